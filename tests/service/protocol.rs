//! The job API and the work protocol, driven by a test client that plays
//! the worker (no solver): results are built by hand with the real
//! trajectory shape, so every number the server reports can be checked
//! against an exact value.

use crate::support::*;
use ignition_shared::protocol::{
    ClaimResponse, ConflictReason, Hull, JobPage, JobSettingsRequest, JobStatus, Objective,
    PointPage, SamplerKind, TaskSpec, Trajectory, VolumeHistory,
};
use ignition_shared::wire::Outcome;
use reqwest::StatusCode;
use serde_json::json;
use std::time::Duration;

/// Each test gets its own time bound.
async fn bounded<F: std::future::Future<Output = ()>>(secs: u64, f: F) {
    tokio::time::timeout(Duration::from_secs(secs), f)
        .await
        .expect("test timed out");
}

fn random(iterations: u64, seed: u64) -> JobSettingsRequest {
    JobSettingsRequest {
        sampler: Some(SamplerKind::Random),
        seed: Some(seed),
        ..settings(iterations)
    }
}

/// Readers see each result once it has committed (the snapshot the writer
/// publishes), and a finished job's hull rebuilt from its stored points
/// after a restart is the very one served before it.
#[tokio::test]
async fn hull_reads_follow_each_result_and_survive_a_restart() {
    bounded(60, async {
        let mut app = spawn_app("snapshots").await;
        let id = app.api.submit(random(6, 5)).await;
        let points = [
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [0.0, 2.0, 0.0],
            [0.0, 0.0, 2.0],
            [0.1, 0.1, 0.1],
            [2.0, 2.0, 2.0],
        ];
        // Hull volume after each point: flat until the fourth, then the
        // corner tetrahedron (8/6), an interior point, and the far corner
        // adding the tetrahedron (e1, e2, e3, (2,2,2)) of |det|/6 = 16/6.
        let volumes = [0.0, 0.0, 0.0, 8.0 / 6.0, 8.0 / 6.0, 4.0];
        for (k, p) in points.iter().enumerate() {
            let tasks = app.api.claim("w1", 1).await;
            assert_eq!(tasks.len(), 1);
            let ack = app.api.result(&tasks[0], &accepted(*p)).await.ok();
            assert_eq!(ack.point_id, Some(k as u64));
            let hull: Hull = app.api.get_as(&format!("/v1/jobs/{id}/hull")).await.ok();
            assert_eq!(hull.points, k as u64 + 1);
            assert!(
                (hull.volume - volumes[k]).abs() < 1e-12,
                "after point {k}: {}",
                hull.volume
            );
            let page: PointPage = app.api.get_as(&format!("/v1/jobs/{id}/points")).await.ok();
            let on_hull: Vec<u64> = page
                .items
                .iter()
                .filter(|p| p.on_hull)
                .map(|p| p.pid)
                .collect();
            let mut vertices: Vec<u64> = hull.vertices.iter().map(|v| v.pid).collect();
            vertices.sort();
            assert_eq!(on_hull, vertices, "after point {k}");
            // The summary's corners are named by pid and sit at their points.
            for (corner, pid) in hull.summary.vertices.iter().zip(&hull.summary.point_ids) {
                assert_eq!(*corner, points[*pid as usize]);
            }
        }
        assert!(app.api.job(&id).await.status == JobStatus::Done);
        let served: Hull = app.api.get_as(&format!("/v1/jobs/{id}/hull")).await.ok();
        assert!(
            !served.vertices.iter().any(|v| v.pid == 4),
            "interior point"
        );
        let (_, _, obj) = app
            .api
            .get_text(&format!("/v1/jobs/{id}/hull?format=obj"), None)
            .await;

        app.restart_server().await;
        let rebuilt: Hull = app.api.get_as(&format!("/v1/jobs/{id}/hull")).await.ok();
        assert_eq!(rebuilt, served);
        let (_, _, rebuilt_obj) = app
            .api
            .get_text(&format!("/v1/jobs/{id}/hull?format=obj"), None)
            .await;
        assert_eq!(rebuilt_obj, obj);

        // Deleted: its snapshot is never served again.
        assert_eq!(
            app.api.delete(&format!("/v1/jobs/{id}")).await,
            StatusCode::NO_CONTENT
        );
        let (status, _) = app.api.get(&format!("/v1/jobs/{id}/hull")).await;
        assert_eq!(status, StatusCode::NOT_FOUND);
        let (status, _) = app.api.get(&format!("/v1/jobs/{id}/points")).await;
        assert_eq!(status, StatusCode::NOT_FOUND);
    })
    .await;
}

