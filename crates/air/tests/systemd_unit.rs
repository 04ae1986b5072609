//! deploy/air.service, the unit that starts `air run` at boot on the Jetson, passes
//! `systemd-analyze verify` (systemd from Debian's packages; scripts/setup.sh installs it)
//! with the binary where the unit expects it, and every option it passes is one `air`
//! knows.

use std::process::Command;

use tests::{TempDir, root};

const AIR: &str = env!("CARGO_BIN_EXE_air");

fn unit() -> String {
    std::fs::read_to_string(root().join("deploy/air.service")).expect("deploy/air.service")
}

#[test]
fn the_unit_passes_systemd_analyze_verify() {
    let tmp = TempDir::new("systemd-unit");
    // The unit names /opt/ibvs-drone/bin/air, which verify checks is executable: point it
    // at the binary under test (nothing else changes).
    let path = tmp.join("air.service");
    std::fs::write(&path, unit().replace("/opt/ibvs-drone/bin/air", AIR)).expect("unit copy");
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .expect("systemd-analyze (Debian's systemd package; scripts/setup.sh installs it)");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "systemd-analyze verify failed:\n{text}");
    assert!(!text.contains("air.service:"), "verify complained about the unit:\n{text}");
}

#[test]
fn the_unit_restarts_on_failure_logs_to_the_journal_and_keeps_runs_in_its_state_folder() {
    let u = unit();
    for line in [
        "Restart=on-failure",
        "StandardOutput=journal",
        "StandardError=journal",
        "StateDirectory=ibvs-drone",
        "WorkingDirectory=/var/lib/ibvs-drone",
        "WantedBy=multi-user.target",
    ] {
        assert!(u.lines().any(|l| l.trim() == line), "{line} missing");
    }
}

#[test]
fn every_option_the_unit_passes_is_one_air_knows() {
    let u = unit();
    for (sub, line) in [("run", "ExecStart="), ("doctor", "ExecStartPre=-")] {
        let cmd = u.lines().find(|l| l.starts_with(line)).unwrap_or_else(|| panic!("no {line}"));
        let help = Command::new(AIR).args([sub, "--help"]).output().expect("air --help");
        let help = String::from_utf8_lossy(&help.stdout).to_string();
        for opt in cmd.split_whitespace().filter(|w| w.starts_with("--")) {
            assert!(help.contains(opt), "`air {sub}` has no {opt} (the unit passes it)");
        }
    }
    // The settings file names every variable the unit expands.
    let env = std::fs::read_to_string(root().join("deploy/air.env")).expect("deploy/air.env");
    for var in ["AIR_CONFIG", "AIR_CAMERA", "AIR_MODEL", "AIR_MAVLINK", "AIR_GROUND", "AIR_ARGS"] {
        assert!(u.contains(var) && env.lines().any(|l| l.starts_with(&format!("{var}="))), "{var}");
    }
}
