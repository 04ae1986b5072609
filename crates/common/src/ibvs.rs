//! Image-based visual servoing on image-moment features of one AprilTag.
//!
//! # Conventions
//! - Corners are undistorted, normalized and de-rotated into the virtual level camera
//!   (see [`crate::frames`]), in the AprilTag C library's order: for an upright tag,
//!   0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left (counter-clockwise on screen).
//! - Features `q = [xn, yn, an, yaw]` (Tahri & Chaumette, with the vanishing-point yaw
//!   feature of ViSP's `vpFeatureVanishingPoint::selectAtanOneOverRho`):
//!   `a = m00` (area), `xg = m10/m00`, `yg = m01/m00`,
//!   `an = z*·sqrt(a*/a)`, `xn = an·xg`, `yn = an·yg`, and
//!   `yaw = atan(1/ρ)` signed: the angle of the vanishing point `v` of the tag's bottom and
//!   top edges out of the image plane, with `v` oriented along the tag's +x edge. It is zero
//!   when the tag faces the camera squarely and positive when the tag's right side is
//!   farther away. Its interaction row is `[0 0 0 −sin α, cos α, 0]` with
//!   `α = atan2(v_y, v_x)`.
//! - Twists are `[vx vy vz ωx ωy ωz]` of the camera, in camera axes. Only
//!   `[vx vy vz ωy]` is controlled (the virtual camera has no roll or pitch of its own).
//! - The law is `u = −λ·L̂⁻¹(q − q*)` on the 4x4 block of L̂, then every axis is clamped.

use nalgebra::{Matrix4, SMatrix, Vector4};

use crate::frames::VirtualCameraTwist;
use crate::moments::{Moments, polygon_moment_jacobian};

mod yaw_filter;
pub use yaw_filter::YawFilter;

/// Four tag corners in normalized virtual-camera coordinates, AprilTag order.
pub type Corners = [(f64, f64); 4];

/// The corners in the upright order of an unturned tag (bottom-left, bottom-right,
/// top-right, top-left as seen, so the edge 3→2 points along +x), and how many quarter
/// turns clockwise the printed tag was turned against the AprilTag library's image of it.
///
/// The detector reports corners in the tag's own order, which turns with the print: OpenCV's
/// aruco module draws tag36h11 turned 180°, and the yaw feature (built on the 0→1 and 3→2
/// edges) would change sign with it. Gate tags hang upright and the virtual camera is level,
/// so the corners are put back in the upright order; a tag drawn the AprilTag library's way
/// is left as it is (0 turns).
pub fn upright(c: &Corners) -> (Corners, u8) {
    let along_x = |s: usize| {
        let (tl, tr) = (c[(3 + s) % 4], c[(2 + s) % 4]);
        let (dx, dy) = (tr.0 - tl.0, tr.1 - tl.1);
        dx / dx.hypot(dy).max(1e-300)
    };
    let s = (0..4).max_by(|a, b| along_x(*a).total_cmp(&along_x(*b))).unwrap_or(0);
    (std::array::from_fn(|k| c[(k + s) % 4]), s as u8)
}

/// The 4x6 interaction matrix: rows `[xn yn an yaw]`, columns `[vx vy vz ωx ωy ωz]`.
pub type InteractionMatrix = SMatrix<f64, 4, 6>;

/// Why a servo step could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IbvsError {
    #[error("tag polygon is degenerate (area {area:.3e} in normalized units)")]
    DegenerateTag { area: f64 },
    #[error("interaction matrix is singular: the tag is seen edge-on")]
    Singular,
}

/// Where the tag should appear at the goal pose.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesiredFeatures {
    /// Desired distance of the camera from the tag plane, metres (z*).
    pub z_star_m: f64,
    /// Desired tag area in normalized image units (a*), dimensionless.
    pub a_star: f64,
    /// Desired centroid, normalized units (0 = centred).
    #[serde(default)]
    pub xg_star: f64,
    #[serde(default)]
    pub yg_star: f64,
}

impl DesiredFeatures {
    /// The goal for a square tag of edge `tag_size_m` faced squarely at `z_star_m`, centred.
    pub fn facing(tag_size_m: f64, z_star_m: f64) -> DesiredFeatures {
        let side = tag_size_m / z_star_m;
        DesiredFeatures { z_star_m, a_star: side * side, xg_star: 0.0, yg_star: 0.0 }
    }

