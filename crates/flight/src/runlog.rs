//! The run folder every flight writes: the resolved config, a CSV telemetry log, the
//! events, and the summary. Rows are flushed at least once a second of flight, so a crash
//! loses at most a second.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use common::avoidance::LockState;
use common::mission::MissionOutput;

/// One row of telemetry.csv.
#[derive(Debug, Clone, Default)]
pub struct Row {
    pub time_s: f64,
    pub state: String,
    pub gate: Option<usize>,
    pub target_id: Option<u32>,
    pub tags_seen: usize,
    pub q: Option<[f64; 4]>,
    pub error: Option<[f64; 4]>,
    pub error_norm: Option<f64>,
    pub command: Option<[f64; 4]>,
    pub decision: String,
    pub locked: bool,
    pub white_fraction: f64,
    pub centroid: Option<(f64, f64)>,
    pub armed: bool,
    pub offboard: bool,
    pub altitude_m: f64,
    /// Simulator ground truth (x, y, z, yaw), when there is one.
    pub truth: Option<[f64; 4]>,
    /// What PX4 measures: velocity (NED, LOCAL_POSITION_NED's vx, vy, vz) and yaw rate
    /// (ATTITUDE's yawspeed).
    pub measured: Option<[f64; 4]>,
    /// The simulator's true velocity (NED) and yaw rate, when there is one.
    pub truth_velocity: Option<[f64; 4]>,
    /// What PX4 believes its position is (LOCAL_POSITION_NED: north, east, down from the
    /// takeoff point) and its heading (ATTITUDE's yaw): on the drone, an estimate.
    pub estimate: Option<[f64; 4]>,
    /// Which avoidance rule acts (`static`, `YIELD`, `GATE WAIT`, `static only`) and the
    /// moving-obstacle watch's verdict (`-`, `still`, `crossing`, `approaching`).
    pub avoid_mode: String,
    pub motion: String,
    /// The movers where the simulator has them (x, y, radius, height), for the recording.
    pub movers: Vec<[f64; 4]>,
}

/// Rows are written to disk at least this often (simulated or wall seconds of the run).
const FLUSH_EVERY_S: f64 = 0.5;

pub const HEADER: &str = "time_s,state,gate,target_id,tags_seen,xn,yn,an,yaw,e_xn,e_yn,e_an,e_yaw,error_norm,cmd_forward_m_s,cmd_right_m_s,cmd_down_m_s,cmd_yaw_rate_rad_s,decision,lock,white_fraction,centroid_u,centroid_v,armed,offboard,altitude_m,truth_x_m,truth_y_m,truth_z_m,truth_yaw_rad,vel_n_m_s,vel_e_m_s,vel_d_m_s,yaw_rate_rad_s,truth_vel_n_m_s,truth_vel_e_m_s,truth_vel_d_m_s,truth_yaw_rate_rad_s,est_n_m,est_e_m,est_d_m,est_yaw_rad,avoid_mode,motion";

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn f6(v: f64) -> String {
    format!("{v:.6}")
}

impl Row {
    /// Fills the mission part of a row from a step's output.
    pub fn from_step(
        time_s: f64,
        output: &MissionOutput,
        state: &str,
        gate: Option<usize>,
        target: Option<u32>,
        lock: LockState,
    ) -> Row {
        let servo = output.ibvs.as_ref();
        Row {
            time_s,
            state: state.to_string(),
            gate,
            target_id: target,
            q: servo.map(|s| [s.features.q[0], s.features.q[1], s.features.q[2], s.features.q[3]]),
            error: servo.map(|s| [s.error[0], s.error[1], s.error[2], s.error[3]]),
            error_norm: servo.map(|s| s.error_norm),
            command: output.setpoint.map(|s| [s.forward_m_s, s.right_m_s, s.down_m_s, s.yaw_rate_rad_s]),
            locked: lock.is_locked(),
            ..Row::default()
        }
    }

