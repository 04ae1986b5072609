//! A camera that moves exactly as commanded: the kinematic closed loop of IBVS.
//!
//! This is the ideal plant the servo law is designed for (no dynamics, no latency, no
//! noise). `air ibvs-demo` and the convergence tests fly it; the simulator adds the rest.
//!
//! # Conventions
//! The tag frame is camera-like: x right, y down, z into the tag; the tag's centre is the
//! origin and its face is the plane z = 0, seen from z < 0. The camera is level (virtual
//! camera) and turns only about the tag frame's y axis.

use nalgebra::{Rotation3, Vector3};

use crate::frames::VirtualCameraTwist;
use crate::ibvs::{Corners, IbvsController, IbvsError};

/// Tag corners in the tag frame, AprilTag order (bottom-left, bottom-right, top-right,
/// top-left).
pub fn tag_corners(tag_size_m: f64) -> [Vector3<f64>; 4] {
    let h = tag_size_m / 2.0;
    [Vector3::new(-h, h, 0.0), Vector3::new(h, h, 0.0), Vector3::new(h, -h, 0.0), Vector3::new(-h, -h, 0.0)]
}

/// A level camera in front of a tag.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicCamera {
    /// Camera position in the tag frame, metres.
    pub position: Vector3<f64>,
    /// Heading about the tag frame's y (down) axis, radians; 0 looks along +z at the tag.
    pub yaw_rad: f64,
    pub tag_size_m: f64,
}

impl KinematicCamera {
    /// Stands `distance_m` from the tag on a line `bearing_rad` off the tag's normal
    /// (positive: to the tag's right), `height_m` below the tag centre (positive down),
    /// and looks back at the tag with `heading_error_rad` added.
    pub fn on_bearing(
        distance_m: f64,
        bearing_rad: f64,
        height_m: f64,
        heading_error_rad: f64,
        tag_size_m: f64,
    ) -> Self {
        KinematicCamera {
            position: Vector3::new(distance_m * bearing_rad.sin(), height_m, -distance_m * bearing_rad.cos()),
            yaw_rad: -bearing_rad + heading_error_rad,
            tag_size_m,
        }
    }

    fn r_tag_cam(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::y_axis(), self.yaw_rad)
    }

    /// Normalized image of the tag's corners; `None` if a corner is behind the camera.
    pub fn corners(&self) -> Option<Corners> {
        let r_cam_tag = self.r_tag_cam().inverse();
        let pts = tag_corners(self.tag_size_m).map(|p| r_cam_tag * (p - self.position));
        pts.iter().all(|p| p.z > 1e-6).then(|| pts.map(|p| (p.x / p.z, p.y / p.z)))
    }

    /// Moves for `dt_s` with the twist (camera axes).
    pub fn apply(&mut self, t: &VirtualCameraTwist, dt_s: f64) {
        self.position += self.r_tag_cam() * Vector3::new(t.vx_m_s, t.vy_m_s, t.vz_m_s) * dt_s;
        self.yaw_rad += t.wy_rad_s * dt_s;
    }
}

/// One control period of a closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub time_s: f64,
    pub error: [f64; 4],
    pub error_norm: f64,
    pub twist: VirtualCameraTwist,
    pub saturated: bool,
}

/// Flies the camera with the controller at period `dt_s` until the error norm falls under
/// `stop_below` or `max_s` passes. Returns every sample; the last one is the final state.
pub fn fly(
    ctl: &IbvsController,
    cam: &mut KinematicCamera,
    dt_s: f64,
    max_s: f64,
    stop_below: f64,
) -> Result<Vec<Sample>, IbvsError> {
    let mut samples = Vec::new();
    let steps = (max_s / dt_s).ceil() as usize;
    for k in 0..=steps {
        let corners = cam.corners().ok_or(IbvsError::DegenerateTag { area: 0.0 })?;
        let out = ctl.step(&corners)?;
        samples.push(Sample {
            time_s: k as f64 * dt_s,
            error: [out.error[0], out.error[1], out.error[2], out.error[3]],
            error_norm: out.error_norm,
            twist: out.twist,
            saturated: out.saturated,
        });
        if out.error_norm < stop_below {
            break;
        }
        cam.apply(&out.twist, dt_s);
    }
    Ok(samples)
}
