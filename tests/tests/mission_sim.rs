//! The paper's experiment as a test, in lockstep (simulated time): in the default arena the
//! mission flies both gates through their openings (simulator ground truth) and touches
//! nothing; with IBVS alone (no avoidance) the same seed ends in a collision or a lost tag.
//! And the same seed twice gives byte-identical telemetry.

use std::path::PathBuf;

use tests::run;

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("ibvs-mission-{}-{name}", std::process::id()))
}

fn lockstep(name: &str, extra: &[&str]) -> serde_json::Value {
    let dir = tmp(name);
    let json = dir.with_extension("json");
    let mut args = vec!["sim", "--lockstep", "--headless", "--seed", "1", "--run-dir", dir.to_str().expect("utf8")];
    args.extend(["--summary-json", json.to_str().expect("utf8")]);
    args.extend(extra);
    let (code, out, err) = run("air", "air", &args);
    assert_eq!(code, 0, "{out}\n{err}");
    serde_json::from_str(&std::fs::read_to_string(&json).expect("summary written")).expect("summary JSON")
}

#[test]
fn the_papers_mission_passes_both_gates_and_ibvs_alone_does_not() {
    let s = lockstep("avoid", &[]);
    eprintln!("with avoidance: {s}");
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["gates_passed"], 2, "{s}");
    assert_eq!(s["collisions"].as_array().map(Vec::len), Some(0), "{s}");
    assert!(s["min_obstacle_clearance_m"].as_f64().expect("clearance") > 0.0);
    let through: Vec<bool> =
        s["gate_crossings"].as_array().expect("crossings").iter().map(|c| c["through_opening"] == true).collect();
    assert_eq!(through, vec![true, true], "each gate crossed once, through its opening: {s}");
    let events = std::fs::read_to_string(tmp("avoid").join("events.log")).expect("events");
    assert!(events.contains("avoidance LOCKED") && events.contains("avoidance UNLOCKED"), "the cylinders were avoided");

    let n = lockstep("no-avoid", &["--no-avoidance"]);
    eprintln!("IBVS alone: {n}");
    let outcome = n["outcome"].as_str().expect("outcome");
    assert!(outcome == "collision" || outcome == "lost target", "{n}");
    assert!(n["gates_passed"].as_u64().expect("gates") < 2, "{n}");
}

#[test]
fn the_same_seed_gives_identical_telemetry() {
    let a = lockstep("det-a", &["--max-time-s", "26"]);
    let b = lockstep("det-b", &["--max-time-s", "26"]);
    assert_eq!(a["frames"], b["frames"]);
    let ta = std::fs::read(tmp("det-a").join("telemetry.csv")).expect("telemetry a");
    let tb = std::fs::read(tmp("det-b").join("telemetry.csv")).expect("telemetry b");
    assert!(ta.len() > 10_000, "a real log");
    assert!(ta == tb, "telemetry differs between two runs of seed 1");
    let ea = std::fs::read(tmp("det-a").join("events.log")).expect("events a");
    let eb = std::fs::read(tmp("det-b").join("events.log")).expect("events b");
    assert_eq!(ea, eb);
    // And a different seed flies a different trajectory.
    let dir = tmp("det-c");
    let (code, _, err) = run(
        "air",
        "air",
        &[
            "sim",
            "--lockstep",
            "--headless",
            "--seed",
            "2",
            "--max-time-s",
            "26",
            "--run-dir",
            dir.to_str().expect("utf8"),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read(dir.join("telemetry.csv")).expect("telemetry c") != ta);
}
