//! What the real-time loop ([`crate::runtime`]) and the lockstep loop (`lab::sim::lockstep`)
//! build the same way, built once: the supervised mission and its parameters, the replay
//! tape's header, the recording's step and depth items, and the figures of the summary.
//! The loops differ only in their I/O (threads and sockets, or the simulator stepped in
//! process); a rule written here holds in both.

use std::sync::Arc;

use anyhow::Result;

use common::avoidance::{ObstacleReport, Region};
use common::camera::CameraIntrinsics;
use common::config::Config;
use common::supervisor::{Supervisor, SupervisorParams};
use vision::depth::DepthMap;
use vision::detect::Detection;

use crate::control;
use crate::recording::{Item, desired_square};
use crate::runlog::Row;
use crate::summary::LoopFigures;
use crate::tape::{self, Line};

/// How a flight is flown, whichever loop flies it.
#[derive(Debug, Clone)]
pub struct Flight<'a> {
    pub config: &'a Config,
    pub intrinsics: &'a CameraIntrinsics,
    pub avoidance: bool,
    /// Start by itself once the autopilot has been heard.
    pub autostart: bool,
    pub max_time_s: f64,
    /// A depth source runs, so its stall is a failsafe.
    pub depth_expected: bool,
    /// "real-time" or "lockstep".
    pub mode: &'static str,
    pub seed: u64,
    /// Where PX4's local frame starts in the simulated world (`None`: a real flight).
    pub origin: Option<[f64; 2]>,
}

impl Flight<'_> {
    pub fn supervisor_params(&self) -> SupervisorParams {
        SupervisorParams {
            runtime: self.config.runtime.clone(),
            autostart: self.autostart,
            max_time_s: self.max_time_s,
            depth_expected: self.depth_expected,
        }
    }

    /// The supervised mission, started at `now_s` on the loop's clock.
    pub fn supervisor(&self, now_s: f64) -> Result<Supervisor> {
        control::supervised_mission(self.config, self.intrinsics, self.supervisor_params(), self.avoidance, now_s)
    }

    /// The replay tape's first line.
    pub fn tape_header(&self, sup: &Supervisor) -> Line {
        let p = sup.params();
        Line::Start(tape::Header {
            version: env!("CARGO_PKG_VERSION").into(),
            mode: self.mode.into(),
            start_s: sup.start_s(),
            intrinsics: self.intrinsics.clone(),
            avoidance: self.avoidance,
            autostart: p.autostart,
            max_time_s: p.max_time_s,
            depth_expected: p.depth_expected,
        })
    }

    /// The recording's item for one control step: the detections, the desired square of
    /// the gate being servoed to, the row, and where the autopilot says the vehicle is
    /// (`position` in PX4's local frame, moved to the world by [`Flight::origin`]).
    pub fn step_item(&self, frame: u64, detections: Vec<Detection>, row: Row, position: [f64; 3]) -> Item {
        let desired = row
            .gate
            .filter(|_| row.q.is_some())
            .and_then(|g| self.config.mission.gates.get(g))
            .map(|g| desired_square(g, self.intrinsics));
        let [x0, y0] = self.origin.unwrap_or_default();
        let position_ned = Some([x0 + position[0], y0 + position[1], position[2]]);
        Item::Step { frame, detections, desired, row: Box::new(row), position_ned }
    }

    /// The recording's item for one depth map and the report taken from it; `t` is its
    /// frame's capture time on the run's clock.
    pub fn depth_item(
        &self,
        t: f64,
        frame: u64,
        map: Arc<DepthMap>,
        gate: Option<Region>,
        report: &ObstacleReport,
    ) -> Item {
        Item::Depth {
            t,
            frame,
            map,
            params: self.config.avoidance.mask,
            gate,
            centroid: report.analysis.centroid_px,
            side: report.side.to_string(),
        }
    }

    /// The summary's figures that only the loop measures.
    pub fn figures<'l>(&self, measured: LoopMeasured<'l>, run_dir: Option<String>) -> LoopFigures<'l> {
        LoopFigures {
            gates_total: self.config.mission.gates.len(),
            latencies_ms: measured.latencies_ms,
            run_time_s: measured.run_time_s,
            wall_time_s: measured.wall_time_s,
            mode: self.mode,
            seed: self.seed,
            run_dir,
            depth_maps_rejected: measured.depth_maps_rejected,
        }
    }
}

/// What a loop measured over a run.
#[derive(Debug, Clone, Copy)]
pub struct LoopMeasured<'a> {
    /// From each frame in hand to its setpoint at the link, ms.
    pub latencies_ms: &'a [f64],
    /// The run on its own clock (simulated in lockstep), s.
    pub run_time_s: f64,
    pub wall_time_s: f64,
    pub depth_maps_rejected: u64,
}
