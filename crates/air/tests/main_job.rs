//! The main job as the README runs it: `air sim` in real time, the simulated PX4 on
//! loopback over UDP, the default arena end to end.

use std::process::Command;

use tests::{TempDir, free_udp_port};

#[test]
fn air_sim_flies_the_default_arena_in_real_time() {
    let tmp = TempDir::new("main-job");
    let dir = tmp.join("run");
    let json = tmp.join("summary.json");
    // As the README runs it (ground link open), but with its key in a folder of its own.
    let output = Command::new(env!("CARGO_BIN_EXE_air"))
        .args(["sim", "--headless", "--max-time-s", "150"])
        // A port of its own, so that another `air sim` on this machine cannot take it.
        .args(["--ground", &format!("127.0.0.1:{}", free_udp_port())])
        .arg("--run-dir")
        .arg(&dir)
        .arg("--summary-json")
        .arg(&json)
        .env("XDG_CONFIG_HOME", tmp.join("config"))
        .output()
        .expect("air sim");
    let (out, err) = (String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "{out}\n{err}");
    assert!(out.contains("run folder:"), "{out}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("summary")).expect("json");
    assert_eq!(s["mode"], "real-time");
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["gates_passed"], 2, "{s}");
    assert_eq!(s["collisions"].as_array().map(Vec::len), Some(0), "{s}");
    assert!(s["latency_ms_p50"].as_f64().expect("latency") > 0.0);
    for f in ["config.toml", "telemetry.csv", "events.log", "summary.json"] {
        assert!(dir.join(f).exists(), "{f} in the run folder");
    }
    assert!(tmp.join("config/ibvs-drone/ground.key").exists(), "the ground link was opened with a fresh key:\n{err}");
}