/// A ray that enters the hull starts where it leaves it: the server
/// blends the exit facet's stored certificates (`tasks.warm_blend`) into
/// the warm start it hands out. The test certificates are affine in their
/// points, so a right blend is the certificate of a point on the ray, past
/// its origin, that no stored point has; parts read for the wrong points
/// would blend to a point off the ray. The random sampler draws a hull
/// vertex and a direction; jobs of successive seeds run until one draws a
/// direction into the hull.
#[tokio::test]
async fn a_ray_across_the_hull_is_warm_started_from_the_exit_facets_blend() {
    bounded(120, async {
        let app = spawn_app("blend").await;
        let c = &app.api;
        // The centre, then a regular tetrahedron around it: the face
        // opposite vertex v lies on -v . x = 1.
        let points = [
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, 1.0],
        ];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        for seed in 1..=400 {
            let id = c.submit(random(6, seed)).await;
            for p in points {
                let t = c.claim("w1", 1).await;
                c.result(&t[0], &accepted(p)).await.ok();
            }
            let t = c.claim("w1", 1).await;
            assert_eq!(t.len(), 1);
            let t = &t[0];
            let TaskSpec::Ray { origin, direction } = t.task.spec else {
                panic!("a ray: {t:?}")
            };
            assert!(
                points.contains(&origin),
                "origin {origin:?}: a stored point"
            );
            let start = t.task.warm_start.as_ref().expect("a warm start");
            if *start == trajectory(origin) {
                // It leaves at its origin: the origin's own certificate.
                assert_eq!(
                    c.delete(&format!("/v1/jobs/{id}")).await,
                    StatusCode::NO_CONTENT
                );
                continue;
            }
            let q = start.ignition_point;
            let want = trajectory(q);
            for (a, b) in start
                .states
                .iter()
                .flatten()
                .zip(want.states.iter().flatten())
            {
                assert!(
                    (a - b).abs() < 1e-9,
                    "warm start {start:?} against {want:?}"
                );
            }
            let along = dot(direction, std::array::from_fn(|a| q[a] - origin[a]));
            assert!(along > 1e-3, "{q:?} is not past the origin {origin:?}");
            for a in 0..3 {
                let off = q[a] - origin[a] - along * direction[a];
                assert!(off.abs() < 1e-9, "{q:?} is off the ray from {origin:?}");
            }
            for v in &points[1..] {
                assert!(-dot(*v, q) <= 1.0 + 1e-9, "{q:?} is outside the hull");
            }
            for p in points {
                let d = (0..3).map(|a| (q[a] - p[a]).powi(2)).sum::<f64>().sqrt();
                assert!(
                    d > 1e-3,
                    "the exit point {q:?} is the stored {p:?}: no blend"
                );
            }
            let ack = c.result(t, &accepted(q.map(|x| 1.5 * x))).await.ok();
            assert_eq!(ack.job_status, JobStatus::Done);
            println!("seed {seed}: a ray from {origin:?} leaves the hull at {q:?}");
            return;
        }
        panic!("no seed drew a ray into the hull");
    })
    .await;
}

