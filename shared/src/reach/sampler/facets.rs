//! Every inner facet's gap, kept up to date from the hull's face journal and
//! the dual's changes, so that a decision costs what changed, not a pass over
//! every facet:
//!
//! - a facet is evaluated (one outer-support query) when it is born, and
//!   again only when the dual facet that attained its support dies or moves,
//!   or, for a support no dual facet attains (unbounded), when the dual
//!   changes at all;
//! - two max-heaps with lazy deletion answer "best open facet" (unbounded
//!   first by area, then by gap; the lower slot on a tie, as a scan in slot
//!   order would) and "largest gap"; an entry is stale once its facet died or
//!   was re-evaluated, and is dropped when it reaches the top. The heaps are
//!   rebuilt when stale entries outnumber live ones.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap, HashSet};

use super::outer::{DualChange, OuterEstimate};
use crate::reach::hull::{FaceCursor, FaceId, Hull, Point};

/// One live inner facet as last evaluated.
#[derive(Debug, Clone)]
struct Entry {
    id: FaceId,
    vertices: [usize; 3],
    normal: Point,
    offset: f64,
    area: f64,
    /// Outer support along the normal, and the dual facet attaining it.
    support: f64,
    hit: Option<[usize; 3]>,
    /// Number of the evaluation (unique in the index), so heap entries of
    /// older evaluations, or of the slot's earlier facets, are stale.
    version: u64,
}

impl Entry {
    fn gap(&self) -> f64 {
        self.support - self.offset
    }
}

/// A facet as [`FacetIndex::best_open`] hands it out.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct OpenFacet {
    pub vertices: [usize; 3],
    pub normal: Point,
    pub gap: f64,
    slot: usize,
    version: u64,
}

/// Heap key: a rank (larger first), then the lower slot.
#[derive(Debug, Clone, Copy)]
struct Ranked {
    unbounded: bool,
    value: f64,
    slot: usize,
    version: u64,
}

impl PartialEq for Ranked {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Ranked {}
impl PartialOrd for Ranked {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Ranked {
    fn cmp(&self, other: &Self) -> Ordering {
        self.unbounded
            .cmp(&other.unbounded)
            .then(self.value.total_cmp(&other.value))
            .then(other.slot.cmp(&self.slot))
            .then(self.version.cmp(&other.version))
    }
}

#[derive(Debug, Clone, Default)]
pub(super) struct FacetIndex {
    cursor: FaceCursor,
    points_seen: usize,
    /// Per hull face slot: the facet it holds, as last evaluated.
    slots: Vec<Option<Entry>>,
    live: usize,
    evaluations: u64,
    /// For the next probe: rank (unbounded, area) or (bounded, gap).
    open: BinaryHeap<Ranked>,
    /// For the convergence measure: (bounded, gap), unbounded first.
    gaps: BinaryHeap<Ranked>,
    /// Facets by the dual facet attaining their support.
    by_hit: HashMap<[usize; 3], Vec<FaceId>>,
    /// Facets whose support no dual facet attains.
    unblamed: Vec<FaceId>,
}

impl FacetIndex {
    /// Whether `hull` is not the hull this index followed.
    pub(super) fn follows_another(&self, hull: &Hull) -> bool {
        hull.points().len() < self.points_seen || !hull.journal_reaches(self.cursor)
    }

    /// Applies the hull's face journal and the dual's change.
    pub(super) fn sync(&mut self, hull: &Hull, outer: &OuterEstimate, change: &DualChange) {
        self.points_seen = hull.points().len();
        let changes = hull.face_changes(self.cursor);
        for id in changes.died {
            let slot = id.slot as usize;
            if self
                .slots
                .get(slot)
                .and_then(|e| e.as_ref())
                .is_some_and(|e| e.id == *id)
            {
                self.slots[slot] = None;
                self.live -= 1;
            }
        }
        // Re-evaluate what the dual's change invalidated, before adding the
        // new facets (evaluated against the current dual anyway).
        if change.any {
            let mut stale: Vec<FaceId> = std::mem::take(&mut self.unblamed);
            for t in &change.removed {
                if let Some(ids) = self.by_hit.remove(t) {
                    stale.extend(ids);
                }
            }
            for id in stale {
                let slot = id.slot as usize;
                let current = self.slots.get(slot).and_then(|e| e.as_ref());
                if current.is_some_and(|e| e.id == id) {
                    self.evaluate(slot, outer);
                }
            }
        }
        for &id in changes.born {
            if let Some(face) = hull.face(id) {
                let slot = id.slot as usize;
                if self.slots.len() <= slot {
                    self.slots.resize(slot + 1, None);
                }
                if self.slots[slot].as_ref().is_some_and(|e| e.id == id) {
                    continue;
                }
                if self.slots[slot].is_none() {
                    self.live += 1;
                }
                self.slots[slot] = Some(Entry {
                    id,
                    vertices: face.vertices,
                    normal: face.normal,
                    offset: face.offset,
                    area: hull.triangle_area(face.vertices),
                    support: f64::INFINITY,
                    hit: None,
                    version: 0,
                });
                self.evaluate(slot, outer);
            }
        }
        self.cursor = changes.next;
        if self.open.len() > 2 * self.live + 64 || self.gaps.len() > 2 * self.live + 64 {
            self.rebuild_heaps();
        }
    }