    /// `q* = [z*·xg*, z*·yg*, z*, 0]`.
    pub fn q_star(&self) -> Vector4<f64> {
        Vector4::new(self.z_star_m * self.xg_star, self.z_star_m * self.yg_star, self.z_star_m, 0.0)
    }

    /// The image of the goal: a square of area a* around (xg*, yg*), at depth z*.
    pub fn corners(&self) -> Corners {
        let h = 0.5 * self.a_star.sqrt();
        let (x, y) = (self.xg_star, self.yg_star);
        [(x - h, y + h), (x + h, y + h), (x + h, y - h), (x - h, y - h)]
    }
}

/// The features of one observation and the quantities the interaction matrix needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureState {
    /// `[xn, yn, an, yaw]`.
    pub q: Vector4<f64>,
    pub area: f64,
    pub xg: f64,
    pub yg: f64,
    /// Direction of the vanishing point in the image, radians.
    pub alpha_rad: f64,
}

/// Computes the features of a tag seen at `corners`.
pub fn features(corners: &Corners, desired: &DesiredFeatures) -> Result<FeatureState, IbvsError> {
    let m = Moments::of_polygon(corners);
    if m.m00.is_nan() || m.m00 <= 1e-12 {
        return Err(IbvsError::DegenerateTag { area: m.m00 });
    }
    let (xg, yg) = (m.m10 / m.m00, m.m01 / m.m00);
    let an = desired.z_star_m * (desired.a_star / m.m00).sqrt();
    let (yaw, alpha_rad) = vanishing_yaw(corners);
    Ok(FeatureState { q: Vector4::new(an * xg, an * yg, an, yaw), area: m.m00, xg, yg, alpha_rad })
}

/// The signed `atan(1/ρ)` feature and `α` from the bottom (0→1) and top (3→2) edges.
fn vanishing_yaw(c: &Corners) -> (f64, f64) {
    let h = |p: (f64, f64)| nalgebra::Vector3::new(p.0, p.1, 1.0);
    let bottom = h(c[0]).cross(&h(c[1]));
    let top = h(c[3]).cross(&h(c[2]));
    let mut v = bottom.cross(&top);
    // Orient v along the tag's +x edge: the image of a point moving along direction v
    // moves by (v_x − x·v_z, v_y − y·v_z), which must agree with the edge 3→2.
    let (x0, y0) = c[3];
    let along = (v.x - x0 * v.z) * (c[2].0 - x0) + (v.y - y0 * v.z) * (c[2].1 - y0);
    if along < 0.0 {
        v = -v;
    }
    let rho_inv = v.z.atan2(v.x.hypot(v.y));
    (rho_inv, v.y.atan2(v.x))
}

/// Interaction matrix of a normalized point at depth `z_m`.
fn point_interaction(x: f64, y: f64, z_m: f64) -> SMatrix<f64, 2, 6> {
    let iz = 1.0 / z_m;
    SMatrix::<f64, 2, 6>::from_row_slice(&[
        -iz,
        0.0,
        x * iz,
        x * y,
        -(1.0 + x * x),
        y,
        0.0,
        -iz,
        y * iz,
        1.0 + y * y,
        -x * y,
        -x,
    ])
}

/// The exact interaction matrix of the features for a tag whose corners are at the given
/// depths (metres, along the optical axis). Chain rule through the polygon moments.
pub fn interaction_matrix(
    corners: &Corners,
    depths_m: &[f64; 4],
    desired: &DesiredFeatures,
) -> Result<InteractionMatrix, IbvsError> {
    let s = features(corners, desired)?;
    let jac = polygon_moment_jacobian(corners);
    let mut l_m = SMatrix::<f64, 3, 6>::zeros();
    for (j, (&(x, y), &z)) in corners.iter().zip(depths_m).enumerate() {
        let lp = point_interaction(x, y, z);
        let jm = SMatrix::<f64, 3, 2>::from_fn(|r, k| jac[j][r][k]);
        l_m += jm * lp;
    }
    let (a, xg, yg, an) = (s.area, s.xg, s.yg, s.q[2]);
    let l_a = l_m.row(0);
    let l_xg = (l_m.row(1) - l_a * xg) / a;
    let l_yg = (l_m.row(2) - l_a * yg) / a;
    let l_an = l_a * (-an / (2.0 * a));
    let mut l = InteractionMatrix::zeros();
    l.set_row(0, &(l_an * xg + l_xg * an));
    l.set_row(1, &(l_an * yg + l_yg * an));
    l.set_row(2, &l_an);
    l[(3, 3)] = -s.alpha_rad.sin();
    l[(3, 4)] = s.alpha_rad.cos();
    Ok(l)
}

