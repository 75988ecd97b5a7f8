//! What the hull keeps up to date face by face, so that nothing a caller asks
//! after each insertion costs a pass over every face or point:
//!
//! - a journal of face births and deaths ([`FaceId`], [`Hull::face_changes`]),
//!   from which a follower (the sampler, the outer estimate) updates only
//!   what an insertion touched;
//! - the corners of the triangulation, the strict vertices (the normal-cone
//!   test of [`Hull::vertex_ids`], redone only for the points whose faces
//!   changed) in an order-statistic tree, so the k-th vertex in ascending
//!   order is found in O(log n);
//! - six times the volume as a compensated sum of tetrahedra on a fixed
//!   apex, plus and minus each face as it is born and dies;
//! - the bounding box (the hull only grows, so it only grows).
//!
//! The journal holds 8 bytes per face ever made (about 6 per inserted hull
//! vertex); it is what a follower that falls behind, or starts late, catches
//! up from.

use super::{plane_normal, Hull, NORMAL_CONE_TOLERANCE};
use crate::reach::hull::Point;
use crate::scalar::{cross, dot, norm, sub};

/// One face of the hull's history: a slot is reused after its face dies,
/// the serial tells its tenants apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FaceId {
    pub slot: u32,
    pub serial: u32,
}

/// How far a follower has read the journal.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaceCursor {
    born: usize,
    died: usize,
}

/// Faces born and died since a cursor, in order.
#[derive(Debug)]
pub struct FaceChanges<'a> {
    pub born: &'a [FaceId],
    pub died: &'a [FaceId],
    pub next: FaceCursor,
}

/// A live face as a follower sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceView {
    pub vertices: [usize; 3],
    pub normal: Point,
    pub offset: f64,
}

/// Fenwick tree of 0/1 flags that grows by appending.
#[derive(Debug, Clone, Default)]
pub(super) struct FlagTree {
    flags: Vec<bool>,
    /// 1-based partial sums.
    tree: Vec<u32>,
    total: usize,
}

impl FlagTree {
    pub(super) fn push(&mut self) {
        self.flags.push(false);
        // A new last index i covers (i - lowbit(i), i]: all zeros but the
        // partial sums of the sub-ranges already stored.
        let i = self.flags.len();
        let mut sum = 0;
        let mut j = i - 1;
        let low = i & i.wrapping_neg();
        while j > i - low {
            sum += self.tree[j - 1];
            j -= j & j.wrapping_neg();
        }
        self.tree.push(sum);
    }

    pub(super) fn pop(&mut self) {
        if self.flags.last() == Some(&true) {
            self.set(self.flags.len() - 1, false);
        }
        self.flags.pop();
        self.tree.pop();
    }

    pub(super) fn set(&mut self, index: usize, on: bool) {
        if self.flags[index] == on {
            return;
        }
        self.flags[index] = on;
        self.total = if on { self.total + 1 } else { self.total - 1 };
        let mut i = index + 1;
        while i <= self.tree.len() {
            if on {
                self.tree[i - 1] += 1;
            } else {
                self.tree[i - 1] -= 1;
            }
            i += i & i.wrapping_neg();
        }
    }

    pub(super) fn count(&self) -> usize {
        self.total
    }

    /// Index of the k-th set flag (0-based), if there are more than k.
    pub(super) fn kth(&self, k: usize) -> Option<usize> {
        if k >= self.total {
            return None;
        }
        let n = self.tree.len();
        let mut pos = 0;
        let mut rest = k as u32;
        let mut step = n.next_power_of_two();
        while step > 0 {
            let next = pos + step;
            if next <= n && self.tree[next - 1] <= rest {
                rest -= self.tree[next - 1];
                pos = next;
            }
            step /= 2;
        }
        Some(pos)
    }

    pub(super) fn ones(&self) -> impl Iterator<Item = usize> + '_ {
        self.flags
            .iter()
            .enumerate()
            .filter_map(|(i, &f)| f.then_some(i))
    }
}

/// Compensated running sum (Neumaier).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RunningSum {
    sum: f64,
    carry: f64,
}

impl RunningSum {
    pub(super) fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.carry += (self.sum - t) + x;
        } else {
            self.carry += (x - t) + self.sum;
        }
        self.sum = t;
    }

    pub(super) fn value(&self) -> f64 {
        self.sum + self.carry
    }

    pub(super) fn parts(&self) -> (f64, f64) {
        (self.sum, self.carry)
    }

    pub(super) fn from_parts(sum: f64, carry: f64) -> Self {
        RunningSum { sum, carry }
    }
}

pub(super) const NOT_ON_SURFACE: u32 = u32::MAX;

