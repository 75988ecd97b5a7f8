//! Which subproblem to solve next to grow the reachable set.
//!
//! Three samplers, all seeded and reproducible:
//!
//! - [`SamplerKind::Random`] is the paper's: a uniformly random hull vertex as
//!   origin and a uniformly random unit direction (Marsaglia's method); the
//!   solver maximizes progress along the ray ([`Expansion::Ray`]). Directions
//!   that point back into the set from a vertex waste the subproblem.
//! - [`SamplerKind::Facet`] refines the facet that is furthest from being
//!   settled, in the spirit of Kamenev's estimate-refinement method: the solver
//!   maximizes `n · r(1/2)` for the facet's outward normal `n`
//!   ([`Expansion::Support`]), and the answer is recorded with
//!   [`Sampler::record_support`].
//!
//! Facet ranking. Every recorded support value `s_i` in direction `d_i` says
//! the set lies in `{x : d_i · x <= s_i}`; their intersection is an outer
//! estimate `P_out` of the set (an estimate, because the solver only finds
//! local maxima). For an inner facet with normal `n` and offset `b` the gap is
//! `h_out(n) - b`, how far the set may still extend beyond the facet.
//! `h_out` is computed by polar duality around a fixed interior point `c` of
//! the inner hull: `P_out - c` is the polar of `Q = conv({0} ∪ {d_i / (s_i -
//! d_i · c)})`, so `h_out(n) = n · c + gauge_Q(n)`, the gauge being the largest
//! `(m · n) / o` over the facets `m · y <= o` of `Q` (infinite through a facet
//! with `o = 0`: no record bounds that direction). `Q` is itself an
//! incremental [`Hull`]. The facet with the largest gap is refined next;
//! facets with an unbounded gap (never probed near their normal) come first,
//! largest area first; a facet whose gap is within tolerance of zero is
//! closed (its support came back equal to its offset) and never chosen, and
//! no facet is handed out twice (while the outer estimate is still
//! unbounded, a probed facet's record does not yet close it, and a failed
//! probe would only fail again). When
//! every facet is closed or probed, or the largest gap is below
//! [`EXPLORE_RELATIVE_GAP`] of the diameter, the support solves have reached
//! their local maxima and the sampler explores with the paper's random rays.
//! A record below the support of the inner hull in its direction is raised
//! to it: a certified point beyond a recorded bound proves the bound was a
//! local maximum.
//!
//! Cost. Nothing a decision needs is recomputed over every facet: the hull
//! reports the faces each insertion made and removed (its journal), each
//! facet's gap is computed once when the facet is born and again only when
//! the dual facet it was attained at changes ([`facets`]), and the best open
//! facet and the largest gap come from heaps. The dual is rebuilt for raised
//! records only at intervals ([`outer`]), so the cost per result stays
//! bounded as the job grows (BENCHMARKS.md, "Cost per result"). Until the
//! next rebuild a raised record keeps its old bound in the dual.
//!
//! [`SamplerKind::Dual`] keeps that outer estimate informed for the whole
//! run, in the spirit of Chan's defect-hull method: every accepted ray also
//! records a supporting plane through the point it reached, its normal
//! taken from the multipliers of the ray's point constraint
//! ([`crate::wire::TaskResult::support_normal`]; exact on a convex set,
//! BENCHMARKS.md). It ranks facets by the same gap, and for the facet where
//! the inner hull and the outer estimate disagree most it asks for a ray
//! from a random hull vertex (the restart point) towards the point above
//! the facet's centroid that the estimate allows ([`Sampler::restart_ray`]).
//! A support solve along the facet's normal, warm-started beside the
//! facet, returns the local maximum near its warm start, often a vertex
//! already known; a ray from a random restart point reaches the facet
//! along another direction, and maximizing progress along it rather than
//! along the normal is what finds the volume the facet sampler's local
//! maxima miss (BENCHMARKS.md, "The dual sampler"). Its plane then bounds
//! that facet. Where a ray's solve starts is the state machine's choice
//! ([`super::state`]: where the ray leaves the hull).
//!
//! While the hull has fewer than three dimensions the Facet sampler asks for
//! the directions that can complete it: a random direction for one point, a
//! random perpendicular and its opposite (twice) for a segment, the plane's
//! normal both ways for a polygon, then random directions if those came back
//! flat.

use std::fmt;
use std::str::FromStr;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use std::collections::HashSet;

mod facets;
mod outer;

use super::hull::{Hull, HullError, Point};
use crate::scalar::{dot, norm, sub};
use facets::FacetIndex;
use outer::OuterEstimate;

