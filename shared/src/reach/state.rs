//! One reachability job as a state machine: the hull of certified points,
//! the sampler and its support records, what a result changes and which
//! task comes next. Pure: no I/O, no clock, no threads. The local engine
//! ([`super::engine`]) and the job server both drive it, so the same seed
//! and the same results in the same order give the same tasks and the same
//! volume history, bit for bit, whoever drives it.
//!
//! The rules, in one place:
//! - a result's point joins the set only if the result is accepted; a point
//!   the hull cannot take (a geometric degeneracy, reported in
//!   [`Applied::hull_error`]) stays a certified point outside the hull,
//!   never a failure of the job;
//! - a support value is recorded only for an accepted support result: the
//!   value of an unconverged or rejected solve bounds nothing; likewise a
//!   ray's supporting plane (normal and point), for the samplers that use
//!   them;
//! - a ray starts where it leaves the hull: its warm start blends the
//!   certificates of the facet it crosses by the crossing point's
//!   barycentric weights, so the solve begins on its ray at the set's
//!   known edge instead of carrying the origin's trajectory across the
//!   interior (BENCHMARKS.md, "A ray starts where it leaves the hull");
//!   a ray that leaves at its origin, a support task and any task on a
//!   hull that is not yet full-dimensional start from one certificate;
//! - after every result the gap is recomputed (the sampler's bookkeeping
//!   advances one result at a time, so how often a driver asks for tasks
//!   does not change its later choices).
//!
//! A state is restored by replaying its events in order
//! ([`Reachability::next_task`] and [`Reachability::apply`] as they
//! happened): the server stores, for each task, how many results had been
//! applied when it was planned, and for each result its order.

use super::hull::{Hull, HullError, Point};
use super::sampler::{Expansion, Sampler, SamplerError, SamplerKind};
use crate::wire::{Outcome, TaskResult, TaskSpec};

/// A task the sampler chose, as it is sent to a solver.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedTask {
    pub spec: TaskSpec,
    /// Point id of the certificate that warm-starts the task: the
    /// heaviest of `warm_blend`.
    pub warm_pid: usize,
    /// Point ids and weights of the certificates whose blend
    /// ([`crate::trajectory::Trajectory::blend`]) is the warm start: one
    /// part of weight 1, or the corners of the facet a ray crosses.
    pub warm_blend: Vec<(usize, f64)>,
    pub expansion: Expansion,
}

/// What one result changed.
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// Point id of the accepted point (None for a rejected result).
    pub pid: Option<usize>,
    /// Whether the hull grew.
    pub hull_grew: bool,
    /// Why the hull could not take the point, if it could not.
    pub hull_error: Option<HullError>,
    pub volume: f64,
    /// The sampler's gap after the result (+inf while unbounded).
    pub gap: f64,
}

/// The result of one task, as the state machine needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResultFacts<'a> {
    pub spec: &'a TaskSpec,
    pub outcome: Outcome,
    pub point: Option<Point>,
    pub support_value: Option<f64>,
    /// A ray result's supporting normal (recorded by samplers that
    /// [`SamplerKind::records_ray_planes`]).
    pub support_normal: Option<Point>,
}

impl<'a> ResultFacts<'a> {
    /// What the state machine reads of a solver's result for `spec`.
    pub fn of(spec: &'a TaskSpec, result: &TaskResult) -> Self {
        ResultFacts {
            spec,
            outcome: result.outcome,
            point: result.ignition_point,
            support_value: result.support_value,
            support_normal: result.support_normal,
        }
    }
}

/// The hull of certified points, each named by its point id (the order in
/// which results were accepted). A point the hull cannot take keeps its id
/// and stays outside. Built point by point by [`Reachability`], or from a
/// finished job's points alone (the same points in the same order give the
/// same hull).
#[derive(Debug, Clone, Default)]
pub struct CertifiedHull {
    hull: Hull,
    /// Point id of each hull point, by hull index.
    hull_pids: Vec<usize>,
}

impl CertifiedHull {
    /// The hull of `points`, inserted in order; `points[k]` has id k.
    pub fn of_points(points: &[Point]) -> Self {
        let mut h = CertifiedHull::default();
        for (pid, &p) in points.iter().enumerate() {
            // A point the hull cannot take stays outside, as in a live job.
            let _ = h.insert(pid, p);
        }
        h
    }

    /// Inserts point `pid`; whether the hull grew.
    pub fn insert(&mut self, pid: usize, p: Point) -> Result<bool, HullError> {
        let grew = self.hull.insert(p)?;
        self.hull_pids.push(pid);
        Ok(grew)
    }

    pub fn hull(&self) -> &Hull {
        &self.hull
    }

    /// Point id of hull point `hull_index`.
    pub fn pid_of(&self, hull_index: usize) -> usize {
        self.hull_pids[hull_index]
    }

    pub fn volume(&self) -> f64 {
        self.hull.volume()
    }

    /// Point ids of the hull's vertices, ascending by hull index.
    pub fn vertex_pids(&self) -> Vec<usize> {
        self.hull
            .vertex_ids()
            .into_iter()
            .map(|i| self.hull_pids[i])
            .collect()
    }

