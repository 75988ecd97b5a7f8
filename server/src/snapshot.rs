//! What readers see of a job's hull: an immutable snapshot, published by
//! the writer after each committed result and served to every GET without
//! the writer lock, so reads of a large job never stall claims and results.
//!
//! - An active job's snapshot is replaced after each of its results has
//!   committed (never before: a rolled-back result is never seen). The
//!   shape (vertices, facets, OBJ) is rebuilt only when the hull grew;
//!   otherwise the new snapshot shares the old shape.
//! - A job without a published snapshot (a finished job, or an active one
//!   the writer has not touched since a restart) is built by the reader
//!   from its stored points (the same points in the same order give the
//!   same hull) and kept: a finished job's in a bounded cache, an active
//!   job's until the writer publishes a newer one.
//! - A snapshot carries the number of results it reflects, and one never
//!   replaces a newer one.
//! - A served snapshot costs no store read. A deleted job's snapshots are
//!   removed after its commit, and a reader's rebuild begun before a
//!   removal is never kept.

use axum::body::Bytes;
use ignition_shared::protocol::{self, HullVertex, HULL_ESTIMATE_NOTE};
use ignition_shared::reach::state::CertifiedHull;
use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// The hull's shape, named by point ids, with its downloads prepared.
#[derive(Debug)]
pub struct HullShape {
    /// Each vertex with the pid of the point certifying it, ascending by
    /// hull index.
    pub vertices: Vec<HullVertex>,
    /// Corners of each facet as point ids, outward by the right-hand rule.
    pub facets: Vec<[u64; 3]>,
    /// The triangulation with its corner coordinates, corners named by pid.
    pub geometry: protocol::HullGeometry,
    /// The hull as a Wavefront OBJ.
    pub obj: String,
    vertex_set: HashSet<u64>,
}

impl HullShape {
    pub fn of(certified: &CertifiedHull) -> Self {
        let hull = certified.hull();
        let points = hull.points();
        let pid = |hull_index: usize| certified.pid_of(hull_index) as u64;
        let vertices: Vec<HullVertex> = hull
            .vertex_ids()
            .into_iter()
            .map(|i| HullVertex {
                pid: pid(i),
                point: points[i],
            })
            .collect();
        let mut geometry = protocol::HullGeometry::from(hull.summary());
        // The summary names corners by hull index; a point the hull could
        // not take shifts every later index off its pid.
        for id in &mut geometry.point_ids {
            *id = pid(*id as usize);
        }
        HullShape {
            vertex_set: vertices.iter().map(|v| v.pid).collect(),
            vertices,
            facets: certified
                .facet_pids()
                .into_iter()
                .map(|f| f.map(|v| v as u64))
                .collect(),
            geometry,
            obj: hull.to_obj(),
        }
    }

    pub fn is_vertex(&self, pid: u64) -> bool {
        self.vertex_set.contains(&pid)
    }
}

/// One job's hull as of `results` applied results.
#[derive(Debug)]
pub struct JobSnapshot {
    /// Results applied (the job's `tasks_finished`) when it was taken.
    pub results: u64,
    /// Certified points.
    pub points: u64,
    pub volume: f64,
    /// The sampler's gap (None while unbounded).
    pub gap: Option<f64>,
    pub shape: Arc<HullShape>,
    /// The `/hull` JSON body, encoded by the first reader that asks: a
    /// dashboard polling a large job then costs a copy of an `Arc`, not an
    /// encoding of every vertex and facet per request.
    hull_body: OnceLock<Bytes>,
}

impl JobSnapshot {
    pub fn new(
        results: u64,
        points: u64,
        volume: f64,
        gap: Option<f64>,
        shape: Arc<HullShape>,
    ) -> Self {
        JobSnapshot {
            results,
            points,
            volume,
            gap,
            shape,
            hull_body: OnceLock::new(),
        }
    }

    /// [`Self::hull`] encoded as JSON, once per snapshot.
    pub fn hull_body(&self, job_id: &str) -> serde_json::Result<Bytes> {
        if let Some(body) = self.hull_body.get() {
            return Ok(body.clone());
        }
        let body = Bytes::from(serde_json::to_vec(&self.hull(job_id))?);
        // Two first readers may both encode; either body is the same.
        Ok(self.hull_body.get_or_init(|| body).clone())
    }

