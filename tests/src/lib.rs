//! Helpers for the whole-system tests in `tests/tests/`.
//!
//! The binaries under test belong to other packages, so cargo does not hand their paths to
//! this crate; [`bin`] builds the one asked for (in the profile the tests run in, a no-op
//! when it is up to date) and returns its path.

use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;

static BUILD: Mutex<()> = Mutex::new(());

/// Path of workspace binary `name` from package `package`, built if needed.
pub fn bin(package: &str, name: &str) -> PathBuf {
    let _guard = BUILD.lock().unwrap_or_else(|e| e.into_inner());
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>
    let profile_dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>").to_path_buf();
    let release = profile_dir.file_name().is_some_and(|n| n == "release");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--quiet", "-p", package, "--bin", name]);
    if release {
        cmd.arg("--release");
    }
    if let Some(target) = profile_dir.parent() {
        cmd.env("CARGO_TARGET_DIR", target);
    }
    let status = cmd.status().expect("running cargo build");
    assert!(status.success(), "cargo build -p {package} --bin {name} failed");
    profile_dir.join(name)
}

/// Runs a binary with arguments; returns (exit code, stdout, stderr).
pub fn run(package: &str, name: &str, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(bin(package, name)).args(args).output().expect("spawn");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The Python with the test helpers (pymavlink, onnx): `IBVS_PYTHON`, else the venv that
/// `scripts/setup.sh` makes in `.local/venv`.
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("IBVS_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.local/venv/bin/python"));
    assert!(venv.exists(), "no Python venv at {}: run scripts/setup.sh first", venv.display());
    venv
}

/// A child process killed (and reaped) when the test is done with it, pass or fail.
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A UDP port on loopback that was free a moment ago.
pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map(|a| a.port()).expect("a free port")
}
