//! The local reachability engine: grows the hull of certified ignition
//! points with expansion tasks run on `threads` solver threads.
//!
//! Scheduling. Results are merged in the order their tasks were planned,
//! and task `i` is planned right after result `i - lookahead` is merged (the
//! first `lookahead` tasks from the initial point). Which hull each task is
//! planned from therefore depends on the seed and the lookahead only, never
//! on thread timing or the thread count: a run is reproducible bit for bit
//! for a seed and a lookahead. There is no round barrier: a thread that
//! finishes takes the next planned task, and a slow subproblem holds up
//! planning only once `lookahead` tasks are waiting behind it (subproblem
//! times spread over a factor of 40, BENCHMARKS.md). A longer lookahead
//! keeps more threads busy; a shorter one plans each task from a fresher
//! hull.

use super::execute::execute_task;
use super::hull::{Hull, HullError};
use super::sampler::{Expansion, SamplerError, SamplerKind};
use super::state::{PlannedTask, Reachability, ResultFacts};
use crate::mission::Mission;
use crate::trajectory::Trajectory;
use crate::wire::{ExpansionTask, Objective, Outcome, TaskResult, TaskSpec};
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone)]
pub struct ReachConfig {
    /// Expansion subproblems after the initial solve (at most: see
    /// `target_gap`).
    pub iterations: usize,
    pub sampler: SamplerKind,
    pub seed: u64,
    pub threads: usize,
    pub objective: Objective,
    /// Tasks planned ahead of the oldest unmerged result (see the module
    /// documentation); `None` is [`default_lookahead`] of `threads`.
    pub lookahead: Option<usize>,
    /// Stop planning once the sampler's gap (largest facet gap over the
    /// hull diameter) is at or below this; the tasks already planned are
    /// still merged. `None` runs all `iterations`.
    pub target_gap: Option<f64>,
}

/// Four tasks per thread: enough that the other threads stay busy behind
/// a subproblem that takes a few times the median.
pub fn default_lookahead(threads: usize) -> usize {
    4 * threads.max(1)
}

