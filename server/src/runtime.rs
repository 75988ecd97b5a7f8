//! The in-memory state of one active job: its hull (rebuilt from the points
//! table in acceptance order) and its sampler. The sampler lives in memory
//! while the process runs; after a restart it is re-derived from the
//! database: seeded with the job's seed plus the number of tasks made so far
//! (so it does not repeat the directions it already handed out) and given
//! back every support value recorded, in the order they were recorded.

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
        let job = sqlx::query("SELECT sampler, seed, tasks_created FROM jobs WHERE id = ?")
            .bind(job_id)
            .fetch_optional(&mut *conn)
            .await?
            .ok_or_else(|| ApiError::NotFound(format!("job {job_id}")))?;
        let sampler_name: String = job.get(0);
        let seed: i64 = job.get(1);
        let tasks_created: i64 = job.get(2);
        let kind = parse_sampler(&sampler_name).ok_or_else(|| {
            ApiError::Internal(anyhow::anyhow!(
                "job {job_id} has unknown sampler {sampler_name}"
            ))
        })?;
        let mut sampler = Sampler::new(kind, reseed(seed as u64, tasks_created as u64));
        let records = sqlx::query(
            "SELECT spec, support_value FROM tasks
             WHERE job_id = ? AND state = 'done' AND support_value IS NOT NULL
             ORDER BY finished_at, id",
        )
        .bind(job_id)
        .fetch_all(&mut *conn)
        .await?;
        for row in records {
            let spec: String = row.get(0);
            if let Ok(TaskSpec::Support { direction }) = serde_json::from_str(&spec) {
                let _ = sampler.record_support(direction, row.get(1));
            }
        }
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

    /// The next expansion task: its spec and the pid it warm-starts from
    /// (None while the hull holds no point to start from).
    pub fn next_task(&mut self) -> Option<(TaskSpec, Option<u64>)> {
        match self.sampler.next(&self.hull) {
            Ok(Expansion::Ray {
                origin_point,
                origin,
                direction,
            }) => Some((
                TaskSpec::Ray { origin, direction },
                Some(self.pid(origin_point)),
            )),
            Ok(Expansion::Support {
                warm_point,
                direction,
                ..
            }) => Some((TaskSpec::Support { direction }, Some(self.pid(warm_point)))),
            Err(e) => {
                tracing::warn!(error = %e, "sampler produced no task");
                None
            }
        }
    }

    pub fn record_support(&mut self, direction: [f64; 3], value: f64) {
        if let Err(e) = self.sampler.record_support(direction, value) {
            tracing::warn!(error = %e, "support value not recorded");
        }
    }

    pub fn volume(&self) -> f64 {
        self.hull.volume()
    }

    /// The sampler's convergence measure; None while it is unbounded (hull
    /// not yet full-dimensional, or facets never probed).
    pub fn gap(&mut self) -> Option<f64> {
        self.sampler.gap(&self.hull).ok().filter(|g| g.is_finite())
    }

    /// Pids of the hull's vertices.
    pub fn vertex_pids(&self) -> Vec<u64> {
        self.hull
            .vertex_ids()
            .into_iter()
            .map(|i| self.pid(i))
            .collect()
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
