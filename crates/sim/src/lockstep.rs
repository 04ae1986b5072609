//! The in-process, lockstep form of the simulated vehicle: no sockets, a simulated clock,
//! the same [`Px4Sim`] as the UDP endpoint, and a seeded camera. The same seed gives the
//! same trajectory and the same frames, bit for bit.

use std::collections::VecDeque;

use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use nalgebra::Vector3;

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use common::rng::SplitMix64;

use crate::arena::Arena;
use crate::movers::MoverPose;
use crate::px4::{Px4Params, Px4Sim};
use crate::render::{CameraPose, Canvas, Effects, Renderer};
use crate::vehicle::{Vehicle, VehicleParams, Wind};
use vision::detect::Window;
use vision::image::DepthImage;

/// Physics step, s.
pub const PHYSICS_DT_S: f64 = 0.002;

/// The simulated camera: a renderer plus the sensor's noise, exposure drift and blur.
#[derive(Debug)]
pub struct SimCamera {
    pub renderer: Renderer,
    /// The renderer of the depth a network is given, at its input size (see
    /// [`SimCamera::set_depth_size`]); without one, the frame's own depth buffer.
    depth_renderer: Option<Renderer>,
    /// A finished frame's canvas, drawn over by the next frame instead of a new one.
    spare: Option<Canvas>,
    pub mount: CameraMount,
    /// Sensor noise, grey levels.
    pub noise_sigma: f64,
    /// Exposure time (for motion blur), s.
    pub exposure_time_s: f64,
    /// Relative size of the slow auto-exposure wander (0 = none).
    pub exposure_wander: f64,
    exposure: f64,
    rng: SplitMix64,
    /// Where the movers are now: the next frame exposed shows them there.
    movers: Vec<MoverPose>,
    /// Copies of the renderers with the movers placed for the frame drawn last (kept, so
    /// that their buffers are too).
    placed: std::sync::Mutex<[Option<Renderer>; 2]>,
}

impl Clone for SimCamera {
    fn clone(&self) -> Self {
        SimCamera {
            renderer: self.renderer.clone(),
            depth_renderer: self.depth_renderer.clone(),
            spare: None,
            mount: self.mount,
            noise_sigma: self.noise_sigma,
            exposure_time_s: self.exposure_time_s,
            exposure_wander: self.exposure_wander,
            exposure: self.exposure,
            rng: self.rng.clone(),
            movers: self.movers.clone(),
            placed: Default::default(),
        }
    }
}

/// One captured frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Capture time on the simulated clock, s.
    pub time_s: f64,
    pub sequence: u64,
    /// The RGB image, its luma and the depth buffer, as far as they are drawn (see
    /// [`SimCamera::expose_at`] and [`SimCamera::develop_rows`]).
    pub canvas: Canvas,
    /// The depth buffer at the depth network's input size, once drawn (see
    /// [`SimCamera::develop_network_depth`]).
    pub network_depth: Option<DepthImage>,
    /// Ground-truth camera pose at capture.
    pub pose: CameraPose,
    /// The sensor's state at capture (noise seed, exposure, blur), so that a frame exposed
    /// without its pixels can be developed later into exactly the image it would have had.
    pub effects: Effects,
    /// Where the movers were at capture (a frame developed later shows them there).
    pub movers: Vec<MoverPose>,
}

impl Frame {
    /// Whether none of the frame's pixels are drawn (see [`SimCamera::expose_at`]); its
    /// depth buffer may be.
    pub fn is_latent(&self) -> bool {
        self.canvas.is_blank()
    }

    /// The depth buffer the depth network's frame has, once drawn: at the network's size
    /// when the camera has one, otherwise the frame's own.
    pub fn network_depth(&self) -> Option<&DepthImage> {
        self.network_depth.as_ref().or(self.canvas.has_depth().then_some(&self.canvas.depth))
    }

    /// Fills the frame with one grey level and one depth, both its own buffers and the
    /// network's (a camera that delivers black frames); a latent frame gets a canvas first.
    pub fn fill(&mut self, camera: &SimCamera, grey: u8, depth: f32) {
        if self.canvas.luma.is_empty() {
            self.canvas = Canvas::new(camera.renderer.intrinsics(), true);
        }
        self.canvas.fill(grey, depth);
        self.network_depth = camera.depth_renderer.as_ref().map(|r| {
            let k = r.intrinsics();
            DepthImage {
                width: k.width as usize,
                height: k.height as usize,
                data: vec![depth; (k.width * k.height) as usize],
            }
        });
    }
}

