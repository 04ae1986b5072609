//! `air report` on the default mission flown with and without avoidance: the CSV's
//! measured velocity follows the command, the figures are written as PNG and SVG, and a
//! folder that is not a run is refused with its name.

use tests::flight::Flight;
use tests::{TempDir, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");

#[test]
fn the_report_draws_both_runs_and_measured_velocity_follows_the_command() {
    let with = Flight::fly(AIR, "report-avoid", &[]);
    let without = Flight::fly(AIR, "report-ibvs", &["--no-avoidance"]);
    // The CSV has PX4's measured velocity and yaw rate, and the true ones.
    let number =
        |f: &Flight, c: &str| -> Vec<f64> { f.column(c).iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect() };
    let (cmd, vn) = (number(&with, "cmd_forward_m_s"), number(&with, "vel_n_m_s"));
    let (truth, yaw_rate) = (number(&with, "truth_vel_n_m_s"), number(&with, "yaw_rate_rad_s"));
    assert!(
        vn.iter().all(|v| v.is_finite())
            && truth.iter().all(|v| v.is_finite())
            && yaw_rate.iter().all(|v| v.is_finite())
    );
    // Flying north on the first gate's forward leg (2 s, from a hover): the forward command
    // shows in the north velocity once the vehicle has sped up, over the leg's last half
    // second, within 0.2 m/s (the estimate's noise is about 0.1 m/s).
    let t = number(&with, "time_s");
    let leg: Vec<(f64, f64)> = (0..t.len())
        .filter(|&k| with.column("state")[k] == "pass-forward" && t[k] < 20.0)
        .map(|k| (cmd[k], vn[k]))
        .collect();
    assert!(leg.len() > 45, "{} rows", leg.len());
    for (c, v) in &leg[leg.len() - 15..] {
        assert!((c - v).abs() < 0.2, "commanded {c} m/s, measured {v} m/s");
    }
    let out = TempDir::new("report-out");
    let (code, o, e) = run(
        AIR,
        &[
            "report",
            &with.dir.arg("run"),
            &without.dir.arg("run"),
            "--labels",
            "IBVS + avoidance,IBVS alone",
            "--out",
            &out.arg("figures"),
        ],
    );
    assert_eq!(code, 0, "{o}{e}");
    for name in ["top-view", "1-velocity", "2-velocity", "1-ibvs-error", "1-avoidance", "2-avoidance"] {
        let png = std::fs::read(out.join(&format!("figures/{name}.png"))).expect(name);
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name}.png");
        let svg = std::fs::read_to_string(out.join(&format!("figures/{name}.svg"))).expect(name);
        assert!(svg.contains("<svg"), "{name}.svg");
    }
    let top = std::fs::read_to_string(out.join("figures/top-view.svg")).expect("svg");
    assert!(top.contains("IBVS alone") && top.contains("tag 1"), "legend and tags in the top view");
}

#[test]
fn a_folder_without_telemetry_is_refused_by_name() {
    let dir = TempDir::new("report-bad");
    let (code, _, err) = run(AIR, &["report", &dir.arg(""), "--out", &dir.arg("x")]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("telemetry.csv") && err.contains("run folder"), "{err}");
    let (code, _, err) = run(AIR, &["report", &dir.arg(""), "--labels", "a,b"]);
    assert_eq!(code, 1);
    assert!(err.contains("--labels has 2 names for 1 run folders"), "{err}");
}
