//! Live updates of a job, as server-sent events (`GET
//! /v1/jobs/{id}/events`): `job` (the job's view, as `GET /v1/jobs/{id}`),
//! `hull` (its points, volume and vertex count, with the vertices new to
//! this stream) and `end` (the final view, after which the stream closes).
//!
//! One feed per watched job does the reading, however many streams watch
//! it: every `event_interval_ms` it reads the job's row (one row by primary
//! key), and only when that changed the view and the hull snapshot (in
//! memory while the job runs). It publishes the result on a `watch`
//! channel; each stream sends what changed since its last event. So a
//! hundred dashboards on one job cost the queue what one does. The events
//! carry state, not a log: a stream that reconnects (sending
//! `Last-Event-ID` or not) gets the current state and every vertex, and
//! misses nothing it needs.

use crate::http::error::{ApiError, ApiResult};
use crate::http::ApiContext;
use crate::jobs;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::Stream;
use ignition_shared::protocol::{HullEvent, HullVertex, Job};
use std::collections::{HashMap, HashSet};
use std::convert::Infallible;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;

/// What a feed last read of its job.
#[derive(Debug)]
pub struct FeedState {
    /// None once the job is gone (deleted).
    job: Option<Job>,
    /// The hull's vertices (pid order), with the points and volume.
    vertices: Arc<Vec<HullVertex>>,
    points: u64,
    volume: f64,
}

impl FeedState {
    fn ended(&self) -> bool {
        self.job.as_ref().is_none_or(|j| !j.status.is_active())
    }
}

/// The feeds of the jobs being watched.
pub struct JobFeeds {
    feeds: Mutex<HashMap<String, watch::Sender<Arc<FeedState>>>>,
    /// Set when the server begins to shut down: every stream then ends (its
    /// client reconnects to the next server), so that a graceful shutdown,
    /// which waits for open connections, is not held up by dashboards.
    closing: watch::Sender<bool>,
}

impl Default for JobFeeds {
    fn default() -> Self {
        JobFeeds {
            feeds: Mutex::default(),
            closing: watch::Sender::new(false),
        }
    }
}

impl JobFeeds {
    /// Ends every stream, now and from now on.
    pub fn close(&self) {
        self.closing.send_replace(true);
    }
}

/// The row fields whose change means the view changed.
#[derive(sqlx::FromRow, PartialEq, Eq, Clone, Copy)]
struct Fingerprint {
    updated_at: i64,
    tasks_finished: i64,
}

async fn fingerprint(ctx: &ApiContext, id: &str) -> ApiResult<Option<Fingerprint>> {
    Ok(
        sqlx::query_as("SELECT updated_at, tasks_finished FROM jobs WHERE id = ?")
            .bind(id)
            .fetch_optional(&ctx.store.reader)
            .await?,
    )
}

async fn read_state(ctx: &ApiContext, id: &str) -> ApiResult<FeedState> {
    let job = match jobs::view(&ctx.store.reader, id).await {
        Ok(job) => job,
        Err(ApiError::NotFound(_)) => {
            return Ok(FeedState {
                job: None,
                vertices: Arc::new(Vec::new()),
                points: 0,
                volume: 0.0,
            })
        }
        Err(e) => return Err(e),
    };
    let snapshot = jobs::snapshot(ctx, id).await?;
    Ok(FeedState {
        job: Some(job),
        vertices: Arc::new(snapshot.shape.vertices.clone()),
        points: snapshot.points,
        volume: snapshot.volume,
    })
}

/// The feed of job `id`, started if none runs.
async fn subscribe(ctx: &ApiContext, id: &str) -> ApiResult<watch::Receiver<Arc<FeedState>>> {
    if let Some(feed) = ctx.feeds.feeds.lock().expect("feeds lock").get(id) {
        return Ok(feed.subscribe());
    }
    let mark = fingerprint(ctx, id).await?;
    let state = read_state(ctx, id).await?;
    let mut feeds = ctx.feeds.feeds.lock().expect("feeds lock");
    // Another stream may have started it meanwhile.
    if let Some(feed) = feeds.get(id) {
        return Ok(feed.subscribe());
    }
    let ended = state.ended();
    let (tx, rx) = watch::channel(Arc::new(state));
    if !ended {
        feeds.insert(id.to_string(), tx.clone());
        tokio::spawn(run_feed(ctx.clone(), id.to_string(), tx, mark));
    }
    Ok(rx)
}

