//! The onboard stack of the IBVS drone.
//!
//! | module | what it holds |
//! |---|---|
//! | [`cli`] | the command line (clap) |
//! | [`clock`] | the runtime clock (the only reader of the wall clock) |
//! | [`slot`] | latest-value slots between threads |
//! | [`camera`] | camera sources (OpenCV VideoCapture, image folders) and the camera worker |
//! | [`detect`] | AprilTag detection through the C library, in OpenCV pixel convention |
//! | [`depth`] | MiDaS through ONNX Runtime: loading, signature check, pre/post-processing |
//! | [`sim_depth`] | a MiDaS-like depth source from the simulator's depth buffer |
//! | [`obstacles`] | depth map → obstacle report |
//! | [`px4_link`] | the PX4 offboard link rules as a state machine |
//! | [`control`] | one control step: detect, normalize, de-rotate, mission |
//! | [`flight`] | the simulated mission (lockstep) and its summary |
//! | [`realtime`] | the threaded runtime for `air run` and `air sim` |
//! | [`runlog`] | the run folder: config, telemetry.csv, events, summary |
//! | [`ground`] | the ground link server (signed MAVLink to `gcs-tui`) |
//! | [`commands`] | `air detect` and `air depth` |
//! | [`demo`] | `air ibvs-demo` |

pub mod camera;
pub mod cli;
pub mod clock;
pub mod commands;
pub mod control;
pub mod demo;
pub mod depth;
pub mod detect;
pub mod flight;
pub mod ground;
pub mod obstacles;
pub mod px4_link;
pub mod realtime;
pub mod runlog;
pub mod sim_depth;
pub mod slot;
