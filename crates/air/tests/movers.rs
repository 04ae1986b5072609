//! Moving obstacles (issue 30), flown end to end in lockstep and judged by the simulator's
//! truth: a person crossing between the two cylinders of the default arena, and a person
//! who stops in gate 1's opening, each with the paper's static rule and with the moving-
//! obstacle rule.

use tests::flight::Flight;

const AIR: &str = env!("CARGO_BIN_EXE_air");
const CROSSING: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/arena.crossing.toml");
const GATE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/arena.gate-blocked.toml");

fn clearance(f: &Flight) -> f64 {
    f.summary["min_mover_clearance_m"].as_f64().unwrap_or_else(|| panic!("a mover clearance: {}", f.summary))
}

fn modes(f: &Flight) -> Vec<String> {
    let mut m: Vec<String> = f.column("avoid_mode").into_iter().collect();
    m.dedup();
    m
}

/// The paper's mission (`config/mission.example.toml`) with the search's look past what may
/// hide the tag turned off (`search_look_around_m = 0`): the crossing is timed to the path
/// of the old relocation leg, west of the first cylinder. With the look on, the vehicle goes
/// round the cylinder's east side and never reaches the person's trigger; a person retimed
/// onto that path (trigger (4.33, 0.07), 0.6 m/s) is hit by the static rule, and the moving-
/// obstacle rule keeps only 0.12 m from them (issue 30, docs/eval/look-30000/README.md).
fn mission_without_the_look(dir: &tests::TempDir) -> String {
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/mission.example.toml");
    let text = std::fs::read_to_string(example).expect("config/mission.example.toml");
    let off = text.replace("search_look_around_m = 1.2 ", "search_look_around_m = 0.0 ");
    assert_ne!(off, text, "mission.example.toml sets search_look_around_m = 1.2");
    std::fs::write(dir.join("mission.toml"), off).expect("a mission file in the test folder");
    dir.arg("mission.toml")
}

#[test]
fn the_static_rule_meets_a_crossing_person_and_the_new_rule_lets_them_pass() {
    let dir = tests::TempDir::new("cross-mission");
    let mission = mission_without_the_look(&dir);
    // The paper's rule alone hits the person or passes dangerously close: within 15 cm,
    // less than a walking person's arm swing (the flight software's changes move which: a
    // few centimetres either way; the memory's near guard keeps 0.14 m from the person's
    // body where the rule alone kept 0.02 m).
    let s = Flight::fly(AIR, "cross-static", &["--arena", CROSSING, "--config", &mission, "--static-rule"]);
    let hit = s.summary["outcome"] == "collision" && s.summary["detail"].as_str().unwrap().contains("person");
    assert!(hit || clearance(&s) < 0.15, "{}", s.summary);
    let n = Flight::fly(AIR, "cross-new", &["--arena", CROSSING, "--config", &mission]);
    assert_eq!(n.summary["outcome"], "completed", "{}", n.summary);
    assert_eq!(n.collisions(), 0);
    assert!(clearance(&n) > 0.25, "kept clear of the person: {}", clearance(&n));
    assert!(n.summary["yield_time_s"].as_f64().unwrap() > 1.0, "{}", n.summary);
    assert!(modes(&n).iter().any(|m| m == "YIELD"), "the telemetry shows the yield: {:?}", modes(&n));
    assert!(n.file("events.log").contains("a mover (Crossing"), "the event names the mover");
}

#[test]
fn a_person_in_a_gate_is_waited_for_and_never_pushed_through() {
    let s = Flight::fly(AIR, "gate-static", &["--arena", GATE, "--static-rule"]);
    assert_eq!(s.summary["outcome"], "collision", "the blind pass meets the person: {}", s.summary);
    let n = Flight::fly(AIR, "gate-new", &["--arena", GATE]);
    assert_eq!(n.summary["outcome"], "completed", "{}", n.summary);
    assert_eq!(n.collisions(), 0);
    assert!(n.summary["yield_time_s"].as_f64().unwrap() > 4.0, "waited for the person: {}", n.summary);
    assert!(modes(&n).iter().any(|m| m == "GATE WAIT"), "{:?}", modes(&n));
    assert!(n.file("events.log").contains("servoing to the tag again"));
}

#[test]
fn a_person_who_never_leaves_the_gate_makes_the_vehicle_land() {
    let text = std::fs::read_to_string(GATE).unwrap().replace("delay_s = 8.0", "delay_s = 600.0");
    let dir = tests::TempDir::new("gate-forever");
    std::fs::write(dir.join("arena.toml"), text).unwrap();
    let arena = dir.arg("arena.toml");
    let n = Flight::fly(AIR, "gate-forever", &["--arena", &arena, "--max-time-s", "90"]);
    assert_eq!(n.summary["outcome"], "gate blocked", "{}", n.summary);
    assert_eq!(n.collisions(), 0);
    assert_eq!(n.summary["gates_in_order"], 0);
}