    /// Outer support of the facet in `slot`, and its heap entries.
    fn evaluate(&mut self, slot: usize, outer: &OuterEstimate) {
        let entry = self.slots[slot].as_mut().expect("a live facet");
        let (support, hit) = outer.support(entry.normal);
        entry.support = support;
        entry.hit = hit;
        self.evaluations += 1;
        entry.version = self.evaluations;
        match hit {
            Some(t) => self.by_hit.entry(t).or_default().push(entry.id),
            None => self.unblamed.push(entry.id),
        }
        let entry = entry.clone();
        self.push(slot, &entry);
    }

    fn push(&mut self, slot: usize, entry: &Entry) {
        let gap = entry.gap();
        let unbounded = gap.is_infinite();
        self.open.push(Ranked {
            unbounded,
            value: if unbounded { entry.area } else { gap },
            slot,
            version: entry.version,
        });
        self.gaps.push(Ranked {
            unbounded,
            value: if unbounded { 0.0 } else { gap },
            slot,
            version: entry.version,
        });
    }

    fn rebuild_heaps(&mut self) {
        self.open.clear();
        self.gaps.clear();
        let entries: Vec<(usize, Entry)> = self
            .slots
            .iter()
            .enumerate()
            .filter_map(|(s, e)| e.clone().map(|e| (s, e)))
            .collect();
        for (slot, entry) in entries {
            self.push(slot, &entry);
        }
        // Drop the names of facets that died or moved to another dual facet.
        let slots = &self.slots;
        let attains = |id: &FaceId, t: &[usize; 3]| {
            slots
                .get(id.slot as usize)
                .and_then(|e| e.as_ref())
                .is_some_and(|e| e.id == *id && e.hit.as_ref() == Some(t))
        };
        self.by_hit.retain(|t, ids| {
            ids.retain(|id| attains(id, t));
            !ids.is_empty()
        });
    }

    fn current(&self, r: &Ranked) -> Option<&Entry> {
        self.slots
            .get(r.slot)
            .and_then(|e| e.as_ref())
            .filter(|e| e.version == r.version)
    }

    /// The open facet of largest rank: not closed (gap above `tol`), not
    /// probed. Closed and probed facets leave the heap for good (a facet's
    /// gap only changes by a re-evaluation, which pushes it anew).
    pub(super) fn best_open(
        &mut self,
        tol: f64,
        probed: &HashSet<[usize; 3]>,
    ) -> Option<OpenFacet> {
        while let Some(top) = self.open.peek().copied() {
            let Some(entry) = self.current(&top) else {
                self.open.pop();
                continue;
            };
            let gap = entry.gap();
            if gap <= tol || probed.contains(&super::facet_key(entry.vertices)) {
                self.open.pop();
                continue;
            }
            return Some(OpenFacet {
                vertices: entry.vertices,
                normal: entry.normal,
                gap,
                slot: top.slot,
                version: top.version,
            });
        }
        None
    }

    /// Removes a facet handed out by [`FacetIndex::best_open`] from the open
    /// heap (it is probed now).
    pub(super) fn take(&mut self, facet: &OpenFacet) {
        if let Some(top) = self.open.peek() {
            if top.slot == facet.slot && top.version == facet.version {
                self.open.pop();
            }
        }
    }

    /// The largest gap over all live facets (+inf if one is unbounded; 0
    /// with no facets).
    pub(super) fn largest_gap(&mut self) -> f64 {
        while let Some(top) = self.gaps.peek().copied() {
            match self.current(&top) {
                Some(entry) => return entry.gap(),
                None => {
                    self.gaps.pop();
                }
            }
        }
        0.0
    }
}
