//! Helpers shared by the workspace's integration tests (each crate's `tests/` folder uses
//! this crate as a dev-dependency): temporary folders that remove themselves, running a
//! binary, the Python with the test helpers, children killed on drop, free ports.
//!
//! Binaries are never built from here: a test runs the binary cargo built for its own
//! package (`env!("CARGO_BIN_EXE_air")` in `crates/air/tests/`, and so on).

use std::path::{Path, PathBuf};
use std::process::Command;

pub mod flight;
pub mod fuzz;

/// A folder under the system's temporary folder, unique to this process and `name`,
/// removed with everything in it when dropped (pass or fail).
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        let p = std::env::temp_dir().join(format!("ibvs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()));
        TempDir(p)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside the folder.
    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// A path inside the folder, as text (for command lines).
    pub fn arg(&self, name: &str) -> String {
        self.join(name).display().to_string()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs a binary with arguments; returns (exit code, stdout, stderr).
pub fn run(exe: &str, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(exe).args(args).output().unwrap_or_else(|e| panic!("cannot run {exe}: {e}"));
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Another binary of the workspace, beside `exe` in the same target folder (for tests
/// that need two programs, such as `air` and `gcs-tui`; `cargo test --workspace` builds
/// every binary before it runs any test).
pub fn sibling(exe: &str, name: &str) -> PathBuf {
    let p = Path::new(exe).with_file_name(name);
    assert!(p.exists(), "{} is not built: run `cargo build --release -p {name}` (or test the workspace)", p.display());
    p
}

/// The repository's root folder: the nearest folder with a `Cargo.lock` above the running
/// test's package (cargo sets `CARGO_MANIFEST_DIR` when it runs a test). This crate's own
/// compile-time folder is the fallback only: a build cache shared by two checkouts can keep
/// this crate built from the other one, with the other's path inside it.
pub fn root() -> PathBuf {
    let run_time = std::env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from);
    run_time
        .and_then(|dir| dir.ancestors().find(|d| d.join("Cargo.lock").is_file()).map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/..")))
}

/// The Python with the test helpers (pymavlink, onnx): `IBVS_PYTHON`, else the venv that
/// `scripts/setup.sh` makes in `.local/venv`.
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("IBVS_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = root().join(".local/venv/bin/python");
    assert!(venv.exists(), "no Python venv at {}: run scripts/setup.sh first", venv.display());
    venv
}

/// `air run` flying the simulated camera of the default mission against a simulated PX4
/// at `mavlink` (any `--mavlink` address), started by itself, without the ground link,
/// writing its run folder to `run_dir`; the caller adds flags and spawns it.
pub fn air_run_sim_camera(air: &str, mavlink: &str, run_dir: &str) -> Command {
    let mut c = Command::new(air);
    let config = root().join("config/mission.example.toml");
    c.args(["run", "--config"]).arg(config);
    c.args(["--camera", "sim", "--start", "--no-ground", "--mavlink", mavlink, "--run-dir", run_dir]);
    c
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

/// Writes the small ONNX models of tests/py/make_models.py (a tiny depth network and
/// models of the wrong shapes) into `dir`.
pub fn make_models(dir: &Path) {
    let status = Command::new(python()).arg(root().join("tests/py/make_models.py")).arg(dir).status().expect("python");
    assert!(status.success(), "tests/py/make_models.py failed");
}
