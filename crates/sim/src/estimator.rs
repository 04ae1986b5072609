//! What a GPS-denied PX4 believes: a modelled estimator between the vehicle's true state
//! and everything the autopilot does with it (its position and velocity loops, its
//! hold and land modes, the LOCAL_POSITION_NED and ATTITUDE it reports).
//!
//! Indoors, PX4's EKF2 gets horizontal velocity from a downward optical-flow sensor (or a
//! tracking camera), height from a downward range sensor, and heading from the gyros alone
//! (a magnetometer is useless near steel and motors). None of it is exact, and the blind
//! parts of a gate pass (climb, forward, descend) and every avoidance manoeuvre are flown on
//! it. The model, per physics step:
//!
//! - **Horizontal velocity**, measured in the body frame: `(1 + scale_error) × truth` from
//!   `delay_s` ago, plus a slowly wandering bias (Ornstein-Uhlenbeck, `velocity_bias_m_s`
//!   over `velocity_bias_tau_s`) and the flow sensor's noise as the EKF's fusion leaves it:
//!   flow noise `flow_noise_rad_s` times the height is the noise of one measurement in m/s;
//!   fused at `flow_rate_hz` with the time constant `fusion_tau_s`, what is left is an
//!   Ornstein-Uhlenbeck error of σ = noise · √(α / (2 − α)), α = 1 / (rate · τ).
//! - **Position** integrated from that velocity: it drifts, as PX4's does without GPS.
//! - **Height** predicted from the vertical velocity estimate and corrected toward the
//!   range sensor (noise `range_noise_m`, fused like the flow), with dropouts
//!   (`range_dropout_per_s`, each `range_dropout_s` long) during which it is only
//!   predicted, and so drifts.
//! - **Heading** drifts at `yaw_drift_rad_s`; roll, pitch and the body rates are the IMU's
//!   and exact. The estimated local frame turns with the heading error, as PX4's does.
//!
//! On the ground the estimate is held (PX4's land detector constrains velocity to zero).
//!
//! # Where the defaults come from
//! - `flow_noise_rad_s` = 0.15: PX4's EKF2_OF_N_MIN, the flow noise EKF2 assumes for a
//!   good-quality flow measurement (EKF2_OF_N_MAX 0.5 for a poor one).
//! - `flow_rate_hz` = 50: a PMW3901-class flow sensor as PX4 publishes it (PX4 drops flow
//!   above 50 Hz into its 20 ms fusion horizon).
//! - `fusion_tau_s` = 0.25: EKF2_TAU_VEL, the time constant of EKF2's output predictor.
//! - `delay_s` = 0.02: EKF2_OF_DELAY, the flow measurement's delay.
//! - `range_noise_m` = 0.05: a TFmini-class lidar's stated ±6 cm (EKF2_RNG_NOISE, 0.1 m, is
//!   what EKF2 assumes, deliberately pessimistic).
//! - `scale_error` = 0.03, `velocity_bias_m_s` = 0.02 over 20 s, `yaw_drift_rad_s` =
//!   0.0005 (1.7°/min), range dropouts 0.05/s of 0.5 s: not published for PX4; chosen so
//!   that the position drifts by 1-3 % of the distance flown, between the < 1 % that Intel
//!   states for its T265 tracking camera and what flow users report. The evaluation spec
//!   draws them over wider ranges.
//! - `enabled` = false turns the model off: the estimate is the truth, for comparison.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use common::rng::SplitMix64;

use crate::body::RigidBody;