    /// The snapshot as `GET /v1/jobs/{id}/hull` answers it.
    pub fn hull(&self, job_id: &str) -> protocol::Hull {
        protocol::Hull {
            job_id: job_id.to_string(),
            points: self.points,
            volume: self.volume,
            gap: self.gap,
            vertices: self.shape.vertices.clone(),
            facets: self.shape.facets.clone(),
            summary: self.shape.geometry.clone(),
            estimate_note: HULL_ESTIMATE_NOTE.to_string(),
        }
    }
}

/// Finished jobs whose snapshots stay cached.
const FINISHED_CACHED: usize = 64;

#[derive(Default)]
struct FinishedCache {
    by_job: HashMap<String, Arc<JobSnapshot>>,
    /// Oldest first.
    order: VecDeque<String>,
}

impl FinishedCache {
    /// Keeps the snapshot unless a newer one is there; the oldest job
    /// leaves past the bound.
    fn insert_newer(&mut self, job_id: &str, snapshot: Arc<JobSnapshot>) {
        match self.by_job.get(job_id) {
            Some(old) if old.results > snapshot.results => return,
            Some(_) => {}
            None => self.order.push_back(job_id.to_string()),
        }
        self.by_job.insert(job_id.to_string(), snapshot);
        while self.order.len() > FINISHED_CACHED {
            if let Some(old) = self.order.pop_front() {
                self.by_job.remove(&old);
            }
        }
    }
}

/// Keeps an active job's snapshot unless a newer one is there.
fn insert_newer(
    map: &mut HashMap<String, Arc<JobSnapshot>>,
    job_id: &str,
    snapshot: Arc<JobSnapshot>,
) {
    match map.get(job_id) {
        Some(old) if old.results > snapshot.results => {}
        _ => {
            map.insert(job_id.to_string(), snapshot);
        }
    }
}

/// Every published snapshot. The locks are held only to clone or swap an
/// `Arc`, never across an await or a computation.
#[derive(Default)]
pub struct Snapshots {
    active: Mutex<HashMap<String, Arc<JobSnapshot>>>,
    finished: Mutex<FinishedCache>,
    /// Jobs removed so far, counted under the `active` lock: a reader's
    /// rebuild begun before a removal is never kept after it.
    removals: AtomicU64,
}

impl Snapshots {
    /// The newest snapshot of the job, active or finished.
    pub fn get(&self, job_id: &str) -> Option<Arc<JobSnapshot>> {
        let active = lock(&self.active).get(job_id).cloned();
        let finished = lock(&self.finished).by_job.get(job_id).cloned();
        match (active, finished) {
            (Some(a), Some(f)) => Some(if a.results > f.results { a } else { f }),
            (a, f) => a.or(f),
        }
    }

    /// The shape of the job's published snapshot, for a writer whose hull
    /// has not grown since.
    pub fn shape(&self, job_id: &str) -> Option<Arc<HullShape>> {
        lock(&self.active).get(job_id).map(|s| s.shape.clone())
    }

    /// Publishes an active job's snapshot (the writer's, after a result)
    /// unless a newer one is there.
    pub fn publish(&self, job_id: &str, snapshot: JobSnapshot) {
        insert_newer(&mut lock(&self.active), job_id, Arc::new(snapshot));
    }

    /// Moves a job that has ended into the cache of finished jobs (its last
    /// published snapshot is final).
    pub fn finish(&self, job_id: &str) {
        let Some(s) = lock(&self.active).remove(job_id) else {
            return;
        };
        self.cache_finished(job_id, s);
    }

    /// Moves every job not in `active` to the finished cache.
    pub fn finish_all_but(&self, active: &HashSet<String>) {
        let ended: Vec<String> = lock(&self.active)
            .keys()
            .filter(|id| !active.contains(*id))
            .cloned()
            .collect();
        for id in ended {
            self.finish(&id);
        }
    }

    /// Caches a finished job's snapshot unless a newer one is there.
    pub fn cache_finished(&self, job_id: &str, snapshot: Arc<JobSnapshot>) {
        lock(&self.finished).insert_newer(job_id, snapshot);
    }

    /// A token for [`Self::keep_rebuilt`], taken before a reader reads the
    /// store.
    pub fn removal_count(&self) -> u64 {
        self.removals.load(Ordering::SeqCst)
    }

    /// Keeps a snapshot a reader built from the store (`active`: the job
    /// was active then), unless a job was removed since `removals` was
    /// taken: the rebuild may then be of a deleted job, and kept it would
    /// be served to every later reader.
    pub fn keep_rebuilt(
        &self,
        job_id: &str,
        snapshot: Arc<JobSnapshot>,
        active: bool,
        removals: u64,
    ) {
        // Checked and kept under one lock: `remove` counts under the
        // active lock before it clears either map, so a count that still
        // matches here is older than its clearing of this map.
        let unchanged = || self.removals.load(Ordering::SeqCst) == removals;
        if active {
            let mut map = lock(&self.active);
            if unchanged() {
                insert_newer(&mut map, job_id, snapshot);
            }
        } else {
            let mut cache = lock(&self.finished);
            if unchanged() {
                cache.insert_newer(job_id, snapshot);
            }
        }
    }