#[tokio::test]
async fn job_runs_to_done_with_exact_hull_points_and_history() {
    bounded(60, async {
        let app = spawn_app("flow").await;
        let c = &app.api;
        let id = c.submit(random(6, 3)).await;
        let job = c.job(&id).await;
        assert_eq!(job.status, JobStatus::Queued);
        assert_eq!(job.progress.target, 6);

        // Only the initial task exists until it is accepted.
        let first = c.claim("w1", 4).await;
        assert_eq!(first.len(), 1);
        assert_eq!(
            first[0].task.spec,
            TaskSpec::Initial {
                objective: Objective::MinFuel
            }
        );
        assert_eq!(first[0].attempt, 1);
        assert!(first[0].task.warm_start.is_none());
        assert!(
            c.claim("w1", 4).await.is_empty(),
            "nothing else before the first point"
        );
        assert_eq!(c.job(&id).await.status, JobStatus::Running);

        // A tetrahedron, then a point beyond its slanted face.
        let points = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
        ];
        let ack = c.result(&first[0], &accepted(points[0])).await.ok();
        assert!(ack.applied);
        assert_eq!(ack.point_id, Some(0));

        let mut next = 1;
        let mut task_ids = vec![first[0].task_id];
        while next < points.len() {
            let tasks = c.claim("w1", 1).await;
            assert_eq!(
                tasks.len(),
                1,
                "a task is always available while the target is not reached"
            );
            let t = &tasks[0];
            assert!(matches!(t.task.spec, TaskSpec::Ray { .. }), "{t:?}");
            let warm = t.task.warm_point.unwrap() as usize;
            assert!(warm < next);
            let start = t.task.warm_start.as_ref().expect("a warm start");
            if next < 4 {
                // A flat hull: the stored certificate of the point it
                // expands from.
                assert_eq!(*start, trajectory(points[warm]));
            } else {
                // The tetrahedron 0, e1, e2, e3: the ray starts where it
                // leaves it, blended from the crossed facet's stored
                // certificates (which are linear in their points).
                let TaskSpec::Ray { origin, direction } = t.task.spec else {
                    unreachable!()
                };
                let planes = [
                    ([-1.0, 0.0, 0.0], 0.0),
                    ([0.0, -1.0, 0.0], 0.0),
                    ([0.0, 0.0, -1.0], 0.0),
                    ([1.0, 1.0, 1.0], 1.0),
                ];
                let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
                let leave = planes
                    .iter()
                    .filter(|(n, _)| dot(*n, direction) > 0.0)
                    .map(|(n, b)| ((b - dot(*n, origin)) / dot(*n, direction)).max(0.0))
                    .fold(f64::INFINITY, f64::min);
                let q: [f64; 3] = std::array::from_fn(|a| origin[a] + leave * direction[a]);
                let want = trajectory(q);
                for (a, b) in start.states.iter().flatten().zip(want.states.iter().flatten()) {
                    assert!((a - b).abs() < 1e-9, "warm start {start:?} against {want:?}");
                }
                for (got, want) in start.ignition_point.iter().zip(q) {
                    assert!((got - want).abs() < 1e-9, "ignition point {got} against {want}");
                }
            }
            let ack = c.result(t, &accepted(points[next])).await.ok();
            assert_eq!(ack.point_id, Some(next as u64));
            task_ids.push(t.task_id);
            next += 1;
        }
        let last = c.claim("w1", 3).await;
        assert_eq!(last.len(), 1, "no more tasks than the target");
        let ack = c
            .result(&last[0], &rejected(Outcome::NotConverged))
            .await
            .ok();
        assert_eq!(ack.job_status, JobStatus::Done);
        assert!(c.claim("w1", 3).await.is_empty());

        let job = c.job(&id).await;
        assert_eq!(job.status, JobStatus::Done);
        let p = &job.progress;
        assert_eq!((p.done, p.accepted), (6, 5));
        assert_eq!(p.rejected.not_converged, 1);
        assert_eq!(p.rejected.landing_miss, 0);
        assert_eq!((p.rejected_total, p.dead), (1, 0));
        assert_eq!((p.in_flight, p.queued), (0, 0));
        // conv{0, e1, e2, e3, (1,1,1)} = unit-corner tetrahedron (1/6) plus
        // tetrahedron (e1, e2, e3, (1,1,1)) of volume |det|/6 = 2/6.
        assert!((job.volume - 0.5).abs() < 1e-12, "volume {}", job.volume);
        assert!(job.finished_at.is_some());

        let hull: Hull = c.get_as(&format!("/v1/jobs/{id}/hull")).await.ok();
        let mut vertex_pids: Vec<u64> = hull.vertices.iter().map(|v| v.pid).collect();
        vertex_pids.sort();
        assert_eq!(vertex_pids, [0, 1, 2, 3, 4]);
        assert_eq!(
            hull.facets.len(),
            6,
            "5 vertices in convex position: 2V - 4 facets"
        );
        assert!((hull.volume - 0.5).abs() < 1e-12);
        assert_eq!(hull.job_id, id);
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

        let page: PointPage = c
            .get_as(&format!("/v1/jobs/{id}/points?limit=2&offset=1"))
            .await
            .ok();
        assert_eq!(page.total, 5);
        assert_eq!(page.items.len(), 2);
        assert_eq!(page.items[0].pid, 1);
        assert_eq!(page.items[0].point, points[1]);
        assert_eq!(page.items[0].task_id, task_ids[1]);
        assert!(page.items[1].on_hull);
        let (_, ct, csv) = c
            .get_text(&format!("/v1/jobs/{id}/points?format=csv"), None)
            .await;
        assert!(ct.starts_with("text/csv"));
        let rows: Vec<&str> = csv.lines().collect();
        // The columns of `ignition reach`'s points.csv.
        assert_eq!(rows[0], ignition_shared::reach::report::POINTS_COLUMNS);
        assert_eq!(
            rows[0],
            "pid,x_m,y_m,z_m,on_hull,warm_pid,worker_id,build,attempt,scp_iterations,solve_s,landing_miss_m,worst_path,worst_path_relative"
        );
        assert_eq!(rows.len(), 6);
        assert!(rows[5].starts_with("4,1e0,1e0,1e0,true,"), "{}", rows[5]);

        let history: VolumeHistory = c
            .get_as(&format!("/v1/jobs/{id}/volume-history"))
            .await
            .ok();
        assert_eq!(history.job_id, id);
        let volumes: Vec<f64> = history.items.iter().map(|h| h.volume).collect();
        let expected = [0.0, 0.0, 0.0, 1.0 / 6.0, 0.5];
        assert_eq!(volumes.len(), expected.len());
        for (v, e) in volumes.iter().zip(expected) {
            assert!((v - e).abs() < 1e-12, "{volumes:?}");
        }

        let traj: Trajectory = c
            .get_as(&format!("/v1/jobs/{id}/points/3/trajectory"))
            .await
            .ok();
        assert_eq!(traj, trajectory(points[3]));
        let missing = c
            .get_as::<Trajectory>(&format!("/v1/jobs/{id}/points/9/trajectory"))
            .await;
        assert_eq!(missing.status, StatusCode::NOT_FOUND);

        let list: JobPage = c.get_as("/v1/jobs?status=done").await.ok();
        assert_eq!(list.total, 1);
        assert_eq!(list.items[0].id, id);
        assert_eq!(list.items[0].links.self_, format!("/v1/jobs/{id}"));

        let (status, scenario) = c.get(&format!("/v1/scenarios/{}", job.scenario.hash)).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(scenario["name"], "lander-3dof");
    })
    .await;
}

