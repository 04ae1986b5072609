//! Frames: the forward camera on an FRD body, the virtual level camera, and the mapping
//! from a virtual-camera twist to a PX4 `BODY_NED` velocity setpoint.
//!
//! # Conventions
//! - Camera optical frame: x right, y down, z forward (OpenCV).
//! - Body frame FRD: x forward, y right, z down. Local frame NED.
//! - Attitude as ZYX Euler angles (yaw, then pitch, then roll), radians, PX4's convention.
//! - `R_a_b` rotates vectors written in frame b into frame a: `v_a = R_a_b * v_b`.
//!
//! With zero mounting tilt the camera axes are the body axes renamed:
//! `x_cam = y_body`, `y_cam = z_body`, `z_cam = x_body`. A positive tilt pitches the camera
//! up (nose-up rotation about body y).
//!
//! The *virtual level camera* has the real camera's heading but no roll and no pitch (and
//! no mounting tilt). IBVS runs there, because PX4 interprets `MAV_FRAME_BODY_NED` velocity
//! as rotated by yaw only: a twist of the virtual camera is then a `BODY_NED` setpoint with
//! the axes renamed and nothing else.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// `R_body_cam` for an untilted forward camera.
pub fn r_body_cam_untilted() -> Matrix3<f64> {
    // Columns are the camera axes written in the body frame.
    Matrix3::new(
        0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0, //
        0.0, 1.0, 0.0,
    )
}

/// How the camera sits on the body.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CameraMount {
    /// Upward tilt of the optical axis from the body x axis, radians (0 = looking along x).
    pub tilt_up_rad: f64,
}

impl CameraMount {
    /// `R_body_cam` including the tilt.
    pub fn r_body_cam(&self) -> Matrix3<f64> {
        // A positive rotation about body +y (right) raises +x (forward) toward -z (up).
        let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), self.tilt_up_rad);
        tilt.matrix() * r_body_cam_untilted()
    }
}

/// Roll and pitch of the body from the attitude estimate (yaw does not matter here).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tilt {
    pub roll_rad: f64,
    pub pitch_rad: f64,
}

impl Tilt {
    /// `R_level_body`: body vectors to the heading-only ("level") frame, ZYX Euler.
    pub fn r_level_body(&self) -> Matrix3<f64> {
        let pitch = Rotation3::from_axis_angle(&Vector3::y_axis(), self.pitch_rad);
        let roll = Rotation3::from_axis_angle(&Vector3::x_axis(), self.roll_rad);
        (pitch * roll).into_inner()
    }
}

/// Maps normalized points of the real camera into the virtual level camera.
#[derive(Debug, Clone, Copy)]
pub struct Derotation {
    r_vcam_cam: Matrix3<f64>,
}

impl Derotation {
    /// The rotation for this mount and the body's current roll and pitch.
    pub fn new(mount: &CameraMount, tilt: Tilt) -> Derotation {
        // vcam <- level <- body <- cam; vcam is the untilted camera on a level body.
        let r_vcam_level = r_body_cam_untilted().transpose();
        Derotation { r_vcam_cam: r_vcam_level * tilt.r_level_body() * mount.r_body_cam() }
    }

    /// A normalized point (x, y) seen by the real camera, as the virtual camera sees it;
    /// `None` when the ray points behind the virtual image plane.
    pub fn apply(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let ray = self.r_vcam_cam * Vector3::new(x, y, 1.0);
        (ray.z > 1e-9).then(|| (ray.x / ray.z, ray.y / ray.z))
    }
}

/// A twist of the virtual level camera, in its own axes: only the four degrees of freedom
/// a multirotor controls directly (three velocities and rotation about the vertical).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VirtualCameraTwist {
    /// Velocity along camera x (right), m/s.
    pub vx_m_s: f64,
    /// Velocity along camera y (down), m/s.
    pub vy_m_s: f64,
    /// Velocity along camera z (forward), m/s.
    pub vz_m_s: f64,
    /// Rotation rate about camera y (down), rad/s: positive turns right.
    pub wy_rad_s: f64,
}

