//! The local reachability engine: grows the hull of certified ignition
//! points with expansion tasks run on a thread pool. Tasks are drawn in
//! rounds of `threads` from the same hull and merged in draw order, so a run
//! is reproducible for a given seed whatever the thread timing.

use super::execute::execute_task;
use super::hull::{Hull, HullError};
use super::sampler::{Expansion, SamplerError, SamplerKind};
use super::state::{PlannedTask, Reachability, ResultFacts};
use crate::mission::Mission;
use crate::trajectory::Trajectory;
use crate::wire::{ExpansionTask, Objective, Outcome, TaskResult, TaskSpec};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone)]
pub struct ReachConfig {
    /// Expansion subproblems after the initial solve.
    pub iterations: usize,
    pub sampler: SamplerKind,
    pub seed: u64,
    pub threads: usize,
    pub objective: Objective,
}

/// One solved subproblem.
#[derive(Debug, Clone, Serialize)]
pub struct PointRecord {
    /// 0 for the initial solve, then 1.. in merge order.
    pub iteration: usize,
    pub outcome: Outcome,
    pub point: Option<[f64; 3]>,
    /// Hull point id when accepted.
    pub hull_id: Option<usize>,
    /// Hull point whose certificate warm-started the task.
    pub origin_point: Option<usize>,
    pub direction: Option<[f64; 3]>,
    pub kind: &'static str,
    pub scp_iterations: usize,
    pub wall_s: f64,
    /// What the re-integration measured (see [`crate::wire::SolveStats`]).
    pub landing_miss_m: Option<f64>,
    pub worst_path: Option<String>,
    pub worst_path_relative: Option<f64>,
    pub message: Option<String>,
}

/// Hull size over the run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct VolumeSample {
    pub iteration: usize,
    pub wall_s: f64,
    pub volume_m3: f64,
    pub gap: f64,
}

/// Progress after each merged result.
#[derive(Debug, Clone)]
pub struct Progress {
    pub done: usize,
    pub target: usize,
    pub accepted: usize,
    pub rejected: usize,
    pub volume_m3: f64,
    pub gap: f64,
    pub elapsed_s: f64,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct ReachRun {
    /// The job's state at the end: hull, sampler, points.
    pub reach: Reachability,
    pub records: Vec<PointRecord>,
    /// Certificate of every accepted point, by point id.
    pub certificates: Vec<Trajectory>,
    pub volume_history: Vec<VolumeSample>,
    pub wall_s: f64,
}

impl ReachRun {
    pub fn hull(&self) -> &Hull {
        self.reach.hull()
    }

    /// Certificate of hull point `hull_index`.
    pub fn hull_certificate(&self, hull_index: usize) -> Option<&Trajectory> {
        self.certificates.get(self.reach.pid_of(hull_index))
    }

    /// Count of records per outcome.
    pub fn outcome_counts(&self) -> BTreeMap<&'static str, usize> {
        let mut m: BTreeMap<&'static str, usize> =
            Outcome::ALL.iter().map(|o| (o.as_str(), 0)).collect();
        for r in &self.records {
            *m.entry(r.outcome.as_str()).or_default() += 1;
        }
        m
    }
}

/// Why a run could not proceed.
#[derive(Debug, thiserror::Error)]
pub enum ReachError {
    #[error("the initial trajectory problem failed ({outcome}): {message}")]
    Initialization {
        outcome: &'static str,
        message: String,
    },
    #[error(transparent)]
    Sampler(#[from] SamplerError),
    #[error(transparent)]
    Hull(#[from] HullError),
    #[error("thread pool: {0}")]
    Threads(String),
}

/// Runs the initial solve and `config.iterations` expansions.
pub fn run_reach(
    mission: &Mission,
    config: &ReachConfig,
    progress: &mut dyn FnMut(&Progress, &PointRecord),
) -> Result<ReachRun, ReachError> {
    let start = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads.max(1))
        .build()
        .map_err(|e| ReachError::Threads(e.to_string()))?;
    let initial_spec = TaskSpec::Initial {
        objective: config.objective,
    };
    let initial = execute_task(
        mission,
        &ExpansionTask {
            spec: initial_spec.clone(),
            warm_start: None,
            warm_point: None,
        },
    );
    if initial.outcome != Outcome::Accepted {
        return Err(ReachError::Initialization {
            outcome: initial.outcome.as_str(),
            message: initial.message.unwrap_or_default(),
        });
    }
    let mut run = ReachRun {
        reach: Reachability::new(config.sampler, config.seed),
        records: Vec::new(),
        certificates: Vec::new(),
        volume_history: Vec::new(),
        wall_s: 0.0,
    };
    let (mut accepted, mut rejected) = (0usize, 0usize);
    let mut merge =
        |run: &mut ReachRun, spec: &TaskSpec, planned: Option<&PlannedTask>, res: TaskResult| {
            let iteration = run.records.len();
            let applied = run.reach.apply(ResultFacts {
                spec,
                outcome: res.outcome,
                point: res.ignition_point,
                support_value: res.support_value,
            });
            if let Some(e) = &applied.hull_error {
                tracing::warn!(iteration, error = %e, "point left out of the hull");
            }
            if applied.pid.is_some() {
                accepted += 1;
                run.certificates.push(
                    res.trajectory
                        .clone()
                        .expect("an accepted result carries its certificate"),
                );
            } else {
                rejected += 1;
            }
            run.volume_history.push(VolumeSample {
                iteration,
                wall_s: start.elapsed().as_secs_f64(),
                volume_m3: applied.volume,
                gap: applied.gap,
            });
            run.records.push(PointRecord {
                iteration,
                outcome: res.outcome,
                point: res.ignition_point,
                hull_id: applied.pid,
                origin_point: planned.map(|p| p.warm_pid),
                direction: planned.map(|p| p.expansion.direction()),
                kind: match planned.map(|p| &p.expansion) {
                    None => "initial",
                    Some(Expansion::Ray { .. }) => "ray",
                    Some(Expansion::Support { .. }) => "support",
                },
                scp_iterations: res.stats.scp_iterations,
                wall_s: res.stats.wall_s,
                landing_miss_m: res.stats.landing_miss_m,
                worst_path: res.stats.worst_path.clone(),
                worst_path_relative: res.stats.worst_path_relative,
                message: res.message,
            });
            let report = Progress {
                done: iteration,
                target: config.iterations,
                accepted,
                rejected,
                volume_m3: applied.volume,
                gap: applied.gap,
                elapsed_s: start.elapsed().as_secs_f64(),
            };
            progress(&report, run.records.last().expect("just pushed"));
        };
    merge(&mut run, &initial_spec, None, initial);
    let mut done = 0usize;
    while done < config.iterations {
        let batch = config.threads.max(1).min(config.iterations - done);
        let mut planned = Vec::with_capacity(batch);
        for _ in 0..batch {
            planned.push(run.reach.next_task()?);
        }
        let tasks: Vec<ExpansionTask> = planned
            .iter()
            .map(|p| ExpansionTask {
                spec: p.spec.clone(),
                warm_start: run.certificates.get(p.warm_pid).cloned(),
                warm_point: Some(p.warm_pid as u64),
            })
            .collect();
        let results: Vec<TaskResult> =
            pool.install(|| tasks.par_iter().map(|t| execute_task(mission, t)).collect());
        for (p, res) in planned.iter().zip(results) {
            done += 1;
            merge(&mut run, &p.spec, Some(p), res);
        }
    }
    run.wall_s = start.elapsed().as_secs_f64();
    Ok(run)
}
