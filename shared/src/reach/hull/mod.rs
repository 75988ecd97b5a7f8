//! Incremental 3-D convex hull of the certified ignition points.
//!
//! The reachable set grows one accepted point at a time (up to ~10^4 points),
//! so the hull is maintained by beneath-beyond insertion: a new point that lies
//! beyond some facet removes the facets it sees and is joined to their horizon.
//! Existing crates did not fit: `chull` and `parry3d` rebuild from a batch of
//! points (no insertion, no serde of the hull), `qhull` binds a C library.
//!
//! Robustness comes from these choices:
//! - a point is added only if it lies beyond some facet plane by more than
//!   `RELATIVE_TOLERANCE * (largest |coordinate| seen)`; points closer to the
//!   hull (duplicates, points on a facet) leave it unchanged;
//! - which facets an added point sees is decided by Shewchuk's exact
//!   orientation predicate (`robust::orient3d`), so rounding never makes the
//!   hull non-convex and every new face is a true hull face, however thin;
//! - facet normals are computed in double-double, so even needle and cap
//!   faces have planes that pass through their own corners;
//! - the set of facets removed for a new point is grown face by face and kept
//!   a topological disk at every step, so its boundary is one simple cycle and
//!   the surface stays a closed triangulated sphere;
//! - while the points span less than 3-D (one point, a segment, a planar
//!   polygon, decided with the tolerance) the hull keeps only the
//!   lower-dimensional extreme points; the first point off their plane starts
//!   the 3-D hull from them, so degenerate prefixes never make faces.
//!
//! Every inserted point is kept (an inner point still has a certifying
//! trajectory) and vertices are reported as indices into that list.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

mod surface;
pub use surface::{FaceChanges, FaceCursor, FaceId, FaceView};
use surface::{FlagTree, RunningSum};
use thiserror::Error;

use crate::scalar::{add, cross, dot, norm, sub};

/// A point of the reachable-set space (ignition position, metres in practice).
pub type Point = [f64; 3];

/// Distances below this fraction of the largest coordinate magnitude seen count
/// as zero when deciding whether a point extends the hull or the dimension of
/// a degenerate hull: ~10^6 double-precision ulps, far above the rounding of a
/// facet plane and far below any distance that matters for a reachable set.
pub const RELATIVE_TOLERANCE: f64 = 1e-10;

/// Facet normals around a point that deviate less than this (radians) from a
/// common plane make a flat normal cone: the point is not a vertex.
pub const NORMAL_CONE_TOLERANCE: f64 = 1e-9;

/// Plane of a removed face: no point is ever beyond it.
const DEAD_PLANE: [f64; 4] = [0.0, 0.0, 0.0, f64::INFINITY];

/// Why a point could not be added or a stored hull could not be read.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HullError {
    #[error("point {index}: coordinate {axis} is {value}, but hull points must be finite")]
    NonFinitePoint {
        index: usize,
        axis: usize,
        value: f64,
    },
    #[error(
        "point {index}: the region of facets it sees has a boundary that is not one cycle \
         ({reason}); the point was not added"
    )]
    BrokenHorizon { index: usize, reason: String },
    #[error("stored hull: face {face} names point {point}, but only {count} points are stored")]
    FacePointOutOfRange {
        face: usize,
        point: usize,
        count: usize,
    },
    #[error("stored hull: {reason}")]
    BadTopology { reason: String },
}

/// One triangular facet of a full-dimensional hull.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Facet {
    /// Indices into [`Hull::points`], counter-clockwise seen from outside.
    pub vertices: [usize; 3],
    /// Outward unit normal.
    pub normal: [f64; 3],
    /// `normal · x <= offset` for every point `x` of the hull.
    pub offset: f64,
    pub area: f64,
}

/// Where a ray leaves the hull ([`Hull::exit`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Indices into [`Hull::points`] of the facet's corners.
    pub facet: [usize; 3],
    /// Distance along the (unit) direction from the origin.
    pub t: f64,
    /// Barycentric weights of the crossing point in the facet, in the
    /// order of `facet`: nonnegative, summing to one (the nearest point of
    /// the triangle when rounding puts the crossing just outside it).
    pub weights: [f64; 3],
}

/// The hull as plain data for reports (JSON) and plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HullSummary {
    /// Affine dimension of the points (0 for no or one point).
    pub dimension: usize,
    pub volume: f64,
    /// Sum of facet areas; 0 while the hull is not full-dimensional.
    pub surface_area: f64,
    /// Corners of the triangulation: the hull vertices, plus, with exactly
    /// coplanar input, points left on flat facets.
    pub vertices: Vec<[f64; 3]>,
    /// For each vertex, its index into the inserted points (the certifying
    /// trajectory's point).
    pub point_ids: Vec<usize>,
    /// Triangles as indices into `vertices`, counter-clockwise from outside.
    pub faces: Vec<[usize; 3]>,
}

#[derive(Debug, Clone)]
struct Face {
    v: [usize; 3],
    /// `nbr[j]` shares the edge `v[j] -> v[(j + 1) % 3]` (traversed the other way).
    nbr: [usize; 3],
    alive: bool,
    /// Insertion round in which this face joined the visible region.
    mark: u64,
}

/// Incremental convex hull; see the module documentation.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "HullRecord", into = "HullRecord")]
pub struct Hull {
    points: Vec<Point>,
    /// Largest |coordinate| inserted: the scale of rounding errors.
    magnitude: f64,
    dim: usize,
    /// While `dim < 3`: the extreme points (dim 1: the two segment ends, dim 2:
    /// the polygon counter-clockwise about `plane_normal`).
    flat: Vec<usize>,
    line_dir: Point,
    plane_normal: Point,
    faces: Vec<Face>,
    /// `[normal, offset]` per face, kept apart from the topology so the
    /// visibility scan over all faces touches little memory.
    planes: Vec<[f64; 4]>,
    free: Vec<usize>,
    round: u64,
    /// Per point: the last round it became a vertex of the visible region.
    vertex_round: Vec<u64>,
    /// Per point: (round, horizon edge starting at it).
    horizon_slot: Vec<(u64, usize)>,
    // Kept up to date face by face (see the `surface` module).
    /// Per face slot: how many faces it has held.
    serial: Vec<u32>,
    born: Vec<FaceId>,
    died: Vec<FaceId>,
    /// Per point: live faces through it, and one of them.
    incident: Vec<u32>,
    any_face: Vec<usize>,
    /// Corners of the triangulation, unordered, and each one's place there.
    surface: Vec<usize>,
    surface_slot: Vec<u32>,
    /// Per point: whether it is a vertex (the normal-cone test).
    vertex_flags: FlagTree,
    bbox: Option<(Point, Point)>,
    /// Six times the volume: tetrahedra on the hull point `apex`.
    six_volume: RunningSum,
    apex: usize,
    /// Points whose faces changed in the current insertion.
    touched: Vec<usize>,
}

