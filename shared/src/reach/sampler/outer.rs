//! The outer estimate in polar-dual form (see the sampler's module
//! documentation), kept so that a change touches only what it changes.
//!
//! Record `k` is always point `k + 1` of the dual hull (point 0 is the
//! origin; a record that bounds nothing is a second copy of the origin), so a
//! dual facet is named by the same vertex triple across a rebuild. A record
//! whose bound a certified point raises moves its dual point towards the
//! origin, which no incremental hull can do: the dual is rebuilt, and the
//! facets named by the same triple before and after (none of them through a
//! raised record) are the same planes, so supports they attained stay exact.
//! Rebuilds are spaced by [`REBUILD_RECORDS_PER_POINT`]; until the next one,
//! a raised record keeps its old bound in the dual (the estimate is then a
//! little tighter than the records allow near it).

use std::collections::{HashMap, HashSet};

use super::{SamplerError, SupportRecord};
use crate::reach::hull::{FaceCursor, FaceId, Hull, Point};
use crate::scalar::{dot, sub};

/// What changed in the dual since the last sync.
#[derive(Debug, Default)]
pub(super) struct DualChange {
    /// Dual facets (vertex triples as the dual hull stores them) that no
    /// longer exist, or whose plane moved.
    pub removed: Vec<[usize; 3]>,
    /// Whether the dual changed at all (supports without a dual facet to
    /// blame must then be recomputed).
    pub any: bool,
}

#[derive(Debug, Clone, Default)]
pub(super) struct OuterEstimate {
    center: Option<Point>,
    /// Per record: the bound used, at least the inner hull's support.
    bounds: Vec<f64>,
    dual: Hull,
    dual_cursor: FaceCursor,
    /// Live dual facets, by journal name and by vertex triple.
    dual_faces: HashMap<FaceId, [usize; 3]>,
    dual_facets: HashSet<[usize; 3]>,
    records_used: usize,
    points_seen: usize,
    /// Hull diameter squared and the number of points it covers.
    diameter: (usize, f64),
    /// Where the inner hull's support ascent starts (a surface point).
    ascent_start: usize,
    /// Records raised since the dual was last rebuilt, and the inner hull's
    /// point count then.
    raised: HashSet<usize>,
    points_at_rebuild: usize,
}

/// A rebuild of the dual costs one insertion per record, so with raises
/// pending it waits until the inner hull has gained one point per this many
/// records (at once while there are fewer): the cost per result stays about
/// this many dual insertions, and the raised bounds reach the estimate within
/// `records / REBUILD_RECORDS_PER_POINT` points.
pub(super) const REBUILD_RECORDS_PER_POINT: usize = 64;

impl OuterEstimate {
    /// Whether `hull` or `records` are not the ones this estimate followed
    /// (fewer points or records than it has seen).
    pub(super) fn follows_another(&self, hull: &Hull, records: &[SupportRecord]) -> bool {
        hull.points().len() < self.points_seen || records.len() < self.records_used
    }

    /// Brings the dual hull up to date with new records and new hull points.
    pub(super) fn sync(
        &mut self,
        hull: &Hull,
        records: &[SupportRecord],
    ) -> Result<DualChange, SamplerError> {
        let center = match self.center {
            Some(c) => c,
            None => {
                let vertices = hull.vertices();
                let k = vertices.len() as f64;
                let c = vertices
                    .iter()
                    .fold([0.0; 3], |m, v| [0, 1, 2].map(|j| m[j] + v[j] / k));
                self.center = Some(c);
                self.points_seen = hull.points().len();
                self.points_at_rebuild = self.points_seen;
                self.dual = Hull::new();
                self.dual.insert([0.0; 3])?;
                c
            }
        };
        let tol = hull.tolerance();
        for x in &hull.points()[self.points_seen..] {
            for (k, (bound, record)) in self.bounds.iter_mut().zip(records).enumerate() {
                let s = dot(record.direction, *x);
                if s > *bound + tol {
                    *bound = s;
                    self.raised.insert(k);
                }
            }
        }
        self.points_seen = hull.points().len();
        let mut change = DualChange::default();
        let gained = self.points_seen - self.points_at_rebuild;
        if !self.raised.is_empty() && gained * REBUILD_RECORDS_PER_POINT >= self.bounds.len() {
            let moved: HashSet<usize> = self.raised.drain().map(|k| k + 1).collect();
            self.points_at_rebuild = self.points_seen;
            let before = std::mem::take(&mut self.dual_facets);
            self.dual = Hull::new();
            self.dual.insert([0.0; 3])?;
            for (record, &bound) in records.iter().zip(&self.bounds) {
                insert_dual(&mut self.dual, center, record.direction, bound)?;
            }
            self.dual_cursor = FaceCursor::default();
            self.dual_faces.clear();
            self.read_dual_journal(&mut Vec::new());
            change.removed = before
                .into_iter()
                .filter(|t| !self.dual_facets.contains(t) || t.iter().any(|v| moved.contains(v)))
                .collect();
            change.any = true;
        }
        for record in &records[self.records_used..] {
            let start = self.ascent_start_for(hull);
            let inner = hull.support_vertex_from(start, record.direction).map_or(
                f64::NEG_INFINITY,
                |(i, s)| {
                    self.ascent_start = i;
                    s
                },
            );
            let bound = record.value.max(inner);
            self.bounds.push(bound);
            insert_dual(&mut self.dual, center, record.direction, bound)?;
            change.any = true;
        }
        self.records_used = records.len();
        self.read_dual_journal(&mut change.removed);
        Ok(change)
    }