/// The estimator's error model (the `[estimator]` table of an arena file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorParams {
    /// `false`: the estimate is the truth.
    pub enabled: bool,
    /// Optical flow's noise as an angular rate (EKF2_OF_N_MIN), rad/s.
    pub flow_noise_rad_s: f64,
    /// Flow measurements per second, Hz.
    pub flow_rate_hz: f64,
    /// How fast the estimate follows its measurements (EKF2_TAU_VEL), s.
    pub fusion_tau_s: f64,
    /// The estimate's horizontal velocity is `(1 + scale_error)` times the truth.
    pub scale_error: f64,
    /// Wandering bias of horizontal velocity (body frame): 1σ, m/s.
    pub velocity_bias_m_s: f64,
    /// Its correlation time, s.
    pub velocity_bias_tau_s: f64,
    /// Age of the velocity and height the estimate is built from (EKF2_OF_DELAY), s.
    pub delay_s: f64,
    /// Range sensor noise, 1σ, m.
    pub range_noise_m: f64,
    /// Range dropouts per second of flight, and the length of each, s.
    pub range_dropout_per_s: f64,
    pub range_dropout_s: f64,
    /// Noise of the vertical velocity estimate (after fusion), 1σ, m/s.
    pub vertical_velocity_noise_m_s: f64,
    /// Heading drift, rad/s (positive: the estimate turns clockwise seen from above).
    pub yaw_drift_rad_s: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        EstimatorParams {
            enabled: true,
            flow_noise_rad_s: 0.15,
            flow_rate_hz: 50.0,
            fusion_tau_s: 0.25,
            scale_error: 0.03,
            velocity_bias_m_s: 0.02,
            velocity_bias_tau_s: 20.0,
            delay_s: 0.02,
            range_noise_m: 0.05,
            range_dropout_per_s: 0.05,
            range_dropout_s: 0.5,
            vertical_velocity_noise_m_s: 0.03,
            yaw_drift_rad_s: 0.0005,
        }
    }
}

impl EstimatorParams {
    /// The estimate is the truth.
    pub fn off() -> EstimatorParams {
        EstimatorParams { enabled: false, ..EstimatorParams::default() }
    }

    /// Checks each field; the error names it and its range.
    pub fn check(&self) -> Result<(), (String, String)> {
        let fields: [(&str, f64, f64, f64); 12] = [
            ("flow_noise_rad_s", self.flow_noise_rad_s, 0.0, 2.0),
            ("flow_rate_hz", self.flow_rate_hz, 1.0, 1000.0),
            ("fusion_tau_s", self.fusion_tau_s, 0.01, 10.0),
            ("scale_error", self.scale_error, -0.5, 0.5),
            ("velocity_bias_m_s", self.velocity_bias_m_s, 0.0, 1.0),
            ("velocity_bias_tau_s", self.velocity_bias_tau_s, 0.1, 1000.0),
            ("delay_s", self.delay_s, 0.0, 0.5),
            ("range_noise_m", self.range_noise_m, 0.0, 1.0),
            ("range_dropout_per_s", self.range_dropout_per_s, 0.0, 10.0),
            ("range_dropout_s", self.range_dropout_s, 0.0, 10.0),
            ("vertical_velocity_noise_m_s", self.vertical_velocity_noise_m_s, 0.0, 1.0),
            ("yaw_drift_rad_s", self.yaw_drift_rad_s, -0.1, 0.1),
        ];
        for (name, v, lo, hi) in fields {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err((format!("estimator.{name}"), format!("= {v} must be in [{lo}, {hi}]")));
            }
        }
        Ok(())
    }

    /// Stationary 1σ of the fused flow error per metre of height, m/s per m.
    fn flow_error_per_m(&self) -> f64 {
        let alpha = (1.0 / (self.flow_rate_hz * self.fusion_tau_s)).min(1.0);
        self.flow_noise_rad_s * (alpha / (2.0 - alpha)).sqrt()
    }
}

/// The estimated state, in PX4's estimated local frame (NED, turned by the heading error).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nav {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    /// The IMU's acceleration, in the estimated frame, m/s².
    pub acceleration: Vector3<f64>,
}

impl Nav {
    /// (roll, pitch, yaw), radians.
    pub fn euler(&self) -> (f64, f64, f64) {
        self.attitude.euler_angles()
    }