impl Default for Hull {
    fn default() -> Self {
        Self::new()
    }
}

impl Hull {
    pub fn new() -> Self {
        Hull {
            points: Vec::new(),
            magnitude: 0.0,
            dim: 0,
            flat: Vec::new(),
            line_dir: [0.0; 3],
            plane_normal: [0.0; 3],
            faces: Vec::new(),
            planes: Vec::new(),
            free: Vec::new(),
            round: 0,
            vertex_round: Vec::new(),
            horizon_slot: Vec::new(),
            serial: Vec::new(),
            born: Vec::new(),
            died: Vec::new(),
            incident: Vec::new(),
            any_face: Vec::new(),
            surface: Vec::new(),
            surface_slot: Vec::new(),
            vertex_flags: FlagTree::default(),
            bbox: None,
            six_volume: RunningSum::default(),
            apex: 0,
            touched: Vec::new(),
        }
    }

    /// Hull of `points`, inserted in the given order.
    pub fn from_points(points: &[Point]) -> Result<Self, HullError> {
        let mut hull = Hull::new();
        for &p in points {
            hull.insert(p)?;
        }
        Ok(hull)
    }

    /// Adds `p` to the point list; returns whether the hull changed (the point
    /// is beyond the current hull by more than the tolerance).
    pub fn insert(&mut self, p: Point) -> Result<bool, HullError> {
        let index = self.points.len();
        if let Some(axis) = (0..3).find(|&k| !p[k].is_finite()) {
            return Err(HullError::NonFinitePoint {
                index,
                axis,
                value: p[axis],
            });
        }
        self.points.push(p);
        self.vertex_round.push(0);
        self.horizon_slot.push((0, 0));
        self.track_point();
        self.magnitude = p.iter().fold(self.magnitude, |m, c| m.max(c.abs()));
        let changed = match self.dim {
            _ if index == 0 => {
                self.flat = vec![0];
                Ok(true)
            }
            0 => Ok(self.insert_near_point(index)),
            1 => Ok(self.insert_near_line(index)),
            2 => self.insert_near_plane(index),
            _ => self.insert_beyond(index),
        };
        if changed.is_err() {
            self.points.pop();
            self.vertex_round.pop();
            self.horizon_slot.pop();
            self.untrack_point();
        }
        self.settle_touched();
        changed
    }

    /// Every inserted point, in insertion order.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// Affine dimension of the inserted points (0 for none or one).
    pub fn dimension(&self) -> usize {
        self.dim
    }

    /// The distance below which two points, or a point and a plane, coincide.
    pub fn tolerance(&self) -> f64 {
        RELATIVE_TOLERANCE * self.magnitude
    }

    /// Indices of the hull vertices (extreme points) into [`Hull::points`],
    /// ascending.
    ///
    /// With exactly coplanar input (a lattice) a point can be extreme when it
    /// arrives and later end up inside a flat facet or on a straight edge; the
    /// triangulation keeps it ([`Hull::surface_point_ids`]) but it is not a
    /// vertex: its incident facet normals span less than 3-D (no direction has
    /// it as the unique maximizer), up to `NORMAL_CONE_TOLERANCE`.
    pub fn vertex_ids(&self) -> Vec<usize> {
        if self.dim < 3 {
            return self.surface_point_ids();
        }
        self.vertex_flags.ones().collect()
    }

    /// Points the triangulation uses as corners, ascending: the hull vertices
    /// plus any non-extreme points left on flat facets (see
    /// [`Hull::vertex_ids`]).
    pub fn surface_point_ids(&self) -> Vec<usize> {
        if self.dim < 3 {
            let mut ids = self.flat.clone();
            ids.sort_unstable();
            ids.dedup();
            return ids;
        }
        let mut ids = self.surface.clone();
        ids.sort_unstable();
        ids
    }

    /// Hull vertex coordinates, in the order of [`Hull::vertex_ids`].
    pub fn vertices(&self) -> Vec<Point> {
        self.vertex_ids()
            .into_iter()
            .map(|i| self.points[i])
            .collect()
    }

    /// Triangular facets (empty while the hull is not full-dimensional).
    pub fn facets(&self) -> Vec<Facet> {
        self.live_faces()
            .map(|(f, face)| {
                let plane = self.planes[f];
                Facet {
                    vertices: face.v,
                    normal: [plane[0], plane[1], plane[2]],
                    offset: plane[3],
                    area: self.face_area(face.v),
                }
            })
            .collect()
    }

    /// Enclosed volume (0 while the hull is not full-dimensional), kept up
    /// to date by each insertion.
    pub fn volume(&self) -> f64 {
        self.running_volume()
    }

    /// Sum of facet areas (0 while the hull is not full-dimensional).
    pub fn surface_area(&self) -> f64 {
        self.live_faces()
            .map(|(_, face)| self.face_area(face.v))
            .sum()
    }

