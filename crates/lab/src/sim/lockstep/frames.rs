//! The lockstep loop's frames: what the camera renders from, how much of a frame to draw
//! before its control step asks for its pixels, and the frame as the step reads it (rows
//! drawn when first asked for). A row comes out bit for bit as in the whole frame, so
//! drawing less flies the same flight.

use common::supervisor::Supervisor;
use flight::control::{GrayFrame, Perception};
use sim::lockstep::{Frame, SimCamera};
use sim::vehicle::Vehicle;
use vision::detect::Window;

/// What the lockstep camera renders from: the body pose and rates at the frame's time.
pub(super) struct CaptureJob {
    position: nalgebra::Vector3<f64>,
    rpy: [f64; 3],
    rates: nalgebra::Vector3<f64>,
    time_s: f64,
    sequence: u64,
    /// Where the movers are at the frame's time.
    movers: Vec<sim::movers::MoverPose>,
}

impl CaptureJob {
    /// The frame the camera on `vehicle` takes at `time_s`.
    pub(super) fn of(vehicle: &Vehicle, time_s: f64, sequence: u64) -> CaptureJob {
        let (roll, pitch, yaw) = vehicle.euler();
        CaptureJob {
            position: vehicle.body.position,
            rpy: [roll, pitch, yaw],
            rates: vehicle.body.rates,
            time_s,
            sequence,
            movers: if vehicle.movers.is_empty() { Vec::new() } else { vehicle.movers.poses(time_s) },
        }
    }

    /// The frame, latent (see [`Draw`] for drawing it).
    pub(super) fn expose(self, camera: &mut SimCamera) -> Frame {
        camera.set_movers(self.movers);
        camera.expose_at(self.position, self.rpy, self.rates, self.time_s, self.sequence)
    }
}

/// How much of a frame to draw before its control step asks for its pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Draw {
    /// Nothing: no decision will read it, as far as is known now.
    Latent,
    /// The window its detection will look in first.
    Window(Window),
    /// The depth network's depth buffer, and this window of the image (maybe empty).
    Depth(Window),
    /// All of it: tags are looked for in the whole frame, or every frame is drawn.
    Whole,
}

impl Draw {
    pub(super) fn apply(self, camera: &SimCamera, frame: &mut Frame) {
        match self {
            Draw::Latent => {}
            Draw::Window(w) => camera.develop_window(frame, w),
            Draw::Depth(w) => camera.develop_depth(frame, w),
            Draw::Whole => camera.develop(frame),
        }
    }
}

/// A simulated frame as the control step reads it: rows are drawn when first asked for.
pub(super) struct Developing<'a> {
    pub(super) camera: &'a SimCamera,
    pub(super) frame: &'a mut Frame,
}

impl GrayFrame for Developing<'_> {
    fn size(&self) -> (usize, usize) {
        let k = self.camera.renderer.intrinsics();
        (k.width as usize, k.height as usize)
    }

    fn window(&mut self, win: Window) -> &[u8] {
        self.camera.develop_window(self.frame, win);
        &self.frame.canvas.luma
    }
}

/// How much of frame k to draw before its step, as far as is known before that: the depth
/// network's frames whole, while tags are read the window detection will look in (a miss
/// draws the rest), otherwise nothing.
pub(super) struct DrawPlan {
    pub(super) lazy: bool,
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) depth_every: u64,
    /// The depth frames are read by a network, whole (not only their depth buffer).
    pub(super) depth_reads_rgb: bool,
}

impl DrawPlan {
    pub(super) fn of(&self, k: u64, sup: &Supervisor, perception: &Perception) -> Draw {
        let (width, height) = (self.width, self.height);
        let win = sup.mission().state().reads_tags().then(|| {
            perception.window(sup.mission().target_id(), width, height).unwrap_or_else(|| Window::whole(width, height))
        });
        let nothing = Window { u0: 0, v0: 0, u1: 0, v1: 0 };
        match (win, k.is_multiple_of(self.depth_every)) {
            _ if !self.lazy => Draw::Whole,
            (_, true) if self.depth_reads_rgb => Draw::Whole,
            (Some(w), _) if w.is_whole(width, height) => Draw::Whole,
            (Some(w), true) => Draw::Depth(w),
            (Some(w), false) => Draw::Window(w),
            (None, true) => Draw::Depth(nothing),
            (None, false) => Draw::Latent,
        }
    }
}
