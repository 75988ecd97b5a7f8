//! The served OpenAPI document against the real server: every route is
//! called over loopback, in success and in its typical failures, and each
//! JSON answer is validated (jsonschema) against the schema the document
//! declares for that route, status and media type, with the document's
//! components embedded so that its `$ref`s resolve.

use crate::support::*;
use ignition_shared::protocol::{
    ClaimRequest, CreateJob, JobSettingsRequest, ResultRequest, SamplerKind,
};
use ignition_shared::wire::Outcome;
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::collections::BTreeSet;
use std::sync::Mutex;

/// The served document, and the (method, path) of every checked answer.
struct Contract {
    doc: Value,
    checked: Mutex<BTreeSet<(String, String)>>,
}

impl Contract {
    async fn fetch(app: &TestApp) -> Contract {
        let (status, doc) = app.api.get("/v1/openapi.json").await;
        assert_eq!(status, StatusCode::OK);
        Contract {
            doc,
            checked: Mutex::new(BTreeSet::new()),
        }
    }

    /// Validates `body`, the answer `status` of `method template`, against
    /// the schema the document declares for it.
    fn check(&self, method: &str, template: &str, status: StatusCode, body: &Value) {
        let operation = &self.doc["paths"][template][method];
        assert!(operation.is_object(), "{method} {template} undocumented");
        let response = &operation["responses"][status.as_str()];
        assert!(
            response.is_object(),
            "{method} {template}: status {status} undocumented; body {body}"
        );
        let schema = &response["content"]["application/json"]["schema"];
        assert!(
            schema.is_object(),
            "{method} {template} {status}: no JSON schema declared"
        );
        let root = json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "components": self.doc["components"],
            "allOf": [schema],
        });
        let validator = jsonschema::draft202012::new(&root)
            .unwrap_or_else(|e| panic!("{method} {template} {status}: bad schema: {e}"));
        let errors: Vec<String> = validator
            .iter_errors(body)
            .map(|e| format!("{e} at {}", e.instance_path()))
            .collect();
        assert!(
            errors.is_empty(),
            "{method} {template} {status}: the body does not match its schema:\n{}\nbody: {body:#}",
            errors.join("\n")
        );
        self.checked
            .lock()
            .unwrap()
            .insert((method.to_string(), template.to_string()));
    }

    /// A text answer: the document declares its media type (none for an
    /// empty body).
    fn check_text(&self, method: &str, template: &str, status: StatusCode, media: &str) {
        let response = &self.doc["paths"][template][method]["responses"][status.as_str()];
        assert!(
            response.is_object(),
            "{method} {template}: status {status} undocumented"
        );
        let content = &response["content"];
        let declared = if media.is_empty() {
            content.is_null()
        } else {
            content
                .as_object()
                .is_some_and(|c| c.keys().any(|k| media.starts_with(k.as_str())))
        };
        assert!(
            declared,
            "{method} {template} {status}: `{media}` undeclared"
        );
        self.checked
            .lock()
            .unwrap()
            .insert((method.to_string(), template.to_string()));
    }

    /// Every operation of the document was checked.
    fn assert_all_checked(&self) {
        let checked = self.checked.lock().unwrap();
        for (path, item) in self.doc["paths"].as_object().unwrap() {
            for method in item.as_object().unwrap().keys() {
                assert!(
                    checked.contains(&(method.clone(), path.clone())),
                    "{method} {path} never checked"
                );
            }
        }
    }
}

async fn get(
    app: &TestApp,
    contract: &Contract,
    template: &str,
    path: &str,
) -> (StatusCode, Value) {
    let (status, body) = app.api.get(path).await;
    contract.check("get", template, status, &body);
    (status, body)
}

async fn post(
    app: &TestApp,
    contract: &Contract,
    template: &str,
    path: &str,
    body: &Value,
    token: Option<&str>,
) -> (StatusCode, Value) {
    let (status, answer) = app.api.post(path, body, token).await;
    contract.check("post", template, status, &answer);
    (status, answer)
}

