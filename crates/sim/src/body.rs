//! The vehicle's true state as a rigid body: what the physics moves, the camera renders
//! from and the referee judges, and what the autopilot's estimator ([`crate::estimator`])
//! only estimates.

use nalgebra::{UnitQuaternion, Vector3};

/// The rigid body's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    /// Body rates (FRD), rad/s.
    pub rates: Vector3<f64>,
    /// Acceleration of the last step (world), m/s².
    pub acceleration: Vector3<f64>,
}
