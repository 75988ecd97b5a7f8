//! Provenance and result bundles, with a worker running the real solver:
//! every accepted point carries who solved it and what its re-integration
//! measured; a job's bundle, fetched with `ignition fetch`, passes
//! `ignition verify`; a bundle with a changed certificate, a changed table
//! or a wrong checksum fails, and the failure names what changed.

use crate::support::*;
use ignition_shared::bundle::check::{check_bundle, BundleCheck, Verdict};
use ignition_shared::bundle::{sha256_hex, unpack_tar_gz, Manifest, MANIFEST_FILE};
use ignition_shared::mission::Mission;
use ignition_shared::optim::solution::trajectory_to_iterate;
use ignition_shared::protocol::{BuildInfo, CreateJob, JobStatus, PointPage, Trajectory};
use ignition_shared::reach::report::build_label;
use ignition_shared::scenario::Scenario;
use ignition_shared::verify::verify_default;
use ignition_shared::with_model;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs a job of `tasks` tasks on the bundled `scenario` with one
/// in-process worker (the real solver) until it is done.
async fn finished_job(app: &TestApp, scenario: &str, tasks: u64, worker_id: &str) -> String {
    let id = app
        .submit_scenario(
            CreateJob::bundled(scenario, Default::default()).scenario,
            tasks,
        )
        .await;
    app.run_worker_until_idle(worker_id).await;
    let job = app.api.job(&id).await;
    assert_eq!(job.status, JobStatus::Done, "{job:#?}");
    id
}

/// `ignition fetch JOB --bundle FILE` as a user runs it.
fn fetch_bundle(app: &TestApp, id: &str, file: &Path) {
    let out = Command::new(BIN)
        .args(["fetch", id, "--server", &app.url, "--bundle"])
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ignition fetch failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `ignition verify PATH`: its exit status and its table.
fn verify_cli(path: &Path) -> (bool, String) {
    let out = Command::new(BIN).arg("verify").arg(path).output().unwrap();
    (
        out.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

fn check(path: &Path) -> BundleCheck {
    check_bundle(path, &|_, _| {}).expect("the bundle reads")
}

fn failures(c: &BundleCheck) -> Vec<(String, String)> {
    c.failures()
        .iter()
        .map(|r| (r.check.to_string(), r.subject.clone()))
        .collect()
}

/// A fresh copy of the unpacked bundle in `dir`, named `name`.
fn copy_of(dir: &Path, name: &str) -> PathBuf {
    let to = dir.with_file_name(format!(
        "{}-{name}",
        dir.file_name().unwrap().to_string_lossy()
    ));
    let _ = std::fs::remove_dir_all(&to);
    copy_dir(dir, &to);
    to
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let target = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &target);
        } else {
            std::fs::copy(&p, &target).unwrap();
        }
    }
}

fn manifest(dir: &Path) -> Manifest {
    serde_json::from_slice(&std::fs::read(dir.join(MANIFEST_FILE)).unwrap()).unwrap()
}

fn write_manifest(dir: &Path, m: &Manifest) {
    std::fs::write(
        dir.join(MANIFEST_FILE),
        serde_json::to_vec_pretty(m).unwrap(),
    )
    .unwrap();
}

/// Records `rel`'s new size and digest in the manifest, as someone
/// covering their tracks would.
fn reseal(dir: &Path, rel: &str) {
    let body = std::fs::read(dir.join(rel)).unwrap();
    let mut m = manifest(dir);
    let f = m.files.iter_mut().find(|f| f.path == rel).unwrap();
    f.bytes = body.len() as u64;
    f.sha256 = sha256_hex(&body);
    write_manifest(dir, &m);
}