    /// Applies the dual hull's journal to the live dual facets; facets
    /// that died are added to `removed`.
    fn read_dual_journal(&mut self, removed: &mut Vec<[usize; 3]>) {
        let changes = self.dual.face_changes(self.dual_cursor);
        for &id in changes.born {
            // A face that already died again is also in `died`: skipped both times.
            if let Some(face) = self.dual.face(id) {
                self.dual_faces.insert(id, face.vertices);
                self.dual_facets.insert(face.vertices);
            }
        }
        for id in changes.died {
            if let Some(t) = self.dual_faces.remove(id) {
                self.dual_facets.remove(&t);
                removed.push(t);
            }
        }
        self.dual_cursor = changes.next;
    }

    fn ascent_start_for(&self, hull: &Hull) -> usize {
        let surface = hull.surface_points();
        if surface.contains(&self.ascent_start) {
            self.ascent_start
        } else {
            surface.first().copied().unwrap_or(0)
        }
    }

    /// Hull diameter, updated with the points added since the last call (the
    /// diameter only grows, and a new largest pair contains a new point).
    pub(super) fn diameter(&mut self, hull: &Hull) -> f64 {
        let (seen, mut d2) = self.diameter;
        if seen > hull.points().len() {
            self.diameter = (0, 0.0);
            return self.diameter(hull);
        }
        // Corners of the triangulation: the vertices plus points on flat
        // facets, which never widen the diameter.
        let corners = hull.surface_points();
        for x in &hull.points()[seen..] {
            for &v in corners {
                let xv = sub(*x, hull.points()[v]);
                d2 = d2.max(dot(xv, xv));
            }
        }
        self.diameter = (hull.points().len(), d2);
        d2.sqrt()
    }

    /// Support value of the outer estimate in unit direction `n` (+inf where
    /// the records do not bound it) and the dual facet attaining it.
    pub(super) fn support(&self, n: Point) -> (f64, Option<[usize; 3]>) {
        let Some(center) = self.center else {
            return (f64::INFINITY, None);
        };
        let tol = self.dual.tolerance();
        let mut gauge = 0.0f64;
        let mut hit = None;
        for (v, m, o) in self.dual.facet_planes() {
            let mn = dot(m, n);
            if mn <= 0.0 {
                continue;
            }
            if o <= tol {
                return (f64::INFINITY, Some(v));
            }
            if mn / o > gauge {
                gauge = mn / o;
                hit = Some(v);
            }
        }
        match hit {
            Some(_) => (dot(n, center) + gauge, hit),
            None => (f64::INFINITY, None),
        }
    }
}

/// Adds the polar point of the halfspace `direction · x <= bound` about
/// `center` to the dual hull: a second origin when the record bounds nothing
/// (the center is inside the hull, so `bound - direction · center > 0`
/// unless rounding says otherwise), so that record k stays dual point k + 1.
fn insert_dual(
    dual: &mut Hull,
    center: Point,
    direction: Point,
    bound: f64,
) -> Result<(), SamplerError> {
    let t = bound - dot(direction, center);
    let point = if t > 0.0 {
        direction.map(|c| c / t)
    } else {
        [0.0; 3]
    };
    dual.insert(point)?;
    Ok(())
}
