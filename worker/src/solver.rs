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
    /// Threads the solves run on; None: rayon's global pool (one thread
    /// per core of the machine).
    pool: Option<rayon::ThreadPool>,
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
    pub fn with_threads(threads: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("solver-{i}"))
            .build()?;
        Ok(SolverExecutor {
            missions: Mutex::default(),
            pool: Some(pool),
        })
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
            Ok(mission) => match &self.pool {
                Some(pool) => pool.install(|| execute_task(&mission, task)),
                None => execute_task(&mission, task),
            },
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
