//! One lockstep flight of `air sim` (seed 1, the default arena) and what it left: the
//! summary and the run folder.

use crate::{TempDir, run};

/// A finished flight.
pub struct Flight {
    pub summary: serde_json::Value,
    pub dir: TempDir,
}

impl Flight {
    /// Flies `air sim --lockstep --headless --seed 1` with `extra` arguments; panics with the
    /// output if it fails.
    pub fn fly(air: &str, name: &str, extra: &[&str]) -> Flight {
        Flight::fly_in(air, name, true, extra)
    }

    /// [`Flight::fly`] in real time (the simulated PX4 behind UDP, no ground link) when not
    /// `lockstep`.
    pub fn fly_in(air: &str, name: &str, lockstep: bool, extra: &[&str]) -> Flight {
        let dir = TempDir::new(&format!("mission-{name}"));
        let (run_dir, json) = (dir.arg("run"), dir.arg("summary.json"));
        let mode = if lockstep { "--lockstep" } else { "--no-ground" };
        let mut args = vec!["sim", mode, "--headless", "--seed", "1", "--run-dir", &run_dir];
        args.extend(["--summary-json", &json]);
        args.extend(extra);
        let (code, out, err) = run(air, &args);
        assert_eq!(code, 0, "{out}\n{err}");
        let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary written");
        Flight { summary: serde_json::from_str(&text).expect("summary JSON"), dir }
    }

    /// A file of the run folder.
    pub fn file(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join("run").join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    pub fn collisions(&self) -> usize {
        self.summary["collisions"].as_array().map_or(usize::MAX, Vec::len)
    }

    /// A column of telemetry.csv, row by row.
    pub fn column(&self, name: &str) -> Vec<String> {
        let csv = self.file("telemetry.csv");
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().expect("header").split(',').collect();
        let col = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
        lines.map(|l| l.split(',').nth(col).unwrap_or("").to_string()).collect()
    }

    /// A numeric column of telemetry.csv (empty cells are NaN).
    pub fn numbers(&self, name: &str) -> Vec<f64> {
        self.column(name).iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect()
    }

    /// When the vehicle took off, on the telemetry's clock: the first row armed and above
    /// 5 cm (the fault plan's times count from about here).
    pub fn takeoff_s(&self) -> f64 {
        let (t, armed, alt) = (self.numbers("time_s"), self.column("armed"), self.numbers("altitude_m"));
        (0..t.len()).find(|&k| armed[k] == "1" && alt[k] > 0.05).map_or(f64::NAN, |k| t[k])
    }

    /// The true horizontal position (x, y) at the first row at or after `t_s`.
    pub fn true_xy_at(&self, t_s: f64) -> Option<(f64, f64)> {
        let (t, x, y) = (self.numbers("time_s"), self.numbers("truth_x_m"), self.numbers("truth_y_m"));
        (0..t.len()).find(|&k| t[k] >= t_s).map(|k| (x[k], y[k]))
    }

    /// The `offboard` column of telemetry.csv, row by row.
    pub fn offboard(&self) -> Vec<bool> {
        self.column("offboard").iter().map(|v| v == "1").collect()
    }

    /// How many times OFFBOARD was entered (rising edges of the `offboard` column).
    pub fn offboard_entries(&self) -> usize {
        let o = self.offboard();
        o.windows(2).filter(|w| !w[0] && w[1]).count() + usize::from(o.first() == Some(&true))
    }
}
