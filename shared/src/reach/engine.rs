//! The local reachability engine: grows the hull of certified ignition
//! points with expansion tasks run on a thread pool. Tasks are drawn in
//! rounds of `threads` from the same hull and merged in draw order, so a run
//! is reproducible for a given seed whatever the thread timing.

use super::execute::execute_task;
use super::hull::{Hull, HullError};
use super::sampler::{Expansion, Sampler, SamplerError, SamplerKind};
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
    pub hull: Hull,
    pub records: Vec<PointRecord>,
    /// Certificate of every hull point, by hull point id.
    pub certificates: Vec<Trajectory>,
    pub volume_history: Vec<VolumeSample>,
    pub wall_s: f64,
}

impl ReachRun {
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

/// The task an expansion becomes.
pub fn expansion_task(expansion: &Expansion, certificates: &[Trajectory]) -> ExpansionTask {
    let warm = expansion.warm_point();
    let spec = match expansion {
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
    ExpansionTask {
        spec,
        warm_start: certificates.get(warm).cloned(),
        warm_point: Some(warm as u64),
    }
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
    let initial = execute_task(
        mission,
        &ExpansionTask {
            spec: TaskSpec::Initial {
                objective: config.objective,
            },
            warm_start: None,
            warm_point: None,
        },
    );
    let mut run = ReachRun {
        hull: Hull::new(),
        records: Vec::new(),
        certificates: Vec::new(),
        volume_history: Vec::new(),
        wall_s: 0.0,
    };
    let first = record(0, &initial, None, None, "initial");
    if initial.outcome != Outcome::Accepted {
        return Err(ReachError::Initialization {
            outcome: initial.outcome.as_str(),
            message: initial.message.unwrap_or_default(),
        });
    }
    let mut sampler = Sampler::new(config.sampler, config.seed);
    merge(
        &mut run,
        &mut sampler,
        first,
        initial,
        None,
        start.elapsed().as_secs_f64(),
    )?;
    let mut rejected = 0usize;
    let mut accepted = 1usize;
    let report = |run: &ReachRun, rejected: usize, accepted: usize| Progress {
        done: run.records.len() - 1,
        target: config.iterations,
        accepted,
        rejected,
        volume_m3: run.hull.volume(),
        gap: run.volume_history.last().map(|v| v.gap).unwrap_or(f64::NAN),
        elapsed_s: start.elapsed().as_secs_f64(),
    };
    progress(&report(&run, rejected, accepted), &run.records[0]);
    let mut done = 0usize;
    while done < config.iterations {
        let batch = config.threads.max(1).min(config.iterations - done);
        let mut expansions = Vec::with_capacity(batch);
        for _ in 0..batch {
            expansions.push(sampler.next(&run.hull)?);
        }
        let tasks: Vec<ExpansionTask> = expansions
            .iter()
            .map(|e| expansion_task(e, &run.certificates))
            .collect();
        let results: Vec<TaskResult> =
            pool.install(|| tasks.par_iter().map(|t| execute_task(mission, t)).collect());
        for (exp, res) in expansions.iter().zip(results) {
            done += 1;
            let kind = match exp {
                Expansion::Ray { .. } => "ray",
                Expansion::Support { .. } => "support",
            };
            let rec = record(
                done,
                &res,
                Some(exp.warm_point()),
                Some(exp.direction()),
                kind,
            );
            if res.outcome == Outcome::Accepted {
                accepted += 1;
            } else {
                rejected += 1;
            }
            let support = match exp {
                Expansion::Support { direction, .. } if res.outcome == Outcome::Accepted => {
                    res.support_value.map(|v| (*direction, v))
                }
                _ => None,
            };
            merge(
                &mut run,
                &mut sampler,
                rec,
                res,
                support,
                start.elapsed().as_secs_f64(),
            )?;
            let last = run.records.last().expect("just merged").clone();
            progress(&report(&run, rejected, accepted), &last);
        }
    }
    run.wall_s = start.elapsed().as_secs_f64();
    Ok(run)
}

fn record(
    iteration: usize,
    res: &TaskResult,
    origin_point: Option<usize>,
    direction: Option<[f64; 3]>,
    kind: &'static str,
) -> PointRecord {
    PointRecord {
        iteration,
        outcome: res.outcome,
        point: res.ignition_point,
        hull_id: None,
        origin_point,
        direction,
        kind,
        scp_iterations: res.stats.scp_iterations,
        wall_s: res.stats.wall_s,
        message: res.message.clone(),
    }
}

fn merge(
    run: &mut ReachRun,
    sampler: &mut Sampler,
    mut rec: PointRecord,
    res: TaskResult,
    support: Option<([f64; 3], f64)>,
    elapsed_s: f64,
) -> Result<(), ReachError> {
    if res.outcome == Outcome::Accepted {
        if let (Some(p), Some(traj)) = (res.ignition_point, res.trajectory) {
            run.hull.insert(p)?;
            rec.hull_id = Some(run.certificates.len());
            run.certificates.push(traj);
        }
    }
    if let Some((d, v)) = support {
        sampler.record_support(d, v)?;
    }
    let gap = sampler.gap(&run.hull).unwrap_or(f64::NAN);
    run.volume_history.push(VolumeSample {
        iteration: rec.iteration,
        wall_s: elapsed_s,
        volume_m3: run.hull.volume(),
        gap,
    });
    run.records.push(rec);
    Ok(())
}