/// Reads the job while anyone watches it and it runs.
async fn run_feed(
    ctx: ApiContext,
    id: String,
    tx: watch::Sender<Arc<FeedState>>,
    mut mark: Option<Fingerprint>,
) {
    let mut tick = tokio::time::interval(Duration::from_millis(ctx.config.event_interval_ms));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut ticks = 0u64;
    loop {
        tick.tick().await;
        ticks += 1;
        {
            // Under the lock a subscriber also takes: none can join a feed
            // that is about to go.
            let mut feeds = ctx.feeds.feeds.lock().expect("feeds lock");
            if tx.receiver_count() == 0 {
                if feeds.get(&id).is_some_and(|f| f.same_channel(&tx)) {
                    feeds.remove(&id);
                }
                return;
            }
        }
        let now = match fingerprint(&ctx, &id).await {
            Ok(now) => now,
            Err(e) => {
                tracing::warn!(job = %id, error = %e, "event feed: reading the job");
                continue;
            }
        };
        // Leases and their expiry change the queue counts and the ETA but
        // not the row: read the view anyway now and then.
        if now == mark && !ticks.is_multiple_of(REFRESH_TICKS) {
            continue;
        }
        match read_state(&ctx, &id).await {
            Ok(state) => {
                mark = now;
                let ended = state.ended();
                tx.send_replace(Arc::new(state));
                if ended {
                    break;
                }
            }
            Err(e) => tracing::warn!(job = %id, error = %e, "event feed: reading the job"),
        }
    }
    let mut feeds = ctx.feeds.feeds.lock().expect("feeds lock");
    if feeds.get(&id).is_some_and(|f| f.same_channel(&tx)) {
        feeds.remove(&id);
    }
}

/// Ticks between reads of the view when the job's row has not changed.
const REFRESH_TICKS: u64 = 10;

/// One stream's progress through its feed.
struct Follower {
    rx: watch::Receiver<Arc<FeedState>>,
    closing: watch::Receiver<bool>,
    sent: HashSet<u64>,
    last_job: Option<Job>,
    last_hull: Option<(u64, usize)>,
    pending: std::collections::VecDeque<Event>,
    first: bool,
    done: bool,
}

impl Follower {
    /// The events that bring this stream up to `state`.
    fn catch_up(&mut self, state: &FeedState) -> Result<(), axum::Error> {
        let Some(job) = &state.job else {
            self.pending.push_back(
                Event::default()
                    .event("gone")
                    .json_data(serde_json::json!({"message": "the job was deleted"}))?,
            );
            self.done = true;
            return Ok(());
        };
        let id = job.progress.done.to_string();
        if self.last_job.as_ref() != Some(job) {
            let mut event = Event::default()
                .event("job")
                .id(id.clone())
                .json_data(job)?;
            if self.first {
                // How long a client waits before it reconnects.
                event = event.retry(Duration::from_secs(2));
            }
            self.pending.push_back(event);
            self.last_job = Some(job.clone());
        }
        let hull = (state.points, state.vertices.len());
        if self.first || self.last_hull != Some(hull) {
            let added: Vec<HullVertex> = state
                .vertices
                .iter()
                .filter(|v| !self.sent.contains(&v.pid))
                .cloned()
                .collect();
            self.sent = state.vertices.iter().map(|v| v.pid).collect();
            self.pending
                .push_back(
                    Event::default()
                        .event("hull")
                        .id(id.clone())
                        .json_data(HullEvent {
                            points: state.points,
                            volume: state.volume,
                            vertices: state.vertices.len() as u64,
                            added,
                        })?,
                );
            self.last_hull = Some(hull);
        }
        if state.ended() {
            self.pending
                .push_back(Event::default().event("end").id(id).json_data(job)?);
            self.done = true;
        }
        self.first = false;
        Ok(())
    }

    async fn next(&mut self) -> Option<Event> {
        loop {
            if let Some(e) = self.pending.pop_front() {
                return Some(e);
            }
            if self.done {
                return None;
            }
            if !self.first {
                tokio::select! {
                    changed = self.rx.changed() => {
                        if changed.is_err() {
                            // The feed stopped without a final state: the
                            // client reconnects.
                            return None;
                        }
                    }
                    _ = self.closing.wait_for(|closing| *closing) => return None,
                }
            }
            let state = self.rx.borrow_and_update().clone();
            if let Err(e) = self.catch_up(&state) {
                tracing::warn!(error = %e, "event stream: encoding");
                return None;
            }
        }
    }
}

/// The event stream of job `id` (its access already checked).
pub async fn stream(
    ctx: &ApiContext,
    id: &str,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let rx = subscribe(ctx, id).await?;
    if rx.borrow().job.is_none() {
        return Err(ApiError::NotFound(format!("job {id}")));
    }
    let follower = Follower {
        rx,
        closing: ctx.feeds.closing.subscribe(),
        sent: HashSet::new(),
        last_job: None,
        last_hull: None,
        pending: Default::default(),
        first: true,
        done: false,
    };
    let events = futures_util::stream::unfold(follower, |mut f| async move {
        f.next().await.map(|e| (Ok(e), f))
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}