/// A PX4 offboard setpoint in `MAV_FRAME_BODY_NED`: velocity in the heading frame and a
/// yaw rate. Positive yaw rate turns right (clockwise seen from above).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct BodyVelocitySetpoint {
    pub forward_m_s: f64,
    pub right_m_s: f64,
    pub down_m_s: f64,
    pub yaw_rate_rad_s: f64,
}

impl BodyVelocitySetpoint {
    /// Zero velocity and zero yaw rate: hover.
    pub const HOLD: BodyVelocitySetpoint =
        BodyVelocitySetpoint { forward_m_s: 0.0, right_m_s: 0.0, down_m_s: 0.0, yaw_rate_rad_s: 0.0 };
}

impl From<VirtualCameraTwist> for BodyVelocitySetpoint {
    fn from(t: VirtualCameraTwist) -> Self {
        // Axis renaming only: z_cam = forward, x_cam = right, y_cam = down.
        BodyVelocitySetpoint {
            forward_m_s: t.vz_m_s,
            right_m_s: t.vx_m_s,
            down_m_s: t.vy_m_s,
            yaw_rate_rad_s: t.wy_rad_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: (f64, f64), b: (f64, f64)) -> bool {
        (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12
    }

    #[test]
    fn untilted_level_is_identity() {
        let d = Derotation::new(&CameraMount::default(), Tilt::default());
        assert!(close(d.apply(0.1, -0.2).expect("front"), (0.1, -0.2)));
    }

    #[test]
    fn body_axes_in_camera() {
        let r = r_body_cam_untilted();
        // Camera z (optical axis) is body forward; camera x is body right; camera y is down.
        assert_eq!(r * Vector3::z(), Vector3::x());
        assert_eq!(r * Vector3::x(), Vector3::y());
        assert_eq!(r * Vector3::y(), Vector3::z());
    }

    #[test]
    fn pitch_down_moves_the_horizon_up_in_the_real_image_and_back() {
        // Nose down by 10 deg: a point on the horizon (virtual y = 0) appears above the image
        // centre of the real camera (y < 0). De-rotation must bring it back to y = 0.
        let tilt = Tilt { roll_rad: 0.0, pitch_rad: -10f64.to_radians() };
        let d = Derotation::new(&CameraMount::default(), tilt);
        let y_real = -(10f64.to_radians()).tan();
        let (x, y) = d.apply(0.0, y_real).expect("front");
        assert!(x.abs() < 1e-12 && y.abs() < 1e-12, "({x}, {y})");
    }

    #[test]
    fn camera_tilt_up_is_undone_by_pitching_down() {
        let mount = CameraMount { tilt_up_rad: 0.3 };
        let d = Derotation::new(&mount, Tilt { roll_rad: 0.0, pitch_rad: -0.3 });
        assert!(close(d.apply(0.05, 0.07).expect("front"), (0.05, 0.07)));
    }

    #[test]
    fn roll_right_rotates_the_image() {
        // Rolled right by 90 deg the camera's x axis points down: a point straight below the
        // centre of the virtual image appears on the real camera's +x side.
        let d =
            Derotation::new(&CameraMount::default(), Tilt { roll_rad: std::f64::consts::FRAC_PI_2, pitch_rad: 0.0 });
        let (x, y) = d.apply(0.2, 0.0).expect("front");
        assert!(x.abs() < 1e-12 && (y - 0.2).abs() < 1e-12, "({x}, {y})");
    }

    #[test]
    fn twist_maps_to_body_ned() {
        let sp: BodyVelocitySetpoint =
            VirtualCameraTwist { vx_m_s: 1.0, vy_m_s: 2.0, vz_m_s: 3.0, wy_rad_s: 0.4 }.into();
        assert_eq!(sp, BodyVelocitySetpoint { forward_m_s: 3.0, right_m_s: 1.0, down_m_s: 2.0, yaw_rate_rad_s: 0.4 });
    }
}
