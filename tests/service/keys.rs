//! API keys, roles and ownership, against the real server with
//! `auth = "keys"`: every route for every kind of caller answers the
//! expected 2xx, 401, 403 or 404 (never a 5xx); another user's job is 404;
//! a key revoked over the API stops working at the next request, one
//! revoked by the CLI within the server's key cache time; worker credentials
//! work the queue and nothing else.

use crate::support::*;
use ignition_server::config::AuthMode;
use ignition_shared::protocol::{JobCreated, JobSettingsRequest, KeyCreated, KeyList};
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::process::Command;
use std::time::Duration;

/// The callers of the matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Who {
    Nobody,
    Unknown,
    Admin,
    Reader,
    Owner,
    Other,
    WorkerKey,
    WorkerToken,
}

const EVERYONE: [Who; 8] = [
    Who::Nobody,
    Who::Unknown,
    Who::Admin,
    Who::Reader,
    Who::Owner,
    Who::Other,
    Who::WorkerKey,
    Who::WorkerToken,
];

struct Keys {
    admin: String,
    reader: String,
    owner: String,
    other: String,
    worker: String,
}

impl Keys {
    fn token(&self, who: Who) -> Option<&str> {
        match who {
            Who::Nobody => None,
            Who::Unknown => Some("ign_key_000000000000_0123456789abcdef"),
            Who::Admin => Some(&self.admin),
            Who::Reader => Some(&self.reader),
            Who::Owner => Some(&self.owner),
            Who::Other => Some(&self.other),
            Who::WorkerKey => Some(&self.worker),
            Who::WorkerToken => Some(TOKEN),
        }
    }
}

async fn call(
    app: &TestApp,
    method: &str,
    path: &str,
    body: Option<&Value>,
    token: Option<&str>,
) -> StatusCode {
    let http = reqwest::Client::new();
    let url = format!("{}{path}", app.url);
    let mut req = match method {
        "get" => http.get(url),
        "post" => http.post(url),
        "delete" => http.delete(url),
        m => unreachable!("{m}"),
    };
    if let Some(b) = body {
        req = req.json(b);
    }
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    let status = req.send().await.unwrap().status();
    assert!(
        status.as_u16() < 500,
        "{method} {path} as {token:?}: {status}"
    );
    status
}

