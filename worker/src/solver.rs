//! The executor of `ignition work`: the reachability task solver of the
//! shared library (SCP solve plus the acceptance test), with one mission
//! (model and settings) built per scenario and kept.

use crate::Executor;
use ignition_shared::mission::Mission;
use ignition_shared::reach::execute::execute_task;
use ignition_shared::scenario::Scenario;
use ignition_shared::wire::{ExpansionTask, Outcome, SolveStats, TaskResult};
use std::collections::HashMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

#[derive(Default)]
pub struct SolverExecutor {
    missions: Mutex<HashMap<String, Arc<Mission>>>,
    /// One-thread pools, one per concurrent solve, that the solves take
    /// and give back; None: rayon's global pool (one thread per core of
    /// the machine).
    pools: Option<Mutex<Vec<rayon::ThreadPool>>>,
}

impl SolverExecutor {
    /// Solves on rayon's global pool: for a worker that has the machine to
    /// itself, or shares a process with others.
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves on a pool of `threads` threads, so that a worker told to use
    /// `threads` cores uses no more: the solver parallelises each solve's
    /// linearisation with rayon, and on the global pool every worker process
    /// would start one thread per core of the machine (two `--threads 1`
    /// workers on two cores: four solver threads).
    ///
    /// The threads are `threads` pools of one thread, one per concurrent
    /// solve, so that each solve's linearisation runs inline: on one shared
    /// pool a thread waiting for its solve's parallel pieces steals another
    /// slot's whole solve and holds its own result back until that one is
    /// done (BENCHMARKS.md, "The engine's schedule").
    pub fn with_threads(threads: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pools = (0..threads.max(1))
            .map(|i| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .thread_name(move |_| format!("solver-{i}"))
                    .build()
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(SolverExecutor {
            missions: Mutex::default(),
            pools: Some(Mutex::new(pools)),
        })
    }

    /// Runs `solve` on a free one-thread pool (a new one if every pool is
    /// busy: more concurrent solves than threads), or on the global pool.
    fn run_solve(&self, solve: impl FnOnce() -> TaskResult + Send) -> TaskResult {
        let Some(pools) = &self.pools else {
            return solve();
        };
        let taken = pools.lock().ok().and_then(|mut free| free.pop());
        let pool = match taken {
            Some(pool) => pool,
            None => match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                Ok(pool) => pool,
                Err(_) => return solve(),
            },
        };
        let result = pool.install(solve);
        if let Ok(mut free) = pools.lock() {
            free.push(pool);
        }
        result
    }

    fn mission(&self, scenario: &Scenario) -> Result<Arc<Mission>, String> {
        let hash = scenario.content_hash();
        if let Some(m) = self
            .missions
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(&hash)
        {
            return Ok(m.clone());
        }
        let mission = Arc::new(Mission::new(scenario).map_err(|e| format!("scenario: {e}"))?);
        self.missions
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(hash, mission.clone());
        Ok(mission)
    }
}

impl Executor for SolverExecutor {
    /// One SCP solve cannot be interrupted part-way; `cancel` is honoured by
    /// the worker, which drops the result.
    fn execute(
        &self,
        scenario: &Scenario,
        task: &ExpansionTask,
        _cancel: &AtomicBool,
    ) -> TaskResult {
        match self.mission(scenario) {
            Ok(mission) => self.run_solve(|| execute_task(&mission, task)),
            Err(message) => TaskResult {
                outcome: Outcome::NumericalFailure,
                ignition_point: None,
                trajectory: None,
                support_value: None,
                support_normal: None,
                stats: SolveStats::default(),
                message: Some(message),
            },
        }
    }
}