impl SimCamera {
    pub fn new(intrinsics: CameraIntrinsics, arena: &Arena, mount: CameraMount, seed: u64) -> SimCamera {
        SimCamera {
            renderer: Renderer::new(intrinsics, arena),
            depth_renderer: None,
            spare: None,
            mount,
            noise_sigma: 2.0,
            exposure_time_s: 0.008,
            exposure_wander: 0.05,
            exposure: 1.0,
            rng: SplitMix64::new(seed),
            movers: Vec::new(),
            placed: Default::default(),
        }
    }

    /// Where the movers are for the frames exposed from now on (the simulated world's
    /// [`crate::movers::MoverSet`] at the capture time).
    pub fn set_movers(&mut self, poses: Vec<MoverPose>) {
        self.movers = poses;
    }

    /// Runs `f` with the renderer (`depth`: the depth network's) showing the movers of
    /// `movers`; without movers, the renderer itself.
    fn placed<T>(&self, depth: bool, movers: &[MoverPose], f: impl FnOnce(&Renderer) -> T) -> T {
        let base = if depth { self.depth_renderer.as_ref().unwrap_or(&self.renderer) } else { &self.renderer };
        if movers.is_empty() {
            return f(base);
        }
        let mut cache = self.placed.lock().unwrap_or_else(|e| e.into_inner());
        let r = cache[usize::from(depth)].get_or_insert_with(|| base.clone());
        r.place_movers(movers);
        f(r)
    }

