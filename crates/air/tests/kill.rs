//! Nothing lost on a crash: `kill -9` of `air sim` (real time) in flight leaves a run folder
//! whose telemetry.csv and events.log parse and reach to within 1 s of the kill; a restart
//! never overwrites it (the same --run-dir is refused, no --run-dir makes a new folder).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tests::{Killed, TempDir, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");

/// The last row's `time_s` of a telemetry file, and whether every line has the header's
/// number of fields.
fn last_row(csv: &str) -> (Option<f64>, bool) {
    let mut lines = csv.lines();
    let Some(header) = lines.next() else { return (None, true) };
    let fields = header.split(',').count();
    let (mut last, mut whole) = (None, true);
    for l in lines {
        whole &= l.split(',').count() == fields;
        last = l.split(',').next().and_then(|t| t.parse().ok()).or(last);
    }
    (last, whole)
}

#[test]
fn kill_9_in_flight_leaves_parseable_files_that_reach_the_kill_and_a_restart_never_overwrites() {
    let dir = TempDir::new("kill");
    let run_dir = dir.join("run");
    let child = Command::new(AIR)
        .args(["sim", "--headless", "--no-ground", "--seed", "2", "--max-time-s", "120", "--run-dir"])
        .arg(&run_dir)
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("air sim");
    let mut child = Killed(child);
    // Follow the file: the run's clock is wall time minus an offset, estimated as the
    // smallest (wall - newest row time) seen, which a poll right after a flush gives.
    let csv = run_dir.join("telemetry.csv");
    let start = Instant::now();
    let mut offset = f64::INFINITY;
    let mut flying = false;
    while start.elapsed() < Duration::from_secs(60) {
        let text = std::fs::read_to_string(&csv).unwrap_or_default();
        let wall = start.elapsed().as_secs_f64();
        if let (Some(t), _) = last_row(&text) {
            offset = offset.min(wall - t);
            flying |= text.lines().any(|l| l.contains(",track,") || l.contains(",search,"));
        }
        if flying && wall - offset > 14.0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(flying, "the mission never got to searching or tracking");
    let killed_at = start.elapsed().as_secs_f64() - offset;
    child.0.kill().expect("kill -9"); // SIGKILL on Unix
    let _ = child.0.wait();

    let text = std::fs::read_to_string(&csv).expect("telemetry.csv");
    let (last, whole) = last_row(&text);
    assert!(whole, "a cut line in telemetry.csv:\n{}", &text[text.len().saturating_sub(600)..]);
    let last = last.expect("rows");
    assert!(killed_at - last <= 1.0, "rows end at {last:.2} s, killed at {killed_at:.2} s");
    let events = std::fs::read_to_string(run_dir.join("events.log")).expect("events.log");
    for l in events.lines() {
        let t = l.split_whitespace().next().and_then(|t| t.parse::<f64>().ok());
        assert!(t.is_some(), "an event line without its time: {l:?}");
    }
    assert!(events.contains("takeoff"), "{events}");

    // A restart into the same folder is refused and leaves it as it was.
    let run_arg = run_dir.display().to_string();
    let (code, _, err) = run(AIR, &["sim", "--lockstep", "--headless", "--run-dir", &run_arg]);
    assert_ne!(code, 0);
    assert!(err.contains("already holds a run"), "{err}");
    assert_eq!(std::fs::read_to_string(&csv).expect("still there"), text);
    // Without --run-dir, a new folder under runs/.
    let out = Command::new(AIR)
        .args(["sim", "--lockstep", "--headless", "--no-avoidance", "--max-time-s", "5"])
        .current_dir(dir.path())
        .output()
        .expect("air sim");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let runs: Vec<_> = std::fs::read_dir(dir.join("runs")).expect("runs/").collect();
    assert_eq!(runs.len(), 1, "one new folder");
    assert_eq!(std::fs::read_to_string(&csv).expect("still there"), text);
}