#[tokio::test]
async fn stale_repeated_and_invalid_results_change_nothing() {
    bounded(60, async {
        let app = spawn_app("stale").await;
        let c = &app.api;
        let id = c.submit(settings(3)).await;
        let task = c.claim("w1", 1).await.remove(0);

        let reply = c
            .result_with_token(&task, "not-the-token", &accepted([1.0, 2.0, 3.0]))
            .await;
        assert_eq!(reply.status, StatusCode::CONFLICT, "{reply:?}");
        let body = reply.error();
        assert_eq!(
            (body.applied, body.reason),
            (Some(false), Some(ConflictReason::StaleAttempt))
        );

        // Validation: the certificate must end where the result says.
        let mut wrong = accepted([1.0, 2.0, 3.0]);
        wrong.trajectory.as_mut().unwrap().ignition_point = [1.0, 2.0, 4.0];
        let reply = c.result(&task, &wrong).await;
        assert_eq!(reply.status, StatusCode::UNPROCESSABLE_ENTITY, "{reply:?}");
        assert_eq!(
            reply.error().fields.unwrap()[0].field,
            "result.trajectory.ignition_point"
        );
        let mut even = accepted([1.0, 2.0, 3.0]);
        even.trajectory.as_mut().unwrap().nodes = 4;
        assert_eq!(
            c.result(&task, &even).await.status,
            StatusCode::UNPROCESSABLE_ENTITY
        );
        // The certificate must be on the job's grid, in its model's shape.
        let mut coarse = accepted([1.0, 2.0, 3.0]);
        let t = coarse.trajectory.as_mut().unwrap();
        let keep: Vec<usize> = (0..LANDER_NODES).step_by(2).collect();
        t.nodes = keep.len();
        for rows in [&mut t.states, &mut t.thrust, &mut t.fins] {
            *rows = keep.iter().map(|&k| rows[k].clone()).collect();
        }
        t.t = Trajectory::node_times(t.nodes, t.tau_a, t.tau_p);
        let mut narrow = accepted([1.0, 2.0, 3.0]);
        for row in &mut narrow.trajectory.as_mut().unwrap().thrust {
            row.truncate(3);
        }
        for (result, name, reason) in [
            (&coarse, "result.trajectory.nodes", "the scenario has 41"),
            (&narrow, "result.trajectory.thrust", "expected 6"),
        ] {
            let reply = c.result(&task, result).await;
            assert_eq!(reply.status, StatusCode::UNPROCESSABLE_ENTITY, "{reply:?}");
            let field = &reply.error().fields.unwrap()[0];
            assert_eq!(field.field, name);
            assert!(field.reason.contains(reason), "{field:?}");
        }
        let mut missing = accepted([1.0, 2.0, 3.0]);
        missing.trajectory = None;
        assert_eq!(
            c.result(&task, &missing).await.status,
            StatusCode::UNPROCESSABLE_ENTITY
        );
        assert_eq!(c.job(&id).await.progress.done, 0);

        let ack = c.result(&task, &accepted([1.0, 2.0, 3.0])).await.ok();
        assert!(ack.applied, "{ack:?}");
        let reply = c.result(&task, &accepted([9.0, 9.0, 9.0])).await;
        assert_eq!(reply.status, StatusCode::OK, "{reply:?}");
        let ack = reply.ok();
        assert_eq!(
            (ack.applied, ack.reason),
            (false, Some(ConflictReason::AlreadyRecorded))
        );
        let job = c.job(&id).await;
        assert_eq!((job.progress.done, job.progress.accepted), (1, 1));
        let page: PointPage = c.get_as(&format!("/v1/jobs/{id}/points")).await.ok();
        assert_eq!(page.total, 1);
        assert_eq!(page.items[0].point, [1.0, 2.0, 3.0]);
        let (status, _) = c
            .post(
                "/v1/tasks/999999/result",
                &json!({"attempt_token": "x", "result": accepted([0.0; 3]), "build": build()}),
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
        let app = TestApp::spawn("lease", Launch::InProcess, |cfg| {
            cfg.lease_seconds = 1;
            cfg.sweep_interval_ms = 100;
        })
        .await;
        let c = &app.api;
        let id = c
            .submit(JobSettingsRequest {
                max_attempts: Some(2),
                sampler: Some(SamplerKind::Random),
                ..settings(3)
            })
            .await;
        let initial = c.claim("w1", 1).await.remove(0);
        assert_eq!(c.heartbeat(&initial).await.status, StatusCode::OK);
        c.result(&initial, &accepted([0.0, 0.0, 0.0])).await.ok();

        let a = c.claim("w1", 1).await.remove(0);
        assert_eq!(a.attempt, 1);
        // Heartbeats keep a lease past its length.
        for _ in 0..4 {
            tokio::time::sleep(Duration::from_millis(400)).await;
            let hb = c.heartbeat(&a).await.ok();
            assert!(!hb.cancelled);
        }
        // Then silence: the lease expires and the task comes back, attempt 2.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let reply = c.heartbeat(&a).await;
        assert_eq!(reply.status, StatusCode::CONFLICT, "{reply:?}");
        let again = c.claim_wait("w2", 1, 2000).await;
        let a2 = again
            .iter()
            .find(|t| t.task_id == a.task_id)
            .expect("the expired task is offered again");
        assert_eq!(a2.attempt, 2);
        assert_ne!(a2.attempt_token, a.attempt_token);
        let reply = c.result(&a, &accepted([1.0, 0.0, 0.0])).await;
        assert_eq!(
            reply.status,
            StatusCode::CONFLICT,
            "the first attempt's result is stale: {reply:?}"
        );

        // The second attempt expires too: past max_attempts the task is dead.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let job = c
            .wait_job(&id, Duration::from_secs(10), |j| j.progress.dead == 1)
            .await;
        assert_eq!(job.status, JobStatus::Running);
        let reply = c.result(a2, &accepted([1.0, 0.0, 0.0])).await;
        assert_eq!(reply.status, StatusCode::CONFLICT, "{reply:?}");

        // Whatever else is outstanding finishes the job.
        loop {
            let tasks = c.claim_wait("w2", 4, 2000).await;
            if tasks.is_empty() {
                break;
            }
            for t in &tasks {
                if t.task_id != a.task_id {
                    c.result(t, &rejected(Outcome::LandingMiss)).await.ok();
                }
            }
        }
        let job = c
            .wait_job(&id, Duration::from_secs(10), |j| {
                j.status == JobStatus::Done
            })
            .await;
        let p = &job.progress;
        assert_eq!((p.done, p.dead, p.accepted), (3, 1, 1));
        assert_eq!(p.rejected.landing_miss, 1);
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
        let app = spawn_app("initial-fail").await;
        let c = &app.api;
        let id = c.submit(settings(10)).await;
        let t = c.claim("w1", 1).await.remove(0);
        let ack = c
            .result(&t, &rejected(Outcome::NumericalFailure))
            .await
            .ok();
        assert_eq!(ack.job_status, JobStatus::Failed);
        let job = c.job(&id).await;
        assert_eq!(job.status, JobStatus::Failed);
        assert!(
            job.message
                .as_deref()
                .unwrap()
                .contains("numerical_failure"),
            "{job:?}"
        );
        assert!(c.claim("w1", 4).await.is_empty());
    })
    .await;
}

#[tokio::test]
async fn cancel_stops_tasks_and_delete_removes_the_job() {
    bounded(30, async {
        let app = spawn_app("cancel").await;
        let c = &app.api;
        let id = c.submit(settings(50)).await;
        let t = c.claim("w1", 1).await.remove(0);
        c.result(&t, &accepted([0.0, 0.0, 0.0])).await.ok();
        let running = c.claim("w1", 1).await.remove(0);

        let cancelled = c.cancel(&id).await.ok();
        assert_eq!(cancelled.status, JobStatus::Cancelled);
        assert_eq!(cancelled.id, id);
        let hb = c.heartbeat(&running).await.ok();
        assert!(hb.cancelled, "{hb:?}");
        let reply = c.result(&running, &accepted([1.0, 1.0, 1.0])).await;
        assert_eq!(reply.status, StatusCode::CONFLICT, "{reply:?}");
        assert!(
            c.claim("w1", 8).await.is_empty(),
            "a cancelled job hands out nothing"
        );
        let job = c.job(&id).await;
        assert_eq!(job.status, JobStatus::Cancelled);
        assert_eq!(job.progress.accepted, 1, "points stay");
        assert_eq!(
            c.cancel(&id).await.status,
            StatusCode::OK,
            "cancel is idempotent"
        );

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
        assert_eq!(c.heartbeat(&running).await.status, StatusCode::NOT_FOUND);
    })
    .await;
}

#[tokio::test]
async fn bad_input_gets_the_right_status_and_names_the_fields() {
    bounded(30, async {
        let app = TestApp::spawn("bad", Launch::InProcess, |cfg| {
            cfg.body_limit_bytes = 64 * 1024;
        })
        .await;
        let c = &app.api;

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
        // The same with settings that parse, but out of range.
        let (status, body) = c
            .post(
                "/v1/jobs",
                &json!({"scenario": scenario, "settings": {"iterations": 0}}),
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
        for expected in ["scenario.m_dry_kg", "scenario.isp_s", "settings.iterations"] {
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
        assert_eq!(
            c.get("/v1/jobs?status=paused").await.0,
            StatusCode::UNPROCESSABLE_ENTITY
        );

        let claim = json!({"worker_id": "w", "capacity": 1, "build": build()});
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
        let app = spawn_app("ops").await;
        let c = &app.api;
        assert_eq!(c.get("/healthz").await.0, StatusCode::OK);
        assert_eq!(c.get("/readyz").await.0, StatusCode::OK);
        c.submit(settings(2)).await;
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
            ("/v1/version", "get"),
            ("/v1/openapi.json", "get"),
            ("/v1/jobs/{id}/bundle", "get"),
            ("/v1/scenarios", "post"),
            ("/v1/keys", "post"),
            ("/v1/keys", "get"),
            ("/v1/keys/{id}", "delete"),
            ("/v1/jobs/{id}/points/{pid}/profile", "get"),
            ("/v1/jobs/{id}/events", "get"),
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
            26
        );
        let events = &paths["/v1/jobs/{id}/events"]["get"]["responses"]["200"]["content"]
            ["text/event-stream"];
        assert_eq!(
            events["x-event-data"],
            json!([
                {"$ref": "#/components/schemas/Job"},
                {"$ref": "#/components/schemas/HullEvent"}
            ]),
            "the events' data are documented"
        );
        for schema in ["HullEvent", "FlightProfile", "ProfileChannel"] {
            assert!(
                doc["components"]["schemas"][schema].is_object(),
                "{schema} missing"
            );
        }
        // The fields the old hand-written document missed, and the
        // required ones.
        let schemas = &doc["components"]["schemas"];
        for (schema, field) in [
            ("Job", "links"),
            ("Hull", "job_id"),
            ("Hull", "estimate_note"),
            ("VolumeHistory", "job_id"),
        ] {
            assert!(
                schemas[schema]["properties"][field].is_object(),
                "{schema}.{field} undeclared"
            );
            assert!(
                schemas[schema]["required"]
                    .as_array()
                    .is_some_and(|r| r.contains(&json!(field))),
                "{schema}.{field} not required"
            );
        }
        let own = &paths["/v1/openapi.json"]["get"]["responses"]["200"]["content"]
            ["application/json"]["schema"];
        assert_eq!(own["type"], "object", "{own}");
    })
    .await;
}

#[tokio::test]
async fn release_returns_a_lease_without_using_an_attempt() {
    bounded(30, async {
        let app = spawn_app("release").await;
        let c = &app.api;
        c.submit(settings(2)).await;
        let t = c.claim("w1", 1).await.remove(0);
        assert!(c.release(&t).await.ok().released);
        let again = c.claim("w2", 1).await.remove(0);
        assert_eq!(again.task_id, t.task_id);
        assert_eq!(again.attempt, 1, "a released lease costs no attempt");
        let reply = c.release(&t).await;
        assert_eq!(reply.status, StatusCode::CONFLICT);
        assert_eq!(reply.error().reason, Some(ConflictReason::StaleAttempt));
    })
    .await;
}

/// SIGKILL the server process while results stream in, restart it on the
/// same database, and check that every acknowledged point survived, none is
/// duplicated, and the job completes.
#[tokio::test]
async fn server_sigkill_mid_job_loses_and_duplicates_nothing() {
    bounded(120, async {
        let mut app = TestApp::spawn("sigkill", Launch::Process, |cfg| {
            cfg.lease_seconds = 2;
            cfg.sweep_interval_ms = 200;
        })
        .await;
        let target = 40;
        let c = app.api.clone();
        let id = c.submit(random(target, 11)).await;
        let t = c.claim("w1", 1).await.remove(0);
        c.result(&t, &accepted([0.0, 0.0, 0.0])).await.ok();

        // Four client "workers" post accepted points until the server dies;
        // they stop at the first failed request.
        let acknowledged = std::sync::Arc::new(std::sync::Mutex::new(Vec::<(i64, u64)>::new()));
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
                        .json(&ignition_shared::protocol::ClaimRequest {
                            worker_id: format!("w{w}"),
                            capacity: 1,
                            threads: Some(1),
                            wait_ms: 0,
                            build: Some(ignition_shared::protocol::BuildInfo::library()),
                        })
                        .send()
                        .await;
                    let Ok(claim) = claim else { return };
                    let Ok(body) = claim.json::<ClaimResponse>().await else {
                        return;
                    };
                    for task in body.tasks {
                        k += 1.0;
                        let p = [w as f64 + 1.0, k, (k * 0.37 + w as f64).sin()];
                        let sent = c
                            .http
                            .post(format!("{}/v1/tasks/{}/result", c.url, task.task_id))
                            .bearer_auth(TOKEN)
                            .json(&ignition_shared::protocol::ResultRequest {
                                attempt_token: task.attempt_token.clone(),
                                result: accepted_for(&task, p),
                                build: Some(ignition_shared::protocol::BuildInfo::library()),
                            })
                            .send()
                            .await;
                        let Ok(response) = sent else { return };
                        let Ok(ack) = response
                            .json::<ignition_shared::protocol::ResultResponse>()
                            .await
                        else {
                            return;
                        };
                        if ack.applied {
                            acknowledged
                                .lock()
                                .unwrap()
                                .push((task.task_id, ack.point_id.unwrap()));
                        }
                    }
                }
            }));
        }
        let start = std::time::Instant::now();
        while acknowledged.lock().unwrap().len() < 12 {
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "results are not coming in"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        app.kill_server();
        for w in workers {
            w.await.unwrap();
        }
        let acknowledged = acknowledged.lock().unwrap().clone();

        app.restart_server().await;
        let c = &app.api;
        let job = c.job(&id).await;
        assert_eq!(job.status, JobStatus::Running);
        let stored = c.point_ids(&id).await;
        // Every acknowledged point is there, under the pid it was given.
        for ack in &acknowledged {
            assert!(stored.contains(ack), "acknowledged point {ack:?} lost");
        }
        // At most the results in flight at the kill were committed unacknowledged.
        assert!(stored.len() <= acknowledged.len() + 4 + 1);
        assert_eq!(job.progress.accepted, stored.len() as u64);

        // Finish the job: leases of the dead server expire and come back.
        loop {
            let job = c.job(&id).await;
            if job.status == JobStatus::Done {
                break;
            }
            for task in c.claim_wait("w9", 4, 1000).await {
                c.result(&task, &rejected(Outcome::DefectTooLarge))
                    .await
                    .ok();
            }
        }
        let job = c.job(&id).await;
        assert_eq!(job.progress.done, target);
        let items = c.point_ids(&id).await;
        let pids: Vec<u64> = items.iter().map(|p| p.1).collect();
        assert_eq!(
            pids,
            (0..items.len() as u64).collect::<Vec<_>>(),
            "pids are 0..n without gaps"
        );
        let mut tasks: Vec<i64> = items.iter().map(|p| p.0).collect();
        tasks.sort();
        tasks.dedup();
        assert_eq!(tasks.len(), items.len(), "no task yielded two points");
        assert_eq!(job.progress.accepted, items.len() as u64);
        let history: VolumeHistory = c
            .get_as(&format!("/v1/jobs/{id}/volume-history"))
            .await
            .ok();
        assert_eq!(history.items.len(), items.len());
    })
    .await;
}

