//! Bring your own vehicle: a scenario with its four tables travels over
//! REST (`POST /v1/scenarios`, the tables inline), is stored by content
//! hash once, and jobs name it by that hash. The reference booster with
//! its drag scaled by 1.3 flies differently from the embedded one, and its
//! certificates re-integrate onto the pad only with the uploaded tables.
//! A broken table is refused naming the table, row and column, and nothing
//! is stored.

use crate::support::*;
use ignition_shared::mission::Mission;
use ignition_shared::optim::solution::trajectory_to_iterate;
use ignition_shared::protocol::{
    CreateJob, JobPage, JobStatus, PointPage, ScenarioInput, ScenarioStored, StoredScenario,
    Trajectory,
};
use ignition_shared::scenario::{BoosterScenario, Scenario};
use ignition_shared::verify::verify_default;
use ignition_shared::with_model;
use serde_json::Value;
use std::process::Command;
use std::time::Duration;

/// `body_fit.csv` with its drag column scaled by `factor` (and, with
/// `broken`, row `broken` of the drag column not a number).
fn body_fit(factor: f64, broken: Option<usize>) -> String {
    let text = ignition_shared::aero_data::kerbin_csv()[1].1;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let drag = header.iter().position(|h| *h == "drag").unwrap();
    let mut out = format!("{}\n", header.join(","));
    for (k, line) in lines.enumerate() {
        let mut fields: Vec<String> = line.split(',').map(str::to_string).collect();
        // Rows count from 2 after the header, as the error messages do.
        fields[drag] = if broken == Some(k + 2) {
            "abc".into()
        } else {
            format!("{:e}", fields[drag].parse::<f64>().unwrap() * factor)
        };
        out.push_str(&fields.join(","));
        out.push('\n');
    }
    out
}

/// The reference booster with `body_fit` as its body table, inline.
fn booster_with(body_fit: String) -> BoosterScenario {
    let Scenario::Booster(b) = Scenario::bundled("kerbin-rtls").unwrap() else {
        unreachable!()
    };
    let mut b = b.with_inline_tables().unwrap();
    b.tables.inline.as_mut().unwrap().body_fit = body_fit;
    b
}

fn document(b: &BoosterScenario) -> Value {
    Scenario::Booster(b.clone()).to_json_value()
}

/// Tasks per job: enough points for a hull with a volume.
const TASKS: u64 = 6;

