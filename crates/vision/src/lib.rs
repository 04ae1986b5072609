//! Perception of the IBVS drone: what the flight stack (`air`) and calibration (`calib`)
//! share, and what the simulator needs to draw what the detector reads.
//!
//! | module | what it holds | feature |
//! |---|---|---|
//! | [`image`] | RGB and depth image buffers, PNG output | |
//! | [`tags`] | tag36h11 bit patterns from the AprilTag C library | |
//! | [`board`] | AprilTag grid boards and rendered views of them | |
//! | [`detect`] | AprilTag detection (the C library), in OpenCV pixel convention | |
//! | [`intrinsics`] | camera intrinsics files (OpenCV and ROS YAML) | |
//! | [`camera`] | frames and the [`camera::CameraSource`] trait | |
//! | [`depth`] | relative depth maps, MiDaS pre-processing, depth settings | |
//! | [`obstacles`] | depth map → obstacle report (the avoidance rule of `common`) | |
//! | `capture` | OpenCV camera sources: V4L2, video files, GStreamer, image folders | `opencv` |
//! | `pose` | tag pose from its corners (OpenCV's IPPE_SQUARE) | `opencv` |
//! | `onnx` | MiDaS through ONNX Runtime | `onnx` |
//!
//! Errors are one [`Error`] type; each names the file, camera or setting it concerns.
//!
//! # Conventions
//! Pixel (u, v) with pixel centres at integers (OpenCV's); corners in the AprilTag C
//! library's order (bottom-left, bottom-right, top-right, top-left of an upright tag);
//! camera optical frame x right, y down, z forward.

pub mod board;
pub mod camera;
#[cfg(feature = "opencv")]
pub mod capture;
pub mod depth;
pub mod detect;
pub mod error;
pub mod image;
pub mod intrinsics;
pub mod obstacles;
#[cfg(feature = "onnx")]
pub mod onnx;
#[cfg(feature = "opencv")]
pub mod pose;
pub mod tags;

pub use error::{Error, Result};