/// GET `path` with `token`, the answer as JSON.
async fn get_json(app: &TestApp, path: &str, token: &str) -> Value {
    reqwest::Client::new()
        .get(format!("{}{path}", app.url))
        .bearer_auth(token)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

pub(crate) fn ignition_keys(app: &TestApp, args: &[&str]) -> String {
    let out = Command::new(BIN)
        .arg("keys")
        .args(args)
        .arg("--database")
        .arg(&app.config.database)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ignition keys {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

async fn new_key(app: &TestApp, admin: &str, name: &str, role: &str) -> KeyCreated {
    let (status, body) = app
        .api
        .post(
            "/v1/keys",
            &json!({"name": name, "role": role}),
            Some(admin),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    serde_json::from_value(body).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_for_every_role_and_owner() {
    let app = TestApp::spawn("keys", Launch::InProcess, |cfg| cfg.auth = AuthMode::Keys).await;
    // The first admin key comes from the database, not the API.
    let admin = ignition_keys(&app, &["create", "--name", "ops", "--role", "admin"])
        .trim()
        .to_string();
    assert!(admin.starts_with("ign_key_"), "{admin}");
    let keys = Keys {
        reader: new_key(&app, &admin, "viewer", "read").await.key,
        owner: new_key(&app, &admin, "alice", "submit").await.key,
        other: new_key(&app, &admin, "bob", "submit").await.key,
        worker: new_key(&app, &admin, "rack-1", "worker").await.key,
        admin,
    };
    let listed = ignition_keys(&app, &["list"]);
    for name in ["ops", "viewer", "alice", "bob", "rack-1"] {
        assert!(listed.contains(name), "{listed}");
    }
    assert!(!listed.contains(&keys.owner[20..]), "a secret was listed");

    // Alice's job, run by a worker that authenticates with a worker key.
    let created: JobCreated = app
        .api
        .post_as(
            "/v1/jobs",
            &ignition_shared::protocol::CreateJob::bundled(
                "lander-3dof",
                JobSettingsRequest {
                    iterations: Some(5),
                    seed: Some(1),
                    ..Default::default()
                },
            ),
            Some(&keys.owner),
        )
        .await
        .ok();
    let job = created.id;
    app.run_worker_until_idle_as("keys-worker", &keys.worker)
        .await;

    let scenario = {
        let (status, doc) = app.api.get(&format!("/v1/jobs/{job}")).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{doc}");
        let page = get_json(&app, &format!("/v1/jobs/{job}"), &keys.owner).await;
        assert_eq!(page["status"], "done", "{page}");
        page["scenario"]["hash"].as_str().unwrap().to_string()
    };
    let mut lander = ignition_shared::scenario::Scenario::bundled("lander-3dof")
        .unwrap()
        .to_json_value();
    lander["name"] = json!("lander-keys");

    use Who::*;
    // (method, path, body, what each caller gets)
    let job_read = |who: Who| match who {
        Nobody | Unknown => 401,
        WorkerKey | WorkerToken => 403,
        Admin | Owner => 200,
        Reader | Other => 404,
    };
    let job_paths = [
        format!("/v1/jobs/{job}"),
        format!("/v1/jobs/{job}/hull"),
        format!("/v1/jobs/{job}/points"),
        format!("/v1/jobs/{job}/points/0/trajectory"),
        format!("/v1/jobs/{job}/points/0/profile"),
        format!("/v1/jobs/{job}/volume-history"),
        format!("/v1/jobs/{job}/bundle"),
        format!("/v1/jobs/{job}/events"),
    ];
    for path in &job_paths {
        for who in EVERYONE {
            assert_eq!(
                call(&app, "get", path, None, keys.token(who)).await,
                job_read(who),
                "GET {path} as {who:?}"
            );
        }
    }
    let client = |ok: u16, reader: u16| {
        move |who: Who| match who {
            Nobody | Unknown => 401,
            WorkerKey | WorkerToken => 403,
            Reader => reader,
            Admin | Owner | Other => ok,
        }
    };
    let listing = client(200, 200);
    for who in EVERYONE {
        assert_eq!(
            call(&app, "get", "/v1/jobs", None, keys.token(who)).await,
            listing(who),
            "GET /v1/jobs as {who:?}"
        );
    }
    // Each lists what it owns: alice her job, bob and the viewer nothing,
    // the admin everything.
    for (who, total) in [(Owner, 1), (Other, 0), (Reader, 0), (Admin, 1)] {
        let page = get_json(&app, "/v1/jobs", keys.token(who).unwrap()).await;
        assert_eq!(page["total"], total, "{who:?}: {page}");
    }
    // Cancelling a finished job is 409 for whoever may reach it.
    let cancel = |who: Who| match who {
        Nobody | Unknown => 401,
        WorkerKey | WorkerToken | Reader => 403,
        Other => 404,
        Admin | Owner => 409,
    };
    for who in EVERYONE {
        assert_eq!(
            call(
                &app,
                "post",
                &format!("/v1/jobs/{job}/cancel"),
                Some(&json!({})),
                keys.token(who)
            )
            .await,
            cancel(who),
            "cancel as {who:?}"
        );
    }
    let submit = client(201, 403);
    let body = json!({"scenario": {"bundled": "lander-3dof"}, "settings": {"iterations": 1}});
    for who in EVERYONE {
        assert_eq!(
            call(&app, "post", "/v1/jobs", Some(&body), keys.token(who)).await,
            submit(who),
            "submit as {who:?}"
        );
    }
    let store = |who: Who| match who {
        Admin => 201,
        _ => client(200, 403)(who),
    };
    for who in [
        Admin,
        Nobody,
        Unknown,
        Reader,
        Owner,
        Other,
        WorkerKey,
        WorkerToken,
    ] {
        assert_eq!(
            call(
                &app,
                "post",
                "/v1/scenarios",
                Some(&lander),
                keys.token(who)
            )
            .await,
            store(who),
            "store a scenario as {who:?}"
        );
    }
    let fetch_scenario = |who: Who| match who {
        Nobody | Unknown => 401,
        _ => 200,
    };
    for who in EVERYONE {
        assert_eq!(
            call(
                &app,
                "get",
                &format!("/v1/scenarios/{scenario}"),
                None,
                keys.token(who)
            )
            .await,
            fetch_scenario(who),
            "scenario as {who:?}"
        );
    }
    let admin_only = |ok: u16| {
        move |who: Who| match who {
            Nobody | Unknown => 401,
            Admin => ok,
            _ => 403,
        }
    };
    for who in EVERYONE {
        assert_eq!(
            call(&app, "get", "/v1/keys", None, keys.token(who)).await,
            admin_only(200)(who),
            "list keys as {who:?}"
        );
        assert_eq!(
            call(
                &app,
                "post",
                "/v1/keys",
                Some(&json!({"name": "x", "role": "read"})),
                keys.token(who)
            )
            .await,
            admin_only(201)(who),
            "create a key as {who:?}"
        );
        assert_eq!(
            call(
                &app,
                "delete",
                "/v1/keys/key_nosuchkey00",
                None,
                keys.token(who)
            )
            .await,
            admin_only(404)(who),
            "revoke a key as {who:?}"
        );
    }
    // The work protocol: worker credentials only. A bogus task is 404 to
    // them, and forbidden to everyone else before any lookup.
    let work = |ok: u16| {
        move |who: Who| match who {
            Nobody | Unknown => 401,
            WorkerKey | WorkerToken => ok,
            _ => 403,
        }
    };
    let claim = json!({"worker_id": "matrix", "capacity": 1, "build": ignition::build_info()});
    for who in EVERYONE {
        assert_eq!(
            call(
                &app,
                "post",
                "/v1/tasks/claim",
                Some(&claim),
                keys.token(who)
            )
            .await,
            work(200)(who),
            "claim as {who:?}"
        );
        for op in ["heartbeat", "release"] {
            assert_eq!(
                call(
                    &app,
                    "post",
                    &format!("/v1/tasks/99999/{op}"),
                    Some(&json!({"attempt_token": "x"})),
                    keys.token(who)
                )
                .await,
                work(404)(who),
                "{op} as {who:?}"
            );
        }
    }
    for path in [
        "/healthz",
        "/readyz",
        "/metrics",
        "/v1/version",
        "/v1/openapi.json",
    ] {
        for who in EVERYONE {
            assert_eq!(
                call(&app, "get", path, None, keys.token(who)).await,
                200,
                "{path} as {who:?}"
            );
        }
    }

    // The client commands take the key from a file, never from argv.
    let key_file = app.dir.join("alice.key");
    std::fs::write(&key_file, format!("{}\n", keys.owner)).unwrap();
    let jobs = |key_file: Option<&std::path::Path>| {
        let mut cmd = Command::new(BIN);
        cmd.args(["jobs", "--server", &app.url])
            .env("IGNITION_CLIENT_CONFIG", "/nonexistent/client.toml")
            .env_remove("IGNITION_API_KEY");
        if let Some(f) = key_file {
            cmd.arg("--key-file").arg(f);
        }
        cmd.output().unwrap()
    };
    let out = jobs(Some(&key_file));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains(&job));
    let out = jobs(None);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("401"));

    // Delete: bob cannot see alice's job, the viewer may not delete, alice may.
    let delete = format!("/v1/jobs/{job}");
    assert_eq!(
        call(&app, "delete", &delete, None, Some(&keys.other)).await,
        404
    );
    assert_eq!(
        call(&app, "delete", &delete, None, Some(&keys.reader)).await,
        403
    );
    assert_eq!(
        call(&app, "delete", &delete, None, Some(&keys.owner)).await,
        204
    );

    // Revocation takes effect at once: over the API, and from the CLI.
    let listed: KeyList =
        serde_json::from_value(get_json(&app, "/v1/keys", &keys.admin).await).unwrap();
    let id_of = |name: &str| {
        listed
            .items
            .iter()
            .find(|k| k.name == name)
            .unwrap()
            .id
            .clone()
    };
    assert_eq!(
        call(&app, "get", "/v1/jobs", None, Some(&keys.other)).await,
        200
    );
    assert_eq!(
        call(
            &app,
            "delete",
            &format!("/v1/keys/{}", id_of("bob")),
            None,
            Some(&keys.admin)
        )
        .await,
        200
    );
    assert_eq!(
        call(&app, "get", "/v1/jobs", None, Some(&keys.other)).await,
        401
    );
    assert_eq!(claim_as(&app, &claim, &keys.worker).await, 200);
    // From the CLI, written to the database under the running server: in
    // effect within the server's key_cache_ms.
    let revoked = ignition_keys(&app, &["revoke", &id_of("rack-1")]);
    assert!(revoked.contains("revoked"), "{revoked}");
    let since = std::time::Instant::now();
    let cache = std::time::Duration::from_millis(app.config.key_cache_ms);
    loop {
        match claim_as(&app, &claim, &keys.worker).await {
            StatusCode::UNAUTHORIZED => break,
            StatusCode::OK => assert!(
                since.elapsed() < cache + std::time::Duration::from_millis(500),
                "the revoked key still works after {:?}",
                since.elapsed()
            ),
            other => panic!("{other}"),
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    // The configured worker token is not a key and stays valid.
    assert_eq!(claim_as(&app, &claim, TOKEN).await, 200);
}

async fn claim_as(app: &TestApp, claim: &Value, token: &str) -> StatusCode {
    call(app, "post", "/v1/tasks/claim", Some(claim), Some(token)).await
}

/// A POST with `token`: its status, Retry-After (if any) and body.
async fn post_as_key(
    app: &TestApp,
    path: &str,
    body: &Value,
    token: &str,
) -> (StatusCode, Option<u64>, Value) {
    let r = reqwest::Client::new()
        .post(format!("{}{path}", app.url))
        .bearer_auth(token)
        .json(body)
        .send()
        .await
        .unwrap();
    let status = r.status();
    let retry = r
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().parse().unwrap());
    (status, retry, r.json().await.unwrap_or(Value::Null))
}

fn lander_job(iterations: u64) -> Value {
    json!({"scenario": {"bundled": "lander-3dof"}, "settings": {"iterations": iterations}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn quotas_and_rate_limits_answer_429_with_retry_after() {
    let app = TestApp::spawn("quotas", Launch::InProcess, |cfg| {
        cfg.auth = AuthMode::Keys;
        cfg.quota_running_jobs = 2;
        cfg.quota_iterations_per_job = 10;
        cfg.quota_queued_iterations = 15;
        cfg.rate_limit_per_second = 2;
        cfg.rate_limit_burst = 20;
    })
    .await;
    let admin = ignition_keys(&app, &["create", "--name", "ops", "--role", "admin"])
        .trim()
        .to_string();
    let alice = new_key(&app, &admin, "alice", "submit").await.key;

    // One job's size: a field error, nothing created.
    let (status, _, body) = post_as_key(&app, "/v1/jobs", &lander_job(11), &alice).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(body["fields"][0]["field"], "settings.iterations");
    assert!(body["fields"][0]["reason"]
        .as_str()
        .unwrap()
        .contains("quota of 10"));
    // Queued iterations: 10 + 5 fit, 1 more does not.
    let (status, _, _) = post_as_key(&app, "/v1/jobs", &lander_job(10), &alice).await;
    assert_eq!(status, StatusCode::CREATED);
    let (status, retry, body) = post_as_key(&app, "/v1/jobs", &lander_job(6), &alice).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(retry, Some(60));
    assert!(
        body["message"].as_str().unwrap().contains("quota of 15"),
        "{body}"
    );
    let (status, _, _) = post_as_key(&app, "/v1/jobs", &lander_job(5), &alice).await;
    assert_eq!(status, StatusCode::CREATED);
    // Running jobs: two are queued, a third is refused whatever its size.
    let (status, retry, body) = post_as_key(&app, "/v1/jobs", &lander_job(1), &alice).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(retry, Some(60));
    assert!(
        body["message"]
            .as_str()
            .unwrap()
            .contains("2 queued or running jobs"),
        "{body}"
    );
    // Admins are exempt from quotas.
    let (status, _, _) = post_as_key(&app, "/v1/jobs", &lander_job(11), &admin).await;
    assert_eq!(status, StatusCode::CREATED);
    // Cancelling a job frees its share at once.
    let page = get_json(&app, "/v1/jobs", &alice).await;
    let first = page["items"][0]["id"].as_str().unwrap().to_string();
    let (status, _, _) = post_as_key(
        &app,
        &format!("/v1/jobs/{first}/cancel"),
        &json!({}),
        &alice,
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    let (status, _, body) = post_as_key(&app, "/v1/jobs", &lander_job(1), &alice).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");

    // Requests per second: a burst of 20, then 429 with Retry-After, per key.
    let bob = new_key(&app, &admin, "bob", "read").await.key;
    let mut limited = None;
    for k in 0..40 {
        let r = reqwest::Client::new()
            .get(format!("{}/v1/jobs", app.url))
            .bearer_auth(&bob)
            .send()
            .await
            .unwrap();
        if r.status() == StatusCode::TOO_MANY_REQUESTS {
            let retry: u64 = r.headers()["retry-after"]
                .to_str()
                .unwrap()
                .parse()
                .unwrap();
            limited = Some((k, retry));
            break;
        }
        assert_eq!(r.status(), StatusCode::OK);
    }
    let (after, retry) = limited.expect("the rate limit never answered 429");
    assert!((20..=22).contains(&after), "limited after {after} requests");
    assert!((1..=2).contains(&retry), "Retry-After {retry}");
    // Another key is not held back by bob's limit; bob is, until the wait.
    assert_eq!(call(&app, "get", "/v1/jobs", None, Some(&alice)).await, 200);
    tokio::time::sleep(Duration::from_secs(retry)).await;
    assert_eq!(call(&app, "get", "/v1/jobs", None, Some(&bob)).await, 200);
}
