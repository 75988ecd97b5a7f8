//! Live updates and the dashboard's data, against the real server: a job's
//! event stream follows it to its end (every hull vertex arrives once, the
//! last event is `end` with the final counts, and the stream closes); a
//! stream opened after the end gets the final state at once; many streams
//! share one feed; the flight profile of a certificate re-integrates to
//! the landing miss the worker measured; the dashboard's files are served.

use crate::support::*;
use ignition_shared::protocol::{FlightProfile, Hull, HullEvent, Job, JobStatus, PointPage};
use std::collections::BTreeSet;
use std::time::Duration;

/// One server-sent event.
#[derive(Debug, Clone)]
struct Sse {
    event: String,
    id: Option<String>,
    data: String,
}

/// Reads the event stream at `url` to its end (or until `timeout`),
/// saying on `connected` when its first bytes came.
async fn read_events_from(
    http: &reqwest::Client,
    url: &str,
    timeout: Duration,
    connected: tokio::sync::oneshot::Sender<()>,
) -> Vec<Sse> {
    let mut connected = Some(connected);
    let mut response = http
        .get(url)
        .header("accept", "text/event-stream")
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    assert_eq!(
        response.headers()["content-type"].to_str().unwrap(),
        "text/event-stream"
    );
    let mut text = String::new();
    let deadline = tokio::time::Instant::now() + timeout;
    while let Ok(chunk) = tokio::time::timeout_at(deadline, response.chunk()).await {
        match chunk.unwrap() {
            Some(bytes) => {
                text.push_str(std::str::from_utf8(&bytes).unwrap());
                if let Some(tx) = connected.take() {
                    let _ = tx.send(());
                }
            }
            None => return parse(&text),
        }
    }
    panic!("the stream did not end within {timeout:?}: {text}");
}

/// [`read_events_from`], with nobody waiting for the connection.
async fn read_events(http: &reqwest::Client, url: &str, timeout: Duration) -> Vec<Sse> {
    read_events_from(http, url, timeout, tokio::sync::oneshot::channel().0).await
}

/// A reader of the stream at `url` in the background, returned once it
/// has received its first event.
async fn follow(
    http: &reqwest::Client,
    url: &str,
    timeout: Duration,
) -> tokio::task::JoinHandle<Vec<Sse>> {
    let (tx, rx) = tokio::sync::oneshot::channel();
    let (http, url) = (http.clone(), url.to_string());
    let reader = tokio::spawn(async move { read_events_from(&http, &url, timeout, tx).await });
    rx.await.expect("the stream's first event");
    reader
}