impl ReachConfig {
    /// The lookahead this run plans with.
    pub fn lookahead(&self) -> usize {
        self.lookahead
            .unwrap_or_else(|| default_lookahead(self.threads))
            .max(1)
    }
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
    /// Where the SCP's time went (see [`crate::wire::SolveStats`]), s.
    pub linearize_s: f64,
    pub assemble_s: f64,
    pub conic_s: f64,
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

/// One of the engine's solver threads: takes planned tasks until the
/// planner hangs up, and sends each result back with its plan index.
///
/// Each thread runs its subproblems in a rayon pool of its own, of one
/// thread, so that a subproblem's parallel linearization runs inline. On a
/// shared pool a thread that waits for its linearization's pieces steals
/// other queued work, whole subproblems among it: that stretches the
/// waiting subproblem by the stolen one (BENCHMARKS.md, "The engine's
/// schedule").
fn solver_thread(
    mission: &Mission,
    tasks: &std::sync::Mutex<std::sync::mpsc::Receiver<(usize, ExpansionTask)>>,
    results: std::sync::mpsc::Sender<(usize, TaskResult)>,
) {
    let inline = rayon::ThreadPoolBuilder::new().num_threads(1).build().ok();
    loop {
        // A poisoned lock means another solver thread panicked: stop.
        let next = match tasks.lock() {
            Ok(receiver) => receiver.recv(),
            Err(_) => return,
        };
        let Ok((index, task)) = next else { return };
        let result = match &inline {
            Some(pool) => pool.install(|| execute_task(mission, &task)),
            None => execute_task(mission, &task),
        };
        if results.send((index, result)).is_err() {
            return;
        }
    }
}

/// The engine's tasks between planning and merging.
#[derive(Default)]
struct Schedule {
    /// Tasks planned, and results merged (both count from the first
    /// expansion; results merge in plan order).
    planned: usize,
    merged: usize,
    /// Planned tasks not merged yet, by plan index.
    waiting: BTreeMap<usize, PlannedTask>,
    /// Results that came back before an older one.
    arrived: BTreeMap<usize, TaskResult>,
}

impl Schedule {
    /// The oldest unmerged task and its result, once that result is in.
    fn next_in_order(&mut self) -> Option<(PlannedTask, TaskResult)> {
        let result = self.arrived.remove(&self.merged)?;
        let planned = self
            .waiting
            .remove(&self.merged)
            .expect("every result belongs to a planned task");
        self.merged += 1;
        Some((planned, result))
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
    let mut merge = |run: &mut ReachRun,
                     spec: &TaskSpec,
                     planned: Option<&PlannedTask>,
                     res: TaskResult|
     -> f64 {
        let iteration = run.records.len();
        let applied = run.reach.apply(ResultFacts::of(spec, &res));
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
            linearize_s: res.stats.linearize_s.unwrap_or(0.0),
            assemble_s: res.stats.assemble_s.unwrap_or(0.0),
            conic_s: res.stats.conic_s.unwrap_or(0.0),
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
        applied.gap
    };
    let mut gap = merge(&mut run, &initial_spec, None, initial);
    let reached = |gap: f64| config.target_gap.is_some_and(|target| gap <= target);
    let lookahead = config.lookahead();
    let (task_sender, task_receiver) = std::sync::mpsc::channel::<(usize, ExpansionTask)>();
    let task_receiver = std::sync::Mutex::new(task_receiver);
    let (sender, receiver) = std::sync::mpsc::channel::<(usize, TaskResult)>();
    let mut schedule = Schedule::default();
    std::thread::scope(|scope| -> Result<(), ReachError> {
        for _ in 0..config.threads.max(1) {
            let sender = sender.clone();
            let tasks = &task_receiver;
            scope.spawn(move || solver_thread(mission, tasks, sender));
        }
        // Plans tasks until `lookahead` are out; called after every single
        // merge, so that each task sees exactly the results before it.
        let plan_ahead =
            |run: &mut ReachRun, schedule: &mut Schedule, stop: bool| -> Result<(), ReachError> {
                while !stop
                    && schedule.planned < config.iterations
                    && schedule.planned - schedule.merged < lookahead
                {
                    let planned = run.reach.next_task()?;
                    let task = ExpansionTask {
                        spec: planned.spec.clone(),
                        warm_start: warm_start(&run.certificates, &planned.warm_blend),
                        warm_point: Some(planned.warm_pid as u64),
                    };
                    task_sender
                        .send((schedule.planned, task))
                        .map_err(|e| ReachError::Threads(e.to_string()))?;
                    schedule.waiting.insert(schedule.planned, planned);
                    schedule.planned += 1;
                }
                Ok(())
            };
        let outcome = (|| {
            plan_ahead(&mut run, &mut schedule, reached(gap))?;
            while schedule.merged < schedule.planned {
                let (index, result) = receiver
                    .recv()
                    .map_err(|e| ReachError::Threads(e.to_string()))?;
                schedule.arrived.insert(index, result);
                while let Some((planned, result)) = schedule.next_in_order() {
                    gap = merge(&mut run, &planned.spec, Some(&planned), result);
                    plan_ahead(&mut run, &mut schedule, reached(gap))?;
                }
            }
            Ok(())
        })();
        // No more tasks: the solver threads finish what they hold and end.
        drop(task_sender);
        outcome
    })?;
    run.wall_s = start.elapsed().as_secs_f64();
    Ok(run)
}

/// The warm start of a planned task from the certificates by point id:
/// the one certificate, or the blend of several (None when one is
/// missing, which the task then reports).
pub fn warm_start(certificates: &[Trajectory], blend: &[(usize, f64)]) -> Option<Trajectory> {
    match blend {
        [(pid, _)] => certificates.get(*pid).cloned(),
        parts => {
            let parts: Option<Vec<(&Trajectory, f64)>> = parts
                .iter()
                .map(|&(pid, w)| certificates.get(pid).map(|t| (t, w)))
                .collect();
            Trajectory::blend(&parts?).ok()
        }
    }
}