/// Which estimate of L the law inverts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InteractionModel {
    /// L at the current features, every corner at the depth estimate `an`.
    Current,
    /// L at the goal (constant).
    Desired,
    /// The mean of both: usually the best-behaved trajectory.
    #[default]
    Mean,
}

/// The gain λ, constant or adaptive (ViSP's `vpAdaptiveGain`):
/// `λ(e) = (λ0 − λ∞)·exp(−λ'0·e/(λ0 − λ∞)) + λ∞` with `e = ‖q − q*‖∞`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Gain {
    /// λ in 1/s.
    Constant { lambda: f64 },
    /// λ0 (at zero error), λ∞ (at large error), both 1/s, and the slope λ'0 at zero.
    Adaptive { at_zero: f64, at_infinity: f64, slope_at_zero: f64 },
}

impl Gain {
    pub fn lambda(&self, error_inf_norm: f64) -> f64 {
        match *self {
            Gain::Constant { lambda } => lambda,
            Gain::Adaptive { at_zero, at_infinity, slope_at_zero } => {
                let span = at_zero - at_infinity;
                if span.abs() < 1e-12 {
                    at_zero
                } else {
                    span * (-slope_at_zero * error_inf_norm / span).exp() + at_infinity
                }
            }
        }
    }
}

/// Largest magnitude of each commanded axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Saturation {
    /// Camera x (body right), m/s.
    pub lateral_m_s: f64,
    /// Camera y (body down), m/s.
    pub vertical_m_s: f64,
    /// Camera z (body forward), m/s.
    pub forward_m_s: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
}

impl Default for Saturation {
    fn default() -> Self {
        Saturation { lateral_m_s: 0.5, vertical_m_s: 0.3, forward_m_s: 0.5, yaw_rate_rad_s: 0.5 }
    }
}

impl Saturation {
    fn limits(&self) -> [f64; 4] {
        [self.lateral_m_s, self.vertical_m_s, self.forward_m_s, self.yaw_rate_rad_s]
    }
}

/// Parameters of the servo law (the `[ibvs]` table of the config).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IbvsParams {
    pub gain: Gain,
    #[serde(default)]
    pub interaction: InteractionModel,
    #[serde(default)]
    pub saturation: Saturation,
    /// Time constant of the low-pass on the yaw feature ([`YawFilter`]), s; 0 turns it off.
    pub yaw_filter_s: f64,
}

impl Default for IbvsParams {
    fn default() -> Self {
        IbvsParams {
            gain: Gain::Constant { lambda: 0.6 },
            interaction: InteractionModel::Mean,
            saturation: Saturation::default(),
            yaw_filter_s: 0.4,
        }
    }
}

/// One servo step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IbvsOutput {
    pub twist: VirtualCameraTwist,
    pub features: FeatureState,
    /// `q − q*`.
    pub error: Vector4<f64>,
    /// Euclidean norm of the error.
    pub error_norm: f64,
    /// λ used.
    pub lambda: f64,
    /// Whether any axis was clamped.
    pub saturated: bool,
}

/// The law for one goal. Cheap to build; holds the goal's interaction matrix.
#[derive(Debug, Clone)]
pub struct IbvsController {
    params: IbvsParams,
    desired: DesiredFeatures,
    l_star: InteractionMatrix,
}

impl IbvsController {
    pub fn new(params: IbvsParams, desired: DesiredFeatures) -> Result<IbvsController, IbvsError> {
        let depths = [desired.z_star_m; 4];
        let l_star = interaction_matrix(&desired.corners(), &depths, &desired)?;
        Ok(IbvsController { params, desired, l_star })
    }

    pub fn desired(&self) -> &DesiredFeatures {
        &self.desired
    }

    pub fn params(&self) -> &IbvsParams {
        &self.params
    }

    /// Computes the saturated twist for the tag seen at `corners`.
    pub fn step(&self, corners: &Corners) -> Result<IbvsOutput, IbvsError> {
        self.law(corners, features(corners, &self.desired)?)
    }

    /// [`IbvsController::step`] on the tag seen at `corners` at `now_s`, its yaw feature
    /// smoothed by `filter` (the output's features carry the smoothed value).
    pub fn step_filtered(
        &self,
        now_s: f64,
        corners: &Corners,
        filter: &mut YawFilter,
    ) -> Result<IbvsOutput, IbvsError> {
        let mut s = features(corners, &self.desired)?;
        s.q[3] = filter.update(now_s, s.q[3]);
        self.law(corners, s)
    }

