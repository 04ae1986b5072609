//! The quadrotor: a 6-DoF rigid body with motor lag, drag and wind, flown by a PX4-like
//! cascade (position → velocity → acceleration → attitude and thrust → body rates →
//! mixer), and its contacts with the arena.
//!
//! # Conventions
//! World NED, body FRD, attitude as the unit quaternion `q_world_body`. Defaults are the
//! paper's vehicle: 1.1485 kg, 0.155 m arms, thrust-to-weight 4:1. Gains follow PX4's
//! multicopter defaults in spirit (velocity P 1.8 / I 0.4 horizontally, 4 / 2 vertically).

use nalgebra::{Matrix3, Matrix4, UnitQuaternion, Vector3, Vector4};

use common::rng::SplitMix64;

use crate::arena::Arena;
use crate::estimator::{Estimator, Nav};
use crate::movers::MoverSet;

pub const GRAVITY_M_S2: f64 = 9.80665;

/// Physical parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub arm_m: f64,
    pub inertia_kg_m2: Vector3<f64>,
    pub thrust_to_weight: f64,
    /// First-order motor time constant, s.
    pub motor_tau_s: f64,
    /// Reaction torque per newton of thrust, m.
    pub yaw_moment_m: f64,
    /// Linear and quadratic drag, N/(m/s) and N/(m/s)^2.
    pub drag_linear: f64,
    pub drag_quadratic: f64,
    /// Radius of the sphere that must not touch anything, m (arms plus propellers).
    pub collision_radius_m: f64,
    /// Largest tilt the attitude loop commands, rad.
    pub tilt_max_rad: f64,
    /// Largest horizontal and vertical speeds the position loop commands, m/s.
    pub max_xy_speed_m_s: f64,
    pub max_up_m_s: f64,
    pub max_down_m_s: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            mass_kg: 1.1485,
            arm_m: 0.155,
            inertia_kg_m2: Vector3::new(0.0082, 0.0082, 0.0149),
            thrust_to_weight: 4.0,
            motor_tau_s: 0.03,
            yaw_moment_m: 0.016,
            drag_linear: 0.25,
            drag_quadratic: 0.05,
            collision_radius_m: 0.2,
            tilt_max_rad: 35f64.to_radians(),
            max_xy_speed_m_s: 3.0,
            max_up_m_s: 1.5,
            max_down_m_s: 1.0,
        }
    }
}

/// Gusty wind: an Ornstein-Uhlenbeck velocity around a mean, from a seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Wind {
    pub mean_m_s: Vector3<f64>,
    pub gust_sigma_m_s: f64,
    pub gust_tau_s: f64,
    gust: Vector3<f64>,
    rng: SplitMix64,
}

impl Wind {
    pub fn calm() -> Wind {
        Wind::new(Vector3::zeros(), 0.0, 2.0, 0)
    }

    pub fn new(mean_m_s: Vector3<f64>, gust_sigma_m_s: f64, gust_tau_s: f64, seed: u64) -> Wind {
        Wind { mean_m_s, gust_sigma_m_s, gust_tau_s, gust: Vector3::zeros(), rng: SplitMix64::new(seed) }
    }

    fn step(&mut self, dt: f64) -> Vector3<f64> {
        if self.gust_sigma_m_s > 0.0 {
            let a = (-dt / self.gust_tau_s).exp();
            let b = self.gust_sigma_m_s * (1.0 - a * a).sqrt();
            for k in 0..3 {
                self.gust[k] = a * self.gust[k] + b * self.rng.normal();
            }
        }
        self.mean_m_s + self.gust
    }
}

/// What the cascade should track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YawTarget {
    /// Hold this heading, rad.
    Angle(f64),
    /// Turn at this rate, rad/s (feed-forward plus an integrated heading setpoint).
    Rate(f64),
}

/// Setpoint of the cascade: an optional position (NED) plus a velocity feed-forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlTarget {
    pub position: Option<Vector3<f64>>,
    pub velocity: Vector3<f64>,
    pub yaw: YawTarget,
    /// Motors off (disarmed or killed).
    pub motors_off: bool,
}

impl ControlTarget {
    pub const OFF: ControlTarget = ControlTarget {
        position: None,
        velocity: Vector3::new(0.0, 0.0, 0.0),
        yaw: YawTarget::Rate(0.0),
        motors_off: true,
    };
}

pub use crate::body::RigidBody;

pub use common::truth::{Collision, GateCrossing};

