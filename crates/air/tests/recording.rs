//! The flight recording (`recording.rrd`), checked with Rerun's own CLI from the
//! `rerun-sdk` wheel (the same version as air's `rerun` crate): `rerun rrd verify` accepts
//! the default mission's recording, and `rerun rrd print` lists every entity the recording
//! module documents, each with the archetype a viewer draws it with.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Command;

use tests::flight::Flight;

const AIR: &str = env!("CARGO_BIN_EXE_air");

/// The Rerun CLI of the test venv (beside its Python).
fn rerun_cli() -> PathBuf {
    tests::python().with_file_name("rerun")
}

/// `rerun rrd <args>`: exit status and output.
fn rrd(args: &[&str]) -> (bool, String) {
    let out = Command::new(rerun_cli())
        .arg("rrd")
        .args(args)
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap_or_else(|e| panic!("cannot run {} (scripts/setup.sh installs it): {e}", rerun_cli().display()));
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text)
}

/// Entity path -> the archetypes of its columns, from `rerun rrd print`'s chunk lines
/// ("Chunk(..) with N rows (..) - /path - data columns: [Archetype:field ...]").
fn entities(print: &str) -> BTreeMap<String, BTreeSet<String>> {
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in print.lines().filter(|l| l.starts_with("Chunk(")) {
        let Some((_, rest)) = line.split_once(" - /") else { continue };
        let Some((path, columns)) = rest.split_once(" - data columns: [") else { continue };
        let archetypes = columns.trim_end_matches(']').split_whitespace().filter_map(|c| c.split(':').next());
        out.entry(format!("/{path}")).or_default().extend(archetypes.map(str::to_string));
    }
    out
}

#[test]
fn the_default_missions_recording_verifies_and_holds_every_entity() {
    let flight = Flight::fly(AIR, "recording", &[]);
    assert_eq!(flight.summary["outcome"], "completed", "{}", flight.summary);
    let rrd_path = flight.dir.join("run/recording.rrd");
    let size = std::fs::metadata(&rrd_path).expect("recording.rrd written").len();
    let (ok, text) = rrd(&["verify", &rrd_path.display().to_string()]);
    assert!(ok, "rerun rrd verify refused the recording:\n{text}");
    let (ok, print) = rrd(&["print", &rrd_path.display().to_string()]);
    assert!(ok, "{print}");
    let found = entities(&print);
    let want: &[(&str, &str)] = &[
        ("/world/camera/image", "EncodedImage"),
        ("/world/camera/image", "Pinhole"),
        ("/world/camera", "Transform3D"),
        ("/world/camera/image/detections", "Boxes2D"),
        ("/world/camera/image/tracked", "LineStrips2D"),
        ("/world/camera/image/desired", "Boxes2D"),
        ("/depth/map", "EncodedDepthImage"),
        ("/depth/mask", "EncodedImage"),
        ("/depth/mask/centroid", "Points2D"),
        ("/avoidance/decision", "TextLog"),
        ("/avoidance/lock", "Scalars"),
        ("/ibvs/feature/xn", "Scalars"),
        ("/ibvs/feature/an", "Scalars"),
        ("/ibvs/error/yaw", "Scalars"),
        ("/ibvs/error/norm", "Scalars"),
        ("/velocity/command/forward", "Scalars"),
        ("/velocity/command/yaw_rate", "Scalars"),
        ("/velocity/measured/north", "Scalars"),
        ("/velocity/measured/yaw_rate", "Scalars"),
        ("/velocity/true/north", "Scalars"),
        ("/mission/state", "TextLog"),
        ("/events", "TextLog"),
        ("/world/scene/room", "Boxes3D"),
        ("/world/scene/gates", "Boxes3D"),
        ("/world/scene/tags", "LineStrips3D"),
        ("/world/scene/cylinders", "Cylinders3D"),
        ("/world/trajectory/true", "LineStrips3D"),
        ("/world/trajectory/estimated", "LineStrips3D"),
    ];
    let missing: Vec<String> = want
        .iter()
        .filter(|(path, arch)| !found.get(*path).is_some_and(|a| a.contains(*arch)))
        .map(|(path, arch)| format!("{path} ({arch})"))
        .collect();
    assert!(missing.is_empty(), "missing from the recording: {missing:?}\nfound: {found:?}");
    // Tens of MB for ten minutes: the default mission (about a minute) well under 10 MB.
    let minutes = flight.summary["flight_time_s"].as_f64().unwrap_or(60.0) / 60.0;
    assert!((size as f64) / minutes < 10e6, "{size} bytes for {minutes:.2} minutes");
    let events = flight.file("events.log");
    assert!(events.contains("recording: "), "the event log says what was recorded");
}

#[test]
fn no_record_writes_no_recording() {
    let flight = Flight::fly(AIR, "no-recording", &["--no-record"]);
    assert!(!flight.dir.join("run/recording.rrd").exists());
}

#[test]
fn a_bad_viewer_address_is_refused_with_an_example() {
    let dir = tests::TempDir::new("record-bad-url");
    let (code, out, err) =
        tests::run(AIR, &["sim", "--lockstep", "--headless", "--run-dir", &dir.arg("run"), "--record-to", "not a url"]);
    assert_ne!(code, 0, "{out}");
    assert!(err.contains("--record-to not a url") && err.contains("rerun+http://"), "{err}");
}

/// A flight with a mover records it where it is at each step (many rows, not one static
/// shape) and the avoidance mode beside the decision.
#[test]
fn a_movers_recording_shows_it_moving() {
    let arena = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/arena.gate-blocked.toml");
    let flight = Flight::fly(AIR, "recording-movers", &["--arena", arena]);
    let rrd_path = flight.dir.join("run/recording.rrd").display().to_string();
    let (ok, print) = rrd(&["print", &rrd_path]);
    assert!(ok, "{print}");
    let found = entities(&print);
    assert!(found.get("/world/movers").is_some_and(|a| a.contains("Cylinders3D")), "{found:?}");
    assert!(found.get("/avoidance/mode").is_some_and(|a| a.contains("TextLog")), "{found:?}");
    let rows: usize = print
        .lines()
        .filter(|l| l.starts_with("Chunk(") && l.contains(" - /world/movers - "))
        .filter_map(|l| l.split(" with ").nth(1)?.split_whitespace().next()?.parse::<usize>().ok())
        .sum();
    assert!(rows > 100, "one row per step of a half-minute flight: {rows}");
}
