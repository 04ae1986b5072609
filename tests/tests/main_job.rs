//! The main job as the README runs it: `air sim` in real time, the simulated PX4 on
//! loopback over UDP, the default arena end to end.

use tests::run;

#[test]
fn air_sim_flies_the_default_arena_in_real_time() {
    let dir = std::env::temp_dir().join(format!("ibvs-main-job-{}", std::process::id()));
    let json = dir.with_extension("json");
    let (code, out, err) = run(
        "air",
        "air",
        &[
            "sim",
            "--headless",
            "--run-dir",
            dir.to_str().expect("utf8"),
            "--summary-json",
            json.to_str().expect("utf8"),
            "--max-time-s",
            "150",
        ],
    );
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("outcome:") && out.contains("run folder:"), "{out}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("summary")).expect("json");
    assert_eq!(s["mode"], "real-time");
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["gates_passed"], 2, "{s}");
    assert_eq!(s["collisions"].as_array().map(Vec::len), Some(0), "{s}");
    assert!(s["latency_ms_p50"].as_f64().expect("latency") > 0.0);
    for f in ["config.toml", "telemetry.csv", "events.log", "summary.json"] {
        assert!(dir.join(f).exists(), "{f} in the run folder");
    }
}