impl Hull {
    /// Journal entries since `cursor` (all of them for the default cursor).
    pub fn face_changes(&self, cursor: FaceCursor) -> FaceChanges<'_> {
        let born = &self.born[cursor.born.min(self.born.len())..];
        let died = &self.died[cursor.died.min(self.died.len())..];
        FaceChanges {
            born,
            died,
            next: FaceCursor {
                born: self.born.len(),
                died: self.died.len(),
            },
        }
    }

    /// Whether `cursor` was read from this hull's journal (is not past its end).
    pub fn journal_reaches(&self, cursor: FaceCursor) -> bool {
        cursor.born <= self.born.len() && cursor.died <= self.died.len()
    }

    /// The face `id`, if it is still alive.
    pub fn face(&self, id: FaceId) -> Option<FaceView> {
        let slot = id.slot as usize;
        let face = self.faces.get(slot)?;
        (face.alive && self.serial[slot] == id.serial).then(|| FaceView {
            vertices: face.v,
            normal: plane_normal(&self.planes[slot]),
            offset: self.planes[slot][3],
        })
    }

    /// Area of a triangle of hull points.
    pub fn triangle_area(&self, vertices: [usize; 3]) -> f64 {
        self.face_area(vertices)
    }

    /// Corners of the triangulation, unordered (see
    /// [`Hull::surface_point_ids`] for the sorted list).
    pub fn surface_points(&self) -> &[usize] {
        if self.dim < 3 {
            &self.flat
        } else {
            &self.surface
        }
    }

    /// Number of hull vertices ([`Hull::vertex_ids`]`.len()`).
    pub fn vertex_count(&self) -> usize {
        if self.dim < 3 {
            self.surface_point_ids().len()
        } else {
            self.vertex_flags.count()
        }
    }

    /// The k-th hull vertex in ascending order ([`Hull::vertex_ids`]`[k]`).
    pub fn vertex_at(&self, k: usize) -> Option<usize> {
        if self.dim < 3 {
            self.surface_point_ids().get(k).copied()
        } else {
            self.vertex_flags.kth(k)
        }
    }

    /// Smallest box holding the hull: `(lower, upper)` corners; `None` when
    /// empty.
    pub fn bounding_box(&self) -> Option<(Point, Point)> {
        if self.dim == 3 {
            return self.bbox;
        }
        let mut corners = self.flat.iter().map(|&i| self.points[i]);
        let first = corners.next()?;
        Some(corners.fold((first, first), |(lo, hi), v| {
            (
                [0, 1, 2].map(|k| lo[k].min(v[k])),
                [0, 1, 2].map(|k| hi[k].max(v[k])),
            )
        }))
    }

    /// Neighbouring corners of surface point `v` (one per incident face, in
    /// turning order), empty off the surface or while the hull is flat.
    pub fn surface_neighbours(&self, v: usize) -> Vec<usize> {
        if self.dim < 3 || self.incident.get(v).is_none_or(|&n| n == 0) {
            return Vec::new();
        }
        self.faces_around(v)
            .into_iter()
            .map(|f| {
                let face = &self.faces[f];
                let j = face.v.iter().position(|&u| u == v).expect("incident");
                face.v[(j + 1) % 3]
            })
            .collect()
    }

    /// Support vertex by ascent along the surface from `start` (a surface
    /// point): a linear function's local maximum over a convex polytope's
    /// vertices is its maximum, so this equals [`Hull::support_vertex`] up to
    /// rounding ties, in a few steps instead of a pass over every face.
    pub fn support_vertex_from(&self, start: usize, d: Point) -> Option<(usize, f64)> {
        if self.dim < 3 || self.incident.get(start).is_none_or(|&n| n == 0) {
            return self.support_vertex(d);
        }
        let mut best = (start, dot(d, self.points[start]));
        loop {
            let mut moved = false;
            for u in self.surface_neighbours(best.0) {
                let s = dot(d, self.points[u]);
                if s > best.1 || (s == best.1 && u < best.0) {
                    best = (u, s);
                    moved = true;
                }
            }
            if !moved {
                return Some(best);
            }
        }
    }

    /// Where a pass over the faces in slot order first meets surface point
    /// `v`: (slot, corner), the order in which [`Hull::support_vertex`]
    /// breaks ties.
    pub fn scan_order(&self, v: usize) -> (usize, usize) {
        if self.dim < 3 || self.incident.get(v).is_none_or(|&n| n == 0) {
            return (usize::MAX, usize::MAX);
        }
        self.faces_around(v)
            .into_iter()
            .map(|f| {
                (
                    f,
                    self.faces[f]
                        .v
                        .iter()
                        .position(|&u| u == v)
                        .expect("incident"),
                )
            })
            .min()
            .expect("a surface point has faces")
    }

    /// Live faces through surface point `v`, turning about it.
    fn faces_around(&self, v: usize) -> Vec<usize> {
        let start = self.any_face[v];
        let mut around = Vec::with_capacity(8);
        let mut f = start;
        // A closed fan has at most as many faces as the hull.
        for _ in 0..self.faces.len() {
            around.push(f);
            let face = &self.faces[f];
            let j = face.v.iter().position(|&u| u == v).expect("face through v");
            f = face.nbr[j];
            if f == start {
                break;
            }
        }
        around
    }

    /// A point joins the point list.
    pub(super) fn track_point(&mut self) {
        self.incident.push(0);
        self.any_face.push(0);
        self.surface_slot.push(NOT_ON_SURFACE);
        self.vertex_flags.push();
    }

    /// The last point leaves the point list (its insertion failed).
    pub(super) fn untrack_point(&mut self) {
        self.incident.pop();
        self.any_face.pop();
        self.surface_slot.pop();
        self.vertex_flags.pop();
    }

    pub(super) fn face_born(&mut self, slot: usize) {
        if self.serial.len() <= slot {
            self.serial.resize(slot + 1, 0);
        }
        self.serial[slot] += 1;
        self.born.push(FaceId {
            slot: slot as u32,
            serial: self.serial[slot],
        });
        let v = self.faces[slot].v;
        self.six_volume.add(self.six_tetra(v));
        for &p in &v {
            self.incident[p] += 1;
            self.any_face[p] = slot;
            if self.surface_slot[p] == NOT_ON_SURFACE {
                self.surface_slot[p] = self.surface.len() as u32;
                self.surface.push(p);
            }
            self.touched.push(p);
        }
    }

    pub(super) fn face_died(&mut self, slot: usize) {
        self.died.push(FaceId {
            slot: slot as u32,
            serial: self.serial[slot],
        });
        let v = self.faces[slot].v;
        self.six_volume.add(-self.six_tetra(v));
        for &p in &v {
            self.incident[p] -= 1;
            if self.incident[p] == 0 {
                let at = self.surface_slot[p] as usize;
                self.surface.swap_remove(at);
                if let Some(&moved) = self.surface.get(at) {
                    self.surface_slot[moved] = at as u32;
                }
                self.surface_slot[p] = NOT_ON_SURFACE;
            }
            self.touched.push(p);
        }
    }

    /// After an insertion: redo the vertex test of every point whose faces
    /// changed, and widen the bounding box by the new corners.
    pub(super) fn settle_touched(&mut self) {
        let mut touched = std::mem::take(&mut self.touched);
        touched.sort_unstable();
        touched.dedup();
        for &p in &touched {
            let vertex = self.incident[p] > 0 && self.passes_normal_cone_test(p);
            self.vertex_flags.set(p, vertex);
            if self.incident[p] > 0 {
                let x = self.points[p];
                self.bbox = Some(match self.bbox {
                    None => (x, x),
                    Some((lo, hi)) => (
                        [0, 1, 2].map(|k| lo[k].min(x[k])),
                        [0, 1, 2].map(|k| hi[k].max(x[k])),
                    ),
                });
            }
        }
        touched.clear();
        self.touched = touched;
    }

    /// The test of [`Hull::vertex_ids`] for one surface point, over its faces
    /// in slot order as that scan meets them.
    fn passes_normal_cone_test(&self, v: usize) -> bool {
        let mut around = self.faces_around(v);
        around.sort_unstable();
        let normals: Vec<Point> = around
            .iter()
            .map(|&f| plane_normal(&self.planes[f]))
            .collect();
        let n0 = normals[0];
        let mut other = (f64::INFINITY, [0.0; 3]);
        for &n in &normals {
            let alignment = dot(n0, n);
            if alignment < other.0 {
                other = (alignment, n);
            }
        }
        let k = cross(n0, other.1);
        if norm(k) <= NORMAL_CONE_TOLERANCE {
            return false;
        }
        let k = k.map(|c| c / norm(k));
        let thickness = normals.iter().fold(0.0f64, |t, &n| t.max(dot(n, k).abs()));
        thickness > NORMAL_CONE_TOLERANCE
    }

    fn six_tetra(&self, v: [usize; 3]) -> f64 {
        let apex = self.points[self.apex];
        let [a, b, c] = v.map(|i| sub(self.points[i], apex));
        dot(a, cross(b, c))
    }

    /// Volume from the running sum (exact to rounding of the sum's terms).
    pub(super) fn running_volume(&self) -> f64 {
        if self.dim < 3 {
            0.0
        } else {
            self.six_volume.value() / 6.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flag_tree_finds_the_kth_set_flag() {
        let mut t = FlagTree::default();
        let mut plain = Vec::new();
        for i in 0..1000usize {
            t.push();
            plain.push(false);
            if i % 3 == 0 || i % 7 == 0 {
                t.set(i, true);
                plain[i] = true;
            }
            if i % 11 == 0 && i > 5 {
                t.set(i - 5, false);
                plain[i - 5] = false;
            }
        }
        let ones: Vec<usize> = (0..plain.len()).filter(|&i| plain[i]).collect();
        assert_eq!(t.count(), ones.len());
        for (k, &i) in ones.iter().enumerate() {
            assert_eq!(t.kth(k), Some(i));
        }
        assert_eq!(t.kth(ones.len()), None);
        assert_eq!(t.ones().collect::<Vec<_>>(), ones);
    }

    #[test]
    fn running_sum_cancels_exactly_where_plain_summing_drifts() {
        let mut s = RunningSum::default();
        s.add(1e16);
        for _ in 0..1000 {
            s.add(1.0);
        }
        s.add(-1e16);
        assert_eq!(s.value(), 1000.0);
    }
}