/// The simulated quadrotor with its flight controller.
#[derive(Debug, Clone)]
pub struct Vehicle {
    pub params: VehicleParams,
    pub body: RigidBody,
    /// What the autopilot believes of `body`; the cascade flies on it (the truth unless
    /// the autopilot sets one, see [`crate::px4::Px4Sim::new`]).
    pub estimator: Estimator,
    pub wind: Wind,
    motors_n: Vector4<f64>,
    mixer_inv: Matrix4<f64>,
    vel_integral: Vector3<f64>,
    rate_integral: Vector3<f64>,
    yaw_setpoint: Option<f64>,
    /// On the floor with the motors idle.
    pub landed: bool,
    /// Crashed: motors stopped for good.
    pub crashed: bool,
    pub crossings: Vec<GateCrossing>,
    pub collisions: Vec<Collision>,
    /// Smallest distance between the collision sphere and any cylinder, m.
    pub min_obstacle_clearance_m: f64,
    /// Smallest distance between the collision sphere and any mover, at each instant, m.
    pub min_mover_clearance_m: f64,
    /// The arena's movers, started as the vehicle comes near (see [`crate::movers`]).
    pub movers: MoverSet,
    /// Time a mover was in the forward camera's view (within [`MOVER_VIEW_HFOV_RAD`] of
    /// the heading) and within [`MOVER_VIEW_M`], up to the vehicle's closest approach to
    /// any mover, s: how long the flight software could have seen what came closest.
    pub mover_in_view_s: f64,
    in_view_total_s: f64,
    gate_side: Vec<f64>,
}

impl Vehicle {
    /// A vehicle standing on the floor at `position_xy` with heading `yaw`.
    pub fn on_ground(params: VehicleParams, position_xy: [f64; 2], yaw: f64, arena: &Arena) -> Vehicle {
        // Motors at 45°, 135°, 225°, 315°; alternating spin directions.
        let a = params.arm_m / std::f64::consts::SQRT_2;
        let motors = [(a, a, 1.0), (-a, -a, 1.0), (a, -a, -1.0), (-a, a, -1.0)];
        let mixer = Matrix4::from_fn(|r, c| {
            let (x, y, s) = motors[c];
            match r {
                0 => 1.0,
                1 => -y,
                2 => x,
                _ => params.yaw_moment_m * s,
            }
        });
        let mixer_inv = mixer.try_inverse().unwrap_or_else(Matrix4::identity);
        let mut v = Vehicle {
            body: RigidBody {
                position: Vector3::new(position_xy[0], position_xy[1], 0.0),
                velocity: Vector3::zeros(),
                attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                rates: Vector3::zeros(),
                acceleration: Vector3::zeros(),
            },
            params,
            estimator: Estimator::truth(),
            wind: Wind::calm(),
            motors_n: Vector4::zeros(),
            mixer_inv,
            vel_integral: Vector3::zeros(),
            rate_integral: Vector3::zeros(),
            yaw_setpoint: None,
            landed: true,
            crashed: false,
            crossings: Vec::new(),
            collisions: Vec::new(),
            min_obstacle_clearance_m: f64::INFINITY,
            min_mover_clearance_m: f64::INFINITY,
            movers: MoverSet::new(&arena.movers),
            mover_in_view_s: 0.0,
            in_view_total_s: 0.0,
            gate_side: Vec::new(),
        };
        v.gate_side = arena.gates.iter().map(|g| v.gate_coordinates(g).0).collect();
        v
    }

    /// (roll, pitch, yaw), radians.
    pub fn euler(&self) -> (f64, f64, f64) {
        self.body.attitude.euler_angles()
    }

    /// The state as the autopilot's estimator has it.
    pub fn nav(&self) -> Nav {
        self.estimator.nav(&self.body)
    }

    pub fn max_thrust_n(&self) -> f64 {
        self.params.thrust_to_weight * self.params.mass_kg * GRAVITY_M_S2
    }

    /// Height above the floor, m.
    pub fn altitude_m(&self) -> f64 {
        -self.body.position.z
    }

    fn gate_coordinates(&self, g: &crate::arena::Gate) -> (f64, f64, f64) {
        let (n, u, _) = g.axes();
        let rel = self.body.position - Vector3::new(g.position_m[0], g.position_m[1], 0.0);
        (rel.dot(&n), rel.dot(&u), -self.body.position.z)
    }

