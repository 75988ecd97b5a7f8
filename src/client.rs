//! A typed client of the reachability service's job routes: every body is a
//! protocol type, and an error answer comes back as its message and its
//! rejected fields. `ignition demo` follows its job through it, and builds
//! the job's report from the replies.

use anyhow::{bail, Context, Result};
use ignition_shared::protocol::{
    CreateJob, ErrorBody, Hull, Job, JobCreated, Point, PointPage, VolumeHistory,
};
use ignition_shared::reach::report::{ReachReport, ReportHull, ReportPoint, ReportVolume};
use ignition_shared::trajectory::Trajectory;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::SystemTime;

/// Points asked for per page when all of a job's points are read.
const POINTS_PAGE: u64 = 500;

pub struct ServiceClient {
    http: reqwest::Client,
    base: String,
}

impl ServiceClient {
    /// A client of the server at `base` (`http://host:port`).
    pub fn new(base: &str) -> ServiceClient {
        ServiceClient {
            http: reqwest::Client::new(),
            base: base.trim_end_matches('/').to_string(),
        }
    }

    async fn answer<T: DeserializeOwned>(what: &str, r: reqwest::Response) -> Result<T> {
        let status = r.status();
        let bytes = r
            .bytes()
            .await
            .with_context(|| format!("{what}: reading"))?;
        if !status.is_success() {
            let detail = match serde_json::from_slice::<ErrorBody>(&bytes) {
                Ok(e) => {
                    let fields = e
                        .fields
                        .unwrap_or_default()
                        .iter()
                        .map(|f| format!("\n  {} = {}: {}", f.field, f.value, f.reason))
                        .collect::<String>();
                    format!("{}{fields}", e.message)
                }
                Err(_) => String::from_utf8_lossy(&bytes).into_owned(),
            };
            bail!("{what}: {status}: {detail}");
        }
        serde_json::from_slice(&bytes).with_context(|| format!("{what}: reading the answer"))
    }

    async fn get<T: DeserializeOwned>(&self, path: &str) -> Result<T> {
        let r = self
            .http
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .with_context(|| format!("GET {path}"))?;
        Self::answer(&format!("GET {path}"), r).await
    }

    async fn post<B: Serialize, T: DeserializeOwned>(&self, path: &str, body: &B) -> Result<T> {
        let r = self
            .http
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .with_context(|| format!("POST {path}"))?;
        Self::answer(&format!("POST {path}"), r).await
    }

    pub async fn submit(&self, job: &CreateJob) -> Result<JobCreated> {
        self.post("/v1/jobs", job).await
    }

    pub async fn job(&self, id: &str) -> Result<Job> {
        self.get(&format!("/v1/jobs/{id}")).await
    }

    pub async fn hull(&self, id: &str) -> Result<Hull> {
        self.get(&format!("/v1/jobs/{id}/hull")).await
    }

    /// Every point of the job, page by page.
    pub async fn points(&self, id: &str) -> Result<Vec<Point>> {
        let mut items = Vec::new();
        loop {
            let page: PointPage = self
                .get(&format!(
                    "/v1/jobs/{id}/points?offset={}&limit={POINTS_PAGE}",
                    items.len()
                ))
                .await?;
            let last = page.items.is_empty();
            items.extend(page.items);
            if last || items.len() as u64 >= page.total {
                return Ok(items);
            }
        }
    }

    pub async fn volume_history(&self, id: &str) -> Result<VolumeHistory> {
        self.get(&format!("/v1/jobs/{id}/volume-history")).await
    }

    /// The certificate of point `pid`.
    pub async fn trajectory(&self, id: &str, pid: u64) -> Result<Trajectory> {
        self.get(&format!("/v1/jobs/{id}/points/{pid}/trajectory"))
            .await
            .with_context(|| format!("certificate of point {pid}"))
    }

    /// The job's reachability report from the service's replies, with the
    /// certificates of the hull's vertices; checked with
    /// [`ReachReport::validated`].
    pub async fn report(&self, id: &str) -> Result<ReachReport> {
        let hull = self.hull(id).await?;
        let points = self.points(id).await?;
        let history = self.volume_history(id).await?;
        let mut certificates = BTreeMap::new();
        for v in &hull.vertices {
            certificates.insert(v.pid as usize, self.trajectory(id, v.pid).await?);
        }
        Ok(report_of(hull, &points, &history, certificates)?.validated()?)
    }
}

/// The report of a job's hull, points and volume history (no task list:
/// the service does not hand out its tasks).
pub fn report_of(
    hull: Hull,
    points: &[Point],
    history: &VolumeHistory,
    certificates: BTreeMap<usize, Trajectory>,
) -> Result<ReachReport> {
    let at = |ts: &str| -> Result<SystemTime> {
        humantime::parse_rfc3339(ts).with_context(|| format!("volume history time `{ts}`"))
    };
    let t0 = match history.items.first() {
        Some(v) => Some(at(&v.at)?),
        None => None,
    };
    let volume_history = history
        .items
        .iter()
        .map(|v| {
            let wall_s = match t0 {
                Some(t0) => at(&v.at)?
                    .duration_since(t0)
                    .map_or(0.0, |d| d.as_secs_f64()),
                None => 0.0,
            };
            Ok(ReportVolume {
                tasks_finished: v.tasks_finished as usize,
                points: v.pid as usize + 1,
                volume_m3: v.volume,
                gap: v.gap,
                wall_s,
            })
        })
        .collect::<Result<_>>()?;
    Ok(ReachReport {
        points: points.iter().map(ReportPoint::from).collect(),
        hull: ReportHull {
            volume_m3: hull.volume,
            gap: hull.gap,
            vertices: hull.vertices.iter().map(|v| v.pid as usize).collect(),
            facets: hull.facets.iter().map(|f| f.map(|v| v as usize)).collect(),
        },
        volume_history,
        tasks: Vec::new(),
        certificates,
    })
}
