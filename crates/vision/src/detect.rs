//! AprilTag detection through the AprilTag C library (the `apriltag` crate).
//!
//! # Corner order and pixel convention
//! Corners come in the C library's order: for an upright tag seen from the front,
//! 0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left (counter-clockwise on screen),
//! which is the order `common::ibvs` expects.
//!
//! The C library places pixel centres at `i + 0.5` (its origin is the top-left corner of
//! the top-left pixel). OpenCV, the camera model in `common` and the simulator put pixel
//! centres at integers, so this wrapper subtracts 0.5 from every corner and centre. The
//! simulator test (`tests/detect_sim.rs`) shows the corners then agree with projected
//! ground truth to a fraction of a pixel; without the shift they are off by (0.5, 0.5).

use serde::Serialize;

pub use common::config::DetectorConfig;

use crate::error::{Error, Result};

/// Sets the C detector's `qtp.min_white_black_diff`. The `apriltag` crate's
/// `set_thresholds` would write every quad threshold, and it stores an angle where the C
/// code expects that angle's cosine (`cos_critical_rad`), so this one field is written
/// directly.
#[allow(unsafe_code)]
fn with_min_white_black_diff(detector: apriltag::Detector, diff: u8) -> apriltag::Detector {
    let ptr = detector.into_raw();
    // SAFETY: `into_raw` hands over the only pointer to a live, valid apriltag_detector_t
    // (of the apriltag-sys copy the `apriltag` crate links, which is this crate's
    // apriltag-sys); one plain int field is written, and `from_raw` takes ownership back,
    // so the detector is destroyed exactly once, by its Drop.
    unsafe {
        (*ptr.as_ptr()).qtp.min_white_black_diff = std::ffi::c_int::from(diff);
        apriltag::Detector::from_raw(ptr.as_ptr())
    }
}

/// One detected tag, in OpenCV pixel coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Detection {
    pub id: u32,
    /// Corners in the order of the module docs, pixels.
    pub corners_px: [[f64; 2]; 4],
    pub centre_px: [f64; 2],
    pub decision_margin: f32,
    pub hamming: u32,
}

/// A configured detector. It can move between threads (the lockstep runs it on whichever
/// of its pool's threads is free) but is used by one at a time (`detect` takes `&mut`).
pub struct TagDetector {
    inner: apriltag::Detector,
    config: DetectorConfig,
    image: Option<apriltag::Image>,
}

// SAFETY: the detector and the image are heap objects of the C library that only this
// value points to (the `apriltag` crate's wrappers are not `Send` because they hold raw
// pointers, not because of any thread affinity). The C detector keeps no thread-local
// state; its worker pool, when it has threads, is driven from whichever thread calls
// `apriltag_detector_detect`. `&mut self` on every use keeps access exclusive.
#[allow(unsafe_code)]
unsafe impl Send for TagDetector {}

impl std::fmt::Debug for TagDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TagDetector").field("config", &self.config).finish()
    }
}

