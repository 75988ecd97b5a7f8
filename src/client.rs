//! A typed client of the reachability service's job routes: every body is a
//! protocol type, and an error answer comes back as its message and its
//! rejected fields. `ignition demo` follows its job through it and fetches
//! the job's result bundle.

use anyhow::{bail, Context, Result};
use ignition_shared::config_layer::{ExposeSecret, Secret};
use ignition_shared::protocol::{
    CreateJob, ErrorBody, Hull, Job, JobCancelled, JobCreated, JobPage, JobStatus, Point,
    PointPage, ScenarioDocument, ScenarioStored, VolumeHistory,
};
use ignition_shared::trajectory::Trajectory;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// Points asked for per page when all of a job's points are read.
const POINTS_PAGE: u64 = 500;

pub struct ServiceClient {
    http: reqwest::Client,
    base: String,
    /// The API key sent as a bearer token, if the server asks for one.
    key: Option<Secret>,
}

impl ServiceClient {
    /// A client of the server at `base` (`http://host:port` or `https://`),
    /// verifying an HTTPS server against `ca_file` (PEM) when given, else
    /// against the system's roots.
    pub fn new(base: &str, ca_file: Option<&Path>) -> Result<ServiceClient> {
        Ok(ServiceClient {
            http: ignition_worker::tls::client_builder("ca_file", ca_file)?.build()?,
            base: base.trim_end_matches('/').to_string(),
            key: None,
        })
    }

    /// The same client, sending `key` with every request.
    pub fn with_key(mut self, key: Option<Secret>) -> ServiceClient {
        self.key = key;
        self
    }

    fn authorized(&self, request: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.key {
            Some(k) => request.bearer_auth(k.expose_secret()),
            None => request,
        }
    }

    /// The body of a success; an error answer as its message and fields.
    async fn answer_bytes(what: &str, r: reqwest::Response) -> Result<Vec<u8>> {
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
        Ok(bytes.to_vec())
    }

    async fn answer<T: DeserializeOwned>(what: &str, r: reqwest::Response) -> Result<T> {
        let bytes = Self::answer_bytes(what, r).await?;
        serde_json::from_slice(&bytes).with_context(|| format!("{what}: reading the answer"))
    }

    async fn send_get(&self, path: &str) -> Result<reqwest::Response> {
        self.authorized(self.http.get(format!("{}{path}", self.base)))
            .send()
            .await
            .with_context(|| format!("GET {}{path}", self.base))
    }

    async fn get<T: DeserializeOwned>(&self, path: &str) -> Result<T> {
        let r = self.send_get(path).await?;
        Self::answer(&format!("GET {path}"), r).await
    }

    async fn post<B: Serialize, T: DeserializeOwned>(&self, path: &str, body: &B) -> Result<T> {
        let r = self
            .authorized(self.http.post(format!("{}{path}", self.base)))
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

    /// A page of jobs, newest first, of one status or all.
    pub async fn jobs(&self, status: Option<JobStatus>, limit: u64) -> Result<JobPage> {
        let filter = status
            .map(|s| format!("&status={}", s.as_str()))
            .unwrap_or_default();
        self.get(&format!("/v1/jobs?limit={limit}{filter}")).await
    }

    /// Stores a scenario document (its tables inline, if its own).
    pub async fn store_scenario(&self, document: &ScenarioDocument) -> Result<ScenarioStored> {
        self.post("/v1/scenarios", document).await
    }

    pub async fn cancel(&self, id: &str) -> Result<JobCancelled> {
        self.post(&format!("/v1/jobs/{id}/cancel"), &()).await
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

    /// The job's result bundle (a gzipped tar, see
    /// `ignition_shared::bundle`).
    pub async fn bundle(&self, id: &str) -> Result<Vec<u8>> {
        let path = format!("/v1/jobs/{id}/bundle");
        let r = self.send_get(&path).await?;
        Self::answer_bytes(&format!("GET {path}"), r).await
    }
}
