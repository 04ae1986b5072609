//! The simulator: everything needed to fly the onboard stack on a machine with no drone.
//!
//! | module | what it holds |
//! |---|---|
//! | [`arena`] | the arena file: room, gates and tags, cylinders, takeoff, light |
//! | [`tags`] | tag36h11 bit patterns from the AprilTag C library |
//! | [`render`] | ray-cast camera frames (distortion, supersampled tags, noise, blur) and depth |
//! | [`image`] | image buffers and PNG output |
//!
//! # Conventions
//! World frame NED (x north, y east, z down) with the origin on the floor; body FRD;
//! camera optical frame as in `common`.

pub mod arena;
pub mod board;
pub mod endpoint;
pub mod image;
pub mod lockstep;
pub mod px4;
pub mod render;
pub mod tags;
pub mod vehicle;
