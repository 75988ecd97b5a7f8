//! Records the source commit this binary is built from, for `ignition
//! --version` and for the build that servers and workers tell each other.
//! `IGNITION_COMMIT` in the environment wins (a container build has no
//! `.git`); else `git rev-parse`; else "unknown". Uncommitted changes are
//! not marked.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!text.is_empty()).then_some(text)
}

fn main() {
    println!("cargo:rerun-if-env-changed=IGNITION_COMMIT");
    println!("cargo:rerun-if-changed=build.rs");
    let commit = std::env::var("IGNITION_COMMIT")
        .ok()
        .filter(|c| !c.is_empty())
        .or_else(|| {
            let commit = git(&["rev-parse", "--short=12", "HEAD"])?;
            // Built again when HEAD moves: on a checkout (HEAD) and on a
            // commit (the branch's ref, loose or packed). Only existing
            // files: a missing one would rebuild every time.
            let mut watched = vec!["HEAD".to_string(), "packed-refs".to_string()];
            if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
                watched.push(branch);
            }
            for name in watched {
                if let Some(path) = git(&["rev-parse", "--git-path", &name]) {
                    if std::path::Path::new(&path).exists() {
                        println!("cargo:rerun-if-changed={path}");
                    }
                }
            }
            Some(commit)
        })
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=IGNITION_COMMIT={commit}");
}