    /// The cascade: target → motor thrust commands, flown on the estimate (the gyros'
    /// body rates are exact).
    fn control(&mut self, target: &ControlTarget, dt: f64) -> Vector4<f64> {
        let p = &self.params;
        let b = &self.estimator.nav(&self.body);
        let rates = self.body.rates;
        if target.motors_off || self.crashed {
            self.vel_integral = Vector3::zeros();
            self.rate_integral = Vector3::zeros();
            self.yaw_setpoint = None;
            return Vector4::zeros();
        }
        // Position loop (P) to a velocity setpoint, limited like MPC_XY_VEL_MAX / Z_VEL_MAX.
        let mut v_sp = target.velocity;
        if let Some(ps) = target.position {
            v_sp += Vector3::new(0.95, 0.95, 1.0).component_mul(&(ps - b.position));
        }
        let xy = v_sp.xy().norm();
        if xy > p.max_xy_speed_m_s {
            let k = p.max_xy_speed_m_s / xy;
            v_sp.x *= k;
            v_sp.y *= k;
        }
        v_sp.z = v_sp.z.clamp(-p.max_up_m_s, p.max_down_m_s);

        // Velocity loop (PID) to an acceleration setpoint.
        let e = v_sp - b.velocity;
        let kp = Vector3::new(1.8, 1.8, 4.0);
        let ki = Vector3::new(0.4, 0.4, 2.0);
        let kd = Vector3::new(0.2, 0.2, 0.0);
        self.vel_integral += e * dt;
        self.vel_integral = self.vel_integral.map(|v| v.clamp(-3.0, 3.0));
        let a_sp = kp.component_mul(&e) + ki.component_mul(&self.vel_integral) - kd.component_mul(&b.acceleration);

        // Acceleration to a thrust vector, tilt-limited.
        let g = Vector3::new(0.0, 0.0, GRAVITY_M_S2);
        let mut f = (a_sp - g) * p.mass_kg;
        let up = -f.z;
        let horiz = f.xy().norm();
        let max_horiz = up.max(0.1 * p.mass_kg * GRAVITY_M_S2) * p.tilt_max_rad.tan();
        if horiz > max_horiz {
            let k = max_horiz / horiz;
            f.x *= k;
            f.y *= k;
        }
        if f.z > -0.1 * p.mass_kg * GRAVITY_M_S2 {
            f.z = -0.1 * p.mass_kg * GRAVITY_M_S2;
        }
        let z_des = -f.normalize();

        // Heading setpoint: held, or integrated from the rate with a bounded lead.
        let (_, _, yaw_now) = b.attitude.euler_angles();
        let (yaw_sp, yaw_rate_ff) = match target.yaw {
            YawTarget::Angle(a) => {
                self.yaw_setpoint = Some(a);
                (a, 0.0)
            }
            YawTarget::Rate(r) => {
                let sp = self.yaw_setpoint.unwrap_or(yaw_now) + r * dt;
                let lead = wrap_pi(sp - yaw_now).clamp(-0.3, 0.3);
                let sp = yaw_now + lead;
                self.yaw_setpoint = Some(sp);
                (sp, r)
            }
        };
        let x_c = Vector3::new(yaw_sp.cos(), yaw_sp.sin(), 0.0);
        let y_des = z_des.cross(&x_c).normalize();
        let x_des = y_des.cross(&z_des);
        let r_des = Matrix3::from_columns(&[x_des, y_des, z_des]);
        let r = b.attitude.to_rotation_matrix().into_inner();

        // Attitude loop (geometric, P) to body rates, with the yaw-rate feed-forward.
        let e_r_m = (r_des.transpose() * r - r.transpose() * r_des) * 0.5;
        let e_r = Vector3::new(e_r_m[(2, 1)], e_r_m[(0, 2)], e_r_m[(1, 0)]);
        let k_att = Vector3::new(6.5, 6.5, 2.8);
        let ff = r.transpose() * Vector3::new(0.0, 0.0, yaw_rate_ff);
        let mut w_sp = -k_att.component_mul(&e_r) + ff;
        w_sp = w_sp.map(|w| w.clamp(-3.5, 3.5));

        // Rate loop (PI) to torques, with the gyroscopic term.
        let j = p.inertia_kg_m2;
        let ew = w_sp - rates;
        self.rate_integral += ew * dt;
        self.rate_integral = self.rate_integral.map(|v| v.clamp(-0.5, 0.5));
        let k_rate = Vector3::new(28.0, 28.0, 14.0);
        let tau = j.component_mul(&(k_rate.component_mul(&ew) + 4.0 * self.rate_integral))
            + rates.cross(&j.component_mul(&rates));

        // Collective thrust along the current body z, then the mixer.
        let z_b = r * Vector3::new(0.0, 0.0, 1.0);
        let thrust = (-f.dot(&z_b)).clamp(0.0, self.max_thrust_n());
        let cmd = self.mixer_inv * Vector4::new(thrust, tau.x, tau.y, tau.z);
        let f_max = self.max_thrust_n() / 4.0;
        cmd.map(|f| f.clamp(0.0, f_max))
    }