    /// Estimated height above the floor, m.
    pub fn altitude_m(&self) -> f64 {
        -self.position.z
    }
}

/// A truth sample kept for the delay.
#[derive(Debug, Clone, Copy)]
struct Sample {
    velocity: Vector3<f64>,
    yaw: f64,
    height: f64,
}

/// The estimator's state.
#[derive(Debug, Clone)]
pub struct Estimator {
    pub params: EstimatorParams,
    rng: SplitMix64,
    /// Truth of the last `delay` steps, oldest first.
    history: std::collections::VecDeque<Sample>,
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    /// Horizontal velocity errors (body frame): fused noise and wandering bias, m/s.
    noise: Vector2<f64>,
    bias: Vector2<f64>,
    vertical_noise: f64,
    /// Height estimate and its fused range error, m.
    height: f64,
    range_error: f64,
    /// Time left in the current range dropout, s.
    dropout_left_s: f64,
    /// Estimated minus true heading, rad.
    yaw_error: f64,
    started: bool,
}

impl Estimator {
    pub fn new(params: EstimatorParams, seed: u64) -> Estimator {
        Estimator {
            params,
            rng: SplitMix64::new(seed),
            history: Default::default(),
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            noise: Vector2::zeros(),
            bias: Vector2::zeros(),
            vertical_noise: 0.0,
            height: 0.0,
            range_error: 0.0,
            dropout_left_s: 0.0,
            yaw_error: 0.0,
            started: false,
        }
    }

    /// An estimator that reports the truth.
    pub fn truth() -> Estimator {
        Estimator::new(EstimatorParams::off(), 0)
    }

    /// Estimated minus true heading, rad.
    pub fn yaw_error_rad(&self) -> f64 {
        self.yaw_error
    }

    /// Whether the range sensor is in a dropout now.
    pub fn range_lost(&self) -> bool {
        self.dropout_left_s > 0.0
    }

