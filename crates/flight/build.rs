//! Names the build for every summary and results line: the commit it was built from (with
//! `-dirty` when tracked files differed from it), the profile and the target CPU, so that a
//! batch flown by mixed binaries can be told apart. Outside a git checkout the commit is
//! "unknown".

use std::path::PathBuf;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let profile = std::env::var("PROFILE").unwrap_or_default();
    let opt = std::env::var("OPT_LEVEL").unwrap_or_default();
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    // `-C target-cpu=...` from .cargo/config.toml or the environment (scripts/env.sh).
    let flags = std::env::var("CARGO_ENCODED_RUSTFLAGS").unwrap_or_default();
    let mut cpu = "baseline".to_string();
    let parts: Vec<&str> = flags.split('\u{1f}').collect();
    for (k, f) in parts.iter().enumerate() {
        let value = f.strip_prefix("target-cpu=").or_else(|| f.strip_prefix("-Ctarget-cpu="));
        let value = value
            .or_else(|| (*f == "-C").then(|| parts.get(k + 1).and_then(|n| n.strip_prefix("target-cpu="))).flatten());
        if let Some(v) = value {
            cpu = v.to_string();
        }
    }
    let dirty = if dirty { "-dirty" } else { "" };
    println!("cargo:rustc-env=FLIGHT_BUILD=commit {commit}{dirty}, {profile} (opt-level {opt}), {arch} {cpu}");
    println!("cargo:rerun-if-env-changed=CARGO_ENCODED_RUSTFLAGS");
    // A new commit or a change to what is staged names the build anew (only files that
    // exist: cargo reruns a script whose watched file is missing on every build).
    let dir = git(&["rev-parse", "--absolute-git-dir"]).map(PathBuf::from);
    let common = git(&["rev-parse", "--git-common-dir"]).map(PathBuf::from);
    let branch = git(&["symbolic-ref", "-q", "HEAD"]);
    let mut watched: Vec<PathBuf> = Vec::new();
    if let Some(d) = &dir {
        watched.extend([d.join("HEAD"), d.join("index")]);
    }
    if let Some(c) = &common {
        let c = if c.is_absolute() { c.clone() } else { std::env::current_dir().unwrap_or_default().join(c) };
        watched.push(c.join("packed-refs"));
        if let Some(b) = &branch {
            watched.push(c.join(b));
        }
    }
    // And an edit to a tracked file without a commit makes the build `-dirty`: the
    // workspace's sources and settings are watched too (a folder counts as changed when
    // any file under it does). Without them, a binary built from an edited tree named
    // itself after its commit, clean, as long as the git index had not moved.
    if let Some(root) = git(&["rev-parse", "--show-toplevel"]).map(PathBuf::from) {
        watched.extend(["crates", "config", "Cargo.toml", "Cargo.lock"].map(|p| root.join(p)));
    }
    for f in watched.into_iter().filter(|f| f.exists()) {
        println!("cargo:rerun-if-changed={}", f.display());
    }
}
