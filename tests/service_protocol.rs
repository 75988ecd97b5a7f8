//! The job API and the work protocol, driven by a test client that plays
//! the worker (no solver): results are built by hand with the real
//! trajectory shape, so every number the server reports can be checked
//! against an exact value.

mod service_support;

use ignition_shared::wire::Outcome;
use reqwest::StatusCode;
use serde_json::{json, Value};
use service_support::*;
use std::time::Duration;

/// Entry point of the child server process of the SIGKILL tests.
#[test]
#[ignore = "runs only as the child server process of another test"]
fn child_server_process() {
    child_server_main();
}

fn spec_kind(task: &Value) -> &str {
    task["task"]["spec"]["kind"].as_str().unwrap()
}

/// Each test gets its own time bound.
async fn bounded<F: std::future::Future<Output = ()>>(secs: u64, f: F) {
    tokio::time::timeout(Duration::from_secs(secs), f)
        .await
        .expect("test timed out");
}

#[tokio::test]
async fn job_runs_to_done_with_exact_hull_points_and_history() {
    bounded(60, async {
        let dir = temp_dir("flow");
        let c = Client::new(&start(config(&dir)).await);
        let id = c
            .submit(json!({"iterations": 6, "sampler": "random", "seed": 3}))
            .await;
        let job = c.job(&id).await;
        assert_eq!(job["status"], "queued");
        assert_eq!(job["progress"]["target"], 6);

        // Only the initial task exists until it is accepted.
        let first = c.claim("w1", 4).await;
        assert_eq!(first.len(), 1);
        assert_eq!(spec_kind(&first[0]), "initial");
        assert_eq!(first[0]["task"]["spec"]["objective"]["kind"], "min-fuel");
        assert_eq!(first[0]["attempt"], 1);
        assert!(first[0]["task"]["warm_start"].is_null());
        assert!(
            c.claim("w1", 4).await.is_empty(),
            "nothing else before the first point"
        );
        assert_eq!(c.job(&id).await["status"], "running");

        // A tetrahedron, then a point beyond its slanted face.
        let points = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
        ];
        let (status, ack) = c.result(&first[0], &accepted(points[0])).await;
        assert_eq!(status, StatusCode::OK, "{ack}");
        assert_eq!(ack["applied"], true);
        assert_eq!(ack["point_id"], 0);

        let mut next = 1;
        let mut task_ids = vec![first[0]["task_id"].as_i64().unwrap()];
        while next < points.len() {
            let tasks = c.claim("w1", 1).await;
            assert_eq!(
                tasks.len(),
                1,
                "a task is always available while the target is not reached"
            );
            let t = &tasks[0];
            assert_eq!(spec_kind(t), "ray");
            // Warm start: the stored certificate of the point it expands from.
            let warm = t["task"]["warm_point"].as_u64().unwrap() as usize;
            assert!(warm < next);
            let expected = serde_json::to_value(trajectory(points[warm])).unwrap();
            assert_eq!(t["task"]["warm_start"], expected);
            let (status, ack) = c.result(t, &accepted(points[next])).await;
            assert_eq!(status, StatusCode::OK, "{ack}");
            assert_eq!(ack["point_id"], next as i64);
            task_ids.push(t["task_id"].as_i64().unwrap());
            next += 1;
        }
        let last = c.claim("w1", 3).await;
        assert_eq!(last.len(), 1, "no more tasks than the target");
        let (status, ack) = c.result(&last[0], &rejected(Outcome::NotConverged)).await;
        assert_eq!(status, StatusCode::OK, "{ack}");
        assert_eq!(ack["job_status"], "done");
        assert!(c.claim("w1", 3).await.is_empty());

        let job = c.job(&id).await;
        assert_eq!(job["status"], "done");
        let p = &job["progress"];
        assert_eq!(
            (p["done"].as_i64(), p["accepted"].as_i64()),
            (Some(6), Some(5))
        );
        assert_eq!(p["rejected"]["not_converged"], 1);
        assert_eq!(p["rejected"]["landing_miss"], 0);
        assert_eq!(
            (p["rejected_total"].as_i64(), p["dead"].as_i64()),
            (Some(1), Some(0))
        );
        assert_eq!(
            (p["in_flight"].as_i64(), p["queued"].as_i64()),
            (Some(0), Some(0))
        );
        // conv{0, e1, e2, e3, (1,1,1)} = unit-corner tetrahedron (1/6) plus
        // tetrahedron (e1, e2, e3, (1,1,1)) of volume |det|/6 = 2/6.
        let volume = job["volume"].as_f64().unwrap();
        assert!((volume - 0.5).abs() < 1e-12, "volume {volume}");
        assert!(job["finished_at"].is_string());

        let (status, hull) = c.get(&format!("/v1/jobs/{id}/hull")).await;
        assert_eq!(status, StatusCode::OK);
        let mut vertex_pids: Vec<i64> = hull["vertices"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["pid"].as_i64().unwrap())
            .collect();
        vertex_pids.sort();
        assert_eq!(vertex_pids, [0, 1, 2, 3, 4]);
        assert_eq!(
            hull["facets"].as_array().unwrap().len(),
            6,
            "5 vertices in convex position: 2V - 4 facets"
        );
        assert!((hull["volume"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        let (status, ct, obj) = c
            .get_text(&format!("/v1/jobs/{id}/hull?format=obj"), None)
            .await;
        assert_eq!(status, StatusCode::OK);
        assert!(ct.starts_with("text/plain"), "{ct}");
        assert_eq!(
            obj.lines().filter(|l| l.starts_with("f ")).count(),
            6,
            "{obj}"
        );
        let (_, _, obj_by_accept) = c
            .get_text(&format!("/v1/jobs/{id}/hull"), Some("text/plain"))
            .await;
        assert_eq!(obj_by_accept, obj);

        let (status, page) = c
            .get(&format!("/v1/jobs/{id}/points?limit=2&offset=1"))
            .await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(page["total"], 5);
        let items = page["items"].as_array().unwrap();
        assert_eq!(items.len(), 2);
        assert_eq!(items[0]["pid"], 1);
        assert_eq!(items[0]["point"], json!(points[1]));
        assert_eq!(items[0]["task_id"], task_ids[1]);
        assert_eq!(items[1]["on_hull"], true);
        let (_, ct, csv) = c
            .get_text(&format!("/v1/jobs/{id}/points?format=csv"), None)
            .await;
        assert!(ct.starts_with("text/csv"));
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], "pid,task_id,x,y,z,on_hull,warm_point,created_at");
        assert_eq!(rows.len(), 6);
        assert!(
            rows[5].starts_with(&format!("4,{},1,1,1,true,", task_ids[4])),
            "{}",
            rows[5]
        );

        let (_, history) = c.get(&format!("/v1/jobs/{id}/volume-history")).await;
        let volumes: Vec<f64> = history["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|h| h["volume"].as_f64().unwrap())
            .collect();
        let expected = [0.0, 0.0, 0.0, 1.0 / 6.0, 0.5];
        assert_eq!(volumes.len(), expected.len());
        for (v, e) in volumes.iter().zip(expected) {
            assert!((v - e).abs() < 1e-12, "{volumes:?}");
        }

        let (status, traj) = c.get(&format!("/v1/jobs/{id}/points/3/trajectory")).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(traj, serde_json::to_value(trajectory(points[3])).unwrap());
        let (status, _) = c.get(&format!("/v1/jobs/{id}/points/9/trajectory")).await;
        assert_eq!(status, StatusCode::NOT_FOUND);

        let (status, list) = c.get("/v1/jobs?status=done").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(list["total"], 1);
        assert_eq!(list["items"][0]["id"], id.as_str());

        let (status, scenario) = c
            .get(&format!(
                "/v1/scenarios/{}",
                job["scenario"]["hash"].as_str().unwrap()
            ))
            .await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(scenario["name"], "lander-3dof");
    })
    .await;
}

#[tokio::test]
async fn stale_repeated_and_invalid_results_change_nothing() {
    bounded(60, async {
        let dir = temp_dir("stale");
        let c = Client::new(&start(config(&dir)).await);
        let id = c.submit(json!({"iterations": 3})).await;
        let task = c.claim("w1", 1).await.remove(0);

        let (status, body) = c
            .result_with_token(&task, "not-the-token", &accepted([1.0, 2.0, 3.0]))
            .await;
        assert_eq!(status, StatusCode::CONFLICT, "{body}");
        assert_eq!(
            (body["applied"].as_bool(), body["reason"].as_str()),
            (Some(false), Some("stale_attempt"))
        );

        // Validation: the certificate must end where the result says.
        let mut wrong = accepted([1.0, 2.0, 3.0]);
        wrong.trajectory.as_mut().unwrap().ignition_point = [1.0, 2.0, 4.0];
        let (status, body) = c.result(&task, &wrong).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(
            body["fields"][0]["field"],
            "result.trajectory.ignition_point"
        );
        let mut even = accepted([1.0, 2.0, 3.0]);
        even.trajectory.as_mut().unwrap().nodes = 4;
        let (status, _) = c.result(&task, &even).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        let mut missing = accepted([1.0, 2.0, 3.0]);
        missing.trajectory = None;
        let (status, _) = c.result(&task, &missing).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(c.job(&id).await["progress"]["done"], 0);

        let (status, ack) = c.result(&task, &accepted([1.0, 2.0, 3.0])).await;
        assert_eq!(
            (status, ack["applied"].as_bool()),
            (StatusCode::OK, Some(true)),
            "{ack}"
        );
        let (status, ack) = c.result(&task, &accepted([9.0, 9.0, 9.0])).await;
        assert_eq!(status, StatusCode::OK, "{ack}");
        assert_eq!(
            (ack["applied"].as_bool(), ack["reason"].as_str()),
            (Some(false), Some("already_recorded"))
        );
        let job = c.job(&id).await;
        assert_eq!(
            (
                job["progress"]["done"].as_i64(),
                job["progress"]["accepted"].as_i64()
            ),
            (Some(1), Some(1))
        );
        let (_, page) = c.get(&format!("/v1/jobs/{id}/points")).await;
        assert_eq!(page["total"], 1);
        assert_eq!(page["items"][0]["point"], json!([1.0, 2.0, 3.0]));
        let (status, _) = c
            .post(
                "/v1/tasks/999999/result",
                &json!({"attempt_token": "x", "result": accepted([0.0; 3])}),
                Some(TOKEN),
            )
            .await;
        assert_eq!(status, StatusCode::NOT_FOUND);
    })
    .await;
}

#[tokio::test]
async fn expired_leases_requeue_with_next_attempt_then_die_and_job_still_finishes() {
    bounded(60, async {
        let dir = temp_dir("lease");
        let mut cfg = config(&dir);
        cfg.lease_seconds = 1;
        cfg.sweep_interval_ms = 100;
        let c = Client::new(&start(cfg).await);
        let id = c
            .submit(json!({"iterations": 3, "max_attempts": 2, "sampler": "random"}))
            .await;
        let initial = c.claim("w1", 1).await.remove(0);
        assert_eq!(c.heartbeat(&initial).await.0, StatusCode::OK);
        c.result(&initial, &accepted([0.0, 0.0, 0.0])).await;

        let a = c.claim("w1", 1).await.remove(0);
        assert_eq!(a["attempt"], 1);
        // Heartbeats keep a lease past its length.
        for _ in 0..4 {
            tokio::time::sleep(Duration::from_millis(400)).await;
            let (status, hb) = c.heartbeat(&a).await;
            assert_eq!(status, StatusCode::OK, "{hb}");
            assert_eq!(hb["cancelled"], false);
        }
        // Then silence: the lease expires and the task comes back, attempt 2.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let (status, body) = c.heartbeat(&a).await;
        assert_eq!(status, StatusCode::CONFLICT, "{body}");
        let again = c.claim_wait("w2", 1, 2000).await;
        let a2 = again
            .iter()
            .find(|t| t["task_id"] == a["task_id"])
            .expect("the expired task is offered again");
        assert_eq!(a2["attempt"], 2);
        assert_ne!(a2["attempt_token"], a["attempt_token"]);
        let (status, body) = c.result(&a, &accepted([1.0, 0.0, 0.0])).await;
        assert_eq!(
            status,
            StatusCode::CONFLICT,
            "the first attempt's result is stale: {body}"
        );

        // The second attempt expires too: past max_attempts the task is dead.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let job = c
            .wait_job(&id, Duration::from_secs(10), |j| j["progress"]["dead"] == 1)
            .await;
        assert_eq!(job["status"], "running");
        let (status, body) = c.result(a2, &accepted([1.0, 0.0, 0.0])).await;
        assert_eq!(status, StatusCode::CONFLICT, "{body}");

        // Whatever else is outstanding finishes the job.
        loop {
            let tasks = c.claim_wait("w2", 4, 2000).await;
            if tasks.is_empty() {
                break;
            }
            for t in &tasks {
                if t["task_id"] != a["task_id"] {
                    c.result(t, &rejected(Outcome::LandingMiss)).await;
                }
            }
        }
        let job = c
            .wait_job(&id, Duration::from_secs(10), |j| j["status"] == "done")
            .await;
        let p = &job["progress"];
        assert_eq!(
            (
                p["done"].as_i64(),
                p["dead"].as_i64(),
                p["accepted"].as_i64()
            ),
            (Some(3), Some(1), Some(1))
        );
        assert_eq!(p["rejected"]["landing_miss"], 1);
        let (_, _, metrics) = c.get_text("/metrics", None).await;
        let rescued: u64 = metrics
            .lines()
            .find_map(|l| l.strip_prefix("ignition_rescued_leases_total "))
            .unwrap()
            .parse()
            .unwrap();
        assert!(rescued >= 2, "{metrics}");
    })
    .await;
}

#[tokio::test]
async fn failed_initial_solve_fails_the_job_with_its_message() {
    bounded(30, async {
        let dir = temp_dir("initial-fail");
        let c = Client::new(&start(config(&dir)).await);
        let id = c.submit(json!({"iterations": 10})).await;
        let t = c.claim("w1", 1).await.remove(0);
        let (status, ack) = c.result(&t, &rejected(Outcome::NumericalFailure)).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(ack["job_status"], "failed");
        let job = c.job(&id).await;
        assert_eq!(job["status"], "failed");
        assert!(
            job["message"]
                .as_str()
                .unwrap()
                .contains("numerical_failure"),
            "{job}"
        );
        assert!(c.claim("w1", 4).await.is_empty());
    })
    .await;
}

#[tokio::test]
async fn cancel_stops_tasks_and_delete_removes_the_job() {
    bounded(30, async {
        let dir = temp_dir("cancel");
        let c = Client::new(&start(config(&dir)).await);
        let id = c.submit(json!({"iterations": 50})).await;
        let t = c.claim("w1", 1).await.remove(0);
        c.result(&t, &accepted([0.0, 0.0, 0.0])).await;
        let running = c.claim("w1", 1).await.remove(0);

        let (status, body) = c
            .post(&format!("/v1/jobs/{id}/cancel"), &json!({}), None)
            .await;
        assert_eq!(
            (status, body["status"].as_str()),
            (StatusCode::OK, Some("cancelled")),
            "{body}"
        );
        let (status, hb) = c.heartbeat(&running).await;
        assert_eq!(
            (status, hb["cancelled"].as_bool()),
            (StatusCode::OK, Some(true)),
            "{hb}"
        );
        let (status, body) = c.result(&running, &accepted([1.0, 1.0, 1.0])).await;
        assert_eq!(status, StatusCode::CONFLICT, "{body}");
        assert!(
            c.claim("w1", 8).await.is_empty(),
            "a cancelled job hands out nothing"
        );
        let job = c.job(&id).await;
        assert_eq!(job["status"], "cancelled");
        assert_eq!(job["progress"]["accepted"], 1, "points stay");
        let (status, _) = c
            .post(&format!("/v1/jobs/{id}/cancel"), &json!({}), None)
            .await;
        assert_eq!(status, StatusCode::OK, "cancel is idempotent");

        assert_eq!(
            c.delete(&format!("/v1/jobs/{id}")).await,
            StatusCode::NO_CONTENT
        );
        assert_eq!(
            c.get(&format!("/v1/jobs/{id}")).await.0,
            StatusCode::NOT_FOUND
        );
        assert_eq!(
            c.get(&format!("/v1/jobs/{id}/points")).await.0,
            StatusCode::NOT_FOUND
        );
        assert_eq!(
            c.delete(&format!("/v1/jobs/{id}")).await,
            StatusCode::NOT_FOUND
        );
        let (status, _) = c.heartbeat(&running).await;
        assert_eq!(status, StatusCode::NOT_FOUND);
    })
    .await;
}

#[tokio::test]
async fn bad_input_gets_the_right_status_and_names_the_fields() {
    bounded(30, async {
        let dir = temp_dir("bad");
        let mut cfg = config(&dir);
        cfg.body_limit_bytes = 64 * 1024;
        let c = Client::new(&start(cfg).await);

        let (status, body) = c
            .post_raw("/v1/jobs", "{\"scenario\": {".into(), None)
            .await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
        assert_eq!(body["error"], "malformed");

        let (status, body) = c
            .post(
                "/v1/jobs",
                &json!({"scenario": {"bundled": "lander-3dof"}, "colour": 1}),
                None,
            )
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(body["fields"][0]["field"], "colour");

        let (status, body) = c
            .post(
                "/v1/tasks/claim",
                &json!({"worker_id": "w", "capacity": 1, "speed": 2}),
                Some(TOKEN),
            )
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");

        let big = format!(
            "{{\"scenario\": {{\"bundled\": \"{}\"}}}}",
            "x".repeat(100 * 1024)
        );
        let (status, body) = c.post_raw("/v1/jobs", big, None).await;
        assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");

        // An inline scenario may not point the server at files on its disk.
        let mut booster = ignition_shared::scenario::Scenario::bundled("kerbin-rtls")
            .unwrap()
            .to_json_value();
        booster["tables"] = json!({"dir": "/etc", "fin_plane": 1});
        let (status, body) = c
            .post(
                "/v1/jobs",
                &json!({"scenario": booster, "settings": {"iterations": 3}}),
                None,
            )
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(body["fields"][0]["field"], "scenario.tables.dir", "{body}");

        // Every bad field at once: scenario values and settings.
        let mut scenario = ignition_shared::scenario::Scenario::bundled("lander-3dof")
            .unwrap()
            .to_json_value();
        scenario["m_dry_kg"] = json!(-5.0);
        scenario["isp_s"] = json!(0.0);
        let (status, body) = c
            .post(
                "/v1/jobs",
                &json!({"scenario": scenario, "settings": {"iterations": 0, "sampler": "grid"}}),
                None,
            )
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        let fields: Vec<&str> = body["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["field"].as_str().unwrap())
            .collect();
        for expected in [
            "scenario.m_dry_kg",
            "scenario.isp_s",
            "settings.iterations",
            "settings.sampler",
        ] {
            assert!(
                fields.contains(&expected),
                "{expected} missing from {fields:?}"
            );
        }

        let (status, body) = c
            .post("/v1/jobs", &json!({"scenario": {"bundled": "mars"}}), None)
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(body["fields"][0]["field"], "scenario.bundled");

        assert_eq!(c.get("/v1/jobs/no-such-job").await.0, StatusCode::NOT_FOUND);
        assert_eq!(
            c.get("/v1/jobs/no-such-job/hull").await.0,
            StatusCode::NOT_FOUND
        );
        assert_eq!(c.get("/v1/scenarios/0000").await.0, StatusCode::NOT_FOUND);
        assert_eq!(c.get("/v1/nowhere").await.0, StatusCode::NOT_FOUND);
        assert_eq!(
            c.get("/v1/jobs?limit=0").await.0,
            StatusCode::UNPROCESSABLE_ENTITY
        );
        assert_eq!(
            c.get("/v1/jobs?page=2").await.0,
            StatusCode::UNPROCESSABLE_ENTITY
        );

        let claim = json!({"worker_id": "w", "capacity": 1});
        assert_eq!(
            c.post("/v1/tasks/claim", &claim, None).await.0,
            StatusCode::UNAUTHORIZED
        );
        assert_eq!(
            c.post("/v1/tasks/claim", &claim, Some("wrong")).await.0,
            StatusCode::UNAUTHORIZED
        );
        assert_eq!(
            c.post(
                "/v1/tasks/1/heartbeat",
                &json!({"attempt_token": "x"}),
                None
            )
            .await
            .0,
            StatusCode::UNAUTHORIZED
        );
        assert_eq!(
            c.post("/v1/tasks/claim", &claim, Some(TOKEN)).await.0,
            StatusCode::OK
        );
        let (status, _) = c
            .post(
                "/v1/tasks/claim",
                &json!({"worker_id": "", "capacity": 0}),
                Some(TOKEN),
            )
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    })
    .await;
}

#[tokio::test]
async fn ops_endpoints_and_openapi_cover_every_route() {
    bounded(30, async {
        let dir = temp_dir("ops");
        let c = Client::new(&start(config(&dir)).await);
        assert_eq!(c.get("/healthz").await.0, StatusCode::OK);
        assert_eq!(c.get("/readyz").await.0, StatusCode::OK);
        c.submit(json!({"iterations": 2})).await;
        let (status, ct, metrics) = c.get_text("/metrics", None).await;
        assert_eq!(status, StatusCode::OK);
        assert!(ct.starts_with("text/plain"));
        for name in [
            "ignition_queue_depth 1",
            "ignition_leases_out 0",
            "ignition_rescued_leases_total 0",
            "ignition_task_latency_seconds_bucket{le=\"+Inf\"} 0",
            "ignition_jobs{status=\"queued\"} 1",
        ] {
            assert!(metrics.contains(name), "{name} missing:\n{metrics}");
        }
        let (status, doc) = c.get("/v1/openapi.json").await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(doc["openapi"], "3.1.0");
        let paths = doc["paths"].as_object().unwrap();
        for (path, method) in [
            ("/v1/jobs", "post"),
            ("/v1/jobs", "get"),
            ("/v1/jobs/{id}", "get"),
            ("/v1/jobs/{id}", "delete"),
            ("/v1/jobs/{id}/cancel", "post"),
            ("/v1/jobs/{id}/hull", "get"),
            ("/v1/jobs/{id}/points", "get"),
            ("/v1/jobs/{id}/points/{pid}/trajectory", "get"),
            ("/v1/jobs/{id}/volume-history", "get"),
            ("/v1/scenarios/{hash}", "get"),
            ("/v1/tasks/claim", "post"),
            ("/v1/tasks/{id}/heartbeat", "post"),
            ("/v1/tasks/{id}/result", "post"),
            ("/v1/tasks/{id}/release", "post"),
            ("/healthz", "get"),
            ("/readyz", "get"),
            ("/metrics", "get"),
            ("/v1/openapi.json", "get"),
        ] {
            assert!(
                paths[path][method].is_object(),
                "{method} {path} undocumented"
            );
        }
        assert_eq!(
            paths
                .values()
                .map(|p| p.as_object().unwrap().len())
                .sum::<usize>(),
            18
        );
    })
    .await;
}

#[tokio::test]
async fn release_returns_a_lease_without_using_an_attempt() {
    bounded(30, async {
        let dir = temp_dir("release");
        let c = Client::new(&start(config(&dir)).await);
        c.submit(json!({"iterations": 2})).await;
        let t = c.claim("w1", 1).await.remove(0);
        let id = t["task_id"].as_i64().unwrap();
        let (status, body) = c
            .post(
                &format!("/v1/tasks/{id}/release"),
                &json!({"attempt_token": t["attempt_token"]}),
                Some(TOKEN),
            )
            .await;
        assert_eq!(status, StatusCode::OK, "{body}");
        let again = c.claim("w2", 1).await.remove(0);
        assert_eq!(again["task_id"], id);
        assert_eq!(again["attempt"], 1, "a released lease costs no attempt");
        let (status, _) = c
            .post(
                &format!("/v1/tasks/{id}/release"),
                &json!({"attempt_token": t["attempt_token"]}),
                Some(TOKEN),
            )
            .await;
        assert_eq!(status, StatusCode::CONFLICT);
    })
    .await;
}

/// SIGKILL the server process while results stream in, restart it on the
/// same database, and check that every acknowledged point survived, none is
/// duplicated, and the job completes.
#[tokio::test]
async fn server_sigkill_mid_job_loses_and_duplicates_nothing() {
    bounded(120, async {
        let dir = temp_dir("sigkill");
        let mut cfg = config(&dir);
        cfg.lease_seconds = 2;
        cfg.sweep_interval_ms = 200;
        let target = 40;
        let server = ServerProcess::start(&cfg, &dir);
        let c = Client::new(&server.url);
        let id = c.submit(json!({"iterations": target, "sampler": "random", "seed": 11})).await;
        let t = c.claim("w1", 1).await.remove(0);
        c.result(&t, &accepted([0.0, 0.0, 0.0])).await;

        // Four client "workers" post accepted points until the server dies.
        let acknowledged = std::sync::Arc::new(std::sync::Mutex::new(Vec::<(i64, i64)>::new()));
        let mut workers = Vec::new();
        for w in 0..4u32 {
            let c = c.clone();
            let acknowledged = acknowledged.clone();
            workers.push(tokio::spawn(async move {
                let mut k = 0.0;
                loop {
                    let claim = c
                        .http
                        .post(format!("{}/v1/tasks/claim", c.url))
                        .bearer_auth(TOKEN)
                        .json(&json!({"worker_id": format!("w{w}"), "capacity": 1, "threads": 1}))
                        .send()
                        .await;
                    let Ok(claim) = claim else { return };
                    let Ok(body) = claim.json::<Value>().await else { return };
                    for task in body["tasks"].as_array().cloned().unwrap_or_default() {
                        k += 1.0;
                        let p = [w as f64 + 1.0, k, (k * 0.37 + w as f64).sin()];
                        let sent = c
                            .http
                            .post(format!("{}/v1/tasks/{}/result", c.url, task["task_id"]))
                            .bearer_auth(TOKEN)
                            .json(&json!({"attempt_token": task["attempt_token"], "result": accepted_for(&task, p)}))
                            .send()
                            .await;
                        let Ok(response) = sent else { return };
                        let Ok(ack) = response.json::<Value>().await else { return };
                        if ack["applied"] == true {
                            acknowledged
                                .lock()
                                .unwrap()
                                .push((task["task_id"].as_i64().unwrap(), ack["point_id"].as_i64().unwrap()));
                        }
                    }
                }
            }));
        }
        let start = std::time::Instant::now();
        while acknowledged.lock().unwrap().len() < 12 {
            assert!(start.elapsed() < Duration::from_secs(30), "results are not coming in");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        server.kill();
        for w in workers {
            w.await.unwrap();
        }
        let acknowledged = acknowledged.lock().unwrap().clone();

        let server = ServerProcess::start(&cfg, &dir);
        let c = Client::new(&server.url);
        let job = c.job(&id).await;
        assert_eq!(job["status"], "running");
        let (_, page) = c.get(&format!("/v1/jobs/{id}/points?limit=1000")).await;
        let stored: Vec<(i64, i64)> = page["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p["task_id"].as_i64().unwrap(), p["pid"].as_i64().unwrap()))
            .collect();
        // Every acknowledged point is there, under the pid it was given.
        for ack in &acknowledged {
            assert!(stored.contains(ack), "acknowledged point {ack:?} lost");
        }
        // At most the results in flight at the kill were committed unacknowledged.
        assert!(stored.len() <= acknowledged.len() + 4 + 1);
        assert_eq!(job["progress"]["accepted"].as_i64().unwrap(), stored.len() as i64);

        // Finish the job: leases of the dead server expire and come back.
        loop {
            let job = c.job(&id).await;
            if job["status"] == "done" {
                break;
            }
            for task in c.claim_wait("w9", 4, 1000).await {
                let (status, ack) = c.result(&task, &rejected(Outcome::DefectTooLarge)).await;
                assert_eq!(status, StatusCode::OK, "{ack}");
            }
        }
        let job = c.job(&id).await;
        assert_eq!(job["progress"]["done"], target);
        let (_, page) = c.get(&format!("/v1/jobs/{id}/points?limit=1000")).await;
        let items = page["items"].as_array().unwrap();
        let pids: Vec<i64> = items.iter().map(|p| p["pid"].as_i64().unwrap()).collect();
        assert_eq!(pids, (0..items.len() as i64).collect::<Vec<_>>(), "pids are 0..n without gaps");
        let mut tasks: Vec<i64> = items.iter().map(|p| p["task_id"].as_i64().unwrap()).collect();
        tasks.sort();
        tasks.dedup();
        assert_eq!(tasks.len(), items.len(), "no task yielded two points");
        assert_eq!(job["progress"]["accepted"].as_i64().unwrap(), items.len() as i64);
        let (_, history) = c.get(&format!("/v1/jobs/{id}/volume-history")).await;
        assert_eq!(history["items"].as_array().unwrap().len(), items.len());
        server.kill();
    })
    .await;
}
