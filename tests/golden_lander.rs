//! Golden-output tests of the CLI on the bundled `lander-3dof` scenario:
//! `solve`, `reach` and `demo` are run as a user runs them, and what they
//! write (the file set, every CSV header and column, every number) is
//! compared with the files under `tests/golden/lander-3dof/`, numbers within
//! a stated tolerance. Timings, timestamps and ids are not compared.
//!
//! After an intended change of results, rewrite the golden files with
//! `IGNITION_BLESS=1 cargo test --test golden_lander` and review the diff.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// |a - b| <= REL * max(|a|, |b|) + ABS: the runs are deterministic on one
/// machine; the tolerance absorbs another machine's libm and compiler.
const REL: f64 = 1e-6;
const ABS: f64 = 1e-6;

/// Keys whose values are wall times, timestamps or ids.
const UNCOMPARED_KEYS: &[&str] = &[
    "linearize_s",
    "assemble_s",
    "solve_s",
    "wall_s",
    "elapsed_s",
    "created_at",
    "updated_at",
    "started_at",
    "finished_at",
    "at",
    "id",
    "job_id",
    "links",
    "eta_seconds",
    "scenario_hash",
    // A bundle's manifest: file sizes and digests cover the timings above,
    // and builds name their commit.
    "bytes",
    "sha256",
    "commit",
    "point_builds",
];
/// CSV columns holding wall times, and the build a point records (it names
/// the commit).
const UNCOMPARED_COLUMNS: &[&str] = &[
    "wall_s",
    "solve_s",
    "linearize_s",
    "assemble_s",
    "conic_s",
    "build",
];

fn golden_dir(case: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden/lander-3dof")
        .join(case)
}

