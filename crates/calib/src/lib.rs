//! Camera calibration from AprilTag captures, and the desired IBVS features.
//!
//! | module | what it holds |
//! |---|---|
//! | [`boardfile`] | the board file (ours and Kalibr's keys) and printable boards (PNG, SVG, PDF) |
//! | [`intrinsics`] | views → OpenCV calibration with outlier rejection → report |
//! | [`layout`] | how a board was printed (numbering, tag turn), found from the views |
//! | [`desired`] | z*, a* and q* from a capture at the goal pose |

pub mod boardfile;
pub mod desired;
pub mod intrinsics;
pub mod layout;
