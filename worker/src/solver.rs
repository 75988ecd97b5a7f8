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
}

impl SolverExecutor {
    pub fn new() -> Self {
        Self::default()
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
            Ok(mission) => execute_task(&mission, task),
            Err(message) => TaskResult {
                outcome: Outcome::NumericalFailure,
                ignition_point: None,
                trajectory: None,
                support_value: None,
                stats: SolveStats::default(),
                message: Some(message),
            },
        }
    }
}