impl TagDetector {
    pub fn new(config: DetectorConfig) -> Result<TagDetector> {
        config.validate().map_err(|reason| Error::Setting { field: "detector", reason })?;
        let mut inner = apriltag::DetectorBuilder::new()
            .add_family_bits(apriltag::Family::tag_36h11(), usize::from(config.max_hamming))
            .build()
            .map_err(|e| Error::Detector(format!("cannot create the AprilTag detector: {e:?}")))?;
        inner.set_decimation(config.decimation);
        inner.set_sigma(config.blur_sigma);
        inner.set_thread_number(config.threads);
        inner.set_refine_edges(config.refine_edges);
        let inner = with_min_white_black_diff(inner, config.min_white_black_diff);
        Ok(TagDetector { inner, config, image: None })
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Detects tags in an 8-bit grey image (row-major, no padding). `only_ids` keeps the
    /// ids the mission expects (empty: keep all).
    pub fn detect(&mut self, gray: &[u8], width: usize, height: usize, only_ids: &[u32]) -> Vec<Detection> {
        self.detect_in(gray, width, height, Window::whole(width, height), only_ids)
    }

    /// [`TagDetector::detect`] in the part `window` of the image only (clamped to it): the
    /// detections are in the whole image's pixel coordinates. Pixels outside the window
    /// are never read.
    pub fn detect_in(
        &mut self,
        gray: &[u8],
        width: usize,
        height: usize,
        window: Window,
        only_ids: &[u32],
    ) -> Vec<Detection> {
        if width == 0 || height == 0 || gray.len() < width * height {
            return Vec::new();
        }
        let w = window.clamped(width, height);
        let (cw, ch) = (w.u1 - w.u0, w.v1 - w.v0);
        if cw == 0 || ch == 0 {
            return Vec::new();
        }
        // Reuse the C image buffer between frames of the same size.
        let reuse = self.image.as_ref().is_some_and(|im| im.width() == cw && im.height() == ch);
        if !reuse {
            self.image = apriltag::Image::zeros_with_alignment(cw, ch, 96).ok();
        }
        let Some(image) = self.image.as_mut() else { return Vec::new() };
        let stride = image.stride();
        let buf = image.as_slice_mut();
        for (dst, src) in buf.chunks_mut(stride).zip(gray[w.v0 * width..].chunks(width).take(ch)) {
            dst[..cw].copy_from_slice(&src[w.u0..w.u1]);
        }
        let image = &*image;
        // The C library's pixel centres are at i + 0.5; the window's origin moves them.
        let (du, dv) = (w.u0 as f64 - 0.5, w.v0 as f64 - 0.5);
        let mut out: Vec<Detection> = self
            .inner
            .detect(image)
            .into_iter()
            .filter(|d| d.decision_margin() >= self.config.min_decision_margin)
            .filter(|d| d.hamming() <= usize::from(self.config.max_hamming))
            .filter(|d| only_ids.is_empty() || only_ids.contains(&(d.id() as u32)))
            .map(|d| {
                let shift = |[u, v]: [f64; 2]| [u + du, v + dv];
                Detection {
                    id: d.id() as u32,
                    corners_px: d.corners().map(shift),
                    centre_px: shift(d.center()),
                    decision_margin: d.decision_margin(),
                    hamming: d.hamming() as u32,
                }
            })
            .collect();
        out.sort_by_key(|d| d.id);
        out
    }
}

/// A rectangle of an image, pixels: columns `u0..u1`, rows `v0..v1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub u0: usize,
    pub v0: usize,
    pub u1: usize,
    pub v1: usize,
}

impl Window {
    /// All of a `width` x `height` image.
    pub fn whole(width: usize, height: usize) -> Window {
        Window { u0: 0, v0: 0, u1: width, v1: height }
    }

    /// The window around a detection: its corners' bounding box grown by `margin` pixels
    /// on every side, its edges moved outward to multiples of `align` (so that the
    /// detector's tiles and a renderer's bands fall where they do in the whole image),
    /// within a `width` x `height` image.
    pub fn around(d: &Detection, margin: f64, align: usize, width: usize, height: usize) -> Window {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for c in &d.corners_px {
            for k in 0..2 {
                lo[k] = lo[k].min(c[k]);
                hi[k] = hi[k].max(c[k]);
            }
        }
        let align = align.max(1);
        let down = |x: f64| ((x - margin).floor().max(0.0) as usize) / align * align;
        let up = |x: f64, n: usize| (((x + margin).ceil().max(0.0) as usize).div_ceil(align) * align).min(n);
        Window { u0: down(lo[0]), v0: down(lo[1]), u1: up(hi[0], width), v1: up(hi[1], height) }.clamped(width, height)
    }

    /// This window within a `width` x `height` image (empty when it lies outside).
    pub fn clamped(self, width: usize, height: usize) -> Window {
        let (u1, v1) = (self.u1.min(width), self.v1.min(height));
        Window { u0: self.u0.min(u1), v0: self.v0.min(v1), u1, v1 }
    }

    /// Whether this is all of a `width` x `height` image.
    pub fn is_whole(&self, width: usize, height: usize) -> bool {
        *self == Window::whole(width, height)
    }
}