    /// Advances the vehicle by `dt` seconds (a few milliseconds) toward `target`.
    pub fn step(&mut self, now_s: f64, target: &ControlTarget, arena: &Arena, dt: f64) {
        let cmd = self.control(target, dt);
        let alpha = (dt / self.params.motor_tau_s).min(1.0);
        self.motors_n += (cmd - self.motors_n) * alpha;

        let p = &self.params;
        let b = &mut self.body;
        let r = b.attitude.to_rotation_matrix();
        let thrust: f64 = self.motors_n.sum();
        let a = p.arm_m / std::f64::consts::SQRT_2;
        let m = &self.motors_n;
        let tau = Vector3::new(
            -(a * m[0] - a * m[1] - a * m[2] + a * m[3]),
            a * m[0] - a * m[1] + a * m[2] - a * m[3],
            p.yaw_moment_m * (m[0] + m[1] - m[2] - m[3]),
        );
        let wind = self.wind.step(dt);
        let air = b.velocity - wind;
        let drag = -air * p.drag_linear - air * air.norm() * p.drag_quadratic;
        let force = r * Vector3::new(0.0, 0.0, -thrust) + Vector3::new(0.0, 0.0, p.mass_kg * GRAVITY_M_S2) + drag;
        let acc = force / p.mass_kg;
        b.acceleration = acc;
        b.velocity += acc * dt;
        b.position += b.velocity * dt;
        let j = p.inertia_kg_m2;
        let w_dot = (tau - b.rates.cross(&j.component_mul(&b.rates))).component_div(&j);
        b.rates += w_dot * dt;
        b.attitude = UnitQuaternion::new_normalize(
            b.attitude.into_inner() + b.attitude.into_inner() * nalgebra::Quaternion::from_imag(b.rates * (0.5 * dt)),
        );

        // The floor: contact, and "landed" when resting with little thrust.
        if b.position.z >= 0.0 {
            if b.velocity.z > 2.0 && !self.crashed {
                self.collisions.push(Collision {
                    time_s: now_s,
                    what: "floor (hard landing)".into(),
                    position_m: b.position.into(),
                });
                self.crashed = true;
            }
            b.position.z = 0.0;
            b.velocity.z = b.velocity.z.min(0.0);
            b.velocity.x *= 0.5;
            b.velocity.y *= 0.5;
            b.rates *= 0.5;
            // Level out on the ground.
            let (_, _, yaw) = b.attitude.euler_angles();
            b.attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        }
        self.landed = b.position.z >= -0.02 && thrust < 0.95 * p.mass_kg * GRAVITY_M_S2;
        self.estimator.update(dt, &self.body, self.landed);
        self.contacts(now_s, arena, dt);
    }

