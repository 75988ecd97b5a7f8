//! The client commands as a user runs them, against the real server over
//! loopback: `ignition submit`, `jobs`, `status` (with `--watch`), `cancel`
//! and `fetch --out`, whose directory `ignition verify` accepts.

use crate::support::*;
use ignition_shared::protocol::{JobPage, JobStatus};
use std::time::Duration;

async fn job_count(app: &TestApp) -> u64 {
    let page: JobPage = app.api.get_as("/v1/jobs").await.ok();
    page.total
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_client_commands_submit_follow_cancel_and_fetch() {
    let app = spawn_app("client-cli").await;
    let url = app.url.clone();

    // A broken scenario file is refused before anything is sent.
    let broken = app.dir.join("broken.toml");
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/scenarios/lander-3dof.toml"),
    )
    .unwrap();
    std::fs::write(
        &broken,
        text.replace("m_dry_kg = 1500.0", "m_dry_kg = -1.0"),
    )
    .unwrap();
    let (ok, _, err) = cli(&url, &["submit", "--scenario", broken.to_str().unwrap()]).await;
    assert!(!ok);
    assert!(err.contains("m_dry_kg"), "{err}");
    assert_eq!(job_count(&app).await, 0, "nothing was submitted");

    // A scenario file (sent inline) and a bundled name.
    let good = app.dir.join("good.toml");
    std::fs::write(&good, &text).unwrap();
    let (ok, out, err) = cli(
        &url,
        &[
            "submit",
            "--scenario",
            good.to_str().unwrap(),
            "--iterations",
            "6",
            "--seed",
            "1",
        ],
    )
    .await;
    assert!(ok, "{err}");
    let id = out.trim().to_string();
    assert_eq!(app.api.job(&id).await.settings.iterations, 6);
    let (ok, out, err) = cli(
        &url,
        &["submit", "--scenario", "lander-3dof", "--iterations", "50"],
    )
    .await;
    assert!(ok, "{err}");
    let other = out.trim().to_string();

    let (ok, out, err) = cli(&url, &["cancel", &other]).await;
    assert!(ok, "{err}");
    assert_eq!(out.trim(), format!("job {other} cancelled"));
    assert_eq!(app.api.job(&other).await.status, JobStatus::Cancelled);
    let (ok, out, _) = cli(&url, &["cancel", &other]).await;
    assert!(ok, "cancelling a cancelled job is a no-op: {out}");

    let (ok, out, _) = cli(&url, &["jobs"]).await;
    assert!(ok);
    assert!(out.contains(&id) && out.contains(&other), "{out}");
    assert!(out.contains("2 of 2 jobs"), "{out}");
    let (ok, out, _) = cli(&url, &["jobs", "--status", "cancelled"]).await;
    assert!(ok);
    assert!(out.contains(&other) && !out.contains(&id), "{out}");

    // Follow the job while a worker runs it: periodic lines off a
    // terminal, then the summary.
    let watching = tokio::spawn({
        let url = url.clone();
        let id = id.clone();
        async move { cli(&url, &["status", &id, "--watch"]).await }
    });
    app.run_worker_until_idle("client-cli-worker").await;
    let (ok, out, err) = tokio::time::timeout(Duration::from_secs(30), watching)
        .await
        .expect("status --watch ends with the job")
        .unwrap();
    assert!(ok, "{out}{err}");
    assert!(out.contains(&format!("job {id} done: 6/6 tasks")), "{out}");
    assert!(
        err.contains("progress: "),
        "no progress line off a terminal: {err}"
    );

    let (ok, out, _) = cli(&url, &["status", &id]).await;
    assert!(ok);
    assert!(out.contains("done: 6/6 tasks, accepted 6"), "{out}");
    let (ok, _, err) = cli(&url, &["status", "no-such-job"]).await;
    assert!(!ok);
    assert!(err.contains("404"), "{err}");

    // The results, unpacked with figures, and their check.
    let dir = app.dir.join("fetched");
    let (ok, out, err) = cli(&url, &["fetch", &id, "--out", dir.to_str().unwrap()]).await;
    assert!(ok, "{err}");
    assert!(out.contains("hull of 6 points"), "{out}");
    for f in [
        "manifest.json",
        "hull.json",
        "hull.obj",
        "points.csv",
        "volume_history.csv",
        "hull_projections.png",
        "volume_history.png",
        "scenario/scenario.toml",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let (ok, out, err) = cli(&url, &["verify", dir.to_str().unwrap()]).await;
    assert!(ok, "{out}{err}");
    assert!(out.contains("every check passed"), "{out}");
}
