//! The onboard stack of the IBVS drone.
//!
//! | module | what it holds |
//! |---|---|
//! | [`cli`] | the command line (clap) |
//! | [`clock`] | the runtime clock (the only reader of the wall clock) |
//! | [`slot`] | latest-value slots between threads |
//! | [`workers`] | named threads whose panics are reported, never swallowed |
//! | [`camera`] | the camera worker thread around a `vision` camera source |
//! | [`depth`] | the depth engine trait (MiDaS through ONNX Runtime implements it) |
//! | [`px4_link`] | the PX4 offboard link rules as a state machine |
//! | [`control`] | one control step: detect, normalize, de-rotate, supervised mission |
//! | [`outputs`] | progress lines, the run folder and the ground station, for both loops |
//! | [`summary`] | the end-of-flight summary |
//! | [`runtime`] | the threaded real-time runtime for `air run` and `air sim` |
//! | [`runlog`] | the run folder: config, telemetry.csv, events, summary |
//! | [`replay`] | `--record-frames`' replay tape and `air replay`, which feeds it back through the stack |
//! | [`recording`] | `recording.rrd` for the Rerun viewer, written on a thread of its own |
//! | [`ground`] | the ground link server (signed MAVLink to `gcs-tui`) |
//! | `commands` | `air detect` and `air depth` (features `opencv` and `onnx`) |
//! | [`demo`] | `air ibvs-demo` |
//! | `sim` | the simulator's camera, depth and PX4, and the lockstep loop (feature `sim`) |
//! | `eval` | `air eval`: seeded arenas, sharded batch flights, the report (feature `sim`) |
//! | `report` | `air report`: a run's figures (trajectory, velocity, IBVS error, avoidance) (feature `sim`) |
//!
//! The supervisor (start, failsafes, limits, end) is `common::supervisor`; perception is
//! the `vision` crate. Without the `sim` feature nothing here depends on the simulator.

pub mod camera;
pub mod cli;
pub mod clock;
#[cfg(all(feature = "opencv", feature = "onnx"))]
pub mod commands;
pub mod control;
pub mod demo;
pub mod depth;
#[cfg(feature = "sim")]
pub mod eval;
pub mod ground;
pub mod outputs;
pub mod px4_link;
pub mod recording;
pub mod replay;
#[cfg(feature = "sim")]
pub mod report;
pub mod runlog;
pub mod runtime;
#[cfg(feature = "sim")]
pub mod sim;
pub mod slot;
pub mod summary;
pub mod workers;