    fn contacts(&mut self, now_s: f64, arena: &Arena, dt: f64) {
        let pos = self.body.position;
        let rv = self.params.collision_radius_m;
        let mut hits: Vec<String> = Vec::new();
        for (i, c) in arena.obstacles.iter().enumerate() {
            let d = ((pos.x - c.position_m[0]).powi(2) + (pos.y - c.position_m[1]).powi(2)).sqrt() - c.radius_m;
            let h = -pos.z;
            let clearance =
                if h > c.height_m { (d.max(0.0).powi(2) + (h - c.height_m).powi(2)).sqrt() } else { d } - rv;
            self.min_obstacle_clearance_m = self.min_obstacle_clearance_m.min(clearance);
            if clearance < 0.0 {
                hits.push(format!("obstacle {i}"));
            }
        }
        if !self.movers.is_empty() {
            self.movers.update(now_s, [pos.x, pos.y]);
            let (_, _, yaw) = self.body.attitude.euler_angles();
            let poses = self.movers.poses(now_s);
            let seen = poses.iter().any(|m| {
                let (dx, dy) = (m.position_m[0] - pos.x, m.position_m[1] - pos.y);
                let bearing = wrap_pi(dy.atan2(dx) - yaw);
                bearing.abs() < MOVER_VIEW_HFOV_RAD / 2.0 && dx.hypot(dy) - m.radius_m < MOVER_VIEW_M
            });
            if seen {
                self.in_view_total_s += dt;
            }
            for (i, m) in poses.iter().enumerate() {
                let clearance = crate::movers::clearance(m, pos.into(), rv);
                if clearance < self.min_mover_clearance_m {
                    self.mover_in_view_s = self.in_view_total_s;
                }
                self.min_mover_clearance_m = self.min_mover_clearance_m.min(clearance);
                if clearance < 0.0 {
                    hits.push(format!("mover {i} ({})", m.kind.name()));
                }
            }
        }
        for (i, g) in arena.gates.iter().enumerate() {
            let (n, u, h) = self.gate_coordinates(g);
            if gate_frame_distance(g, n, u, h) < rv {
                hits.push(format!("gate {i} frame"));
            }
            let before = self.gate_side[i];
            if before < 0.0 && n >= 0.0 {
                let half = g.opening_width_m / 2.0;
                let through = u.abs() < half && h > g.opening_bottom_m && h < g.opening_bottom_m + g.opening_height_m;
                self.crossings.push(GateCrossing {
                    gate: i,
                    time_s: now_s,
                    through_opening: through,
                    u_m: u,
                    height_m: h,
                });
            }
            self.gate_side[i] = n;
        }
        let r = &arena.room;
        if pos.x - rv < r.x_m[0] || pos.x + rv > r.x_m[1] || pos.y - rv < r.y_m[0] || pos.y + rv > r.y_m[1] {
            hits.push("wall".into());
        }
        if -pos.z + rv > r.height_m {
            hits.push("ceiling".into());
        }
        for what in hits {
            // One record per contact episode: skip repeats while still touching.
            let repeat = self.collisions.last().is_some_and(|c| c.what == what && now_s - c.time_s < 0.5);
            if !repeat {
                self.collisions.push(Collision { time_s: now_s, what, position_m: pos.into() });
            }
            self.crashed = true;
        }
    }
}

/// The forward camera's horizontal field of view the referee counts a mover in view with,
/// rad: the simulated camera's 2 atan(320 / 615) (the referee used 1.2, the colour stream's
/// 69° for 16:9 modes, before 2026-12-24).
pub const MOVER_VIEW_HFOV_RAD: f64 = 0.958;
/// How near a mover must be to count as in view, m (the moving-obstacle watch's 3 m).
pub const MOVER_VIEW_M: f64 = 3.0;

