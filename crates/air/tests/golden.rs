//! The default mission's fingerprint in lockstep (seed 1, with avoidance): its outcome, the
//! gates by truth and by belief, the frame count, the flight time, and a hash of the whole
//! telemetry. A seeded lockstep flight replays bit for bit, so any change of behaviour,
//! meant or not, changes the fingerprint and fails here with both versions side by side.
//!
//! To accept a change on purpose, run
//! `IBVS_UPDATE_GOLDEN=1 cargo test --release -p air --test golden`, and commit the new
//! `tests/golden/default-mission.txt` with the change that moved it (say why in the message).

use std::process::Command;

use tests::TempDir;

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/default-mission.txt");

/// FNV-1a, 64 bits: enough to tell two telemetry files apart, and no dependency.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3))
}

fn fingerprint() -> String {
    let tmp = TempDir::new("golden");
    let (dir, json) = (tmp.join("run"), tmp.join("summary.json"));
    let out = Command::new(env!("CARGO_BIN_EXE_air"))
        .args(["sim", "--lockstep", "--headless", "--seed", "1", "--no-record", "--no-ground"])
        .arg("--run-dir")
        .arg(&dir)
        .arg("--summary-json")
        .arg(&json)
        .output()
        .expect("air sim");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("summary")).expect("json");
    let telemetry = std::fs::read(dir.join("telemetry.csv")).expect("telemetry");
    let rows = telemetry.iter().filter(|b| **b == b'\n').count();
    format!(
        "outcome = {}\ngates_in_order = {}\ngates_believed = {}\nframes = {}\nflight_time_s = {:.2}\ntelemetry_rows = {rows}\ntelemetry_fnv1a64 = {:016x}\n",
        s["outcome"],
        s["gates_in_order"],
        s["gates_believed"],
        s["frames"],
        s["flight_time_s"].as_f64().unwrap_or(f64::NAN),
        fnv1a(&telemetry)
    )
}

#[test]
fn the_default_mission_flies_as_it_did() {
    let now = fingerprint();
    if std::env::var_os("IBVS_UPDATE_GOLDEN").is_some() {
        std::fs::write(GOLDEN, &now).expect("write the golden file");
        eprintln!("wrote {GOLDEN}:\n{now}");
        return;
    }
    let golden = std::fs::read_to_string(GOLDEN).unwrap_or_default();
    assert_eq!(
        golden, now,
        "the default mission's fingerprint changed (golden first, then this build's); if the change is meant, \
         update it: IBVS_UPDATE_GOLDEN=1 cargo test --release -p air --test golden"
    );
    assert!(now.contains("outcome = \"completed\"") && now.contains("gates_in_order = 2"), "{now}");
}
