//! The ground and offline tools around the flight crate: what runs on a desk, never on the
//! drone. The `air` binary calls them for `air sim`, `air eval`, `air report` and `air
//! replay` (its default feature `sim`); the flight build leaves this crate out.
//!
//! | module | what it holds |
//! |---|---|
//! | [`sim`] | the simulator's camera, depth and PX4 as the runtime's parts, and the lockstep loop |
//! | [`eval`] | `air eval`: seeded arenas, sharded batch flights, the report |
//! | [`report`] | `air report`: a run's figures (trajectory, velocity, IBVS error, avoidance) |
//! | [`replay`] | `air replay`: a replay tape fed back through the flight crate's control step |
//! | [`dataset`] | `air depth-dataset`: rendered images and true depth for a depth network |
//! | [`commands`] | the commands above wired from plain option structs (the binary parses the flags) |

pub mod commands;
pub mod dataset;
pub mod eval;
pub mod replay;
pub mod report;
pub mod sim;