    /// Whether `p` lies in the hull enlarged by `tol` (in every direction, also
    /// out of the span of a degenerate hull). An empty hull contains nothing.
    pub fn contains(&self, p: Point, tol: f64) -> bool {
        if self.points.is_empty() {
            return false;
        }
        match self.dim {
            0 => norm(sub(p, self.points[self.flat[0]])) <= tol,
            1 => {
                let a = self.points[self.flat[0]];
                let b = self.points[self.flat[1]];
                let ab = sub(b, a);
                let t = (dot(sub(p, a), ab) / dot(ab, ab)).clamp(0.0, 1.0);
                norm(sub(p, add(a, ab.map(|c| c * t)))) <= tol
            }
            2 => {
                let o = self.points[self.flat[0]];
                dot(self.plane_normal, sub(p, o)).abs() <= tol && self.in_polygon(p, tol)
            }
            _ => self
                .live_faces()
                .all(|(f, _)| plane_distance(&self.planes[f], p) <= tol),
        }
    }

    /// Support function: the largest `d · v` over hull points (-inf when empty).
    pub fn support(&self, d: [f64; 3]) -> f64 {
        self.support_vertex(d).map_or(f64::NEG_INFINITY, |(_, s)| s)
    }

    /// The hull vertex attaining [`Hull::support`] (the first one found on ties)
    /// and the support value; `None` when empty.
    pub fn support_vertex(&self, d: [f64; 3]) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        let mut consider = |i: usize| {
            let s = dot(d, self.points[i]);
            if best.is_none_or(|(_, b)| s > b) {
                best = Some((i, s));
            }
        };
        if self.dim < 3 {
            self.flat.iter().for_each(|&i| consider(i));
        } else {
            self.live_faces()
                .for_each(|(_, face)| face.v.iter().for_each(|&i| consider(i)));
        }
        best
    }

    /// Largest distance between two hull vertices (0 when fewer than two).
    pub fn diameter(&self) -> f64 {
        let v = self.vertices();
        let mut d2: f64 = 0.0;
        for (k, a) in v.iter().enumerate() {
            for b in &v[k + 1..] {
                let ab = sub(*a, *b);
                d2 = d2.max(dot(ab, ab));
            }
        }
        d2.sqrt()
    }

    /// Unit vectors orthogonal to the affine span of the points: the directions
    /// in which a degenerate hull can still grow (empty once full-dimensional).
    pub fn span_normals(&self) -> Vec<[f64; 3]> {
        match self.dim {
            0 => vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            1 => {
                let e1 = perpendicular(self.line_dir);
                vec![e1, cross(self.line_dir, e1)]
            }
            2 => vec![self.plane_normal],
            _ => Vec::new(),
        }
    }

    /// Wavefront OBJ: hull vertices, then triangles (a degenerate hull gives its
    /// polygon as one face, or its segment as a line).
    pub fn to_obj(&self) -> String {
        let summary = self.summary();
        let mut obj = format!(
            "# convex hull: {} vertices, volume {:e}\n",
            summary.vertices.len(),
            summary.volume
        );
        for v in &summary.vertices {
            obj.push_str(&format!("v {:e} {:e} {:e}\n", v[0], v[1], v[2]));
        }
        for f in &summary.faces {
            obj.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
        }
        if self.dim == 2 {
            let position: HashMap<usize, usize> = summary
                .point_ids
                .iter()
                .enumerate()
                .map(|(k, &i)| (i, k + 1))
                .collect();
            let polygon: Vec<String> = self.flat.iter().map(|i| position[i].to_string()).collect();
            obj.push_str(&format!("f {}\n", polygon.join(" ")));
        } else if self.dim == 1 {
            obj.push_str("l 1 2\n");
        }
        obj
    }

    pub fn summary(&self) -> HullSummary {
        let point_ids = self.surface_point_ids();
        let position: HashMap<usize, usize> =
            point_ids.iter().enumerate().map(|(k, &i)| (i, k)).collect();
        HullSummary {
            dimension: self.dim,
            volume: self.volume(),
            surface_area: self.surface_area(),
            vertices: point_ids.iter().map(|&i| self.points[i]).collect(),
            faces: self
                .live_faces()
                .map(|(_, f)| f.v.map(|v| position[&v]))
                .collect(),
            point_ids,
        }
    }

    /// Where the ray `origin + t * direction` (`t >= 0`) from a point of the
    /// hull leaves it: the first facet whose plane it crosses, `t` (0 when
    /// the direction points out of the hull at `origin`) and the crossing
    /// point's barycentric weights in that facet. `None` while the hull is
    /// not full-dimensional or for a zero direction. A scan over the
    /// facets: microseconds at 10,000 points, against a subproblem's
    /// tenths of a second.
    pub fn exit(&self, origin: Point, direction: Point) -> Option<Crossing> {
        if self.dim < 3 {
            return None;
        }
        let mut best: Option<([usize; 3], f64)> = None;
        for (v, n, offset) in self.facet_planes() {
            let rate = dot(n, direction);
            if rate <= 0.0 {
                continue;
            }
            let t = ((offset - dot(n, origin)) / rate).max(0.0);
            if best.is_none_or(|(_, b)| t < b) {
                best = Some((v, t));
            }
        }
        let (facet, t) = best?;
        let point: Point = std::array::from_fn(|a| origin[a] + t * direction[a]);
        Some(Crossing {
            facet,
            t,
            weights: barycentric(facet.map(|i| self.points[i]), point),
        })
    }

    /// `(vertices, outward unit normal, offset)` of every facet, without the
    /// area computation of [`Hull::facets`].
    pub(crate) fn facet_planes(&self) -> impl Iterator<Item = ([usize; 3], Point, f64)> + '_ {
        self.live_faces()
            .map(|(f, face)| (face.v, plane_normal(&self.planes[f]), self.planes[f][3]))
    }

    fn live_faces(&self) -> impl Iterator<Item = (usize, &Face)> {
        self.faces.iter().enumerate().filter(|(_, f)| f.alive)
    }

    fn face_area(&self, v: [usize; 3]) -> f64 {
        let [a, b, c] = v.map(|i| self.points[i]);
        0.5 * norm(cross(sub(b, a), sub(c, a)))
    }

    fn insert_near_point(&mut self, i: usize) -> bool {
        let a = self.points[self.flat[0]];
        let offset = sub(self.points[i], a);
        if norm(offset) <= self.tolerance() {
            return false;
        }
        self.dim = 1;
        self.flat = vec![self.flat[0], i];
        self.line_dir = unit(offset);
        true
    }

    fn insert_near_line(&mut self, i: usize) -> bool {
        let eps = self.tolerance();
        let a = self.points[self.flat[0]];
        let b = self.points[self.flat[1]];
        let w = sub(self.points[i], a);
        let t = dot(w, self.line_dir);
        let off_line = sub(w, self.line_dir.map(|c| c * t));
        if norm(off_line) > eps {
            self.dim = 2;
            self.plane_normal = unit(cross(sub(b, a), w));
            self.flat = self.polygon_hull(&[self.flat[0], self.flat[1], i]);
            self.refresh_plane_normal();
            return true;
        }
        if t < -eps {
            self.flat[0] = i;
        } else if t > dot(sub(b, a), self.line_dir) + eps {
            self.flat[1] = i;
        } else {
            return false;
        }
        self.line_dir = unit(sub(self.points[self.flat[1]], self.points[self.flat[0]]));
        true
    }

    fn insert_near_plane(&mut self, i: usize) -> Result<bool, HullError> {
        let eps = self.tolerance();
        let p = self.points[i];
        let o = self.points[self.flat[0]];
        if dot(self.plane_normal, sub(p, o)).abs() > eps {
            return self.start_solid(i);
        }
        if self.in_polygon(p, eps) {
            return Ok(false);
        }
        let mut ids = self.flat.clone();
        ids.push(i);
        self.flat = self.polygon_hull(&ids);
        self.refresh_plane_normal();
        Ok(true)
    }

    /// Plane normal from the whole polygon (Newell's method): the first three
    /// points may be nearly collinear, the polygon only gets rounder.
    fn refresh_plane_normal(&mut self) {
        let o = self.points[self.flat[0]];
        let mut n = [0.0; 3];
        for k in 0..self.flat.len() {
            let a = sub(self.points[self.flat[k]], o);
            let b = sub(self.points[self.flat[(k + 1) % self.flat.len()]], o);
            n = add(n, cross(a, b));
        }
        if norm(n) > 0.0 {
            self.plane_normal = unit(n);
        }
    }

    /// In-plane coordinates along two axes orthogonal to the plane normal,
    /// oriented so that counter-clockwise in them is counter-clockwise about it.
    fn plane_axes(&self) -> (Point, Point) {
        let e1 = perpendicular(self.plane_normal);
        (e1, cross(self.plane_normal, e1))
    }

    /// Extreme points of coplanar `ids` (Andrew's monotone chain), counter-
    /// clockwise about the plane normal; points within tolerance of an edge
    /// are dropped.
    fn polygon_hull(&self, ids: &[usize]) -> Vec<usize> {
        let eps = self.tolerance();
        let (e1, e2) = self.plane_axes();
        let mut pts: Vec<(f64, f64, usize)> = ids
            .iter()
            .map(|&i| (dot(self.points[i], e1), dot(self.points[i], e2), i))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        // `b` is kept after `a` only if it is strictly left of `a -> c` by more
        // than the tolerance.
        let keeps = |a: (f64, f64, usize), b: (f64, f64, usize), c: (f64, f64, usize)| {
            let area2 = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
            area2 > eps * (c.0 - a.0).hypot(c.1 - a.1)
        };
        let mut chain: Vec<(f64, f64, usize)> = Vec::with_capacity(pts.len() + 1);
        for pass in 0..2 {
            let start = chain.len();
            let ordered: Box<dyn Iterator<Item = &(f64, f64, usize)>> = if pass == 0 {
                Box::new(pts.iter())
            } else {
                Box::new(pts.iter().rev())
            };
            for &p in ordered {
                while chain.len() >= start + 2
                    && !keeps(chain[chain.len() - 2], chain[chain.len() - 1], p)
                {
                    chain.pop();
                }
                chain.push(p);
            }
            chain.pop();
        }
        let mut out: Vec<usize> = chain.into_iter().map(|p| p.2).collect();
        out.dedup();
        out
    }

    fn in_polygon(&self, p: Point, tol: f64) -> bool {
        let (e1, e2) = self.plane_axes();
        let q = (dot(p, e1), dot(p, e2));
        let m = self.flat.len();
        (0..m).all(|k| {
            let a = self.points[self.flat[k]];
            let b = self.points[self.flat[(k + 1) % m]];
            let (a, b) = ((dot(a, e1), dot(a, e2)), (dot(b, e1), dot(b, e2)));
            let area2 = (b.0 - a.0) * (q.1 - a.1) - (b.1 - a.1) * (q.0 - a.0);
            area2 >= -tol * (b.0 - a.0).hypot(b.1 - a.1)
        })
    }

    /// The first point off the plane: a tetrahedron on the widest triangle of
    /// the polygon, then the other polygon vertices inserted into it.
    fn start_solid(&mut self, apex: usize) -> Result<bool, HullError> {
        let polygon = self.flat.clone();
        let pt = |i: usize| self.points[i];
        let a = polygon[0];
        let far = |from: &dyn Fn(usize) -> f64| {
            polygon
                .iter()
                .copied()
                .max_by(|&x, &y| from(x).total_cmp(&from(y)))
                .unwrap_or(a)
        };
        let b = far(&|i| norm(sub(pt(i), pt(a))));
        let ab = sub(pt(b), pt(a));
        let c = far(&|i| norm(cross(ab, sub(pt(i), pt(a)))));
        // orient3d is positive when the apex is below a, b, c seen
        // counter-clockwise, i.e. when (a, b, c, apex) has negative volume.
        let six_volume =
            -robust::orient3d(coord(pt(a)), coord(pt(b)), coord(pt(c)), coord(pt(apex)));
        if a == b || c == a || c == b || six_volume == 0.0 {
            // Only reachable if rounding collapsed the polygon: stay planar.
            return Ok(false);
        }
        let (b, c) = if six_volume > 0.0 { (b, c) } else { (c, b) };
        let d = apex;
        // Faces and neighbours of the tetrahedron a, b, c, d (positive volume).
        let tetra = [[a, c, b], [a, b, d], [b, c, d], [c, a, d]];
        self.faces.clear();
        self.planes.clear();
        self.free.clear();
        for v in tetra {
            self.faces.push(Face {
                v,
                nbr: [0; 3],
                alive: true,
                mark: 0,
            });
            self.planes.push(self.plane_of(v));
        }
        self.link_all_faces()?;
        self.apex = a;
        for f in 0..4 {
            self.face_born(f);
        }
        self.dim = 3;
        self.flat.clear();
        for i in polygon {
            if i != a && i != b && i != c {
                self.insert_beyond(i)?;
            }
        }
        Ok(true)
    }

    /// Neighbour links from the face vertex triples (used to start a hull and
    /// to read a stored one); checks that every edge has exactly one twin.
    fn link_all_faces(&mut self) -> Result<(), HullError> {
        let mut edge_face: HashMap<(usize, usize), usize> = HashMap::new();
        for (f, face) in self.faces.iter().enumerate() {
            for j in 0..3 {
                let edge = (face.v[j], face.v[(j + 1) % 3]);
                if edge_face.insert(edge, f).is_some() {
                    return Err(HullError::BadTopology {
                        reason: format!("edge {} -> {} belongs to two faces", edge.0, edge.1),
                    });
                }
            }
        }
        for f in 0..self.faces.len() {
            for j in 0..3 {
                let v = self.faces[f].v;
                let twin = (v[(j + 1) % 3], v[j]);
                self.faces[f].nbr[j] =
                    *edge_face.get(&twin).ok_or_else(|| HullError::BadTopology {
                        reason: format!(
                            "edge {} -> {} of face {f} has no opposite face",
                            v[j],
                            v[(j + 1) % 3]
                        ),
                    })?;
            }
        }
        Ok(())
    }

    fn plane_of(&self, v: [usize; 3]) -> [f64; 4] {
        let [a, b, c] = v.map(|i| self.points[i]);
        let n = unit(triangle_normal(a, b, c));
        let offset = (dot(n, a) + dot(n, b) + dot(n, c)) / 3.0;
        [n[0], n[1], n[2], offset]
    }

    /// Beneath-beyond step for a full-dimensional hull.
    fn insert_beyond(&mut self, i: usize) -> Result<bool, HullError> {
        let p = self.points[i];
        let eps = self.tolerance();
        // Points within tolerance of the hull are not added (a hull of
        // near-duplicates would be all slivers); beyond that, the topology
        // follows exact predicates.
        let Some(seed) = self
            .climb_to_visible(p, eps)
            .or_else(|| self.most_visible(p, eps))
            .filter(|&f| self.is_beyond(f, p))
        else {
            return Ok(false);
        };

        self.round += 1;
        let round = self.round;
        let region = self.visible_region(seed, i, round);
        let horizon = self.horizon_cycle(i, &region, round)?;
        let m = horizon.len();
        for &f in &region {
            self.face_died(f);
            self.faces[f].alive = false;
            self.planes[f] = DEAD_PLANE;
            self.free.push(f);
        }
        let new_ids: Vec<usize> = (0..m)
            .map(|_| {
                self.free.pop().unwrap_or_else(|| {
                    self.faces.push(Face {
                        v: [0; 3],
                        nbr: [0; 3],
                        alive: false,
                        mark: 0,
                    });
                    self.planes.push(DEAD_PLANE);
                    self.faces.len() - 1
                })
            })
            .collect();
        for (k, &(a, b, outside)) in horizon.iter().enumerate() {
            let id = new_ids[k];
            let v = [a, b, i];
            self.faces[id] = Face {
                v,
                nbr: [outside, new_ids[(k + 1) % m], new_ids[(k + m - 1) % m]],
                alive: true,
                mark: 0,
            };
            self.planes[id] = self.plane_of(v);
            let out = &mut self.faces[outside];
            if let Some(j) = (0..3).find(|&j| out.v[j] == b && out.v[(j + 1) % 3] == a) {
                out.nbr[j] = id;
            }
        }
        for &id in &new_ids {
            self.face_born(id);
        }
        Ok(true)
    }

    /// A face `p` sees, found by walking from the newest face to neighbours
    /// further below `p`; `None` at a local maximum it does not see (the walk
    /// is only a shortcut: [`Hull::most_visible`] decides then).
    fn climb_to_visible(&self, p: Point, eps: f64) -> Option<usize> {
        let mut f = self.faces.iter().rposition(|face| face.alive)?;
        let mut d = plane_distance(&self.planes[f], p);
        while d <= eps {
            let (next, next_d) = self.faces[f]
                .nbr
                .iter()
                .map(|&g| (g, plane_distance(&self.planes[g], p)))
                .max_by(|a, b| a.1.total_cmp(&b.1))?;
            if next_d <= d {
                return None;
            }
            (f, d) = (next, next_d);
        }
        Some(f)
    }

    /// The face `p` is furthest beyond, if it is beyond any by more than `eps`.
    fn most_visible(&self, p: Point, eps: f64) -> Option<usize> {
        let mut seed = None;
        let mut seed_distance = eps;
        for (f, plane) in self.planes.iter().enumerate() {
            let d = plane_distance(plane, p);
            if d > seed_distance {
                seed_distance = d;
                seed = Some(f);
            }
        }
        seed
    }

    /// Faces `p` is strictly beyond (exact orientation test), grown from
    /// `seed`. The region is kept a disk: a face joins if it shares two edges
    /// with the region, or one edge and its third vertex is not yet on the
    /// region (otherwise it would pinch the region into an annulus; it is
    /// retried after the region has grown). With exact predicates the visible
    /// set of a convex hull is a disk anyway; the rule guards the topology.
    fn visible_region(&mut self, seed: usize, i: usize, round: u64) -> Vec<usize> {
        let p = self.points[i];
        let mut region = Vec::new();
        let mut pending = Vec::new();
        self.join_region(seed, round, &mut region, &mut pending);
        self.grow_region(&mut region, pending, round, &|hull, f| hull.is_beyond(f, p));
        region
    }

    /// Whether `p` lies strictly on the outer side of face `f`, decided
    /// exactly (Shewchuk's adaptive orientation predicate): rounding can never
    /// make the hull non-convex, however thin its faces.
    fn is_beyond(&self, f: usize, p: Point) -> bool {
        let [a, b, c] = self.faces[f].v.map(|v| coord(self.points[v]));
        robust::orient3d(a, b, c, coord(p)) < 0.0
    }

    /// Adds the `wanted` faces reachable from `pending` while the region stays
    /// a disk (see [`Hull::visible_region`]).
    fn grow_region(
        &mut self,
        region: &mut Vec<usize>,
        mut pending: Vec<usize>,
        round: u64,
        wanted: &dyn Fn(&Hull, usize) -> bool,
    ) {
        loop {
            let mut grew = false;
            let mut k = 0;
            while k < pending.len() {
                let f = pending[k];
                let face = &self.faces[f];
                if face.mark == round || !wanted(self, f) {
                    pending.swap_remove(k);
                    continue;
                }
                let shared: Vec<usize> = (0..3)
                    .filter(|&j| self.faces[face.nbr[j]].mark == round)
                    .collect();
                let admissible = match shared.len() {
                    1 => self.vertex_round[face.v[(shared[0] + 2) % 3]] != round,
                    2 => true,
                    // Three shared edges would close the surface: p cannot see
                    // every face of a convex hull.
                    3 => {
                        pending.swap_remove(k);
                        continue;
                    }
                    _ => false,
                };
                if admissible {
                    pending.swap_remove(k);
                    self.join_region(f, round, region, &mut pending);
                    grew = true;
                } else {
                    k += 1;
                }
            }
            if !grew {
                break;
            }
        }
    }

    /// Edges `(a, b, face beyond)` of the region's boundary, oriented as in
    /// the region's faces.
    fn boundary_edges(&self, region: &[usize], round: u64) -> Vec<(usize, usize, usize)> {
        let mut edges = Vec::new();
        for &f in region {
            let face = &self.faces[f];
            for j in 0..3 {
                let nb = face.nbr[j];
                if self.faces[nb].mark != round {
                    edges.push((face.v[j], face.v[(j + 1) % 3], nb));
                }
            }
        }
        edges
    }

    fn join_region(
        &mut self,
        f: usize,
        round: u64,
        region: &mut Vec<usize>,
        pending: &mut Vec<usize>,
    ) {
        self.faces[f].mark = round;
        region.push(f);
        for k in 0..3 {
            self.vertex_round[self.faces[f].v[k]] = round;
            let nb = self.faces[f].nbr[k];
            if self.faces[nb].mark != round {
                pending.push(nb);
            }
        }
    }

    /// Boundary edges of the region, ordered into the cycle `(a, b, outside
    /// face)` with each edge oriented as in the removed face.
    fn horizon_cycle(
        &mut self,
        index: usize,
        region: &[usize],
        round: u64,
    ) -> Result<Vec<(usize, usize, usize)>, HullError> {
        let edges = self.boundary_edges(region, round);
        let broken = |reason: String| HullError::BrokenHorizon { index, reason };
        for (e, &(a, _, _)) in edges.iter().enumerate() {
            if self.horizon_slot[a].0 == round {
                return Err(broken(format!("vertex {a} starts two boundary edges")));
            }
            self.horizon_slot[a] = (round, e);
        }
        let mut cycle = Vec::with_capacity(edges.len());
        let mut e = 0;
        while cycle.len() < edges.len() {
            cycle.push(edges[e]);
            let (slot_round, next) = self.horizon_slot[edges[e].1];
            if slot_round != round {
                return Err(broken(format!("boundary ends at vertex {}", edges[e].1)));
            }
            e = next;
            if e == 0 {
                break;
            }
        }
        if cycle.len() != edges.len() || e != 0 || edges.is_empty() {
            return Err(broken(format!(
                "{} boundary edges form several cycles",
                edges.len()
            )));
        }
        Ok(cycle)
    }
}