    /// The law on features `s` of the tag seen at `corners`.
    fn law(&self, corners: &Corners, s: FeatureState) -> Result<IbvsOutput, IbvsError> {
        let error = s.q - self.desired.q_star();
        let l_hat = match self.params.interaction {
            InteractionModel::Desired => self.l_star,
            InteractionModel::Current | InteractionModel::Mean => {
                let l = interaction_matrix(corners, &[s.q[2]; 4], &self.desired)?;
                if self.params.interaction == InteractionModel::Mean { (l + self.l_star) * 0.5 } else { l }
            }
        };
        let l4 = Matrix4::from_fn(|r, c| l_hat[(r, [0, 1, 2, 4][c])]);
        let inv = l4.try_inverse().ok_or(IbvsError::Singular)?;
        let lambda = self.params.gain.lambda(error.amax());
        let raw = -lambda * (inv * error);
        let limits = self.params.saturation.limits();
        let mut u = [0.0; 4];
        let mut saturated = false;
        for i in 0..4 {
            u[i] = raw[i].clamp(-limits[i], limits[i]);
            saturated |= u[i] != raw[i];
        }
        Ok(IbvsOutput {
            twist: VirtualCameraTwist { vx_m_s: u[0], vy_m_s: u[1], vz_m_s: u[2], wy_rad_s: u[3] },
            features: s,
            error,
            error_norm: error.norm(),
            lambda,
            saturated,
        })
    }
}

/// Declares convergence once the error norm, averaged over the last hold time, is under a
/// threshold and no sample in that window is above three times it. Averaging keeps the
/// measurement noise of a small or distant tag (a few pixels of corner jitter move the
/// area and yaw features by a few hundredths) from holding the vehicle in front of a gate
/// forever, while a real transient (a spike, or a servo still closing in) still restarts
/// the wait until it has left the window.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvergenceMonitor {
    threshold: f64,
    hold_s: f64,
    /// When the current run of samples began (since the last reset).
    since_s: Option<f64>,
    /// The samples of the last `hold_s`: (time, error norm).
    window: std::collections::VecDeque<(f64, f64)>,
}

/// A sample above this many thresholds keeps the window from counting as converged.
const SPIKE_FACTOR: f64 = 3.0;

impl ConvergenceMonitor {
    pub fn new(threshold: f64, hold_s: f64) -> ConvergenceMonitor {
        ConvergenceMonitor { threshold, hold_s, since_s: None, window: std::collections::VecDeque::new() }
    }

    /// Feeds one error norm at time `now_s`; true once converged.
    pub fn update(&mut self, now_s: f64, error_norm: f64) -> bool {
        let since = *self.since_s.get_or_insert(now_s);
        self.window.push_back((now_s, error_norm));
        while self.window.front().is_some_and(|(t, _)| *t < now_s - self.hold_s - 1e-9) {
            self.window.pop_front();
        }
        if now_s - since < self.hold_s - 1e-9 {
            return false;
        }
        let n = self.window.len() as f64;
        let mean = self.window.iter().map(|(_, e)| e).sum::<f64>() / n;
        let spike = self.window.iter().any(|(_, e)| *e > SPIKE_FACTOR * self.threshold);
        mean < self.threshold && !spike
    }

    pub fn reset(&mut self) {
        self.since_s = None;
        self.window.clear();
    }
}

#[cfg(test)]
mod upright_tests {
    use super::*;

    const SQUARE: Corners = [(-0.1, 0.1), (0.1, 0.1), (0.1, -0.1), (-0.1, -0.1)];

    #[test]
    fn an_upright_tag_is_left_as_it_is() {
        assert_eq!(upright(&SQUARE), (SQUARE, 0));
    }

    #[test]
    fn a_turned_print_is_put_back_and_its_turn_named() {
        for turns in 0..4u8 {
            // A tag turned a quarter clockwise reports its own bottom-left corner where an
            // upright tag's top-left is, and so on round.
            let seen: Corners = std::array::from_fn(|k| SQUARE[(k + 4 - usize::from(turns)) % 4]);
            assert_eq!(upright(&seen), (SQUARE, turns), "turned {turns} quarter(s)");
        }
    }