fn scratch(case: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ignition-golden-{case}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ignition(args: &[&str], cwd: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_ignition"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the ignition binary runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "ignition {args:?} failed: {}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// Every file under `dir`, relative, sorted.
fn file_set(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= REL * a.abs().max(b.abs()) + ABS || (a.is_nan() && b.is_nan())
}

fn compare_json(path: &str, got: &Value, want: &Value, errors: &mut Vec<String>) {
    match (got, want) {
        (Value::Number(g), Value::Number(w)) => {
            let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            if !close(g, w) {
                errors.push(format!("{path}: {g:e} against golden {w:e}"));
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            if g.len() != w.len() {
                errors.push(format!(
                    "{path}: {} items against golden {}",
                    g.len(),
                    w.len()
                ));
                return;
            }
            for (k, (g, w)) in g.iter().zip(w).enumerate() {
                compare_json(&format!("{path}[{k}]"), g, w, errors);
            }
        }
        (Value::Object(g), Value::Object(w)) => {
            let keys = |m: &serde_json::Map<String, Value>| -> Vec<String> {
                m.keys()
                    .filter(|k| !UNCOMPARED_KEYS.contains(&k.as_str()))
                    .cloned()
                    .collect()
            };
            if keys(g) != keys(w) {
                errors.push(format!(
                    "{path}: keys {:?} against golden {:?}",
                    keys(g),
                    keys(w)
                ));
                return;
            }
            for k in keys(g) {
                compare_json(&format!("{path}.{k}"), &g[&k], &w[&k], errors);
            }
        }
        (g, w) if g == w => {}
        (g, w) => errors.push(format!("{path}: {g} against golden {w}")),
    }
}

fn compare_csv(name: &str, got: &str, want: &str, errors: &mut Vec<String>) {
    let (g, w): (Vec<&str>, Vec<&str>) = (got.lines().collect(), want.lines().collect());
    if g.first() != w.first() {
        errors.push(format!(
            "{name}: columns {:?} against golden {:?}",
            g.first(),
            w.first()
        ));
        return;
    }
    if g.len() != w.len() {
        errors.push(format!(
            "{name}: {} rows against golden {}",
            g.len(),
            w.len()
        ));
        return;
    }
    let header: Vec<&str> = g[0].split(',').collect();
    for (row, (gl, wl)) in g.iter().zip(&w).enumerate().skip(1) {
        let (gf, wf): (Vec<&str>, Vec<&str>) = (gl.split(',').collect(), wl.split(',').collect());
        if gf.len() != wf.len() {
            errors.push(format!("{name} row {row}: {gl:?} against golden {wl:?}"));
            continue;
        }
        for (col, (a, b)) in gf.iter().zip(&wf).enumerate() {
            let column = header.get(col).copied().unwrap_or("?");
            if UNCOMPARED_COLUMNS.contains(&column) {
                continue;
            }
            let same = match (a.parse::<f64>(), b.parse::<f64>()) {
                (Ok(x), Ok(y)) => close(x, y),
                _ => a == b,
            };
            if !same {
                errors.push(format!("{name} row {row} {column}: {a} against golden {b}"));
            }
        }
    }
}

/// Compares (or, with IGNITION_BLESS=1, rewrites) the golden copy of the
/// files of `out` that the case keeps: every CSV and JSON file. PNGs are
/// checked to be PNGs; the file set is compared as a list.
fn check_against_golden(case: &str, out: &Path) {
    let golden = golden_dir(case);
    let files = file_set(out);
    let kept: Vec<&String> = files
        .iter()
        .filter(|f| f.ends_with(".csv") || f.ends_with(".json") || f.ends_with(".obj"))
        .collect();
    for f in files.iter().filter(|f| f.ends_with(".png")) {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert!(
            bytes.len() > 1000 && bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{case}: {f} is not a PNG figure"
        );
    }
    if std::env::var_os("IGNITION_BLESS").is_some() {
        let _ = std::fs::remove_dir_all(&golden);
        for f in &kept {
            let dst = golden.join(f);
            std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
            std::fs::copy(out.join(f), dst).unwrap();
        }
        std::fs::write(golden.join("files.txt"), files.join("\n") + "\n").unwrap();
        return;
    }
    let want_files = std::fs::read_to_string(golden.join("files.txt"))
        .unwrap_or_else(|e| panic!("{case}: golden file list missing ({e}); bless first"));
    let want_files: Vec<&str> = want_files.lines().collect();
    assert_eq!(
        files, want_files,
        "{case}: the file set differs from the golden one"
    );
    let mut errors = Vec::new();
    for f in kept {
        let got = std::fs::read_to_string(out.join(f)).unwrap();
        let want = std::fs::read_to_string(golden.join(f)).unwrap();
        if f.ends_with(".csv") {
            compare_csv(f, &got, &want, &mut errors);
        } else if f.ends_with(".json") {
            let (g, w): (Value, Value) = (
                serde_json::from_str(&got).unwrap(),
                serde_json::from_str(&want).unwrap(),
            );
            compare_json(f, &g, &w, &mut errors);
        } else {
            compare_obj(f, &got, &want, &mut errors);
        }
    }
    assert!(
        errors.is_empty(),
        "{case}: {} differences from the golden output (first 20):\n{}",
        errors.len(),
        errors
            .iter()
            .take(20)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

fn compare_obj(name: &str, got: &str, want: &str, errors: &mut Vec<String>) {
    let rows = |s: &str| -> Vec<Vec<String>> {
        s.lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| l.split_whitespace().map(str::to_string).collect())
            .collect()
    };
    let (g, w) = (rows(got), rows(want));
    if g.len() != w.len() {
        errors.push(format!(
            "{name}: {} lines against golden {}",
            g.len(),
            w.len()
        ));
        return;
    }
    for (k, (a, b)) in g.iter().zip(&w).enumerate() {
        let same = a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| match (x.parse::<f64>(), y.parse::<f64>()) {
                    (Ok(x), Ok(y)) => close(x, y),
                    _ => x == y,
                });
        if !same {
            errors.push(format!("{name} line {k}: {a:?} against golden {b:?}"));
        }
    }
}

/// The lander's min-fuel solve: converged, verified with nothing flagged
/// (the report marks a constraint only beyond the stated tolerance), and the
/// trajectory file equal to the golden one.
#[test]
fn solve_lander_min_fuel_matches_the_golden_output() {
    let dir = scratch("solve");
    let stdout = ignition(
        &[
            "solve",
            "--scenario",
            "lander-3dof",
            "--objective",
            "min-fuel",
            "--out",
            "out/min-fuel.json",
            "--plot",
            "out/min-fuel.png",
        ],
        &dir,
    );
    assert!(stdout.contains("status: Converged"), "{stdout}");
    assert!(
        !stdout.lines().any(|l| l.trim_end().ends_with("VIOLATED")),
        "a converged solve flags a constraint:\n{stdout}"
    );
    assert!(
        stdout.contains("every constraint holds within the tolerance"),
        "{stdout}"
    );
    check_against_golden("solve", &dir.join("out"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Arguments of a one-thread facet-sampler run of `command` (`reach` counts
/// expansions, `demo` tasks with the initial solve, so 11 and 12 are the
/// same job).
fn expansion_args<'a>(command: &'a str, iterations: &'a str) -> Vec<&'a str> {
    vec![
        command,
        "--scenario",
        "lander-3dof",
        "--iterations",
        iterations,
        "--sampler",
        "facet",
        "--threads",
        "1",
        "--seed",
        "1",
        "--out",
        "out",
    ]
}

/// `reach` on one thread: the report's file set and columns, and every
/// point, volume and certificate equal to the golden run; the directory is
/// a bundle that `ignition verify` accepts.
#[test]
fn reach_lander_matches_the_golden_output() {
    let dir = scratch("reach");
    // One task planned at a time, as the demo's one-worker service plans.
    let mut args = expansion_args("reach", "11");
    args.extend(["--lookahead", "1"]);
    ignition(&args, &dir);
    check_against_golden("reach", &dir.join("out"));
    check_task_times(&dir.join("out/tasks.csv"));
    let verified = ignition(&["verify", "out"], &dir);
    assert!(verified.contains("every check passed"), "{verified}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The time columns golden runs do not compare: every task's SCP steps
/// took time, and together no more than the task.
fn check_task_times(tasks: &Path) {
    let text = std::fs::read_to_string(tasks).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let [iterations, wall, linearize, assemble, conic] = [
        "scp_iterations",
        "wall_s",
        "linearize_s",
        "assemble_s",
        "conic_s",
    ]
    .map(column);
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let value = |k: usize| f[k].parse::<f64>().unwrap();
        let steps = [linearize, assemble, conic].map(value);
        if value(iterations) > 0.0 {
            assert!(
                steps.iter().all(|&s| s > 0.0),
                "a step took no time: {line}"
            );
        }
        // `wall_s` is rounded to 0.1 ms, the steps to 1 us.
        assert!(
            steps.iter().sum::<f64>() <= value(wall) + 1e-4,
            "the steps take longer than the task: {line}"
        );
    }
}

/// `demo` through the real service with one worker thread: the same report
/// file set and columns as `reach` (its own `job.json` added, `tasks.csv`
/// absent since a client does not see each task), values equal to the
/// golden run.
#[test]
fn demo_lander_matches_the_golden_output() {
    let dir = scratch("demo");
    let mut args = expansion_args("demo", "12");
    args.extend(["--data", "data", "--exit-when-done"]);
    ignition(&args, &dir);
    check_against_golden("demo", &dir.join("out"));
    let verified = ignition(&["verify", "out"], &dir);
    assert!(verified.contains("every check passed"), "{verified}");
    // One report, one set of columns: demo's CSVs have reach's headers.
    for f in ["points.csv", "volume_history.csv"] {
        let header = |case: &str| {
            std::fs::read_to_string(golden_dir(case).join(f))
                .unwrap()
                .lines()
                .next()
                .unwrap()
                .to_string()
        };
        assert_eq!(header("demo"), header("reach"), "{f} columns");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
