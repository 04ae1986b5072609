//! `air` has a real `--help` and explains bad input in one line.

use tests::{TempDir, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");

#[test]
fn help_names_every_command() {
    let (code, out, _) = run(AIR, &["--help"]);
    assert_eq!(code, 0);
    for w in ["ibvs-demo", "sim", "run", "doctor", "detect", "depth", "depth-threshold", "check-config", "keygen"] {
        assert!(out.contains(w), "air --help mentions {w}:\n{out}");
    }
}

#[test]
fn sim_help_documents_the_fault_switch() {
    let (_, out, _) = run(AIR, &["sim", "--help"]);
    assert!(out.contains("--fault <KIND@T[+D]>"), "{out}");
}

#[test]
fn keygen_writes_a_private_key_where_both_ends_look() {
    let dir = TempDir::new("keygen-cli");
    let out = std::process::Command::new(AIR).arg("keygen").env("XDG_CONFIG_HOME", dir.path()).output().expect("spawn");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(dir.join("ibvs-drone/ground.key")).expect("key written at the default path");
    assert_eq!(text.trim().len(), 64);
}

#[test]
fn keygen_never_replaces_a_key_silently() {
    let dir = TempDir::new("keygen-again");
    let keygen = || std::process::Command::new(AIR).arg("keygen").env("XDG_CONFIG_HOME", dir.path()).output();
    keygen().expect("first");
    let again = keygen().expect("second");
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"), "{again:?}");
}

#[test]
fn ibvs_demo_prints_a_decaying_error() {
    let (code, out, err) = run(AIR, &["ibvs-demo", "--every-s", "1"]);
    assert_eq!(code, 0, "{err}");
    let errors: Vec<f64> = out
        .lines()
        .filter_map(|l| {
            let mut cols = l.split_whitespace();
            let t = cols.next()?.parse::<f64>().ok()?;
            let e = cols.next()?.parse::<f64>().ok()?;
            (t >= 0.0).then_some(e)
        })
        .collect();
    assert!(errors.len() > 5, "{out}");
    assert!(errors.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{errors:?}");
    assert!(errors.last().copied().unwrap_or(1.0) <= 1.05e-3, "{errors:?}");
}

#[test]
fn ibvs_demo_rejects_bad_arguments_with_one_line() {
    let (code, _, err) = run(AIR, &["ibvs-demo", "--gain=-2"]);
    assert_eq!(code, 1);
    assert!(err.contains("--gain = -2 is out of range"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

const EXAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/mission.example.toml");

#[test]
fn check_config_accepts_the_example() {
    let (code, out, err) = run(AIR, &["check-config", EXAMPLE]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("tag_id = 1"), "{out}");
}

#[test]
fn check_config_prints_the_runtime_detector_and_link_sections() {
    let (_, out, _) = run(AIR, &["check-config", EXAMPLE]);
    for section in ["[runtime]", "[detector]", "[link]"] {
        assert!(out.contains(section), "{section} in:\n{out}");
    }
}

fn check_edited(name: &str, from: &str, to: &str) -> (i32, String) {
    let dir = TempDir::new(name);
    let text = std::fs::read_to_string(EXAMPLE).expect("example");
    assert!(text.contains(from), "the example has `{from}`");
    std::fs::write(dir.join("bad.toml"), text.replace(from, to)).expect("write");
    let (code, _, err) = run(AIR, &["check-config", &dir.arg("bad.toml")]);
    (code, err)
}

#[test]
fn check_config_names_the_bad_field_and_the_fix_in_one_line() {
    let (code, err) = check_edited("check-gain", "lambda = 0.6", "lambda = -0.6");
    assert_eq!(code, 1);
    assert!(err.contains("bad.toml: `ibvs.gain.constant.lambda` = -0.6 must be positive"), "{err}");
    assert!(err.contains("fix:"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn check_config_checks_the_runtime_section() {
    let (_, err) = check_edited("check-runtime", "camera_stall_s = 0.5", "camera_stall_s = -1");
    assert!(err.contains("`runtime.camera_stall_s` = -1 must be positive"), "{err}");
}

#[test]
fn check_config_checks_the_link_section() {
    let (_, err) = check_edited("check-link", "setpoint_rate_hz = 30.0", "setpoint_rate_hz = 5.0");
    assert!(err.contains("`link.setpoint_rate_hz` = 5 is out of range [20, 100] Hz"), "{err}");
}

#[test]
fn check_config_checks_the_detector_section() {
    let (_, err) = check_edited("check-detector", "decimation = 2.0", "decimation = 0.5");
    assert!(err.contains("detector.decimation = 0.5 must be in [1, 8]"), "{err}");
}

#[test]
fn check_config_names_a_missing_file() {
    let (code, _, err) = run(AIR, &["check-config", "/nonexistent/m.toml"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read /nonexistent/m.toml"), "{err}");
}

#[test]
fn a_bad_fault_says_what_is_expected() {
    let (code, _, err) = run(AIR, &["sim", "--lockstep", "--fault", "gremlins@3"]);
    assert_eq!(code, 2);
    assert!(err.contains("expected KIND@T[+D]"), "{err}");
}