    /// Forgets a job (deleted).
    pub fn remove(&self, job_id: &str) {
        {
            let mut active = lock(&self.active);
            self.removals.fetch_add(1, Ordering::SeqCst);
            active.remove(job_id);
        }
        let mut cache = lock(&self.finished);
        cache.by_job.remove(job_id);
        cache.order.retain(|j| j != job_id);
    }
}

/// A poisoned lock only means another thread panicked while swapping an
/// `Arc`; the map itself is always whole.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snapshot(results: u64, volume: f64) -> JobSnapshot {
        let shape = Arc::new(HullShape::of(&CertifiedHull::default()));
        JobSnapshot::new(results, 0, volume, None, shape)
    }

    #[test]
    fn the_hull_body_is_the_hull_encoded() {
        let pts = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let certified = CertifiedHull::of_points(&pts);
        let shape = Arc::new(HullShape::of(&certified));
        let s = JobSnapshot::new(7, 4, certified.volume(), Some(0.5), shape);
        let body = s.hull_body("j").unwrap();
        let decoded: protocol::Hull = serde_json::from_slice(&body).unwrap();
        assert_eq!(decoded, s.hull("j"));
        assert!((decoded.volume - 1.0 / 6.0).abs() < 1e-15);
        // The second read is the same encoding, not a new one.
        assert_eq!(s.hull_body("j").unwrap().as_ptr(), body.as_ptr());
    }

    #[test]
    fn an_older_snapshot_never_replaces_a_newer_one() {
        let s = Snapshots::default();
        s.publish("a", snapshot(5, 5.0));
        s.publish("a", snapshot(3, 3.0));
        assert_eq!(s.get("a").unwrap().volume, 5.0);
        s.publish("a", snapshot(6, 6.0));
        assert_eq!(s.get("a").unwrap().volume, 6.0);
        // A reader's rebuild that lost a race with the job's end never
        // hides the final snapshot, nor replaces it in the cache.
        s.publish("a", snapshot(8, 8.0));
        s.finish("a");
        s.publish("a", snapshot(7, 7.0));
        assert_eq!(s.get("a").unwrap().volume, 8.0);
        s.finish("a");
        assert_eq!(s.get("a").unwrap().volume, 8.0);
    }

    #[test]
    fn a_rebuild_begun_before_a_removal_is_not_kept() {
        let s = Snapshots::default();
        for active in [true, false] {
            let before = s.removal_count();
            s.remove("gone");
            s.keep_rebuilt("gone", Arc::new(snapshot(2, 2.0)), active, before);
            assert!(s.get("gone").is_none());
            // A rebuild begun after it is kept.
            let after = s.removal_count();
            s.keep_rebuilt("other", Arc::new(snapshot(3, 3.0)), active, after);
            assert_eq!(s.get("other").unwrap().volume, 3.0);
            s.remove("other");
        }
    }

    #[test]
    fn finished_jobs_are_cached_up_to_the_bound() {
        let s = Snapshots::default();
        for k in 0..(FINISHED_CACHED + 3) {
            s.publish(&k.to_string(), snapshot(1, k as f64));
            s.finish(&k.to_string());
        }
        assert!(s.get("0").is_none() && s.get("2").is_none());
        assert_eq!(s.get("3").unwrap().volume, 3.0);
        s.remove("3");
        assert!(s.get("3").is_none());
    }

    #[test]
    fn a_shape_names_corners_by_pid_when_a_point_was_left_out() {
        // The hull cannot take pid 1, so hull indices and pids part from
        // then on.
        let pts = [
            [0.0, 0.0, 0.0],
            [f64::NAN, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let certified = CertifiedHull::of_points(&pts);
        let shape = HullShape::of(&certified);
        assert_eq!(shape.vertices.len(), 4);
        assert!(!shape.is_vertex(1) && shape.is_vertex(4));
        for (k, pid) in shape.geometry.point_ids.iter().enumerate() {
            assert_eq!(shape.geometry.vertices[k], pts[*pid as usize]);
        }
        for v in &shape.vertices {
            assert_eq!(v.point, pts[v.pid as usize]);
        }
    }
}