    /// The estimate given the true `body`.
    pub fn nav(&self, body: &RigidBody) -> Nav {
        if !self.params.enabled || !self.started {
            return Nav {
                position: body.position,
                velocity: body.velocity,
                attitude: body.attitude,
                acceleration: body.acceleration,
            };
        }
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw_error);
        Nav {
            position: self.position,
            velocity: self.velocity,
            attitude: turn * body.attitude,
            acceleration: turn * body.acceleration,
        }
    }

    /// Moves the estimate on by `dt` after the body moved; `landed`: resting on the floor.
    pub fn update(&mut self, dt: f64, body: &RigidBody, landed: bool) {
        if !self.params.enabled {
            return;
        }
        let (_, _, yaw) = body.attitude.euler_angles();
        let now = Sample { velocity: body.velocity, yaw, height: -body.position.z };
        if !self.started {
            self.started = true;
            self.position = body.position;
            self.height = now.height;
        }
        let lag = (self.params.delay_s / dt).round() as usize;
        self.history.push_back(now);
        while self.history.len() > lag + 1 {
            self.history.pop_front();
        }
        let then = self.history.front().copied().unwrap_or(now);
        let p = self.params.clone();

        // The velocity and range errors move on in every step, on the floor too; the
        // heading drifts only in the air (on the floor PX4 holds it).
        let a = (-dt / p.fusion_tau_s).exp();
        let spread = (1.0 - a * a).sqrt();
        let sigma_flow = p.flow_error_per_m() * then.height.max(0.3);
        for k in 0..2 {
            self.noise[k] = a * self.noise[k] + spread * sigma_flow * self.rng.normal();
        }
        self.vertical_noise = a * self.vertical_noise + spread * p.vertical_velocity_noise_m_s * self.rng.normal();
        let alpha_r = (1.0 / (p.flow_rate_hz * p.fusion_tau_s)).min(1.0);
        let sigma_range = p.range_noise_m * (alpha_r / (2.0 - alpha_r)).sqrt();
        self.range_error = a * self.range_error + spread * sigma_range * self.rng.normal();
        let b = (-dt / p.velocity_bias_tau_s).exp();
        let b_spread = (1.0 - b * b).sqrt();
        for k in 0..2 {
            self.bias[k] = b * self.bias[k] + b_spread * p.velocity_bias_m_s * self.rng.normal();
        }

        if landed {
            // Zero velocity on the ground, height from the range sensor's minimum.
            self.velocity = Vector3::zeros();
            self.height = 0.0;
            self.position.z = 0.0;
            self.dropout_left_s = 0.0;
            return;
        }
        self.yaw_error += p.yaw_drift_rad_s * dt;

        // Horizontal velocity, measured in the body frame, reported in the estimated frame.
        let (c, s) = (then.yaw.cos(), then.yaw.sin());
        let forward = c * then.velocity.x + s * then.velocity.y;
        let right = -s * then.velocity.x + c * then.velocity.y;
        let k = 1.0 + p.scale_error;
        let fwd = k * forward + self.bias[0] + self.noise[0];
        let rgt = k * right + self.bias[1] + self.noise[1];
        let yaw_est = then.yaw + self.yaw_error;
        let (ce, se) = (yaw_est.cos(), yaw_est.sin());
        self.velocity.x = ce * fwd - se * rgt;
        self.velocity.y = se * fwd + ce * rgt;
        self.velocity.z = then.velocity.z + self.vertical_noise;

        // Height: predicted from the vertical velocity estimate (so it keeps up with a
        // climb), corrected toward the range sensor, which a dropout takes away; after one
        // the correction brings it back over the fusion time, not in one jump.
        self.height -= self.velocity.z * dt;
        if self.dropout_left_s > 0.0 {
            self.dropout_left_s -= dt;
        } else if self.rng.next_f64() < p.range_dropout_per_s * dt {
            self.dropout_left_s = p.range_dropout_s;
        } else {
            let measured = then.height + self.range_error;
            self.height += (measured - self.height) * (dt / p.fusion_tau_s).min(1.0);
        }
        self.position.x += self.velocity.x * dt;
        self.position.y += self.velocity.y * dt;
        self.position.z = -self.height;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(position: Vector3<f64>, velocity: Vector3<f64>, yaw: f64) -> RigidBody {
        RigidBody {
            position,
            velocity,
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            rates: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        }
    }

    /// Flies a straight line at `speed` for `seconds`; returns (estimator, true body).
    fn straight(params: EstimatorParams, speed: f64, yaw: f64, seconds: f64, seed: u64) -> (Estimator, RigidBody) {
        let dt = 0.002;
        let mut e = Estimator::new(params, seed);
        let v = Vector3::new(speed * yaw.cos(), speed * yaw.sin(), 0.0);
        let mut b = body(Vector3::new(0.0, 0.0, -1.5), v, yaw);
        for _ in 0..(seconds / dt) as usize {
            b.position += v * dt;
            e.update(dt, &b, false);
        }
        (e, b)
    }

    #[test]
    fn off_is_the_truth() {
        let (e, b) = straight(EstimatorParams::off(), 1.0, 0.3, 5.0, 1);
        let n = e.nav(&b);
        assert_eq!(n.position, b.position);
        assert_eq!(n.velocity, b.velocity);
        assert_eq!(n.attitude, b.attitude);
    }

    #[test]
    fn scale_error_shows_in_the_distance_believed() {
        let quiet = EstimatorParams {
            flow_noise_rad_s: 0.0,
            velocity_bias_m_s: 0.0,
            range_noise_m: 0.0,
            range_dropout_per_s: 0.0,
            vertical_velocity_noise_m_s: 0.0,
            yaw_drift_rad_s: 0.0,
            scale_error: 0.05,
            ..EstimatorParams::default()
        };
        let (e, b) = straight(quiet, 1.0, 0.0, 10.0, 1);
        let n = e.nav(&b);
        // 10 m flown, 10.5 m believed (less the delay's first 20 ms at the start).
        assert!((n.position.x - 10.5).abs() < 0.03, "believed {}", n.position.x);
        assert!((n.velocity.x - 1.05).abs() < 1e-9);
        assert!((n.altitude_m() - 1.5).abs() < 1e-9);
    }

    #[test]
    fn default_errors_have_the_stated_size() {
        // Hovering at 1.5 m: the fused flow noise alone is 0.15 · 1.5 · √(0.08/1.92) m/s.
        let p = EstimatorParams { velocity_bias_m_s: 0.0, scale_error: 0.0, ..EstimatorParams::default() };
        let dt = 0.002;
        let mut e = Estimator::new(p.clone(), 3);
        let b = body(Vector3::new(0.0, 0.0, -1.5), Vector3::zeros(), 0.0);
        let mut sq = 0.0;
        let n = 200_000;
        for _ in 0..n {
            e.update(dt, &b, false);
            sq += e.nav(&b).velocity.x.powi(2);
        }
        let rms = (sq / n as f64).sqrt();
        let expected = 0.15 * 1.5 * (0.08f64 / 1.92).sqrt();
        assert!((rms / expected - 1.0).abs() < 0.15, "rms {rms}, expected {expected}");
    }

    #[test]
    fn position_drifts_and_heading_turns() {
        let (e, b) = straight(EstimatorParams::default(), 1.0, 0.0, 30.0, 5);
        let n = e.nav(&b);
        let err = (n.position - b.position).xy().norm();
        // The 3 % scale error alone is 0.9 m over 30 m; the bias and noise add or take.
        assert!(err > 0.3 && err < 3.0, "drift {err} m over 30 m");
        let (_, _, yaw) = n.euler();
        assert!((yaw - 0.0005 * 30.0).abs() < 1e-3, "heading error {yaw}");
    }

    #[test]
    fn the_height_keeps_up_with_a_climb() {
        // Climbing at 1 m/s the estimate trails the truth by the delay alone (20 ms, 2 cm),
        // not by the fusion time constant (0.25 s, 25 cm).
        let p = EstimatorParams { range_dropout_per_s: 0.0, ..EstimatorParams::default() };
        let dt = 0.002;
        let mut e = Estimator::new(p, 4);
        let v = Vector3::new(0.0, 0.0, -1.0);
        let mut b = body(Vector3::new(0.0, 0.0, -0.3), v, 0.0);
        for _ in 0..1000 {
            b.position += v * dt;
            e.update(dt, &b, false);
        }
        let lag = -b.position.z - e.nav(&b).altitude_m();
        assert!(lag > 0.0 && lag < 0.06, "height lags by {lag} m");
    }

    #[test]
    fn a_range_dropout_integrates_the_height() {
        let p = EstimatorParams { range_dropout_per_s: 1e6, range_dropout_s: 0.5, ..EstimatorParams::default() };
        let (e, _) = straight(p, 0.0, 0.0, 0.1, 2);
        assert!(e.range_lost());
    }

    #[test]
    fn landed_holds_the_estimate() {
        let mut e = Estimator::new(EstimatorParams::default(), 1);
        let b = body(Vector3::new(2.0, 1.0, 0.0), Vector3::zeros(), 0.0);
        for _ in 0..5000 {
            e.update(0.002, &b, true);
        }
        let n = e.nav(&b);
        assert_eq!(n.position, Vector3::new(2.0, 1.0, 0.0));
        assert_eq!(n.velocity, Vector3::zeros());
    }

    #[test]
    fn bad_fields_are_named() {
        let p = EstimatorParams { fusion_tau_s: 0.0, ..EstimatorParams::default() };
        let (field, why) = p.check().unwrap_err();
        assert_eq!(field, "estimator.fusion_tau_s");
        assert!(why.contains("[0.01, 10]"), "{why}");
        assert!(EstimatorParams::default().check().is_ok());
    }
}