    pub fn csv(&self) -> String {
        let four = |v: Option<[f64; 4]>| match v {
            Some(a) => a.iter().map(|x| f6(*x)).collect::<Vec<_>>().join(","),
            None => ",,,".to_string(),
        };
        [
            format!("{:.3}", self.time_s),
            self.state.clone(),
            opt(self.gate.map(|g| g + 1)),
            opt(self.target_id),
            self.tags_seen.to_string(),
            four(self.q),
            four(self.error),
            opt(self.error_norm.map(f6)),
            four(self.command),
            self.decision.clone(),
            if self.locked { "LOCKED" } else { "UNLOCKED" }.to_string(),
            f6(self.white_fraction),
            opt(self.centroid.map(|c| format!("{:.2}", c.0))),
            opt(self.centroid.map(|c| format!("{:.2}", c.1))),
            u8::from(self.armed).to_string(),
            u8::from(self.offboard).to_string(),
            f6(self.altitude_m),
            four(self.truth),
            four(self.measured),
            four(self.truth_velocity),
            four(self.estimate),
            self.avoid_mode.clone(),
            self.motion.clone(),
        ]
        .join(",")
    }
}

/// Writer of one run folder.
pub struct RunLog {
    pub dir: PathBuf,
    telemetry: BufWriter<File>,
    events: BufWriter<File>,
    last_flush_s: f64,
}

impl RunLog {
    /// Creates the folder and writes the resolved config.
    /// The run folder of a flight named by what it flies (an evaluation case): an older
    /// flight of the same name is replaced.
    pub fn replace(dir: &Path, config_toml: &str) -> Result<RunLog> {
        for name in ["telemetry.csv", "events.log", "summary.json", "config.toml", "arena.toml"] {
            let p = dir.join(name);
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("cannot replace {}", p.display()))?;
            }
        }
        RunLog::create(dir, config_toml)
    }

    /// A new run folder; one that already holds a run is refused, never overwritten.
    pub fn create(dir: &Path, config_toml: &str) -> Result<RunLog> {
        if dir.join("telemetry.csv").exists() {
            anyhow::bail!(
                "the run folder {} already holds a run; runs are never overwritten: give another --run-dir, \
                 or none for a new folder under runs/",
                dir.display()
            );
        }
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create the run folder {}", dir.display()))?;
        std::fs::write(dir.join("config.toml"), config_toml)
            .with_context(|| format!("writing {}/config.toml", dir.display()))?;
        // Buffers far larger than what is written between flushes, so that the files only
        // ever grow by whole lines (a `kill -9` leaves both parseable).
        let open = |name: &str| -> Result<BufWriter<File>> {
            let p = dir.join(name);
            let file = File::create(&p).with_context(|| format!("cannot create {}", p.display()))?;
            Ok(BufWriter::with_capacity(1 << 20, file))
        };
        let mut telemetry = open("telemetry.csv")?;
        writeln!(telemetry, "{HEADER}")?;
        Ok(RunLog { dir: dir.to_path_buf(), telemetry, events: open("events.log")?, last_flush_s: f64::NEG_INFINITY })
    }

    pub fn row(&mut self, row: &Row) -> Result<()> {
        writeln!(self.telemetry, "{}", row.csv())?;
        if row.time_s - self.last_flush_s >= FLUSH_EVERY_S {
            self.flush()?;
            self.last_flush_s = row.time_s;
        }
        Ok(())
    }

    /// An event line, on disk at once (events are rare and the last ones matter most).
    pub fn event(&mut self, time_s: f64, text: &str) -> Result<()> {
        writeln!(self.events, "{time_s:9.3}  {text}")?;
        self.events.flush()?;
        Ok(())
    }

    pub fn flush(&mut self) -> Result<()> {
        self.telemetry.flush()?;
        self.events.flush()?;
        Ok(())
    }

    pub fn write_summary(&mut self, json: &str) -> Result<()> {
        self.flush()?;
        std::fs::write(self.dir.join("summary.json"), json)
            .with_context(|| format!("writing {}/summary.json", self.dir.display()))
    }
}

impl Drop for RunLog {
    fn drop(&mut self) {
        let _ = self.flush();
    }
}
