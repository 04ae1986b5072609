//! Plain image buffers and PNG output.

use std::io::BufWriter;
use std::path::Path;

use crate::error::{Error, Result};

/// 8-bit RGB, row-major, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl RgbImage {
    pub fn new(width: usize, height: usize) -> RgbImage {
        RgbImage { width, height, data: vec![0; width * height * 3] }
    }

    /// Luma (BT.601), as a camera driver's grey conversion gives it.
    pub fn to_gray(&self) -> Vec<u8> {
        common::camera::rgb_to_luma(&self.data)
    }

    pub fn write_png(&self, path: &Path) -> Result<()> {
        write_png(path, self.width, self.height, png::ColorType::Rgb, png::BitDepth::Eight, &self.data)
    }
}

/// Depth along the optical axis (z-depth), metres; `f32::INFINITY` where nothing was hit.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl DepthImage {
    /// 16-bit PNG in millimetres (0 = no return), the convention of depth cameras.
    pub fn write_png_mm(&self, path: &Path) -> Result<()> {
        let bytes: Vec<u8> = self
            .data
            .iter()
            .flat_map(|d| {
                let mm = if d.is_finite() { (d * 1000.0).round().clamp(0.0, 65535.0) as u16 } else { 0 };
                mm.to_be_bytes()
            })
            .collect();
        write_png(path, self.width, self.height, png::ColorType::Grayscale, png::BitDepth::Sixteen, &bytes)
    }
}

/// Writes an 8-bit greyscale PNG.
pub fn write_gray_png(path: &Path, width: usize, height: usize, data: &[u8]) -> Result<()> {
    write_png(path, width, height, png::ColorType::Grayscale, png::BitDepth::Eight, data)
}

fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    colour: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| Error::io("create", path, e))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), width as u32, height as u32);
    enc.set_color(colour);
    enc.set_depth(depth);
    let encoding = |e: png::EncodingError| Error::bad_file(path, format!("writing PNG: {e}"));
    let mut writer = enc.write_header().map_err(encoding)?;
    writer.write_image_data(data).map_err(encoding)?;
    writer.finish().map_err(encoding)
}