/// How the next expansion direction is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SamplerKind {
    Random,
    Facet,
    Dual,
}

impl SamplerKind {
    pub const ALL: [SamplerKind; 3] = [SamplerKind::Random, SamplerKind::Facet, SamplerKind::Dual];

    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Random => "random",
            SamplerKind::Facet => "facet",
            SamplerKind::Dual => "dual",
        }
    }

    /// Whether accepted rays' supporting planes join the outer estimate.
    pub fn records_ray_planes(self) -> bool {
        self == SamplerKind::Dual
    }
}

impl fmt::Display for SamplerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SamplerKind {
    type Err = SamplerError;

    fn from_str(s: &str) -> Result<Self, SamplerError> {
        SamplerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| SamplerError::UnknownKind {
                value: s.to_string(),
            })
    }
}

/// The subproblem to solve next.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Expansion {
    /// The paper's P2: maximize `mu` with `r(1/2) = origin + mu * direction`
    /// from hull point `origin_point` (the paper warm-starts from its
    /// trajectory; the state machine starts where the ray leaves the hull).
    Ray {
        origin_point: usize,
        origin: Point,
        direction: Point,
    },
    /// Maximize `direction · r(1/2)`, warm-started from point `warm_point`
    /// (the hull vertex furthest along `direction`); `facet` is the hull facet
    /// whose outward normal `direction` is, if one was chosen.
    Support {
        warm_point: usize,
        direction: Point,
        facet: Option<[usize; 3]>,
    },
}

impl Expansion {
    /// Index of the hull point whose certificate warm-starts the expansion
    /// when it starts from one point (a ray's origin, a support's warm
    /// point; see [`super::state`] for a ray that crosses the hull).
    pub fn warm_point(&self) -> usize {
        match self {
            Expansion::Ray { origin_point, .. } => *origin_point,
            Expansion::Support { warm_point, .. } => *warm_point,
        }
    }

    /// Unit direction of the subproblem.
    pub fn direction(&self) -> Point {
        match self {
            Expansion::Ray { direction, .. } | Expansion::Support { direction, .. } => *direction,
        }
    }
}