fn unpacked(archive: &Path) -> PathBuf {
    let dir = archive.with_extension("d");
    let _ = std::fs::remove_dir_all(&dir);
    unpack_tar_gz(archive, &dir).unwrap();
    dir
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lander_bundle_verifies_and_every_tampering_is_named() {
    let app = spawn_app("bundle-lander").await;
    let id = finished_job(&app, "lander-3dof", 12, "bundle-lander-worker").await;

    // Provenance of every point, against an independent re-integration of
    // its certificate.
    let page: PointPage = app
        .api
        .get_as(&format!("/v1/jobs/{id}/points?limit=100"))
        .await
        .ok();
    assert!(page.items.len() >= 10, "{page:#?}");
    let mission = Mission::new(&Scenario::bundled("lander-3dof").unwrap()).unwrap();
    let label = build_label(&BuildInfo::library());
    for p in &page.items {
        let v = p.provenance.as_ref().expect("a point with provenance");
        assert_eq!(v.worker_id, "bundle-lander-worker");
        assert_eq!(v.build, label);
        assert_eq!(v.attempt, 1);
        assert!(v.scp_iterations >= 1 && v.solve_s > 0.0, "{v:?}");
        let cert: Trajectory = app
            .api
            .get_as(&format!("/v1/jobs/{id}/points/{}/trajectory", p.pid))
            .await
            .ok();
        let it = trajectory_to_iterate(&cert);
        let check = with_model!(&mission.vehicle, m => {
            verify_default(m, &it, mission.acceptance.verify_rtol).unwrap().0
        });
        let miss = check.landing_miss_m;
        // The path quantity nearest its limit, as the re-integration finds
        // it, and within the acceptance's 1%.
        let worst = check.worst_path().expect("the lander reports path values");
        assert_eq!(v.worst_path.as_deref(), Some(worst.name.as_str()), "{v:?}");
        let relative = v.worst_path_relative.unwrap();
        assert!(
            (relative - worst.relative_violation).abs() <= 1e-6 && relative <= 0.01,
            "point {}: stored {relative}, re-integrated {}",
            p.pid,
            worst.relative_violation
        );
        let stored = v.landing_miss_m.unwrap();
        assert!(
            (stored - miss).abs() <= 1e-6 * (1.0 + miss),
            "point {}: stored landing miss {stored} m, re-integrated {miss} m",
            p.pid
        );
    }
    let (_, csv_type, csv) = app
        .api
        .get_text(&format!("/v1/jobs/{id}/points?format=csv"), None)
        .await;
    assert!(csv_type.starts_with("text/csv"), "{csv_type}");
    let header = csv.lines().next().unwrap();
    assert!(
        header.ends_with(
            "worker_id,build,attempt,scp_iterations,solve_s,landing_miss_m,worst_path,worst_path_relative"
        ),
        "{header}"
    );
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .contains(&format!(",bundle-lander-worker,{label},1,")),
        "{csv}"
    );

    // The bundle as fetched verifies, as an archive and unpacked.
    let archive = app.dir.join("lander.tar.gz");
    fetch_bundle(&app, &id, &archive);
    let (ok, table) = verify_cli(&archive);
    assert!(ok, "{table}");
    let dir = unpacked(&archive);
    let good = check(&dir);
    assert!(good.passed(), "{}", good.table());
    let m = manifest(&dir);
    assert_eq!(m.job.as_ref().unwrap().id, id);
    assert_eq!(m.point_builds, vec![label.clone()]);
    assert_eq!(m.counts.points, page.items.len() as u64);
    let certificates = good
        .rows
        .iter()
        .filter(|r| r.check == "certificate" && r.verdict == Verdict::Pass)
        .count() as u64;
    assert_eq!(certificates, m.counts.hull_vertices);
    assert!(certificates >= 4);

    // One certificate's controls changed, its checksum updated to match:
    // the re-integration names that point and only it.
    let victim = m
        .files
        .iter()
        .find(|f| f.path.starts_with("trajectories/"))
        .unwrap()
        .path
        .clone();
    let tampered = copy_of(&dir, "certificate");
    let mut cert: Value =
        serde_json::from_slice(&std::fs::read(tampered.join(&victim)).unwrap()).unwrap();
    for row in cert["thrust"].as_array_mut().unwrap() {
        for v in row.as_array_mut().unwrap() {
            *v = Value::from(v.as_f64().unwrap() * 0.97);
        }
    }
    std::fs::write(tampered.join(&victim), serde_json::to_vec(&cert).unwrap()).unwrap();
    reseal(&tampered, &victim);
    let c = check(&tampered);
    let failed = failures(&c);
    assert_eq!(failed.len(), 1, "{}", c.table());
    assert_eq!(failed[0].0, "certificate");
    assert!(failed[0].1.contains(&victim), "{failed:?}");
    let row = c.failures()[0].detail.clone();
    assert!(row.contains("from the pad (tolerance 20 m)"), "{row}");
    let (ok, table) = verify_cli(&tampered);
    assert!(!ok, "ignition verify exits non-zero on a failure:\n{table}");
    assert!(table.contains(&victim), "{table}");

    // The same change without the checksum: the checksum names the file.
    let unsealed = copy_of(&dir, "unsealed");
    std::fs::write(unsealed.join(&victim), serde_json::to_vec(&cert).unwrap()).unwrap();
    let failed = failures(&check(&unsealed));
    assert!(
        failed.contains(&("checksums".to_string(), victim.clone())),
        "{failed:?}"
    );

    // A wrong checksum in the manifest, the files untouched.
    let wrong = copy_of(&dir, "checksum");
    let mut m2 = manifest(&wrong);
    let f = m2
        .files
        .iter_mut()
        .find(|f| f.path == "points.csv")
        .unwrap();
    f.sha256 = sha256_hex(b"another file");
    write_manifest(&wrong, &m2);
    let c = check(&wrong);
    let failed = failures(&c);
    assert!(
        failed.contains(&("checksums".to_string(), "points.csv".to_string())),
        "{}",
        c.table()
    );
    assert!(
        c.failures().iter().all(|r| r.check == "checksums"),
        "only the checksum is wrong:\n{}",
        c.table()
    );

    // A moved vertex: hull.json and points.csv no longer agree with the
    // rebuilt hull and the certificate.
    let moved = copy_of(&dir, "vertex");
    let mut hull: Value =
        serde_json::from_slice(&std::fs::read(moved.join("hull.json")).unwrap()).unwrap();
    let x = &mut hull["vertices"][0]["point"][0];
    *x = Value::from(x.as_f64().unwrap() + 50.0);
    std::fs::write(moved.join("hull.json"), serde_json::to_vec(&hull).unwrap()).unwrap();
    reseal(&moved, "hull.json");
    let failed = failures(&check(&moved));
    assert!(failed.iter().any(|(c, _)| c == "certificate"), "{failed:?}");
    assert!(failed.iter().any(|(c, _)| c == "hull"), "{failed:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_booster_bundle_with_a_changed_table_fails_its_certificates() {
    let app = spawn_app("bundle-booster").await;
    let id = finished_job(&app, "kerbin-rtls", 5, "bundle-booster-worker").await;
    let archive = app.dir.join("booster.tar.gz");
    fetch_bundle(&app, &id, &archive);
    let dir = unpacked(&archive);
    let good = check(&dir);
    assert!(good.passed(), "{}", good.table());
    let m = manifest(&dir);
    let table = "scenario/tables/body_fit.csv";
    assert!(m.scenario.tables.iter().any(|t| t == table), "{m:#?}");
    // Provenance names the path constraint nearest its limit.
    let page: PointPage = app.api.get_as(&format!("/v1/jobs/{id}/points")).await.ok();
    for p in &page.items {
        let v = p.provenance.as_ref().unwrap();
        assert!(v.worst_path.is_some(), "{v:?}");
        assert!(v.worst_path_relative.unwrap() <= 0.05, "{v:?}");
    }

    // The drag column scaled by 1.3, the checksum updated: the tables now
    // describe another vehicle, whose re-integrated flights miss the pad.
    let changed = copy_of(&dir, "drag");
    let text = std::fs::read_to_string(changed.join(table)).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let drag = header.iter().position(|h| *h == "drag").unwrap();
    let mut out = format!("{}\n", header.join(","));
    for line in lines {
        let mut fields: Vec<String> = line.split(',').map(str::to_string).collect();
        fields[drag] = format!("{:e}", fields[drag].parse::<f64>().unwrap() * 1.3);
        out.push_str(&fields.join(","));
        out.push('\n');
    }
    std::fs::write(changed.join(table), out).unwrap();
    reseal(&changed, table);
    let c = check(&changed);
    let failed = failures(&c);
    let vertices = m.counts.hull_vertices as usize;
    assert_eq!(failed.len(), vertices, "{}", c.table());
    assert!(
        c.failures()
            .iter()
            .all(|r| r.check == "certificate" && r.detail.contains("from the pad")),
        "{}",
        c.table()
    );

    // Without the checksum update, the checksum names the table first.
    let unsealed = copy_of(&changed, "unsealed");
    let mut m2 = manifest(&unsealed);
    *m2.files.iter_mut().find(|f| f.path == table).unwrap() =
        m.files.iter().find(|f| f.path == table).unwrap().clone();
    write_manifest(&unsealed, &m2);
    let failed = failures(&check(&unsealed));
    assert!(
        failed.contains(&("checksums".to_string(), table.to_string())),
        "{failed:?}"
    );
}
