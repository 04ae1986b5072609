//! What flies on the drone: everything between the camera and PX4 that is not pure logic.
//! The pure core (camera model, IBVS, avoidance, mission, supervisor, config) is `common`;
//! perception is `vision`. The ground and offline tools (the simulator's wiring, the
//! lockstep loop, evaluation, figures, the replayer) are the `lab` crate, which uses this
//! one; nothing here knows the simulator.
//!
//! | module | what it holds |
//! |---|---|
//! | [`clock`] | the runtime clock (the only reader of the wall clock) |
//! | [`slot`] | latest-value slots between threads |
//! | [`workers`] | named threads whose panics are reported, never swallowed |
//! | [`camera`] | the camera worker thread around a `vision` camera source |
//! | [`depth`] | the depth engine trait (MiDaS through ONNX Runtime implements it) |
//! | [`doctor`] | `air doctor`: the pre-flight checks, their verdicts and the PX4 probe |
//! | [`threshold`] | `air depth-threshold`: the raw threshold for an obstacle distance, fitted to a model's maps |
//! | [`px4_link`] | the PX4 offboard link rules as a state machine |
//! | [`control`] | one control step: detect, normalize, de-rotate, supervised mission |
//! | [`outputs`] | progress lines, the run folder and the ground station, for both loops |
//! | [`summary`] | the end-of-flight summary |
//! | [`loops`] | what the real-time and the lockstep loop build the same way (supervisor, tape header, recorded items, figures) |
//! | [`runtime`] | the threaded real-time runtime of `air run` (and, driven by `lab`, `air sim`) |
//! | [`runlog`] | the run folder: config, telemetry.csv, events, summary |
//! | [`setup`] | the mission file, the intrinsics it names, a new run folder |
//! | [`tape`] | the replay tape that `--record-frames` writes (read back by `lab::replay`) |
//! | [`recording`] | `recording.rrd` for the Rerun viewer, written on a thread of its own |
//! | [`ground`] | the ground link server (signed MAVLink to `gcs-tui`) |
//! | `commands` | `air detect` and `air depth` (features `opencv` and `onnx`) |
//! | [`demo`] | `air ibvs-demo` |
//!
//! Library modules take plain option structs; the command line (clap) is the `air` binary's.

pub mod camera;
pub mod clock;
#[cfg(all(feature = "opencv", feature = "onnx"))]
pub mod commands;
pub mod control;
pub mod demo;
pub mod depth;
pub mod doctor;
pub mod ground;
pub mod loops;
pub mod outputs;
pub mod px4_link;
pub mod recording;
pub mod runlog;
pub mod runtime;
pub mod setup;
pub mod slot;
pub mod summary;
pub mod tape;
pub mod threshold;
pub mod workers;

/// The flight software of this binary, for every summary and results line: "commit
/// 1a2b3c4d5e6f, release (opt-level 3), x86_64 x86-64-v3" (`-dirty` after the commit when
/// tracked files differed from it at build time; see build.rs).
pub const BUILD: &str = env!("FLIGHT_BUILD");