/// Where the re-integrated controls of `cert` land, m from the pad, when
/// flown with the tables of `scenario`.
fn landing_miss(scenario: &Scenario, cert: &Trajectory) -> f64 {
    let mission = Mission::new(scenario).unwrap();
    let it = trajectory_to_iterate(cert);
    with_model!(&mission.vehicle, m => {
        verify_default(m, &it, mission.acceptance.verify_rtol).unwrap().0.landing_miss_m
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_uploaded_vehicle_flies_its_own_tables() {
    let app = spawn_app("vehicle-upload").await;
    let heavy = booster_with(body_fit(1.3, None));
    let stored: ScenarioStored = app
        .api
        .post_as("/v1/scenarios", &document(&heavy), None)
        .await
        .ok();
    assert!(stored.created);
    let embedded = Scenario::bundled("kerbin-rtls").unwrap();
    assert_ne!(
        stored.hash,
        embedded.content_hash(),
        "the tables count in the hash"
    );
    assert_eq!(stored.hash, Scenario::Booster(heavy.clone()).content_hash());
    // Stored once: the same scenario again is the same hash, not a copy.
    let again = app
        .api
        .post_as::<ScenarioStored>("/v1/scenarios", &document(&heavy), None)
        .await;
    assert_eq!(again.status, 200);
    assert_eq!(
        again.ok(),
        ScenarioStored {
            created: false,
            ..stored.clone()
        }
    );
    let (status, served) = app.api.get(&format!("/v1/scenarios/{}", stored.hash)).await;
    assert_eq!(status, 200);
    assert_eq!(
        served["tables"]["inline"]["body_fit"].as_str().unwrap(),
        heavy.tables.inline.as_ref().unwrap().body_fit
    );

    // The same file through the client: its tables directory is read,
    // sent inline, and lands on the same hash.
    let dir = app.dir.join("heavy");
    std::fs::create_dir_all(dir.join("tables")).unwrap();
    for (name, text) in heavy.tables.inline.as_ref().unwrap().files() {
        std::fs::write(dir.join("tables").join(name), text).unwrap();
    }
    let mut file = Scenario::bundled_text("kerbin-rtls").unwrap().to_string();
    file = file.replace("[tables]\n", "[tables]\ndir = \"tables\"\n");
    assert!(
        file.contains("dir = \"tables\""),
        "the bundled file has a [tables] section"
    );
    std::fs::write(dir.join("heavy.toml"), file).unwrap();
    let out = Command::new(BIN)
        .args(["submit", "--scenario"])
        .arg(dir.join("heavy.toml"))
        .args([
            "--iterations",
            &TASKS.to_string(),
            "--sampler",
            "facet",
            "--seed",
            "1",
            "--server",
            &app.url,
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("stored as {} (already there)", stored.hash)),
        "{stderr}"
    );
    let by_file = String::from_utf8_lossy(&out.stdout).trim().to_string();

    let own = app
        .submit_scenario(
            ScenarioInput::Stored(StoredScenario {
                hash: stored.hash.clone(),
            }),
            TASKS,
        )
        .await;
    let reference = app
        .submit_scenario(
            CreateJob::bundled("kerbin-rtls", Default::default()).scenario,
            TASKS,
        )
        .await;
    app.run_worker_until_idle("vehicle-worker").await;
    for id in [&own, &reference, &by_file] {
        assert_eq!(app.api.job(id).await.status, JobStatus::Done, "job {id}");
    }
    assert_eq!(app.api.job(&own).await.scenario.hash, stored.hash);

    // Different tables, a different min-fuel solution and hull.
    let first = |id: String| {
        let api = &app.api;
        async move {
            let page: PointPage = api.get_as(&format!("/v1/jobs/{id}/points")).await.ok();
            let cert: Trajectory = api
                .get_as(&format!("/v1/jobs/{id}/points/0/trajectory"))
                .await
                .ok();
            (page.items[0].point, cert, api.job(&id).await.volume)
        }
    };
    let (p_own, cert_own, v_own) = first(own.clone()).await;
    let (p_ref, cert_ref, v_ref) = first(reference.clone()).await;
    let (p_file, _, v_file) = first(by_file.clone()).await;
    let apart = (0..3)
        .map(|i| (p_own[i] - p_ref[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        apart > 10.0,
        "min-fuel ignition points only {apart} m apart"
    );
    let fuel = |t: &Trajectory| t.states[0][0] - t.states.last().unwrap()[0];
    assert!(
        (fuel(&cert_own) - fuel(&cert_ref)).abs() > 10.0,
        "fuel {} kg against {} kg",
        fuel(&cert_own),
        fuel(&cert_ref)
    );
    assert!(
        (v_own - v_ref).abs() > 1e-6 * v_ref,
        "volumes {v_own} and {v_ref}"
    );
    assert_eq!(
        (p_file, v_file),
        (p_own, v_own),
        "same scenario, same seed, same answer"
    );

    // The worker flew the uploaded tables: the certificate lands with them,
    // and misses the pad with the embedded ones.
    let heavy = Scenario::Booster(heavy);
    assert!(landing_miss(&heavy, &cert_own) <= 20.0);
    let miss = landing_miss(&embedded, &cert_own);
    assert!(
        miss > 20.0,
        "with the embedded tables it lands {miss} m off"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_broken_table_is_refused_naming_table_row_and_column() {
    let app = spawn_app("vehicle-broken").await;
    let broken = booster_with(body_fit(1.0, Some(5)));
    let hash = Scenario::Booster(broken.clone()).content_hash();
    let reply = app
        .api
        .post_as::<ScenarioStored>("/v1/scenarios", &document(&broken), None)
        .await;
    assert_eq!(reply.status, 422);
    let e = reply.error();
    let fields = e.fields.unwrap();
    assert_eq!(fields.len(), 1, "{fields:?}");
    assert_eq!(fields[0].field, "scenario.tables.body_fit.csv");
    assert!(
        fields[0]
            .reason
            .contains("row 5, column `drag`: `abc` is not a number"),
        "{}",
        fields[0].reason
    );
    let (status, _) = app.api.get(&format!("/v1/scenarios/{hash}")).await;
    assert_eq!(status, 404, "nothing stored");

    // Inline in a job, the same answer, and no job.
    let (status, body) = app
        .api
        .post(
            "/v1/jobs",
            &serde_json::json!({"scenario": document(&broken), "settings": {"iterations": 2}}),
            None,
        )
        .await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["fields"][0]["field"], "scenario.tables.body_fit.csv");
    let page: JobPage = app.api.get_as("/v1/jobs").await.ok();
    assert_eq!(page.total, 0);
    // An unknown hash names the field.
    let (status, body) = app
        .api
        .post(
            "/v1/jobs",
            &serde_json::json!({"scenario": {"hash": hash}}),
            None,
        )
        .await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["fields"][0]["field"], "scenario.hash");

    // `ignition scenario check` says the same locally, and derives the
    // figures of a good one.
    let dir = app.dir.join("broken");
    std::fs::create_dir_all(dir.join("tables")).unwrap();
    for (name, text) in broken.tables.inline.as_ref().unwrap().files() {
        std::fs::write(dir.join("tables").join(name), text).unwrap();
    }
    let file = Scenario::bundled_text("kerbin-rtls")
        .unwrap()
        .replace("[tables]\n", "[tables]\ndir = \"tables\"\n");
    std::fs::write(dir.join("broken.toml"), file).unwrap();
    let out = Command::new(BIN)
        .args(["scenario", "check"])
        .arg(dir.join("broken.toml"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("body_fit.csv") && stderr.contains("row 5, column `drag`"),
        "{stderr}"
    );
    let out = Command::new(BIN)
        .args(["scenario", "check", "kerbin-rtls"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    let Scenario::Booster(b) = Scenario::bundled("kerbin-rtls").unwrap() else {
        unreachable!()
    };
    let g0 = b.planet.mu_m3_s2 / b.planet.radius_m.powi(2);
    let thrust_to_weight = b.vehicle.thrust_max_n / (b.initial.mass_kg * g0);
    let expected = format!("thrust to weight at ignition: {thrust_to_weight:.2} ");
    for want in [
        "kerbin-rtls (booster): valid",
        expected.as_str(),
        "ballistic coefficient at zero angle of attack:",
        "body_fit.csv (body aerodynamics): mach",
    ] {
        assert!(stdout.contains(want), "{want:?} missing:\n{stdout}");
    }
}

/// POSTs a multipart form of (part name, text) to `/v1/scenarios`; the
/// status and the JSON answer (a connection that ends before a response
/// fails the test).
async fn upload(app: &TestApp, parts: &[(&str, String)]) -> (u16, Value) {
    let mut form = reqwest::multipart::Form::new();
    for (name, text) in parts {
        let file = if *name == "scenario" {
            "vehicle.toml".to_string()
        } else {
            format!("{name}.csv")
        };
        form = form.part(
            name.to_string(),
            reqwest::multipart::Part::text(text.clone()).file_name(file),
        );
    }
    let r = app
        .api
        .http
        .post(format!("{}/v1/scenarios", app.url))
        .multipart(form)
        .send()
        .await
        .expect("the upload got a response");
    let status = r.status().as_u16();
    (status, r.json().await.unwrap())
}

/// Raw HTTP/1.1 over loopback: a request that declares an oversize body but
/// waits for `100 Continue` before sending it, or declares more than the
/// server reads on, is answered 413 at once, without the body.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_oversize_declared_body_is_refused_before_it_is_sent() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let app = TestApp::spawn("oversize-declared", Launch::InProcess, |c| {
        c.body_limit_bytes = 1024 * 1024;
    })
    .await;
    let addr = app.url.strip_prefix("http://").unwrap().to_string();
    for (length, expect) in [(2 * 1024 * 1024u64, true), (1u64 << 40, false)] {
        let mut stream = tokio::net::TcpStream::connect(&addr).await.unwrap();
        let expect = if expect {
            "Expect: 100-continue\r\n"
        } else {
            ""
        };
        let head = format!(
            "POST /v1/scenarios HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\n\
             Content-Length: {length}\r\n{expect}\r\n"
        );
        stream.write_all(head.as_bytes()).await.unwrap();
        let mut answer = Vec::new();
        tokio::time::timeout(Duration::from_secs(5), stream.read_to_end(&mut answer))
            .await
            .expect("answered and closed within 5 s")
            .unwrap();
        let answer = String::from_utf8_lossy(&answer);
        assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
        assert!(!answer.contains("100 Continue"), "{answer}");
        assert!(answer.contains("\"too_large\""), "{answer}");
    }
    let page: JobPage = app.api.get_as("/v1/jobs").await.ok();
    assert_eq!(page.total, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_multipart_upload_of_the_file_and_its_tables_is_the_same_scenario() {
    let app = TestApp::spawn("vehicle-multipart", Launch::InProcess, |c| {
        c.body_limit_bytes = 1024 * 1024;
    })
    .await;
    let heavy = booster_with(body_fit(1.3, None));
    let file = Scenario::bundled_text("kerbin-rtls")
        .unwrap()
        .replace("[tables]\n", "[tables]\ndir = \"tables\"\n");
    let parts = |tables: &ignition_shared::aero_data::InlineTables| {
        let mut parts = vec![("scenario", file.clone())];
        for (name, text) in tables.files() {
            parts.push((name.trim_end_matches(".csv"), text.to_string()));
        }
        parts
    };
    let tables = heavy.tables.inline.clone().unwrap();

    // The file and its four tables, as `curl -F` sends them: the same
    // scenario as the JSON document, stored once under one hash.
    let (status, body) = upload(&app, &parts(&tables)).await;
    assert_eq!(status, 201, "{body}");
    let hash = Scenario::Booster(heavy.clone()).content_hash();
    assert_eq!(body["hash"], hash.as_str());
    let again = app
        .api
        .post_as::<ScenarioStored>("/v1/scenarios", &document(&heavy), None)
        .await;
    assert_eq!(again.status, 200, "the JSON form finds it stored");
    assert_eq!(again.ok().hash, hash);
    let (status, served) = app.api.get(&format!("/v1/scenarios/{hash}")).await;
    assert_eq!(status, 200);
    assert_eq!(
        served["tables"]["inline"]["body_fit"],
        tables.body_fit.as_str()
    );
    assert!(
        served["tables"]["dir"].is_null(),
        "the upload replaced the directory"
    );
    // A lander file needs no tables.
    let lander = Scenario::bundled_text("lander-3dof").unwrap().to_string();
    let (status, body) = upload(&app, &[("scenario", lander)]).await;
    assert_eq!(status, 201, "{body}");
    assert_eq!(
        body["hash"],
        Scenario::bundled("lander-3dof")
            .unwrap()
            .content_hash()
            .as_str()
    );

    // Refusals name what is wrong, and store nothing.
    let broken = booster_with(body_fit(1.0, Some(5)));
    let broken_hash = Scenario::Booster(broken.clone()).content_hash();
    let (status, body) = upload(&app, &parts(broken.tables.inline.as_ref().unwrap())).await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["fields"][0]["field"], "scenario.tables.body_fit.csv");
    assert!(
        body["fields"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("row 5, column `drag`: `abc` is not a number"),
        "{body}"
    );
    let (status, _) = app.api.get(&format!("/v1/scenarios/{broken_hash}")).await;
    assert_eq!(status, 404, "nothing stored");

    let three: Vec<_> = parts(&tables).into_iter().take(4).collect();
    let (status, body) = upload(&app, &three).await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["fields"][0]["field"], "tables");
    assert_eq!(body["fields"][0]["value"], "control_lims");

    let (status, body) = upload(&app, &[("scenario", file.clone())]).await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["fields"][0]["field"], "scenario.tables.dir");

    let mut extra = parts(&tables);
    extra.push(("notes", "hello".into()));
    extra.push(("body_fit", tables.body_fit.clone()));
    let (status, body) = upload(&app, &extra).await;
    assert_eq!(status, 422, "{body}");
    let named: Vec<&str> = body["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["field"].as_str().unwrap())
        .collect();
    assert_eq!(named, ["notes", "body_fit"], "{body}");

    let (status, body) = upload(&app, &[("scenario", "name = \"x\n".into())]).await;
    assert_eq!(status, 422, "{body}");
    assert_eq!(body["fields"][0]["field"], "scenario");
    assert!(body["fields"][0]["reason"]
        .as_str()
        .unwrap()
        .starts_with("is not valid TOML"));

    // Far over the 1 MiB limit (4 MiB of table): the server reads the
    // declared body to its end before it answers, so the client finishes
    // writing and reads the 413, every time. (Before, it stopped reading at
    // the limit and closed, and such an upload ended in a broken pipe.)
    let mut large = parts(&tables);
    large[2].1 = "x".repeat(4 * 1024 * 1024);
    for _ in 0..5 {
        let (status, body) = upload(&app, &large).await;
        assert_eq!(status, 413, "{body}");
        assert_eq!(body["error"], "too_large", "{body}");
    }

    let page: JobPage = app.api.get_as("/v1/jobs").await.ok();
    assert_eq!(page.total, 0);
}