/// A claim or a result from a worker whose build differs in its work
/// protocol or results model (or that sends none) is refused with 409
/// `incompatible_worker`, naming what differs and what to upgrade; nothing
/// it sent is recorded, and a worker of the server's build then gets the
/// same task. `GET /v1/version` answers the server's build.
#[tokio::test]
async fn an_incompatible_worker_is_refused_and_nothing_it_sent_is_recorded() {
    use ignition_shared::protocol::{
        BuildInfo, ClaimRequest, ResultRequest, ResultResponse, RESULTS_MODEL, WORK_PROTOCOL,
    };
    bounded(60, async {
        let app = spawn_app("incompatible").await;
        let version: BuildInfo = app.api.get_as("/v1/version").await.ok();
        assert_eq!(version, BuildInfo::library());
        assert_eq!(
            (version.work_protocol, version.results_model),
            (WORK_PROTOCOL, RESULTS_MODEL)
        );
        let id = app.api.submit(settings(3)).await;
        let mut other = BuildInfo::library();
        other.results_model += 1;
        for (build, says) in [
            (Some(other.clone()), "results model"),
            (None, "sent no build"),
        ] {
            let claim = ClaimRequest {
                worker_id: "old-worker".into(),
                capacity: 4,
                threads: None,
                wait_ms: 0,
                build,
            };
            let reply = app
                .api
                .post_as::<ClaimResponse>("/v1/tasks/claim", &claim, Some(TOKEN))
                .await;
            assert_eq!(reply.status, StatusCode::CONFLICT);
            let e = reply.error();
            assert_eq!(e.reason, Some(ConflictReason::IncompatibleWorker));
            assert!(e.message.contains(says), "{}", e.message);
            assert!(e.message.contains("upgrade"), "{}", e.message);
        }
        let job = app.api.job(&id).await;
        assert_eq!(job.status, JobStatus::Queued, "{job:?}");
        assert_eq!((job.progress.in_flight, job.progress.done), (0, 0));

        // A compatible claim gets the initial task; the result of another
        // build is refused and leaves the job as it was.
        let tasks = app.api.claim("new-worker", 1).await;
        assert_eq!(tasks.len(), 1);
        let foreign = ResultRequest {
            attempt_token: tasks[0].attempt_token.clone(),
            result: accepted([0.0; 3]),
            build: Some(other),
        };
        let path = format!("/v1/tasks/{}/result", tasks[0].task_id);
        let reply = app
            .api
            .post_as::<ResultResponse>(&path, &foreign, Some(TOKEN))
            .await;
        assert_eq!(reply.status, StatusCode::CONFLICT);
        assert_eq!(
            reply.error().reason,
            Some(ConflictReason::IncompatibleWorker)
        );
        let job = app.api.job(&id).await;
        assert_eq!((job.progress.done, job.progress.accepted), (0, 0));
        let page: PointPage = app.api.get_as(&format!("/v1/jobs/{id}/points")).await.ok();
        assert_eq!(page.total, 0);
        // The lease still holds: the right build's result is applied.
        let ack = app.api.result(&tasks[0], &accepted([0.0; 3])).await.ok();
        assert!(ack.applied);
        assert_eq!(app.api.job(&id).await.progress.accepted, 1);
    })
    .await;
}

/// A worker refused for its build stops claiming at once and exits with
/// the server's reason, instead of failing task by task.
#[tokio::test]
async fn a_worker_of_another_build_stops_with_the_reason() {
    use ignition_shared::protocol::BuildInfo;
    bounded(60, async {
        let app = TestApp::spawn("refused-worker", Launch::InProcess, |cfg| {
            cfg.build.work_protocol += 1;
        })
        .await;
        let id = app.api.submit(settings(3)).await;
        let mut config = app.worker_config("old-build");
        config.build = BuildInfo::library().with_commit(Some("0ld"));
        let started = std::time::Instant::now();
        let exit = ignition_worker::run(
            config,
            std::sync::Arc::new(ignition_worker::SolverExecutor::new()),
            std::future::pending(),
        )
        .await;
        let e = exit.expect_err("a refused worker exits with an error");
        let text = e.to_string();
        assert!(text.contains("refused this worker"), "{text}");
        assert!(text.contains("work protocol"), "{text}");
        assert!(text.contains("commit 0ld"), "{text}");
        assert!(started.elapsed() < Duration::from_secs(10));
        let job = app.api.job(&id).await;
        assert_eq!((job.progress.in_flight, job.progress.done), (0, 0));
    })
    .await;
}
