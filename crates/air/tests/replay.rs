//! `air replay`: a flight recorded with `--record-frames`, fed back through detection,
//! avoidance and the mission. With the flight's own config every decision comes out as it
//! was flown (in lockstep and in real time, where the depth results arrive when the
//! threads deliver them); with avoidance's threshold changed, the frames whose decision
//! changed are reported. The depth maps on the tape are read by numpy itself.
//! (The real-time flight also shows that its telemetry carries the simulator's truth.)

use std::path::Path;
use std::process::Command;

use tests::flight::Flight;

const AIR: &str = env!("CARGO_BIN_EXE_air");

/// `air replay <args>`: exit code and stdout + stderr.
fn replay(args: &[&str]) -> (i32, String) {
    let out = Command::new(AIR).arg("replay").args(args).output().expect("run air replay");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code().unwrap_or(-1), text)
}

fn run_dir(flight: &Flight) -> String {
    flight.dir.join("run").display().to_string()
}

/// The run's config with avoidance's raw depth threshold set to `raw`.
fn with_threshold(flight: &Flight, raw: f64) -> std::path::PathBuf {
    let own = flight.file("config.toml");
    let (head, tail) = own.split_once("[avoidance.mask.threshold]\nraw = ").expect("threshold in config.toml");
    let rest = tail.split_once('\n').map_or("", |(_, r)| r);
    let path = flight.dir.join(&format!("threshold-{raw}.toml"));
    std::fs::write(&path, format!("{head}[avoidance.mask.threshold]\nraw = {raw:.1}\n{rest}")).expect("write config");
    path
}

/// Frame numbers of the changed frames that `air replay` printed.
fn changed_frames(text: &str) -> Vec<u64> {
    text.lines().filter_map(|l| l.strip_prefix("frame ")?.split_whitespace().next()?.parse().ok()).collect()
}

/// The recorded depth side of each frame line that decided with a depth map.
fn recorded_sides(run: &str) -> std::collections::BTreeMap<u64, String> {
    let tape = std::fs::read_to_string(Path::new(run).join("replay/tape.jsonl")).expect("tape");
    tape.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| {
            let f = v.get("frame")?;
            f.get("depth_frame")?.as_u64()?;
            Some((f["frame"].as_u64()?, f["decision"]["side"].as_str()?.to_string()))
        })
        .collect()
}

#[test]
fn a_lockstep_flight_replays_without_differences_and_a_changed_threshold_shows() {
    let flight = Flight::fly(AIR, "replay", &["--record-frames", "--no-record"]);
    assert_eq!(flight.summary["outcome"], "completed", "{}", flight.summary);
    let run = run_dir(&flight);
    assert!(flight.file("events.log").contains("replay tape:"), "the tape's size is noted");

    let (code, text) = replay(&[&run, "--fail-on-difference"]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("no decision differs"), "{text}");
    assert!(changed_frames(&text).is_empty(), "{text}");
    assert!(text.contains(" 0 images missing"), "{text}");
    assert!(!text.contains("warning"), "a whole tape, nothing lost: {text}");

    // A lower threshold puts more of every map in the mask: the avoidance decisions change.
    let config = with_threshold(&flight, 300.0);
    let (code, text) = replay(&[&run, "--config", &config.display().to_string(), "--max-lines", "100000"]);
    assert_eq!(code, 0, "differences alone do not fail without --fail-on-difference:\n{text}");
    let changed = changed_frames(&text);
    assert!(!changed.is_empty(), "{text}");
    assert!(text.contains("decisions differ, the first at frame"), "{text}");
    // The first change is a depth decision: the frame decided with a depth map, and its
    // side is what changed (later frames may differ in everything, the flight having
    // diverged).
    let sides = recorded_sides(&run);
    let first = changed[0];
    assert!(sides.contains_key(&first), "frame {first} decided with no depth map:\n{text}");
    let block: Vec<&str> = text.lines().skip_while(|l| !l.starts_with(&format!("frame {first} "))).take(3).collect();
    assert!(block.len() == 3 && block[1] != block[2].replace("replayed:", "recorded:"), "{block:?}");
    let (code, _) = replay(&[&run, "--config", &config.display().to_string(), "--fail-on-difference"]);
    assert_eq!(code, 1, "--fail-on-difference fails on a difference");

    // The depth maps are numpy arrays of the network's size.
    let npy = std::fs::read_dir(Path::new(&run).join("replay/depth"))
        .expect("depth folder")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "npy"))
        .expect("a depth map");
    let out = Command::new(tests::python())
        .args([
            "-c",
            "import sys, numpy as np; a = np.load(sys.argv[1]); print(a.dtype, a.shape, bool(np.isfinite(a).all()))",
        ])
        .arg(&npy)
        .output()
        .expect("python");
    let said = String::from_utf8_lossy(&out.stdout);
    assert_eq!(said.trim(), "float32 (256, 256) True", "{said}{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_real_time_flight_replays_without_differences() {
    let flight = Flight::fly_in(AIR, "replay-rt", false, &["--record-frames", "--no-record"]);
    assert_eq!(flight.summary["outcome"], "completed", "{}", flight.summary);
    let (code, text) = replay(&[&run_dir(&flight), "--fail-on-difference"]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("no decision differs"), "{text}");
    let frames: u64 = text
        .lines()
        .find_map(|l| l.split_once(" frames replayed")?.0.trim().parse().ok())
        .unwrap_or_else(|| panic!("no count in {text}"));
    assert!(frames > 500, "{text}");
    // The real-time simulation's rows carry the truth too (the recording's true trajectory
    // and the CSV's true velocity come from them).
    for column in ["truth_x_m", "truth_vel_n_m_s", "truth_yaw_rate_rad_s"] {
        let filled = flight.column(column).iter().filter(|v| !v.is_empty()).count();
        assert!(filled > 500, "{column}: {filled} rows");
    }
}

#[test]
fn replay_refuses_a_run_without_a_tape_and_a_spoilt_tape_with_the_line() {
    let dir = tests::TempDir::new("replay-bad");
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/mission.example.toml");
    std::fs::copy(example, dir.join("config.toml")).expect("config");
    let (code, text) = replay(&[&dir.arg("")]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("tape.jsonl") && text.contains("--record-frames"), "{text}");

    std::fs::create_dir_all(dir.join("replay")).expect("mkdir");
    std::fs::write(dir.join("replay/tape.jsonl"), "{\"tick\": {\"t\": 0.0}}\n").expect("tape");
    let (code, text) = replay(&[&dir.arg("")]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("tape.jsonl:1"), "the error names the line: {text}");
    assert!(!text.contains("panicked"), "{text}");

    let (code, text) = replay(&[&dir.arg(""), "--config", "/nonexistent/other.toml"]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("/nonexistent/other.toml"), "{text}");
}

#[test]
fn a_folder_that_is_not_a_run_folder_says_what_one_is_and_how_to_make_one() {
    let tmp = tests::TempDir::new("replay-not-a-run");
    let (code, text) = replay(&[tmp.path().to_str().unwrap()]);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("is not a run folder") && text.contains("--record-frames") && text.contains("air sim"),
        "{text}"
    );
    std::fs::write(tmp.join("config.toml"), "").expect("config");
    let (code, text) = replay(&[tmp.path().to_str().unwrap()]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("not recorded with --record-frames"), "{text}");
    let (code, text) = replay(&["/nonexistent/run"]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("is not a folder"), "{text}");
}