/// A solved support subproblem: the largest `direction · r(1/2)` found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SupportRecord {
    /// Unit direction.
    pub direction: Point,
    pub value: f64,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum SamplerError {
    #[error("sampler kind {value:?} is unknown; expected \"random\", \"facet\" or \"dual\"")]
    UnknownKind { value: String },
    #[error("the hull has no point yet; an expansion starts from a certified point")]
    EmptyHull,
    #[error("support record direction {direction:?} {reason}")]
    BadDirection {
        direction: Point,
        reason: &'static str,
    },
    #[error("support record value {value} must be finite")]
    BadValue { value: f64 },
    #[error("outer estimate: {0}")]
    OuterEstimate(#[from] HullError),
}

/// Chooses expansions from the current hull; see the module documentation.
#[derive(Debug, Clone)]
pub struct Sampler {
    kind: SamplerKind,
    seed: u64,
    rng: ChaCha8Rng,
    records: Vec<SupportRecord>,
    outer: OuterEstimate,
    facets: FacetIndex,
    /// Facets (sorted vertex triples) already handed out: a facet is probed
    /// once. A success bounds its normal through the records; a failure
    /// would repeat, since the same facet gives the same subproblem; and
    /// concurrent tasks must not duplicate each other.
    probed: HashSet<[usize; 3]>,
    /// Directions already asked for at the current degenerate dimension.
    span_probes: (usize, usize),
    span_direction: Point,
}

/// Relative tolerance (of the hull's bounding-box diagonal) below which a
/// facet's gap counts as closed.
pub const CLOSED_RELATIVE_GAP: f64 = 1e-9;

/// Largest facet gap (relative to the hull diameter) below which the facet
/// sampler stops refining facets and explores with the paper's random rays:
/// on the reference booster the gap falls below it after about 250
/// subproblems, and further support solves only confirm local maxima.
pub const EXPLORE_RELATIVE_GAP: f64 = 1e-3;

/// Largest lift of the dual sampler's target above a facet, relative to
/// the hull diameter.
pub const DUAL_LIFT_OF_DIAMETER: f64 = 0.05;

impl Sampler {
    pub fn new(kind: SamplerKind, seed: u64) -> Self {
        Sampler {
            kind,
            seed,
            rng: ChaCha8Rng::seed_from_u64(seed),
            records: Vec::new(),
            outer: OuterEstimate::default(),
            facets: FacetIndex::default(),
            probed: HashSet::new(),
            span_probes: (usize::MAX, 0),
            span_direction: [0.0; 3],
        }
    }

    pub fn kind(&self) -> SamplerKind {
        self.kind
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn records(&self) -> &[SupportRecord] {
        &self.records
    }

    /// Records the best `direction · x` a support subproblem found (both are
    /// rescaled so the stored direction is a unit vector).
    pub fn record_support(&mut self, direction: Point, value: f64) -> Result<(), SamplerError> {
        if direction.iter().any(|c| !c.is_finite()) {
            return Err(SamplerError::BadDirection {
                direction,
                reason: "must be finite",
            });
        }
        let length = norm(direction);
        if length == 0.0 {
            return Err(SamplerError::BadDirection {
                direction,
                reason: "must not be zero",
            });
        }
        if !value.is_finite() {
            return Err(SamplerError::BadValue { value });
        }
        self.records.push(SupportRecord {
            direction: direction.map(|c| c / length),
            value: value / length,
        });
        Ok(())
    }

    /// The next subproblem for `hull` (the hull the sampler follows; it may
    /// only grow between calls).
    pub fn next(&mut self, hull: &Hull) -> Result<Expansion, SamplerError> {
        if hull.points().is_empty() {
            return Err(SamplerError::EmptyHull);
        }
        match self.kind {
            SamplerKind::Random => Ok(self.random_ray(hull)),
            SamplerKind::Facet | SamplerKind::Dual if hull.dimension() < 3 => {
                Ok(self.complete_span(hull))
            }
            SamplerKind::Facet | SamplerKind::Dual => {
                self.sync(hull)?;
                let tol = closed_tolerance(hull);
                let best = self.facets.best_open(tol, &self.probed);
                // Settled to the estimate's resolution: what is left is
                // beyond the support solves' local maxima.
                let settled = best.as_ref().is_some_and(|f| {
                    f.gap.is_finite() && f.gap < EXPLORE_RELATIVE_GAP * self.outer.diameter(hull)
                });
                match best.filter(|_| !settled) {
                    Some(facet) => {
                        self.facets.take(&facet);
                        self.probed.insert(facet_key(facet.vertices));
                        Ok(match self.kind {
                            SamplerKind::Dual => self.restart_ray(hull, &facet),
                            _ => Expansion::Support {
                                warm_point: facet_warm_point(hull, &facet.vertices, facet.normal),
                                direction: facet.normal,
                                facet: Some(facet.vertices),
                            },
                        })
                    }
                    // Every facet is closed, probed or settled: the support
                    // solves have found their local maxima, so explore as
                    // the paper does, with rays from random vertices.
                    None => Ok(self.random_ray(hull)),
                }
            }
        }
    }

    /// Convergence measure reported beside the volume: the largest facet gap
    /// (see the module documentation) divided by the hull diameter. Infinite
    /// while the hull is not full-dimensional or some facet's normal is not
    /// bounded by the records (the Random sampler records nothing by itself).
    pub fn gap(&mut self, hull: &Hull) -> Result<f64, SamplerError> {
        if hull.dimension() < 3 {
            return Ok(f64::INFINITY);
        }
        self.sync(hull)?;
        let largest = self.facets.largest_gap().max(0.0);
        Ok(largest / self.outer.diameter(hull))
    }

    /// Brings the outer estimate and the facet gaps up to date with new
    /// records and the faces the hull made or removed since the last call.
    fn sync(&mut self, hull: &Hull) -> Result<(), SamplerError> {
        if self.facets.follows_another(hull) || self.outer.follows_another(hull, &self.records) {
            self.facets = FacetIndex::default();
            self.outer = OuterEstimate::default();
        }
        let change = self.outer.sync(hull, &self.records)?;
        self.facets.sync(hull, &self.outer, &change);
        Ok(())
    }

    /// The paper's expansion: a uniformly random hull vertex as origin and a
    /// uniformly random direction.
    fn random_ray(&mut self, hull: &Hull) -> Expansion {
        let k = self.rng.random_range(0..hull.vertex_count());
        let origin_point = hull.vertex_at(k).expect("k below the vertex count");
        Expansion::Ray {
            origin_point,
            origin: hull.points()[origin_point],
            direction: random_unit(&mut self.rng),
        }
    }

    /// The dual sampler's expansion for `facet`: a ray from a uniformly
    /// random hull vertex (the restart point) towards the point above the facet's centroid where the outer
    /// estimate says the set may reach: lifted by the facet's gap, at most
    /// [`DUAL_LIFT_OF_DIAMETER`] of the diameter (that much while the gap
    /// is unbounded). The ray crosses the set to the facet.
    fn restart_ray(&mut self, hull: &Hull, facet: &facets::OpenFacet) -> Expansion {
        let diameter = self.outer.diameter(hull);
        let most = DUAL_LIFT_OF_DIAMETER * diameter;
        let lift = if facet.gap.is_finite() {
            facet.gap.clamp(0.0, most)
        } else {
            most
        };
        let centroid = facet_centroid(hull, &facet.vertices);
        let target: Point = std::array::from_fn(|a| centroid[a] + lift * facet.normal[a]);
        let k = self.rng.random_range(0..hull.vertex_count());
        let origin_point = hull.vertex_at(k).expect("k below the vertex count");
        let origin = hull.points()[origin_point];
        let towards = sub(target, origin);
        let length = norm(towards);
        // A restart point at the target itself (a flat facet's corner with
        // no lift): the facet's normal.
        let direction = if length > 1e-9 * diameter.max(1.0) {
            towards.map(|c| c / length)
        } else {
            facet.normal
        };
        Expansion::Ray {
            origin_point,
            origin,
            direction,
        }
    }

    fn complete_span(&mut self, hull: &Hull) -> Expansion {
        let dim = hull.dimension();
        if self.span_probes.0 != dim {
            self.span_probes = (dim, 0);
        }
        let attempt = self.span_probes.1;
        self.span_probes.1 += 1;
        let normals = hull.span_normals();
        let direction = match dim {
            1 if attempt < 4 => {
                if attempt.is_multiple_of(2) {
                    // A random direction perpendicular to the segment.
                    let line = crate::scalar::cross(normals[0], normals[1]);
                    self.span_direction = loop {
                        let r = random_unit(&mut self.rng);
                        let perp = sub(r, line.map(|c| c * dot(r, line)));
                        if norm(perp) > 0.1 {
                            break perp.map(|c| c / norm(perp));
                        }
                    };
                    self.span_direction
                } else {
                    self.span_direction.map(|c| -c)
                }
            }
            2 if attempt < 2 => {
                let sign = if attempt == 0 { 1.0 } else { -1.0 };
                normals[0].map(|c| sign * c)
            }
            _ => random_unit(&mut self.rng),
        };
        Expansion::Support {
            warm_point: hull.support_vertex(direction).map_or(0, |(i, _)| i),
            direction,
            facet: None,
        }
    }
}

/// Gap below which a facet is closed: [`CLOSED_RELATIVE_GAP`] of the
/// bounding-box diagonal, at least the hull's tolerance.
fn closed_tolerance(hull: &Hull) -> f64 {
    let diagonal = hull
        .bounding_box()
        .map_or(0.0, |(lo, hi)| norm(sub(hi, lo)));
    (CLOSED_RELATIVE_GAP * diagonal).max(hull.tolerance())
}

fn facet_key(mut vertices: [usize; 3]) -> [usize; 3] {
    vertices.sort_unstable();
    vertices
}

/// Warm start of a facet's support subproblem: the hull vertex furthest
/// along its normal, as [`Hull::support_vertex`] finds it (the first in its
/// scan on a tie), looked for among the facet's corners (the maximizers) and
/// their neighbours (equal to rounding when nearly coplanar) instead of over
/// every face.
fn facet_warm_point(hull: &Hull, vertices: &[usize; 3], normal: Point) -> usize {
    let mut candidates: Vec<usize> = vertices.to_vec();
    for &v in vertices {
        candidates.extend(hull.surface_neighbours(v));
    }
    let along = |i: usize| dot(normal, hull.points()[i]);
    let top = candidates
        .iter()
        .map(|&i| along(i))
        .fold(f64::NEG_INFINITY, f64::max);
    candidates
        .into_iter()
        .filter(|&i| along(i) == top)
        .min_by_key(|&i| hull.scan_order(i))
        .unwrap_or(vertices[0])
}

/// Centroid of a facet's corners.
fn facet_centroid(hull: &Hull, vertices: &[usize; 3]) -> Point {
    let p = vertices.map(|v| hull.points()[v]);
    std::array::from_fn(|a| (p[0][a] + p[1][a] + p[2][a]) / 3.0)
}

/// Uniform on the unit sphere (Marsaglia 1972).
fn random_unit(rng: &mut ChaCha8Rng) -> Point {
    loop {
        let x1 = 2.0 * rng.random::<f64>() - 1.0;
        let x2 = 2.0 * rng.random::<f64>() - 1.0;
        let s = x1 * x1 + x2 * x2;
        if s > 0.0 && s < 1.0 {
            let f = 2.0 * (1.0 - s).sqrt();
            return [x1 * f, x2 * f, 1.0 - 2.0 * s];
        }
    }
}
