//! The project's own depth network (models/depth/tiny-depth.onnx) in the loop: the paper's
//! default mission flown on its maps, through ONNX Runtime on the rendered RGB frames and
//! calibrated on the floor, completes with the paper's avoidance and hits the first cylinder
//! without (as the paper's Table 3), and an evaluation batch flown on it says so in each
//! results line.

use std::sync::OnceLock;

use tests::{TempDir, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");
const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/depth/tiny-depth.onnx");

fn flown(name: &str, extra: &[&str]) -> tests::flight::Flight {
    let mut args = vec!["--depth-model", MODEL];
    args.extend(extra);
    tests::flight::Flight::fly(AIR, name, &args)
}

/// The paper's rule: avoidance with the static rule alone, as the network's evaluation
/// batches fly (`--static-rule`).
fn with_avoidance() -> &'static tests::flight::Flight {
    static F: OnceLock<tests::flight::Flight> = OnceLock::new();
    F.get_or_init(|| flown("net-avoid", &["--static-rule"]))
}

#[test]
fn the_default_mission_completes_on_the_network_with_avoidance() {
    let s = &with_avoidance().summary;
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["gates_in_order"], 2, "{s}");
    assert_eq!(s["collisions"].as_array().map(Vec::len), Some(0), "{s}");
    assert!(s["depth_source"].as_str().unwrap().contains("tiny-depth.onnx"), "{s}");
    // The network ran on every depth frame, and well within the 10 Hz it is given.
    let ms = s["depth_inference_ms_p50"].as_f64().expect("inference time measured");
    assert!(ms > 0.0 && ms < 100.0, "{ms} ms");
    // The maps after takeoff calibrate on the floor (on the ground there is no height to
    // fit with, and those maps are refused), but for a stray one: through a gate's opening
    // at the pass altitude the view may hold too little floor.
    let events = std::fs::read_to_string(with_avoidance().dir.join("run/events.log")).unwrap();
    let time = |l: &str| l.split_whitespace().next().and_then(|t| t.parse::<f64>().ok()).unwrap_or(f64::NAN);
    let takeoff = events.lines().find(|l| l.ends_with("takeoff")).map(time).expect("a takeoff event");
    let late: Vec<&str> = events.lines().filter(|l| l.contains("not calibrated") && time(l) >= takeoff).collect();
    assert!(late.len() <= 2, "maps refused in flight: {late:?}");
    assert!(s["avoidance_manoeuvres"].as_u64().unwrap() >= 1, "{s}");
    // And no manoeuvre, or yield, to nothing: when the floor's fit followed the gate's
    // panel instead of the floor, this flight made 49 of them and took 217 s.
    assert!(s["false_manoeuvres"].as_u64().unwrap() <= 1, "{s}");
}

/// With the moving-obstacle watch on as well (the default), the flight still completes
/// without touching anything. The watch takes some of the network's frame-to-frame noise
/// for a mover crossing the view and yields to it (4 yields on this flight at d9957a3;
/// issue 30), so its false manoeuvres are not bounded here: the static rule's are, above.
#[test]
fn the_default_mission_completes_on_the_network_with_the_motion_watch_too() {
    let s = flown("net-motion", &[]).summary;
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["gates_in_order"], 2, "{s}");
    assert_eq!(s["collisions"].as_array().map(Vec::len), Some(0), "{s}");
}

#[test]
fn ibvs_alone_on_the_network_hits_the_first_cylinder() {
    let s = flown("net-ibvs", &["--no-avoidance"]).summary;
    assert_eq!(s["outcome"], "collision", "{s}");
}

/// `air eval run --depth-model` flies the arenas on the network: each line names it (file
/// and SHA-256) and the arena's texture family, and the run folders are apart from the oracle's.
#[test]
fn an_evaluation_batch_on_the_network_says_so_in_each_line() {
    let tmp = TempDir::new("eval-net");
    let (cases, results) = (tmp.arg("cases"), tmp.arg("results.jsonl"));
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/eval/spec-textures.toml");
    let (code, _, err) = run(AIR, &["eval", "gen", "--spec", spec, "--count", "2", "--seed", "91000", "--out", &cases]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = run(AIR, &["eval", "run", &cases, "--out", &results, "--depth-model", MODEL]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&results).unwrap();
    let sums = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/depth/SHA256SUMS")).unwrap();
    let sha256sums = sums.lines().find(|l| l.ends_with(" tiny-depth.onnx")).and_then(|l| l.split_whitespace().next());
    let sha256sums = sha256sums.expect("SHA256SUMS names tiny-depth.onnx");
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 2, "{text}");
    for l in &lines {
        assert_eq!(l["depth"], "tiny-depth.onnx", "{l}");
        assert_eq!(l["depth_sha256"], sha256sums, "the model's hash, as SHA256SUMS has it: {l}");
        assert!(["lab", "wood", "brick", "camo"].contains(&l["texture"].as_str().unwrap()), "{l}");
        assert!(l["run_dir"].as_str().unwrap().ends_with("-avoidance-net"), "{l}");
        assert!(l["depth_inference_ms_p50"].as_f64().is_some(), "{l}");
    }
}