fn coord(p: Point) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn plane_distance(plane: &[f64; 4], p: Point) -> f64 {
    plane[0] * p[0] + plane[1] * p[1] + plane[2] * p[2] - plane[3]
}

/// `(b - a) × (c - a)` to about full precision of the result, however thin
/// the triangle: the edge differences are kept exactly (hi + lo) and the
/// products are summed in double-double. In plain arithmetic the result of
/// a needle or cap triangle has a relative error of ulp / altitude, and its
/// plane misses its own far vertex by more than the hull tolerance.
fn triangle_normal(a: Point, b: Point, c: Point) -> Point {
    let e1 = [0, 1, 2].map(|k| two_sum(b[k], -a[k]));
    let e2 = [0, 1, 2].map(|k| two_sum(c[k], -a[k]));
    let component = |i: usize, j: usize| {
        // e1[i] e2[j] - e1[j] e2[i]
        let (p, pe) = two_product(e1[i].0, e2[j].0);
        let (q, qe) = two_product(e1[j].0, e2[i].0);
        let (s, se) = two_sum(p, -q);
        let small =
            pe - qe + e1[i].0 * e2[j].1 + e1[i].1 * e2[j].0 - e1[j].0 * e2[i].1 - e1[j].1 * e2[i].0;
        s + (se + small)
    };
    [component(1, 2), component(2, 0), component(0, 1)]
}