/// Distance from a point (gate coordinates n, u, height) to the nearest part of the gate's
/// frame or panel, m.
fn gate_frame_distance(g: &crate::arena::Gate, n: f64, u: f64, h: f64) -> f64 {
    let t = g.frame_thickness_m;
    let w = g.opening_width_m;
    let top = g.opening_bottom_m + g.opening_height_m;
    // Boxes as (u centre, height centre, half u, half height); all have half n = t/2.
    let boxes = [
        (-(w + t) / 2.0, (top + t) / 2.0, t / 2.0, (top + t) / 2.0),
        ((w + t) / 2.0, (top + t) / 2.0, t / 2.0, (top + t) / 2.0),
        (0.0, top + t / 2.0, w / 2.0, t / 2.0),
        (0.0, (g.opening_bottom_m) / 2.0, w / 2.0, g.opening_bottom_m / 2.0),
    ];
    boxes
        .iter()
        .map(|&(cu, ch, hu, hh)| {
            let dn = (n.abs() - t / 2.0).max(0.0);
            let du = ((u - cu).abs() - hu).max(0.0);
            let dh = ((h - ch).abs() - hh).max(0.0);
            (dn * dn + du * du + dh * dh).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Wraps an angle to [-π, π).
pub fn wrap_pi(a: f64) -> f64 {
    let t = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
    t - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hover_target(z: f64) -> ControlTarget {
        ControlTarget {
            position: Some(Vector3::new(0.0, 0.0, z)),
            velocity: Vector3::zeros(),
            yaw: YawTarget::Angle(0.0),
            motors_off: false,
        }
    }

    fn fly(v: &mut Vehicle, arena: &Arena, target: &ControlTarget, from_s: f64, seconds: f64) -> f64 {
        let dt = 0.002;
        let steps = (seconds / dt) as usize;
        for k in 0..steps {
            v.step(from_s + k as f64 * dt, target, arena, dt);
        }
        from_s + steps as f64 * dt
    }

    fn empty_arena() -> Arena {
        let mut a = Arena::paper_default();
        a.gates.clear();
        a.obstacles.clear();
        a
    }

    #[test]
    fn takes_off_and_hovers_at_the_setpoint() {
        let arena = empty_arena();
        let mut v = Vehicle::on_ground(VehicleParams::default(), [0.0, 0.0], 0.0, &arena);
        assert!(v.landed);
        let t = fly(&mut v, &arena, &hover_target(-1.5), 0.0, 8.0);
        assert!((v.altitude_m() - 1.5).abs() < 0.05, "altitude {}", v.altitude_m());
        assert!(v.body.velocity.norm() < 0.05);
        assert!(!v.landed && v.collisions.is_empty());
        // Motors off: it falls and lands (hard).
        fly(&mut v, &arena, &ControlTarget::OFF, t, 2.0);
        assert!(v.altitude_m() < 0.01);
    }

    #[test]
    fn tracks_a_velocity_and_a_yaw_rate() {
        let arena = empty_arena();
        let mut v = Vehicle::on_ground(VehicleParams::default(), [0.0, 0.0], 0.0, &arena);
        let t = fly(&mut v, &arena, &hover_target(-1.0), 0.0, 5.0);
        let cmd = ControlTarget {
            position: None,
            velocity: Vector3::new(1.0, 0.0, 0.0),
            yaw: YawTarget::Rate(0.3),
            motors_off: false,
        };
        let t2 = fly(&mut v, &arena, &cmd, t, 4.0);
        assert!(
            (v.body.velocity.x - 1.0).abs() < 0.1 && v.body.velocity.y.abs() < 0.1,
            "velocity {:?}",
            v.body.velocity
        );
        let (_, _, yaw) = v.euler();
        // 4 s at 0.3 rad/s after a short lag.
        assert!((yaw - 1.2).abs() < 0.15, "yaw {yaw}");
        let _ = t2;
    }

    #[test]
    fn crossing_a_gate_through_its_opening_is_recorded() {
        let mut arena = empty_arena();
        arena.gates = Arena::paper_default().gates;
        let g = arena.gates[0].clone();
        let start = g.local_to_world(-1.5, 0.0, 0.0);
        let mut v = Vehicle::on_ground(VehicleParams::default(), [start.x, start.y], g.yaw_rad, &arena);
        let through_height = g.opening_bottom_m + g.opening_height_m / 2.0;
        let t = fly(&mut v, &arena, &hover_target(-through_height).with_xy(start), 0.0, 6.0);
        let cmd = ControlTarget {
            position: None,
            velocity: Vector3::new(0.6, 0.0, 0.0),
            yaw: YawTarget::Angle(0.0),
            motors_off: false,
        };
        fly(&mut v, &arena, &cmd, t, 5.0);
        assert!(v.collisions.is_empty(), "{:?}", v.collisions);
        assert_eq!(v.crossings.len(), 1);
        assert!(v.crossings[0].through_opening, "{:?}", v.crossings[0]);
    }

    #[test]
    fn flying_into_the_panel_is_a_collision() {
        let mut arena = empty_arena();
        arena.gates = Arena::paper_default().gates;
        let g = arena.gates[0].clone();
        let start = g.local_to_world(-1.5, 0.0, 0.0);
        let mut v = Vehicle::on_ground(VehicleParams::default(), [start.x, start.y], g.yaw_rad, &arena);
        let t = fly(&mut v, &arena, &hover_target(-1.0).with_xy(start), 0.0, 6.0);
        let cmd = ControlTarget {
            position: None,
            velocity: Vector3::new(0.6, 0.0, 0.0),
            yaw: YawTarget::Angle(0.0),
            motors_off: false,
        };
        fly(&mut v, &arena, &cmd, t, 5.0);
        assert!(v.collisions.iter().any(|c| c.what == "gate 0 frame"), "{:?}", v.collisions);
        assert!(v.crashed);
    }

    impl ControlTarget {
        fn with_xy(mut self, p: Vector3<f64>) -> ControlTarget {
            if let Some(pos) = self.position.as_mut() {
                pos.x = p.x;
                pos.y = p.y;
            }
            self
        }
    }

    #[test]
    fn wrap() {
        assert!((wrap_pi(2.5 * std::f64::consts::PI) - 0.5 * std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-12);
    }
}