    /// Lets the renderers split a frame into tasks of the current rayon pool, or not (see
    /// [`Renderer::parallel`]); the pixels are the same either way.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.renderer.parallel = parallel;
        if let Some(r) = &mut self.depth_renderer {
            r.parallel = parallel;
        }
    }

    /// Draws the depth network's frames at its input size, `width` x `height` (MiDaS small:
    /// 256x256): one ray per pixel of the resized image, through the camera's own lens
    /// ([`CameraIntrinsics::resized`]), instead of the full frame's depth buffer resampled.
    /// Both are the scene's depth where the resized image's pixels look; the full frame
    /// costs six times the rays.
    pub fn set_depth_size(&mut self, width: u32, height: u32, arena: &Arena) {
        let k = self.renderer.intrinsics().resized(width, height);
        let mut r = Renderer::new(k, arena);
        r.parallel = self.renderer.parallel;
        self.depth_renderer = Some(r);
    }

    /// Shows or hides tag `id` in the frames drawn from now on (see [`Renderer::show_tag`]).
    pub fn show_tag(&mut self, id: u32, shown: bool) {
        self.renderer.show_tag(id, shown);
        if let Some(r) = &mut self.depth_renderer {
            r.show_tag(id, shown);
        }
    }

    /// The depth buffer the depth network's frame needs, drawn once (see
    /// [`Frame::network_depth`]).
    pub fn develop_network_depth<'f>(&self, frame: &'f mut Frame) -> &'f DepthImage {
        if self.depth_renderer.is_none() {
            self.draw(frame, Window { u0: 0, v0: 0, u1: 0, v1: 0 }, true);
            return &frame.canvas.depth;
        }
        let depth = match frame.network_depth.take() {
            Some(d) => d,
            None => self.placed(true, &frame.movers, |r| {
                let mut canvas = Canvas::new(r.intrinsics(), false);
                r.draw_rows(&frame.pose, &frame.effects, 0, 0, true, &mut canvas);
                canvas.depth
            }),
        };
        frame.network_depth.insert(depth)
    }

    /// Renders what the camera on `vehicle` sees now.
    pub fn capture(&mut self, vehicle: &Vehicle, time_s: f64, sequence: u64) -> Frame {
        let (roll, pitch, yaw) = vehicle.euler();
        self.capture_at(vehicle.body.position, [roll, pitch, yaw], vehicle.body.rates, time_s, sequence)
    }

    /// Renders the view from a body pose (NED position, roll/pitch/yaw) with body rates
    /// (for motion blur) — e.g. the pose an autopilot reports.
    pub fn capture_at(
        &mut self,
        position: Vector3<f64>,
        rpy: [f64; 3],
        rates: Vector3<f64>,
        time_s: f64,
        sequence: u64,
    ) -> Frame {
        let mut frame = self.expose_at(position, rpy, rates, time_s, sequence);
        self.develop(&mut frame);
        frame
    }

    /// Takes the frame as [`SimCamera::capture_at`] does (the sensor's state moves on the
    /// same way) but leaves its pixels undrawn: a latent frame, for a caller that knows no
    /// one will look at it, or that will [`SimCamera::develop`] it when someone does.
    pub fn expose_at(
        &mut self,
        position: Vector3<f64>,
        rpy: [f64; 3],
        rates: Vector3<f64>,
        time_s: f64,
        sequence: u64,
    ) -> Frame {
        let pose = CameraPose::from_body(position, rpy[0], rpy[1], rpy[2], &self.mount);
        // Body rates seen in the camera frame, for motion blur.
        let w_cam = self.mount.r_body_cam().transpose() * rates;
        // Auto-exposure wanders slowly around nominal.
        self.exposure += 0.1 * (1.0 - self.exposure) + 0.2 * self.exposure_wander * self.rng.normal();
        self.exposure = self.exposure.clamp(1.0 - 3.0 * self.exposure_wander, 1.0 + 3.0 * self.exposure_wander);
        let fx = Effects {
            noise_sigma: self.noise_sigma,
            exposure: self.exposure,
            angular_velocity_cam: w_cam,
            exposure_time_s: self.exposure_time_s,
            seed: self.rng.next_u64(),
        };
        let canvas = self.spare.take().map_or_else(Canvas::empty, |mut c| {
            c.reset();
            c
        });
        Frame { time_s, sequence, canvas, network_depth: None, pose, effects: fx, movers: self.movers.clone() }
    }

    /// Takes back a frame no one reads any more: the next frame is drawn into its buffers
    /// (a frame's pixels are only read where they are drawn, so what it held is never seen).
    pub fn recycle(&mut self, frame: Frame) {
        self.spare = Some(frame.canvas);
    }

    /// Draws the rest of a frame's pixels (what is already drawn is left as it is).
    pub fn develop(&self, frame: &mut Frame) {
        let h = self.renderer.intrinsics().height as usize;
        self.develop_rows(frame, 0, h);
    }

    /// Draws rows `v0..v1` of a frame (and the rest of their bands of
    /// [`crate::render::BAND_ROWS`] rows), as they are in the whole frame, bit for bit.
    pub fn develop_rows(&self, frame: &mut Frame, v0: usize, v1: usize) {
        let w = self.renderer.intrinsics().width as usize;
        self.draw(frame, Window { u0: 0, v0, u1: w, v1 }, false);
    }

    /// Draws the pixels of `win` of a frame (and the rest of their tiles, see
    /// [`Renderer::draw_window`]), as they are in the whole frame, bit for bit.
    pub fn develop_window(&self, frame: &mut Frame, win: Window) {
        self.draw(frame, win, false);
    }

    /// Draws the depth network's buffer of a frame (see [`SimCamera::develop_network_depth`])
    /// and the pixels of `win` (none when it is empty), the sensor exposing only what is asked.
    pub fn develop_depth(&self, frame: &mut Frame, win: Window) {
        if self.depth_renderer.is_none() {
            return self.draw(frame, win, true);
        }
        self.develop_network_depth(frame);
        if win.u0 < win.u1 && win.v0 < win.v1 {
            self.draw(frame, win, false);
        }
    }

    fn draw(&self, frame: &mut Frame, win: Window, all_depth: bool) {
        if frame.canvas.luma.is_empty() {
            frame.canvas = Canvas::new(self.renderer.intrinsics(), true);
        }
        let (pose, effects, canvas) = (&frame.pose, &frame.effects, &mut frame.canvas);
        self.placed(false, &frame.movers, |r| r.draw_window(pose, effects, win, all_depth, canvas));
    }
}

/// Options of a lockstep run.
#[derive(Debug, Clone)]
pub struct LockstepOptions {
    pub seed: u64,
    /// Mean wind (NED, m/s) and gust strength (m/s); gusts come from the seed.
    pub wind_mean_m_s: Vector3<f64>,
    pub gust_sigma_m_s: f64,
    /// Companion → autopilot delivery delay, s (serial or UDP plus PX4's queueing).
    pub link_latency_s: f64,
    pub px4: Px4Params,
    pub vehicle: VehicleParams,
}

impl Default for LockstepOptions {
    fn default() -> Self {
        LockstepOptions {
            seed: 1,
            wind_mean_m_s: Vector3::zeros(),
            gust_sigma_m_s: 0.15,
            link_latency_s: 0.005,
            px4: Px4Params::default(),
            vehicle: VehicleParams::default(),
        }
    }
}