fn parse(text: &str) -> Vec<Sse> {
    let mut events = Vec::new();
    for block in text.split("\n\n").filter(|b| !b.trim().is_empty()) {
        let mut e = Sse {
            event: "message".into(),
            id: None,
            data: String::new(),
        };
        for line in block.lines() {
            if let Some(v) = line.strip_prefix("event:") {
                e.event = v.trim().into();
            } else if let Some(v) = line.strip_prefix("id:") {
                e.id = Some(v.trim().into());
            } else if let Some(v) = line.strip_prefix("data:") {
                e.data.push_str(v.trim_start());
            }
        }
        if !block
            .lines()
            .all(|l| l.starts_with(':') || l.starts_with("retry:"))
        {
            events.push(e);
        }
    }
    events
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_event_stream_follows_a_job_to_its_end() {
    let app = TestApp::spawn("events", Launch::InProcess, |c| c.event_interval_ms = 50).await;
    let id = app.api.submit(settings(10)).await;
    let url = format!("{}/v1/jobs/{id}/events", app.url);
    let http = app.api.http.clone();
    // Several streams on one job, open before it runs.
    let mut streams = Vec::new();
    for _ in 0..5 {
        streams.push(follow(&http, &url, Duration::from_secs(120)).await);
    }
    app.run_worker_until_idle("events-worker").await;
    let job = app.api.job(&id).await;
    assert_eq!(job.status, JobStatus::Done);
    let hull: Hull = app.api.get_as(&format!("/v1/jobs/{id}/hull")).await.ok();
    let final_vertices: BTreeSet<u64> = hull.vertices.iter().map(|v| v.pid).collect();

    for stream in streams {
        let events = stream.await.unwrap();
        let kinds: Vec<&str> = events.iter().map(|e| e.event.as_str()).collect();
        assert_eq!(kinds[0], "job", "{kinds:?}");
        let first: Job = serde_json::from_str(&events[0].data).unwrap();
        assert_eq!(
            first.status,
            JobStatus::Queued,
            "the stream opened before the job ran"
        );
        assert_eq!(*kinds.last().unwrap(), "end", "{kinds:?}");
        assert!(kinds.contains(&"hull"), "{kinds:?}");
        // Ids count finished tasks: they never go back.
        let ids: Vec<u64> = events
            .iter()
            .map(|e| e.id.as_deref().unwrap().parse().unwrap())
            .collect();
        assert!(ids.windows(2).all(|w| w[0] <= w[1]), "{ids:?}");
        let end: Job = serde_json::from_str(&events.last().unwrap().data).unwrap();
        assert_eq!(end.status, JobStatus::Done);
        assert_eq!(end.progress.done, 10);
        assert_eq!(end.progress.accepted, job.progress.accepted);
        // Progress as the stream saw it never goes back either.
        let done: Vec<u64> = events
            .iter()
            .filter(|e| e.event == "job")
            .map(|e| serde_json::from_str::<Job>(&e.data).unwrap().progress.done)
            .collect();
        assert!(done.windows(2).all(|w| w[0] <= w[1]), "{done:?}");
        // Every vertex arrives once; the last hull event is the final hull.
        let hulls: Vec<HullEvent> = events
            .iter()
            .filter(|e| e.event == "hull")
            .map(|e| serde_json::from_str(&e.data).unwrap())
            .collect();
        let mut seen = BTreeSet::new();
        for h in &hulls {
            for v in &h.added {
                assert!(seen.insert(v.pid), "vertex {} sent twice", v.pid);
            }
        }
        let last = hulls.last().unwrap();
        assert_eq!(last.points, hull.points);
        assert_eq!(last.vertices as usize, final_vertices.len());
        assert!((last.volume - hull.volume).abs() <= 1e-9 * hull.volume);
        assert!(
            final_vertices.is_subset(&seen),
            "vertices {final_vertices:?}, sent {seen:?}"
        );
    }

    // After the end, a new stream gets the final state at once and closes.
    let events = read_events(&http, &url, Duration::from_secs(10)).await;
    let kinds: Vec<&str> = events.iter().map(|e| e.event.as_str()).collect();
    assert_eq!(kinds, ["job", "hull", "end"]);
    let h: HullEvent = serde_json::from_str(&events[1].data).unwrap();
    let sent: BTreeSet<u64> = h.added.iter().map(|v| v.pid).collect();
    assert_eq!(sent, final_vertices, "a new stream gets every vertex");

    // An unknown job is 404, as everywhere.
    let r = http
        .get(format!("{}/v1/jobs/nope/events", app.url))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_and_a_delete_reach_the_stream() {
    let app = TestApp::spawn("events-cancel", Launch::InProcess, |c| {
        c.event_interval_ms = 50
    })
    .await;
    let http = app.api.http.clone();
    for remove in [false, true] {
        let id = app.api.submit(settings(1000)).await;
        let url = format!("{}/v1/jobs/{id}/events", app.url);
        let reader = follow(&http, &url, Duration::from_secs(20)).await;
        if remove {
            assert_eq!(app.api.delete(&format!("/v1/jobs/{id}")).await, 204);
        } else {
            app.api.cancel(&id).await.ok();
        }
        let events = reader.await.unwrap();
        let last = events.last().unwrap();
        if remove {
            assert_eq!(last.event, "gone", "{events:?}");
        } else {
            assert_eq!(last.event, "end", "{events:?}");
            let job: Job = serde_json::from_str(&last.data).unwrap();
            assert_eq!(job.status, JobStatus::Cancelled);
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_certificate_flies_again_to_the_landing_miss_the_worker_measured() {
    let app = spawn_app("profile").await;
    let id = app.api.submit(settings(4)).await;
    app.run_worker_until_idle("profile-worker").await;
    let page: PointPage = app.api.get_as(&format!("/v1/jobs/{id}/points")).await.ok();
    assert!(!page.items.is_empty());
    for point in &page.items {
        let profile: FlightProfile = app
            .api
            .get_as(&format!("/v1/jobs/{id}/points/{}/profile", point.pid))
            .await
            .ok();
        let n = profile.t.len();
        assert!(n > 50, "{n} samples");
        assert_eq!(profile.model, "lander3dof");
        assert_eq!(profile.position.len(), n);
        assert_eq!(profile.speed.len(), n);
        assert!(profile.t.windows(2).all(|w| w[0] <= w[1]));
        // Aerodynamic phase, then powered, once.
        let switches = profile.phase.windows(2).filter(|w| w[0] != w[1]).count();
        assert_eq!(switches, 1, "{:?}", profile.phase);
        assert_eq!(profile.phase[0], "aero");
        // An independent re-integration (the worker's, at 50 samples per
        // segment) measured the same landing miss.
        let measured = point.provenance.as_ref().unwrap().landing_miss_m.unwrap();
        assert!(
            (profile.landing_miss_m - measured).abs() <= 1e-6 * (1.0 + measured),
            "profile {} m, worker {measured} m",
            profile.landing_miss_m
        );
        let end = profile.position[n - 1];
        let miss = end.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((miss - profile.landing_miss_m).abs() < 1e-6 * (1.0 + miss));
        // The aerodynamic phase ends at the ignition point.
        let k = profile.phase.iter().position(|p| p == "powered").unwrap();
        let at = profile.position[k - 1];
        let off = (0..3)
            .map(|i| (at[i] - point.point[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(off < 1.0, "ignition {off} m from the point");
    }
    let (status, _) = app
        .api
        .get(&format!("/v1/jobs/{id}/points/999/profile"))
        .await;
    assert_eq!(status, 404);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_is_served_from_the_binary() {
    let app = spawn_app("dashboard").await;
    let (status, media, page) = app.api.get_text("/", None).await;
    assert_eq!(status, 200);
    assert!(media.starts_with("text/html"), "{media}");
    assert!(page.contains("/assets/dashboard/"), "{page}");
    let http = &app.api.http;
    for asset in ignition_server::http::dashboard::files() {
        let r = http
            .get(format!("{}/assets/{asset}", app.url))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{asset}");
        let etag = r.headers()["etag"].to_str().unwrap().to_string();
        let again = http
            .get(format!("{}/assets/{asset}", app.url))
            .header("if-none-match", &etag)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), 304, "{asset}");
    }
    let r = http
        .get(format!("{}/assets/nope.js", app.url))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_shutting_down_ends_its_event_streams() {
    let mut app = TestApp::spawn("events-shutdown", Launch::Process, |c| {
        c.event_interval_ms = 50
    })
    .await;
    // No worker runs: the job stays queued, its stream would stay open.
    let id = app.api.submit(settings(100)).await;
    let url = format!("{}/v1/jobs/{id}/events", app.url);
    let reader = follow(&app.api.http, &url, Duration::from_secs(30)).await;
    let started = std::time::Instant::now();
    let status = tokio::task::block_in_place(|| app.terminate_server(Duration::from_secs(10)))
        .expect("a server process");
    assert!(status.success(), "{status}");
    let events = reader.await.unwrap();
    assert!(
        events.iter().all(|e| e.event != "end"),
        "the job did not end: {events:?}"
    );
    println!(
        "server stopped {:.2} s after SIGTERM with a stream open",
        started.elapsed().as_secs_f64()
    );
}
