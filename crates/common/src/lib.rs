//! The pure core of the IBVS drone: no I/O, no threads, no wall clock.
//!
//! Every function here takes time (`now_s`, seconds on the caller's clock) as an argument,
//! so the onboard runtime, the lockstep simulator and the tests drive the same code.
//!
//! # Conventions
//! - Camera optical frame (OpenCV): x right, y down, z forward; pixels (u, v).
//! - Body frame FRD (x forward, y right, z down); local frame NED.
//! - SI units and radians everywhere; the unit is in the name where it is not obvious.
//!
//! | module | what it holds |
//! |---|---|
//! | [`camera`] | pinhole + radial-tangential distortion, OpenCV and ROS YAML |
//! | [`frames`] | camera mount, de-rotation into the virtual level camera, BODY_NED setpoints |
//! | [`moments`] | polygon and mask moments |
//! | [`ibvs`] | features, interaction matrix, the servo law, convergence |
//! | [`kinematic`] | the ideal camera that moves as commanded (demo and convergence tests) |
//! | [`avoidance`] | depth-mask analysis, decision with persistence, LOCK/UNLOCK manoeuvres |
//! | [`mission`] | the gate plan and the switching-law state machine |
//! | [`supervisor`] | the rules around the mission both flight loops share: start, failsafes, limits, end |
//! | [`truth`] | the simulator's ground truth records (gate crossings, collisions) |
//! | [`link`] | MAVLink link addresses (udpin, udpout, serial) |
//! | [`config`] | typed TOML configuration, checked on load |
//! | [`rng`] | a seeded random generator for deterministic runs |

pub mod avoidance;
pub mod camera;
pub mod config;
pub mod frames;
pub mod ibvs;
pub mod kinematic;
pub mod link;
pub mod mission;
pub mod moments;
pub mod rng;
pub mod supervisor;
pub mod truth;