/// The vehicle in simulated time, driven message by message.
#[derive(Debug, Clone)]
pub struct Lockstep {
    pub px4: Px4Sim,
    companion: MavHeader,
    link_latency_s: f64,
    in_flight: VecDeque<(f64, MavMessage)>,
    pending_out: Vec<MavMessage>,
}

impl Lockstep {
    pub fn new(arena: Arena, options: LockstepOptions) -> Lockstep {
        let mut px4 = Px4Sim::new(arena, options.vehicle.clone(), options.px4.clone());
        px4.vehicle.wind =
            Wind::new(options.wind_mean_m_s, options.gust_sigma_m_s, 2.0, common::rng::Stream::Wind.seed(options.seed));
        Lockstep {
            px4,
            companion: MavHeader { system_id: 1, component_id: 191, sequence: 0 },
            link_latency_s: options.link_latency_s,
            in_flight: VecDeque::new(),
            pending_out: Vec::new(),
        }
    }

    pub fn now_s(&self) -> f64 {
        self.px4.now_s()
    }

    /// Queues a message from the companion; it reaches the autopilot after the link latency.
    pub fn send(&mut self, msg: MavMessage) {
        self.in_flight.push_back((self.now_s() + self.link_latency_s, msg));
    }

    /// Advances the simulated clock by `dt_s` and returns what the autopilot sent meanwhile
    /// (acks, status texts and telemetry at their rates), in order.
    pub fn advance(&mut self, dt_s: f64) -> Vec<MavMessage> {
        let end = self.now_s() + dt_s;
        while self.now_s() + PHYSICS_DT_S <= end + 1e-9 {
            while self.in_flight.front().is_some_and(|(t, _)| *t <= self.now_s()) {
                if let Some((_, msg)) = self.in_flight.pop_front() {
                    self.px4.handle(&self.companion, &msg);
                }
            }
            self.px4.step(PHYSICS_DT_S);
            let outbox = self.px4.drain_outbox();
            self.pending_out.extend(outbox);
            let telemetry = self.px4.due_telemetry();
            self.pending_out.extend(telemetry);
        }
        std::mem::take(&mut self.pending_out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::px4::{body_velocity_setpoint, command_long};
    use mavlink::dialects::common::MavCmd;

    /// A scripted flight: stream, arm, offboard, climb, fly a curve. Returns every position.
    fn scripted(seed: u64) -> Vec<[u64; 3]> {
        let mut arena = Arena::paper_default();
        arena.obstacles.clear();
        arena.gates.clear();
        let mut ls = Lockstep::new(arena, LockstepOptions { seed, gust_sigma_m_s: 0.4, ..LockstepOptions::default() });
        let mut track = Vec::new();
        for k in 0..(12.0 * 30.0) as usize {
            let t = k as f64 / 30.0;
            let (fwd, down, yaw_rate) = if t < 5.0 { (0.0, -0.3, 0.0) } else { (0.6, 0.0, 0.3) };
            ls.send(body_velocity_setpoint(1, fwd, 0.0, down, yaw_rate));
            if k == 75 {
                ls.send(command_long(1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
                ls.send(command_long(1, MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
            }
            ls.advance(1.0 / 30.0);
            let p = ls.px4.vehicle.body.position;
            track.push([p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]);
        }
        assert!(ls.px4.vehicle.altitude_m() > 0.5, "the script flies: {}", ls.px4.vehicle.altitude_m());
        track
    }

    #[test]
    fn same_seed_same_trajectory_bit_for_bit() {
        let a = scripted(7);
        let b = scripted(7);
        assert_eq!(a, b);
        let c = scripted(8);
        assert_ne!(a, c, "the gusts come from the seed");
    }

    #[test]
    fn frames_replay_bit_for_bit() {
        let arena = Arena::paper_default();
        let mut cams =
            [1, 1].map(|seed| SimCamera::new(CameraIntrinsics::d435i_640x480(), &arena, CameraMount::default(), seed));
        let v = Vehicle::on_ground(VehicleParams::default(), [0.0, 0.0], 0.0, &arena);
        let f0 = cams[0].capture(&v, 0.0, 0);
        let f1 = cams[1].capture(&v, 0.0, 0);
        assert_eq!(f0.canvas.rgb, f1.canvas.rgb);
        let g0 = cams[0].capture(&v, 0.033, 1);
        assert_ne!(f0.canvas.rgb, g0.canvas.rgb, "noise changes from frame to frame");
    }
}