fn value(v: impl serde::Serialize) -> Value {
    serde_json::to_value(v).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_answers_as_the_served_document_declares() {
    let app = TestApp::spawn("openapi", Launch::InProcess, |cfg| {
        cfg.body_limit_bytes = 16 * 1024;
    })
    .await;
    let c = &app.api;
    let contract = Contract::fetch(&app).await;
    contract.check("get", "/v1/openapi.json", StatusCode::OK, &contract.doc);

    let (status, _) = get(&app, &contract, "/healthz", "/healthz").await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(&app, &contract, "/readyz", "/readyz").await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(&app, &contract, "/v1/version", "/v1/version").await;
    assert_eq!(status, StatusCode::OK);

    // Submission: created, malformed, invalid, too large.
    let submission = CreateJob::bundled(
        "lander-3dof",
        JobSettingsRequest {
            iterations: Some(6),
            sampler: Some(SamplerKind::Random),
            seed: Some(5),
            max_attempts: None,
            target_gap: None,
        },
    );
    let (status, created) = post(
        &app,
        &contract,
        "/v1/jobs",
        "/v1/jobs",
        &value(&submission),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let id = created["id"].as_str().unwrap().to_string();
    let (status, body) = c.post_raw("/v1/jobs", "{\"scenario\"".into(), None).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    contract.check("post", "/v1/jobs", status, &body);
    let (status, _) = post(
        &app,
        &contract,
        "/v1/jobs",
        "/v1/jobs",
        &json!({"scenario": {"bundled": "mars"}, "settings": {"sampler": "grid"}}),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let big = format!(
        "{{\"scenario\": {{\"bundled\": \"{}\"}}}}",
        "x".repeat(32 * 1024)
    );
    let (status, body) = c.post_raw("/v1/jobs", big, None).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
    contract.check("post", "/v1/jobs", status, &body);
    // Any route answers a declared body over the limit, before it looks
    // at the key (none is sent here), and declares that answer.
    for (template, path) in [
        ("/healthz", "/healthz".to_string()),
        ("/v1/jobs/{id}", format!("/v1/jobs/{id}")),
    ] {
        let r = reqwest::Client::new()
            .get(format!("{}{path}", app.url))
            .body(vec![b' '; 32 * 1024])
            .send()
            .await
            .unwrap();
        let status = r.status();
        let body: Value = r.json().await.unwrap();
        assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{path}: {body}");
        contract.check("get", template, status, &body);
    }

    let job_path = format!("/v1/jobs/{id}");
    let (status, _) = get(&app, &contract, "/v1/jobs/{id}", &job_path).await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(&app, &contract, "/v1/jobs/{id}", "/v1/jobs/nope").await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // The work protocol: claims, heartbeats, results, releases.
    let claim = |worker: &str, capacity: u32| {
        value(ClaimRequest {
            worker_id: worker.into(),
            capacity,
            threads: Some(2),
            wait_ms: 0,
            build: Some(ignition_shared::protocol::BuildInfo::library()),
        })
    };
    let (status, _) = post(
        &app,
        &contract,
        "/v1/tasks/claim",
        "/v1/tasks/claim",
        &claim("w", 1),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let (status, _) = post(
        &app,
        &contract,
        "/v1/tasks/claim",
        "/v1/tasks/claim",
        &claim("", 0),
        Some(TOKEN),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, body) = c.post_raw("/v1/tasks/claim", "[".into(), Some(TOKEN)).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    contract.check("post", "/v1/tasks/claim", status, &body);

    let points = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    for (n, p) in points.iter().enumerate() {
        let (status, claimed) = post(
            &app,
            &contract,
            "/v1/tasks/claim",
            "/v1/tasks/claim",
            &claim("w", 1),
            Some(TOKEN),
        )
        .await;
        assert_eq!(status, StatusCode::OK);
        let task: ignition_shared::protocol::ClaimedTask =
            serde_json::from_value(claimed["tasks"][0].clone()).unwrap();
        let heartbeat = format!("/v1/tasks/{}/heartbeat", task.task_id);
        let attempt = json!({"attempt_token": task.attempt_token});
        let (status, _) = post(
            &app,
            &contract,
            "/v1/tasks/{id}/heartbeat",
            &heartbeat,
            &attempt,
            Some(TOKEN),
        )
        .await;
        assert_eq!(status, StatusCode::OK);
        let result_path = format!("/v1/tasks/{}/result", task.task_id);
        if n == 0 {
            let mut wrong = accepted(*p);
            wrong.trajectory = None;
            let (status, _) = post(
                &app,
                &contract,
                "/v1/tasks/{id}/result",
                &result_path,
                &value(ResultRequest {
                    attempt_token: task.attempt_token.clone(),
                    result: wrong,
                    build: Some(ignition_shared::protocol::BuildInfo::library()),
                }),
                Some(TOKEN),
            )
            .await;
            assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        }
        let request = value(ResultRequest {
            attempt_token: task.attempt_token.clone(),
            result: accepted_for(&task, *p),
            build: Some(ignition_shared::protocol::BuildInfo::library()),
        });
        let (status, _) = post(
            &app,
            &contract,
            "/v1/tasks/{id}/result",
            &result_path,
            &request,
            Some(TOKEN),
        )
        .await;
        assert_eq!(status, StatusCode::OK);
        if n == 0 {
            // A repeat is answered 200, applied = false; a stale token 409;
            // heartbeats of a finished task 409.
            let (status, ack) = post(
                &app,
                &contract,
                "/v1/tasks/{id}/result",
                &result_path,
                &request,
                Some(TOKEN),
            )
            .await;
            assert_eq!(
                (status, &ack["reason"]),
                (StatusCode::OK, &json!("already_recorded"))
            );
            let stale = json!({"attempt_token": "stale", "result": accepted(*p), "build": build()});
            let (status, _) = post(
                &app,
                &contract,
                "/v1/tasks/{id}/result",
                &result_path,
                &stale,
                Some(TOKEN),
            )
            .await;
            assert_eq!(status, StatusCode::CONFLICT);
            let (status, _) = post(
                &app,
                &contract,
                "/v1/tasks/{id}/heartbeat",
                &heartbeat,
                &attempt,
                Some(TOKEN),
            )
            .await;
            assert_eq!(status, StatusCode::CONFLICT);
        }
    }
    let (status, _) = post(
        &app,
        &contract,
        "/v1/tasks/{id}/heartbeat",
        "/v1/tasks/999999/heartbeat",
        &json!({"attempt_token": "x"}),
        Some(TOKEN),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (status, _) = post(
        &app,
        &contract,
        "/v1/tasks/{id}/result",
        "/v1/tasks/999999/result",
        &json!({"attempt_token": "x", "result": accepted([0.0; 3]), "build": build()}),
        Some(TOKEN),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // Release: given back, then stale; unknown task.
    let (_, claimed) = post(
        &app,
        &contract,
        "/v1/tasks/claim",
        "/v1/tasks/claim",
        &claim("w", 1),
        Some(TOKEN),
    )
    .await;
    let task: ignition_shared::protocol::ClaimedTask =
        serde_json::from_value(claimed["tasks"][0].clone()).unwrap();
    let release = format!("/v1/tasks/{}/release", task.task_id);
    let attempt = json!({"attempt_token": task.attempt_token});
    let (status, _) = post(
        &app,
        &contract,
        "/v1/tasks/{id}/release",
        &release,
        &attempt,
        Some(TOKEN),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = post(
        &app,
        &contract,
        "/v1/tasks/{id}/release",
        &release,
        &attempt,
        Some(TOKEN),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT);
    let (status, _) = post(
        &app,
        &contract,
        "/v1/tasks/{id}/release",
        "/v1/tasks/nope/release",
        &attempt,
        Some(TOKEN),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);

    // The result views of a running job with a full-dimensional hull.
    let (status, job) = get(&app, &contract, "/v1/jobs/{id}", &job_path).await;
    assert_eq!(
        (status, &job["status"]),
        (StatusCode::OK, &json!("running"))
    );
    let (status, _) = get(&app, &contract, "/v1/jobs", "/v1/jobs").await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(
        &app,
        &contract,
        "/v1/jobs",
        "/v1/jobs?status=running&limit=5&offset=0",
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(&app, &contract, "/v1/jobs", "/v1/jobs?limit=0").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, _) = get(&app, &contract, "/v1/jobs", "/v1/jobs?status=paused").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, hull) = get(
        &app,
        &contract,
        "/v1/jobs/{id}/hull",
        &format!("{job_path}/hull"),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(hull["vertices"].as_array().unwrap().len(), 4);
    let (status, ct, _) = c
        .get_text(&format!("{job_path}/hull?format=obj"), None)
        .await;
    assert_eq!(status, StatusCode::OK);
    contract.check_text("get", "/v1/jobs/{id}/hull", status, &ct);
    let (status, _) = get(
        &app,
        &contract,
        "/v1/jobs/{id}/hull",
        &format!("{job_path}/hull?format=stl"),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, _) = get(&app, &contract, "/v1/jobs/{id}/hull", "/v1/jobs/nope/hull").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (status, _) = get(
        &app,
        &contract,
        "/v1/jobs/{id}/points",
        &format!("{job_path}/points?limit=2"),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, ct, _) = c
        .get_text(&format!("{job_path}/points?format=csv"), None)
        .await;
    assert_eq!(status, StatusCode::OK);
    contract.check_text("get", "/v1/jobs/{id}/points", status, &ct);
    let (status, _) = get(
        &app,
        &contract,
        "/v1/jobs/{id}/points",
        &format!("{job_path}/points?limit=-1"),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, _) = get(
        &app,
        &contract,
        "/v1/jobs/{id}/points",
        "/v1/jobs/nope/points",
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let trajectory = "/v1/jobs/{id}/points/{pid}/trajectory";
    let (status, _) = get(
        &app,
        &contract,
        trajectory,
        &format!("{job_path}/points/1/trajectory"),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(
        &app,
        &contract,
        trajectory,
        &format!("{job_path}/points/99/trajectory"),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let profile = "/v1/jobs/{id}/points/{pid}/profile";
    let (status, body) = get(
        &app,
        &contract,
        profile,
        &format!("{job_path}/points/1/profile"),
    )
    .await;
    // This test's certificates are stand-ins on the job's grid: the profile
    // flies them (the events tests check a real one's numbers).
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body["model"], "lander3dof", "{body}");
    let (status, _) = get(
        &app,
        &contract,
        profile,
        &format!("{job_path}/points/99/profile"),
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let events = "/v1/jobs/{id}/events";
    // The job runs on: read the head of its stream only.
    let stream = c
        .http
        .get(format!("{}{job_path}/events", c.url))
        .send()
        .await
        .unwrap();
    let ct = stream.headers()["content-type"]
        .to_str()
        .unwrap()
        .to_string();
    contract.check_text("get", events, stream.status(), &ct);
    drop(stream);
    let (status, _) = get(&app, &contract, events, "/v1/jobs/nope/events").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let history = "/v1/jobs/{id}/volume-history";
    let (status, _) = get(
        &app,
        &contract,
        history,
        &format!("{job_path}/volume-history"),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(&app, &contract, history, "/v1/jobs/nope/volume-history").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let bundle = "/v1/jobs/{id}/bundle";
    let (status, ct, _) = c.get_text(&format!("{job_path}/bundle"), None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(ct, "application/gzip");
    contract.check_text("get", bundle, status, &ct);
    let (status, _) = get(&app, &contract, bundle, "/v1/jobs/nope/bundle").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let hash = job["scenario"]["hash"].as_str().unwrap();
    let (status, _) = get(
        &app,
        &contract,
        "/v1/scenarios/{hash}",
        &format!("/v1/scenarios/{hash}"),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = get(
        &app,
        &contract,
        "/v1/scenarios/{hash}",
        "/v1/scenarios/0000",
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let store = "/v1/scenarios";
    let mut lander = ignition_shared::scenario::Scenario::bundled("lander-3dof")
        .unwrap()
        .to_json_value();
    // Renamed: the bundled one is stored already, by the job above.
    lander["name"] = json!("lander-copy");
    let (status, _) = post(&app, &contract, store, store, &lander, None).await;
    assert_eq!(status, StatusCode::CREATED);
    let (status, _) = post(&app, &contract, store, store, &lander, None).await;
    assert_eq!(status, StatusCode::OK);
    let mut bad = lander.clone();
    bad["m_dry_kg"] = json!(-1.0);
    let (status, _) = post(&app, &contract, store, store, &bad, None).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, answer) = app.api.post_raw(store, "{".into(), None).await;
    contract.check("post", store, status, &answer);
    assert_eq!(status, StatusCode::BAD_REQUEST);
    // The reference booster with its tables inline is over this server's
    // 16 KiB limit.
    let ignition_shared::scenario::Scenario::Booster(b) =
        ignition_shared::scenario::Scenario::bundled("kerbin-rtls").unwrap()
    else {
        unreachable!()
    };
    let whole = ignition_shared::scenario::Scenario::Booster(b.with_inline_tables().unwrap())
        .to_json_value();
    let (status, _) = post(&app, &contract, store, store, &whole, None).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
    // Keys (open to anyone with auth = "none", as here).
    let keys = "/v1/keys";
    let (status, created) = post(
        &app,
        &contract,
        keys,
        keys,
        &json!({"name": "contract", "role": "read"}),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let (status, _) = post(
        &app,
        &contract,
        keys,
        keys,
        &json!({"name": "", "role": "read"}),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (status, _) = get(&app, &contract, keys, keys).await;
    assert_eq!(status, StatusCode::OK);
    let revoke = "/v1/keys/{id}";
    let path = format!("/v1/keys/{}", created["id"].as_str().unwrap());
    let (status, answer) = c.delete_json(&path).await;
    contract.check("delete", revoke, status, &answer);
    assert_eq!(status, StatusCode::OK);
    let (status, answer) = c.delete_json("/v1/keys/key_nosuchkey00").await;
    contract.check("delete", revoke, status, &answer);
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (status, ct, _) = c.get_text("/metrics", None).await;
    assert_eq!(status, StatusCode::OK);
    contract.check_text("get", "/metrics", status, &ct);

    // Cancel: cancelled, unknown, and a finished job refuses (409).
    let cancel = "/v1/jobs/{id}/cancel";
    let (status, _) = post(
        &app,
        &contract,
        cancel,
        &format!("{job_path}/cancel"),
        &json!({}),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = post(
        &app,
        &contract,
        cancel,
        "/v1/jobs/nope/cancel",
        &json!({}),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let failed = c.submit(settings(3)).await;
    let task = c.claim("w", 1).await.remove(0);
    c.result(&task, &rejected(Outcome::NumericalFailure))
        .await
        .ok();
    let (status, body) = post(
        &app,
        &contract,
        cancel,
        &format!("/v1/jobs/{failed}/cancel"),
        &json!({}),
        None,
    )
    .await;
    assert_eq!(
        (status, &body["reason"]),
        (StatusCode::CONFLICT, &json!("job_finished"))
    );
    let (status, _) = get(
        &app,
        &contract,
        "/v1/jobs/{id}",
        &format!("/v1/jobs/{failed}"),
    )
    .await;
    assert_eq!(status, StatusCode::OK);

    // Delete: gone, then unknown.
    assert_eq!(c.delete(&job_path).await, StatusCode::NO_CONTENT);
    contract.check_text("delete", "/v1/jobs/{id}", StatusCode::NO_CONTENT, "");
    let response = c
        .http
        .delete(format!("{}{job_path}", c.url))
        .send()
        .await
        .unwrap();
    let status = response.status();
    let body: Value = response.json().await.unwrap();
    assert_eq!(status, StatusCode::NOT_FOUND);
    contract.check("delete", "/v1/jobs/{id}", status, &body);

    contract.assert_all_checked();
}
