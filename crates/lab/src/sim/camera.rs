//! The simulated camera of the real-time simulation: renders the arena, at the configured
//! rate and stamped on the runtime's clock, from a pose it is given: the simulated
//! vehicle's true pose (`air sim`), or the pose an external simulated autopilot reports
//! (`air run --camera sim` against `sim px4`).

use std::sync::Arc;
use std::time::Duration;

use sim::lockstep::SimCamera;
use vision::camera::{CameraSource, RawImage};

use crate::sim::live_faults::LiveFaults;
use crate::sim::px4::TruePose;
use flight::clock::Clock;
use sim::faults::FaultKind;

/// Where the camera is, asked before each frame (`None`: not known yet).
pub type PoseFeed = Box<dyn FnMut() -> Option<TruePose> + Send>;

/// Frames of the simulated camera.
pub struct SimCameraSource {
    camera: SimCamera,
    pose: PoseFeed,
    clock: Arc<dyn Clock>,
    period_s: f64,
    next_s: f64,
    sequence: u64,
    /// Camera faults (stall, dropped and black frames, covered tags), if any.
    pub faults: Option<Arc<LiveFaults>>,
    /// The arena's movers, for a pose feed that does not carry them (an external `sim
    /// px4`): started by the true pose the feed gives, on this camera's clock, so they may
    /// run a frame apart from the simulator's own (which judges collisions).
    movers: sim::movers::MoverSet,
}

impl SimCameraSource {
    pub fn new(camera: SimCamera, pose: PoseFeed, clock: Arc<dyn Clock>, rate_hz: f64) -> SimCameraSource {
        SimCameraSource {
            camera,
            pose,
            clock,
            period_s: 1.0 / rate_hz,
            next_s: 0.0,
            sequence: 0,
            faults: None,
            movers: sim::movers::MoverSet::default(),
        }
    }

    /// Keeps the movers of `arena` itself (for a feed whose poses carry none).
    pub fn with_movers(mut self, arena: &sim::arena::Arena) -> SimCameraSource {
        self.movers = sim::movers::MoverSet::new(&arena.movers);
        self
    }
}

impl CameraSource for SimCameraSource {
    fn describe(&self) -> String {
        "simulated camera".into()
    }

    fn open(&mut self) -> vision::Result<()> {
        Ok(())
    }

    fn grab(&mut self) -> vision::Result<Option<RawImage>> {
        loop {
            let frame = self.next_frame()?;
            // A stalled camera delivers nothing; a dropped frame is lost on the way.
            let lost = self.faults.as_ref().is_some_and(|f| f.is(FaultKind::CameraStall) || f.drops_frame());
            if !lost {
                return Ok(Some(frame));
            }
        }
    }
}

impl SimCameraSource {
    /// The next frame at the camera's rate, with the faults that change what it shows.
    fn next_frame(&mut self) -> vision::Result<RawImage> {
        if let Some(f) = &self.faults {
            for fault in f.faults() {
                if let FaultKind::TagOcclusion { id } = fault.kind {
                    self.camera.renderer.show_tag(id, !f.is(fault.kind));
                }
            }
        }
        let now = self.clock.now_s();
        if self.next_s > now {
            std::thread::sleep(Duration::from_secs_f64(self.next_s - now));
        }
        self.next_s = self.next_s.max(now) + self.period_s;
        let Some(pose) = (self.pose)() else {
            return Err(vision::Error::Camera { camera: self.describe(), reason: "no pose yet".into() });
        };
        let time_s = self.clock.now_s();
        // On the ground the body sits at the floor: keep the eye just above it.
        let mut position = pose.position;
        let movers = match pose.movers {
            Some(m) => m,
            None if self.movers.is_empty() => Vec::new(),
            None => {
                self.movers.update(time_s, [position.x, position.y]);
                self.movers.poses(time_s)
            }
        };
        self.camera.set_movers(movers);
        position.z = position.z.min(-0.02);
        let f = self.camera.capture_at(position, pose.rpy, pose.rates, time_s, self.sequence);
        self.sequence += 1;
        let mut c = f.canvas;
        if self.faults.as_ref().is_some_and(|f| f.is(FaultKind::CameraBlack)) {
            // A black frame shows MiDaS nothing near: a flat, far map.
            c.fill(0, f32::INFINITY);
        }
        Ok(RawImage {
            width: c.rgb.width,
            height: c.rgb.height,
            rgb: c.rgb.data,
            time_s: Some(time_s),
            luma: Some(c.luma),
            depth_m: Some(c.depth.data),
        })
    }
}
