//! Camera frames and the trait every frame source implements. The sources that need
//! OpenCV (V4L2 devices, video files, GStreamer pipelines, image folders) are in
//! [`crate::capture`] (feature `opencv`); the simulator's camera implements the same trait.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// One camera frame: RGB8, row-major, with its capture time and sequence number.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub sequence: u64,
    /// Capture time on the runtime's clock, seconds.
    pub time_s: f64,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// The luma of `rgb`, when the source drew it (the simulator); see [`Frame::gray`].
    pub luma: Option<Vec<u8>>,
    /// Metric z-depth per pixel, only from the simulator (for its MiDaS-like source).
    pub depth_m: Option<Vec<f32>>,
}

impl Frame {
    /// Luma, as the detector wants it: the source's own, or computed from `rgb`.
    pub fn gray(&self) -> std::borrow::Cow<'_, [u8]> {
        match &self.luma {
            Some(l) => std::borrow::Cow::Borrowed(l),
            None => std::borrow::Cow::Owned(common::camera::rgb_to_luma(&self.rgb)),
        }
    }
}

/// An image as a source delivers it, before the worker stamps it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawImage {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// A source with its own clock (the simulator) gives the capture time; others leave it
    /// to the worker, which stamps the frame when it arrives.
    pub time_s: Option<f64>,
    /// The luma of `rgb`, from a source that draws it (the simulator).
    pub luma: Option<Vec<u8>>,
    /// Metric depth, from the simulator only.
    pub depth_m: Option<Vec<f32>>,
}

/// Something that yields frames.
pub trait CameraSource: Send {
    /// A human-readable name for logs ("/dev/video0", "images in captures/").
    fn describe(&self) -> String;
    /// (Re)opens the device.
    fn open(&mut self) -> Result<()>;
    /// Blocks for the next frame; `Ok(None)` at the end of a finite source.
    fn grab(&mut self) -> Result<Option<RawImage>>;
}

/// Image files in a folder, sorted by name.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io("read folder", dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                matches!(
                    e.to_ascii_lowercase().as_str(),
                    "png" | "jpg" | "jpeg" | "bmp" | "pgm" | "ppm" | "tif" | "tiff"
                )
            })
        })
        .collect();
    files.sort();
    Ok(files)
}