    /// Corners of each facet as point ids, outward by the right-hand rule.
    pub fn facet_pids(&self) -> Vec<[usize; 3]> {
        self.hull
            .facet_planes()
            .map(|(v, _, _)| v.map(|i| self.hull_pids[i]))
            .collect()
    }
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct Reachability {
    certified: CertifiedHull,
    sampler: Sampler,
    /// Ignition point of each accepted result, by point id.
    points: Vec<Point>,
    results: usize,
}

impl Reachability {
    pub fn new(sampler: SamplerKind, seed: u64) -> Self {
        Reachability {
            certified: CertifiedHull::default(),
            sampler: Sampler::new(sampler, seed),
            points: Vec::new(),
            results: 0,
        }
    }

    /// The next task: an expansion from the current hull (an error while
    /// the set has no point to start from).
    pub fn next_task(&mut self) -> Result<PlannedTask, SamplerError> {
        let expansion = self.sampler.next(self.certified.hull())?;
        let spec = match &expansion {
            Expansion::Ray {
                origin, direction, ..
            } => TaskSpec::Ray {
                origin: *origin,
                direction: *direction,
            },
            Expansion::Support { direction, .. } => TaskSpec::Support {
                direction: *direction,
            },
        };
        let warm_blend = self.warm_blend(&expansion);
        let warm_pid = warm_blend
            .iter()
            .fold(
                warm_blend[0],
                |best, &part| if part.1 > best.1 { part } else { best },
            )
            .0;
        Ok(PlannedTask {
            spec,
            warm_pid,
            warm_blend,
            expansion,
        })
    }

    /// Where a task starts (see the module documentation): a ray at its
    /// crossing of the hull's surface, blended from the crossed facet's
    /// certificates; anything else from its expansion's warm point.
    fn warm_blend(&self, expansion: &Expansion) -> Vec<(usize, f64)> {
        let hull = self.certified.hull();
        let crossing = match expansion {
            Expansion::Ray {
                origin, direction, ..
            } => hull.exit(*origin, *direction),
            Expansion::Support { .. } => None,
        };
        match crossing {
            Some(c) => c
                .facet
                .iter()
                .zip(c.weights)
                .filter(|(_, w)| *w > 0.0)
                .map(|(&i, w)| (self.certified.pid_of(i), w))
                .collect(),
            None => vec![(self.certified.pid_of(expansion.warm_point()), 1.0)],
        }
    }

    /// Applies one result (see the module documentation for the rules).
    pub fn apply(&mut self, result: ResultFacts<'_>) -> Applied {
        self.results += 1;
        let mut applied = Applied {
            pid: None,
            hull_grew: false,
            hull_error: None,
            volume: 0.0,
            gap: f64::INFINITY,
        };
        if result.outcome == Outcome::Accepted {
            if let Some(p) = result.point {
                let pid = self.points.len();
                self.points.push(p);
                applied.pid = Some(pid);
                match self.certified.insert(pid, p) {
                    Ok(grew) => applied.hull_grew = grew,
                    Err(e) => applied.hull_error = Some(e),
                }
                match (result.spec, result.support_value, result.support_normal) {
                    (TaskSpec::Support { direction }, Some(value), _) => {
                        // Directions come from the sampler (unit, finite)
                        // and values are validated finite, so this cannot
                        // fail for a result of one of this machine's tasks.
                        let _ = self.sampler.record_support(*direction, value);
                    }
                    (TaskSpec::Ray { .. }, _, Some(normal))
                        if self.sampler.kind().records_ray_planes() =>
                    {
                        // A bad normal (zero, not finite) bounds nothing:
                        // the point still joins the set.
                        let value = crate::scalar::dot(normal, p);
                        let _ = self.sampler.record_support(normal, value);
                    }
                    _ => {}
                }
            }
        }
        applied.volume = self.certified.volume();
        applied.gap = self.gap();
        applied
    }

    pub fn hull(&self) -> &Hull {
        self.certified.hull()
    }

    /// The hull with its points named by id.
    pub fn certified(&self) -> &CertifiedHull {
        &self.certified
    }

    pub fn sampler_kind(&self) -> SamplerKind {
        self.sampler.kind()
    }

    /// Ignition point of every accepted result, by point id.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// Results applied so far.
    pub fn results(&self) -> usize {
        self.results
    }

    /// Point id of hull point `hull_index`.
    pub fn pid_of(&self, hull_index: usize) -> usize {
        self.certified.pid_of(hull_index)
    }

    pub fn volume(&self) -> f64 {
        self.certified.volume()
    }

    /// The sampler's gap (+inf while unbounded).
    pub fn gap(&mut self) -> f64 {
        self.sampler
            .gap(self.certified.hull())
            .unwrap_or(f64::INFINITY)
    }

    /// Point ids of the hull's vertices, ascending by hull index.
    pub fn vertex_pids(&self) -> Vec<usize> {
        self.certified.vertex_pids()
    }

    /// Corners of each facet as point ids, outward by the right-hand rule.
    pub fn facet_pids(&self) -> Vec<[usize; 3]> {
        self.certified.facet_pids()
    }
}