/// `a + b = s + e` exactly (Knuth).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `a b = p + e` exactly (fused multiply-add).
fn two_product(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

fn plane_normal(plane: &[f64; 4]) -> Point {
    [plane[0], plane[1], plane[2]]
}

fn unit(v: Point) -> Point {
    let n = norm(v);
    if n > 0.0 {
        v.map(|c| c / n)
    } else {
        v
    }
}

/// A unit vector orthogonal to the unit vector `n`.
fn perpendicular(n: Point) -> Point {
    let k = (0..3)
        .min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap_or(0);
    let mut axis = [0.0; 3];
    axis[k] = 1.0;
    unit(cross(n, axis))
}

/// Stored form: the points and the triangles; everything else is derived,
/// but for the running volume sum, kept so that a restored hull reports the
/// same volume to the last bit (it is checked against the faces).
#[derive(Serialize, Deserialize)]
struct HullRecord {
    points: Vec<Point>,
    faces: Vec<[usize; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    volume_sum: Option<VolumeSum>,
}

#[derive(Serialize, Deserialize)]
struct VolumeSum {
    apex: usize,
    sum: f64,
    carry: f64,
}

impl From<Hull> for HullRecord {
    fn from(hull: Hull) -> Self {
        let volume_sum = (hull.dim == 3).then(|| {
            let (sum, carry) = hull.six_volume.parts();
            VolumeSum {
                apex: hull.apex,
                sum,
                carry,
            }
        });
        HullRecord {
            faces: hull.live_faces().map(|(_, f)| f.v).collect(),
            points: hull.points,
            volume_sum,
        }
    }
}

impl TryFrom<HullRecord> for Hull {
    type Error = HullError;

    fn try_from(record: HullRecord) -> Result<Self, HullError> {
        if record.faces.is_empty() {
            // A degenerate hull is a function of its points in order.
            let hull = Hull::from_points(&record.points)?;
            if hull.dim == 3 {
                return Err(HullError::BadTopology {
                    reason: "no faces stored, but the points span three dimensions".into(),
                });
            }
            return Ok(hull);
        }
        let mut hull = Hull::new();
        for (index, p) in record.points.iter().enumerate() {
            if let Some(axis) = (0..3).find(|&k| !p[k].is_finite()) {
                return Err(HullError::NonFinitePoint {
                    index,
                    axis,
                    value: p[axis],
                });
            }
            hull.magnitude = p.iter().fold(hull.magnitude, |m, c| m.max(c.abs()));
        }
        let count = record.points.len();
        let mut is_vertex = vec![false; count];
        for (face, v) in record.faces.iter().enumerate() {
            if let Some(&point) = v.iter().find(|&&i| i >= count) {
                return Err(HullError::FacePointOutOfRange { face, point, count });
            }
            v.iter().for_each(|&i| is_vertex[i] = true);
        }
        let vertices = is_vertex.iter().filter(|&&b| b).count();
        if record.faces.len() + 4 != 2 * vertices {
            return Err(HullError::BadTopology {
                reason: format!(
                    "{} faces on {vertices} vertices is not a triangulated sphere (needs {})",
                    record.faces.len(),
                    (2 * vertices).saturating_sub(4)
                ),
            });
        }
        hull.points = record.points;
        hull.vertex_round = vec![0; count];
        hull.horizon_slot = vec![(0, 0); count];
        for _ in 0..count {
            hull.track_point();
        }
        hull.dim = 3;
        hull.faces = record
            .faces
            .iter()
            .map(|&v| Face {
                v,
                nbr: [0; 3],
                alive: true,
                mark: 0,
            })
            .collect();
        hull.planes = record.faces.iter().map(|&v| hull.plane_of(v)).collect();
        hull.link_all_faces()?;
        hull.apex = record.faces[0][0];
        for f in 0..hull.faces.len() {
            hull.face_born(f);
        }
        hull.settle_touched();
        let volume = hull.volume();
        if volume.is_nan() || volume <= 0.0 {
            return Err(HullError::BadTopology {
                reason: format!("faces enclose volume {volume}; they must face outward"),
            });
        }
        if let Some(stored) = record.volume_sum {
            let stored_volume = (stored.sum + stored.carry) / 6.0;
            if stored.apex >= count || (stored_volume - volume).abs() > 1e-9 * volume {
                return Err(HullError::BadTopology {
                    reason: format!(
                        "stored volume {stored_volume} does not match the faces' {volume}"
                    ),
                });
            }
            hull.apex = stored.apex;
            hull.six_volume = RunningSum::from_parts(stored.sum, stored.carry);
        }
        Ok(hull)
    }
}

/// Barycentric weights of the point of triangle `t` nearest to `p` in the
/// triangle's plane, clipped to the triangle and renormalized (a crossing
/// found through a neighbouring facet's plane lies outside this one by
/// rounding only). A degenerate triangle gives its first corner.
fn barycentric(t: [Point; 3], p: Point) -> [f64; 3] {
    let e1 = sub(t[1], t[0]);
    let e2 = sub(t[2], t[0]);
    let r = sub(p, t[0]);
    let (a, b, c) = (dot(e1, e1), dot(e1, e2), dot(e2, e2));
    let (f, g) = (dot(e1, r), dot(e2, r));
    let det = a * c - b * b;
    if det.is_nan() || det <= f64::EPSILON * a * c {
        return [1.0, 0.0, 0.0];
    }
    let u = (c * f - b * g) / det;
    let v = (a * g - b * f) / det;
    let w = [(1.0 - u - v).max(0.0), u.max(0.0), v.max(0.0)];
    let total: f64 = w.iter().sum();
    w.map(|x| x / total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Internal topology: every live face's neighbour is live and links back
    /// across the same edge, reversed; dead faces are exactly the free list.
    fn assert_linked(hull: &Hull) {
        for (f, face) in hull.faces.iter().enumerate() {
            if !face.alive {
                assert!(hull.free.contains(&f), "dead face {f} not free");
                assert_eq!(hull.planes[f], DEAD_PLANE);
                continue;
            }
            for j in 0..3 {
                let (a, b) = (face.v[j], face.v[(j + 1) % 3]);
                let g = &hull.faces[face.nbr[j]];
                assert!(g.alive, "face {f} links to a dead face");
                let k = (0..3).find(|&k| g.v[k] == b && g.v[(k + 1) % 3] == a);
                assert!(
                    k.is_some_and(|k| g.nbr[k] == f),
                    "edge {a}-{b} of face {f} not linked back"
                );
            }
        }
    }

    /// The vertex test of [`Hull::vertex_ids`] as one pass over every face.
    fn vertex_ids_by_scan(hull: &Hull) -> Vec<usize> {
        let n = hull.points.len();
        let mut first: Vec<Option<Point>> = vec![None; n];
        let mut other: Vec<(f64, Point)> = vec![(f64::INFINITY, [0.0; 3]); n];
        for (f, face) in hull.live_faces() {
            let normal = plane_normal(&hull.planes[f]);
            for &v in &face.v {
                let n0 = *first[v].get_or_insert(normal);
                let alignment = dot(n0, normal);
                if alignment < other[v].0 {
                    other[v] = (alignment, normal);
                }
            }
        }
        let axis: Vec<Option<Point>> = (0..n)
            .map(|v| first[v].map(|n0| cross(n0, other[v].1)))
            .map(|k| k.filter(|k| norm(*k) > NORMAL_CONE_TOLERANCE).map(unit))
            .collect();
        let mut thickness = vec![0.0f64; n];
        for (f, face) in hull.live_faces() {
            let normal = plane_normal(&hull.planes[f]);
            for &v in &face.v {
                if let Some(k) = axis[v] {
                    thickness[v] = thickness[v].max(dot(normal, k).abs());
                }
            }
        }
        (0..n)
            .filter(|&v| thickness[v] > NORMAL_CONE_TOLERANCE)
            .collect()
    }

    /// What the hull keeps up to date, recomputed from its faces.
    fn assert_bookkeeping(hull: &Hull) {
        let vertices = vertex_ids_by_scan(hull);
        assert_eq!(hull.vertex_ids(), vertices);
        assert_eq!(hull.vertex_count(), vertices.len());
        for (k, &v) in vertices.iter().enumerate() {
            assert_eq!(hull.vertex_at(k), Some(v));
        }
        let mut corners: Vec<usize> = hull.live_faces().flat_map(|(_, f)| f.v).collect();
        corners.sort_unstable();
        corners.dedup();
        assert_eq!(hull.surface_point_ids(), corners);
        let apex = hull.points[corners[0]];
        let six: f64 = hull
            .live_faces()
            .map(|(_, f)| {
                let [a, b, c] = f.v.map(|v| sub(hull.points[v], apex));
                dot(a, cross(b, c))
            })
            .sum();
        assert!((hull.volume() - six / 6.0).abs() <= 1e-12 * six.abs());
        let (lo, hi) = hull.bounding_box().unwrap();
        for k in 0..3 {
            let coords = corners.iter().map(|&v| hull.points[v][k]);
            assert_eq!(lo[k], coords.clone().fold(f64::INFINITY, f64::min));
            assert_eq!(hi[k], coords.fold(f64::NEG_INFINITY, f64::max));
        }
        // The journal's live faces are the live faces.
        let changes = hull.face_changes(FaceCursor::default());
        let mut live: Vec<[usize; 3]> = changes
            .born
            .iter()
            .filter_map(|&id| hull.face(id).map(|f| f.vertices))
            .collect();
        let mut expected: Vec<[usize; 3]> = hull.live_faces().map(|(_, f)| f.v).collect();
        live.sort_unstable();
        expected.sort_unstable();
        assert_eq!(live, expected);
        // Support by ascent equals the scan's value.
        for d in [[1.0, 0.2, -0.3], [-0.4, 0.9, 0.1], [0.0, 0.0, -1.0]] {
            let d = unit(d);
            let (_, by_scan) = hull.support_vertex(d).unwrap();
            let (_, by_ascent) = hull.support_vertex_from(corners[0], d).unwrap();
            assert_eq!(by_scan, by_ascent);
        }
    }

    #[test]
    fn kept_up_to_date_state_matches_a_recomputation() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut hull = Hull::new();
        for k in 0..3000 {
            let v: Point = [0, 1, 2].map(|_| 2.0 * rng.random::<f64>() - 1.0);
            let r = norm(v).max(1e-3);
            // Sphere points, interior points and a lattice (flat facets,
            // points on edges that stop being vertices).
            let p = match k % 4 {
                0 => v.map(|c| 3.0 * c / r),
                1 => v.map(|c| 0.5 * c),
                2 => v.map(|c| (c * 2.0).round()),
                _ => v.map(|c| 2.9 * c / r),
            };
            hull.insert(p).unwrap();
            if hull.dimension() == 3 && (k < 100 || k % 37 == 0) {
                assert_bookkeeping(&hull);
            }
        }
        assert_bookkeeping(&hull);
    }

    #[test]
    fn neighbour_links_stay_consistent_through_insertions() {
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        let mut hull = Hull::new();
        for k in 0..2000 {
            // Mix of sphere points, interior points and near-duplicates.
            let v: Point = [0, 1, 2].map(|_| 2.0 * rng.random::<f64>() - 1.0);
            let r = norm(v).max(1e-3);
            let p = match k % 3 {
                0 => v.map(|c| c / r),
                1 => v.map(|c| 0.5 * c),
                _ => {
                    let q = hull.points()[rng.random_range(0..hull.points().len())];
                    q.map(|c| c + 1e-9 * (rng.random::<f64>() - 0.5))
                }
            };
            hull.insert(p).unwrap();
            if hull.dimension() == 3 && k % 97 == 0 {
                assert_linked(&hull);
            }
        }
        assert_linked(&hull);
        let restored: Hull = serde_json::from_str(&serde_json::to_string(&hull).unwrap()).unwrap();
        assert_linked(&restored);
    }

    #[test]
    fn needle_facet_plane_passes_through_its_corners() {
        // A needle from a stress run: two corners 7e-9 apart, the third 1.5
        // away. The plain cross product from the far corner tilts the plane
        // by ~2e-8; the double-double one keeps every corner on it.
        let corners = [
            [
                -0.2197093510654137,
                -0.9492680021641239,
                -0.22498457974214106,
            ],
            [0.8154130779381326, -0.18857726670936, 0.5473025916327162],
            [0.8154130823740073, -0.1885772629583161, 0.5473025955686015],
        ];
        let miss = |n: Point| {
            let n = unit(n);
            let d = corners.map(|v| dot(n, v));
            let mean = (d[0] + d[1] + d[2]) / 3.0;
            d.iter().map(|x| (x - mean).abs()).fold(0.0, f64::max)
        };
        let [a, b, c] = corners;
        assert!(miss(triangle_normal(a, b, c)) < 1e-15);
        assert!(miss(cross(sub(b, a), sub(c, a))) > 1e-12);
    }
}