    #[test]
    fn the_yaw_feature_of_a_turned_print_is_the_upright_one() {
        let goal = DesiredFeatures { z_star_m: 1.0, a_star: 0.04, xg_star: 0.0, yg_star: 0.0 };
        let skewed: Corners = [(-0.1, 0.12), (0.1, 0.1), (0.1, -0.1), (-0.1, -0.12)];
        let turned: Corners = std::array::from_fn(|k| skewed[(k + 2) % 4]);
        let a = features(&upright(&skewed).0, &goal).expect("features");
        let b = features(&upright(&turned).0, &goal).expect("features");
        assert!((a.q[3] - b.q[3]).abs() < 1e-12, "{} vs {}", a.q[3], b.q[3]);
        let raw = features(&turned, &goal).expect("features");
        assert!(raw.q[3] * a.q[3] < 0.0, "unturned, the yaw feature flips sign: {} vs {}", raw.q[3], a.q[3]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematic::{KinematicCamera, fly, tag_corners};
    use crate::rng::SplitMix64;
    use nalgebra::{Rotation3, Vector3};

    const TAG_M: f64 = 0.16;

    /// A camera pose relative to the tag: the tag's corners in the camera frame.
    fn corners_in_camera(r_cam_tag: &Rotation3<f64>, t_cam_tag: &Vector3<f64>) -> [Vector3<f64>; 4] {
        tag_corners(TAG_M).map(|p| r_cam_tag * p + t_cam_tag)
    }

    fn project(p: &[Vector3<f64>; 4]) -> Corners {
        p.map(|q| (q.x / q.z, q.y / q.z))
    }

    fn random_pose(rng: &mut SplitMix64) -> (Rotation3<f64>, Vector3<f64>) {
        loop {
            let r =
                Rotation3::from_euler_angles(rng.uniform(-0.4, 0.4), rng.uniform(-0.7, 0.7), rng.uniform(-0.4, 0.4));
            let t = Vector3::new(rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4), rng.uniform(0.7, 4.0));
            let pts = corners_in_camera(&r, &t);
            if pts.iter().all(|p| p.z > 0.3) {
                return (r, t);
            }
        }
    }

    #[test]
    fn interaction_matrix_matches_numerical_differentiation() {
        let mut rng = SplitMix64::new(7);
        let desired = DesiredFeatures::facing(TAG_M, 1.0);
        for _ in 0..300 {
            let (r, t) = random_pose(&mut rng);
            let pts = corners_in_camera(&r, &t);
            let l = interaction_matrix(&project(&pts), &pts.map(|p| p.z), &desired).expect("L");
            let eps = 1e-6;
            for axis in 0..6 {
                let mut twist = [0.0; 6];
                twist[axis] = 1.0;
                let v = Vector3::new(twist[0], twist[1], twist[2]);
                let w = Vector3::new(twist[3], twist[4], twist[5]);
                // A world-fixed point seen from a camera moving with (v, ω): dP/dt = −v − ω×P.
                let moved = |sgn: f64| pts.map(|p| p + sgn * eps * (-v - w.cross(&p)));
                let fp = features(&project(&moved(1.0)), &desired).expect("f+").q;
                let fm = features(&project(&moved(-1.0)), &desired).expect("f-").q;
                let numeric = (fp - fm) / (2.0 * eps);
                for row in 0..4 {
                    let diff = (numeric[row] - l[(row, axis)]).abs();
                    assert!(diff < 1e-4, "row {row} axis {axis}: numeric {} analytic {}", numeric[row], l[(row, axis)]);
                }
            }
        }
    }

    #[test]
    fn planar_parallel_translation_block_is_minus_identity() {
        let desired = DesiredFeatures::facing(TAG_M, 1.5);
        let l = interaction_matrix(&desired.corners(), &[1.5; 4], &desired).expect("L");
        for r in 0..3 {
            for c in 0..3 {
                let want = if r == c { -1.0 } else { 0.0 };
                assert!((l[(r, c)] - want).abs() < 1e-12, "L[{r},{c}] = {}", l[(r, c)]);
            }
        }
        assert!((l[(3, 4)] - 1.0).abs() < 1e-12, "yaw row responds to ωy");
    }

    #[test]
    fn yaw_feature_sign_and_zero() {
        let desired = DesiredFeatures::facing(TAG_M, 1.0);
        let facing = features(&desired.corners(), &desired).expect("f");
        assert!(facing.q[3].abs() < 1e-12 && facing.alpha_rad.abs() < 1e-12);
        // Right side farther: rotate the tag about its vertical axis so +x recedes.
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), -0.3);
        let s = features(&project(&corners_in_camera(&r, &Vector3::new(0.0, 0.0, 2.0))), &desired).expect("f");
        let pts = corners_in_camera(&r, &Vector3::new(0.0, 0.0, 2.0));
        assert!(pts[1].z > pts[0].z, "right corner is farther");
        assert!((s.q[3] - 0.3).abs() < 1e-9, "yaw feature {}", s.q[3]);
    }

    #[test]
    fn adaptive_gain_goes_from_zero_to_infinity_values() {
        let g = Gain::Adaptive { at_zero: 2.0, at_infinity: 0.5, slope_at_zero: 30.0 };
        assert!((g.lambda(0.0) - 2.0).abs() < 1e-12);
        assert!((g.lambda(10.0) - 0.5).abs() < 1e-9);
        assert!(g.lambda(0.05) < 2.0 && g.lambda(0.05) > 0.5);
    }

    #[test]
    fn convergence_needs_the_hold_time() {
        let mut m = ConvergenceMonitor::new(0.05, 1.0);
        assert!(!m.update(0.0, 0.01));
        assert!(!m.update(0.5, 0.01));
        assert!(!m.update(0.9, 0.2), "a spike restarts the hold");
        assert!(!m.update(1.0, 0.01));
        assert!(!m.update(1.9, 0.01));
        assert!(m.update(2.0, 0.01));
    }

    #[test]
    fn noise_around_the_goal_converges_on_its_mean() {
        let mut m = ConvergenceMonitor::new(0.05, 1.0);
        // Jitter of a small tag at its goal: above the threshold every third frame.
        let noisy = |k: u32| if k.is_multiple_of(3) { 0.08 } else { 0.02 };
        let done = (0..31).map(|k| m.update(f64::from(k) / 30.0, noisy(k))).last();
        assert_eq!(done, Some(true));
    }

    #[test]
    fn an_error_still_closing_in_does_not_converge() {
        let mut m = ConvergenceMonitor::new(0.05, 1.0);
        let done = (0..31).any(|k| m.update(f64::from(k) / 30.0, 0.3 - 0.005 * f64::from(k)));
        assert!(!done);
    }

    fn random_start(rng: &mut SplitMix64) -> KinematicCamera {
        loop {
            let cam = KinematicCamera::on_bearing(
                rng.uniform(1.0, 4.0),
                rng.uniform(-40f64, 40.0).to_radians(),
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.1, 0.1),
                TAG_M,
            );
            let in_view = cam.corners().is_some_and(|c| c.iter().all(|(x, y)| x.abs() < 0.5 && y.abs() < 0.37));
            if in_view {
                return cam;
            }
        }
    }

    #[test]
    fn closed_loop_converges_from_random_starts() {
        let mut rng = SplitMix64::new(2024);
        let desired = DesiredFeatures::facing(TAG_M, 1.0);
        let params = IbvsParams::default();
        let ctl = IbvsController::new(params, desired).expect("controller");
        let limits = params.saturation.limits();
        let mut saturated_runs = 0;
        for start in 0..60 {
            let mut cam = random_start(&mut rng);
            let run = fly(&ctl, &mut cam, 1.0 / 30.0, 90.0, 1e-3).expect("flies");
            for pair in run.windows(2) {
                assert!(
                    pair[1].error_norm <= pair[0].error_norm * (1.0 + 1e-3) + 1e-9,
                    "start {start} at {:.2} s: error grew {} -> {}",
                    pair[1].time_s,
                    pair[0].error_norm,
                    pair[1].error_norm
                );
            }
            for s in &run {
                let u = [s.twist.vx_m_s, s.twist.vy_m_s, s.twist.vz_m_s, s.twist.wy_rad_s];
                for i in 0..4 {
                    assert!(u[i].abs() <= limits[i] + 1e-12, "start {start}: axis {i} exceeds its limit");
                }
            }
            let last = run.last().expect("samples");
            assert!(
                last.error_norm < 1e-3,
                "start {start} did not converge: {} -> {}",
                run[0].error_norm,
                last.error_norm
            );
            assert!(
                (cam.position.z + 1.0).abs() < 0.01 && cam.position.x.abs() < 0.01,
                "ends at z* in front: {:?}",
                cam.position
            );
            saturated_runs += usize::from(run.iter().any(|s| s.saturated));
        }
        assert!(saturated_runs > 20, "the sweep exercises saturation ({saturated_runs} runs saturated)");
    }
}
