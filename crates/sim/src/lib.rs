//! The simulator: everything needed to fly the onboard stack on a machine with no drone.
//!
//! | module | what it holds |
//! |---|---|
//! | [`arena`] | the arena file: room, gates and tags, cylinders, takeoff, light |
//! | [`movers`] | people and cylinders that walk a path, triggered by the vehicle's approach |
//! | [`render`] | ray-cast camera frames (distortion, supersampled tags, noise, blur) and depth |
//! | [`vehicle`] | 6-DoF quadrotor with PX4-like cascaded control, collisions, gate crossings |
//! | [`body`] | the vehicle's true state as a rigid body |
//! | [`estimator`] | what a GPS-denied PX4 believes: flow velocity, range height, drifting heading |
//! | [`px4`] | a PX4-like autopilot for the offboard subset (modes, arming, failsafes) |
//! | [`endpoint`] | that autopilot behind a real UDP MAVLink socket |
//! | [`lockstep`] | the autopilot and the camera stepped in simulated time |
//! | [`faults`] | faults to inject into a simulated flight (`--fault KIND@T[+D]`) |
//!
//! Images, tag patterns and boards come from `vision`, so the simulator draws exactly the
//! codes the detector reads.
//!
//! # Conventions
//! World frame NED (x north, y east, z down) with the origin on the floor; body FRD;
//! camera optical frame as in `common`.

pub mod arena;
pub mod body;
pub mod endpoint;
pub mod estimator;
pub mod faults;
pub mod lockstep;
pub mod movers;
pub mod px4;
pub mod render;
pub mod vehicle;
