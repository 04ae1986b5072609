//! The onboard stack of the IBVS drone.
//!
//! Today it holds the command-line front end and the commands that work without hardware
//! (`ibvs-demo`, `check-config`). Camera sources, AprilTag detection, depth inference, the
//! PX4 link and the runtime arrive with their issues; each of those subcommands already has
//! its interface and says plainly that it is not built yet.

pub mod cli;
pub mod demo;
