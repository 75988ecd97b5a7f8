//! The in-memory state of one active job: its hull (rebuilt from the points
//! table in acceptance order, so hull point ids are the job's pids) and its
//! sampler (restored from the JSON stored after its last change, or seeded
//! from the job's seed and the number of tasks made so far).

use crate::http::error::ApiError;
use ignition_shared::reach::hull::Hull;
use ignition_shared::reach::sampler::{Expansion, Sampler, SamplerKind};
use ignition_shared::wire::TaskSpec;
use sqlx::{Row, SqliteConnection};

pub struct JobRuntime {
    pub hull: Hull,
    pub sampler: Sampler,
    /// Ignition point of each pid.
    pub points: Vec<[f64; 3]>,
    /// pid of each hull point (a point the hull refused has no hull index).
    hull_pids: Vec<u64>,
}

/// Sampler names as the API spells them.
pub fn parse_sampler(name: &str) -> Option<SamplerKind> {
    match name {
        "random" => Some(SamplerKind::Random),
        "facet" => Some(SamplerKind::Facet),
        _ => None,
    }
}

pub const SAMPLER_NAMES: [&str; 2] = ["random", "facet"];

/// Seed of a sampler made fresh after `tasks_created` tasks, so that a job
/// whose stored sampler state is unusable still continues deterministically.
fn reseed(seed: u64, tasks_created: u64) -> u64 {
    seed.wrapping_add(tasks_created)
}

impl JobRuntime {
    /// Rebuilds the runtime of `job_id` from what the database holds.
    pub async fn load(conn: &mut SqliteConnection, job_id: &str) -> Result<JobRuntime, ApiError> {
        let job = sqlx::query("SELECT sampler, seed, tasks_created, sampler_state FROM jobs WHERE id = ?")
            .bind(job_id)
            .fetch_optional(&mut *conn)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("job {job_id}")))?;
        let sampler_name: String = job.get(0);
        let seed: i64 = job.get(1);
        let tasks_created: i64 = job.get(2);
        let state: Option<String> = job.get(3);
        let kind = parse_sampler(&sampler_name)
            .ok_or_else(|| ApiError::Internal(anyhow::anyhow!("job {job_id} has unknown sampler {sampler_name}")))?;
        let sampler = state
            .and_then(|s| serde_json::from_str::<Sampler>(&s).ok())
            .unwrap_or_else(|| Sampler::new(kind, reseed(seed as u64, tasks_created as u64)));
        let rows = sqlx::query("SELECT x, y, z FROM points WHERE job_id = ? ORDER BY pid")
            .bind(job_id)
            .fetch_all(&mut *conn)
            .await?;
        let mut runtime = JobRuntime {
            hull: Hull::new(),
            sampler,
            points: Vec::with_capacity(rows.len()),
            hull_pids: Vec::with_capacity(rows.len()),
        };
        for row in rows {
            runtime.add_point([row.get(0), row.get(1), row.get(2)]);
        }
        Ok(runtime)
    }

    /// Adds an accepted point (pid = number of points before it); returns
    /// whether the hull grew. A point the hull cannot take (degenerate
    /// geometry) stays a certified point outside the hull.
    pub fn add_point(&mut self, p: [f64; 3]) -> bool {
        let pid = self.points.len() as u64;
        self.points.push(p);
        match self.hull.insert(p) {
            Ok(grew) => {
                self.hull_pids.push(pid);
                grew
            }
            Err(e) => {
                tracing::warn!(pid, error = %e, "point left out of the hull");
                false
            }
        }
    }

    fn pid(&self, hull_index: usize) -> u64 {
        self.hull_pids[hull_index]
    }

    /// The next expansion task: its spec and the pid it warm-starts from.
    pub fn next_task(&mut self) -> (TaskSpec, Option<u64>) {
        match self.sampler.next(&self.hull) {
            Expansion::Ray {
                origin,
                direction,
                warm_point,
                ..
            } => (TaskSpec::Ray { origin, direction }, Some(self.pid(warm_point))),
            Expansion::Support {
                direction, warm_point, ..
            } => (TaskSpec::Support { direction }, Some(self.pid(warm_point))),
        }
    }

    pub fn record_support(&mut self, direction: [f64; 3], value: f64) {
        self.sampler.record_support(direction, value);
    }

    pub fn volume(&self) -> f64 {
        self.hull.volume()
    }

    pub fn gap(&self) -> Option<f64> {
        self.sampler.gap(&self.hull)
    }

    pub fn sampler_state(&self) -> Option<String> {
        serde_json::to_string(&self.sampler).ok()
    }

    /// Pids of the hull's vertices.
    pub fn vertex_pids(&self) -> Vec<u64> {
        self.hull.vertex_ids().into_iter().map(|i| self.pid(i)).collect()
    }

    /// Corners of each facet as pids, outward by the right-hand rule.
    pub fn facet_pids(&self) -> Vec<[u64; 3]> {
        self.hull
            .facets()
            .into_iter()
            .map(|f| f.vertices.map(|i| self.pid(i)))
            .collect()
    }
}
