//! The sensor: motion blur, exposure, noise and quantization, row by row.

use super::*;

impl Renderer {
    /// Runs `job(k, band)` for every band `k` of `bands`: on this thread alone unless
    /// `parallel`, otherwise as separate tasks of the rayon pool this is called from
    /// (the global one, a thread per core, unless the caller installed its own). Idle
    /// threads take the next band not yet taken, so a thread busy with other work of the
    /// pool (the control loop, in lockstep) does less of the frame instead of holding the
    /// others up. Deterministic: a band's result depends on its rows only, never on which
    /// thread ran it. A panic in a band is passed on to the caller.
    pub(crate) fn in_bands<B: Send>(&self, bands: Vec<B>, job: impl Fn(usize, B) + Sync) {
        if !self.parallel || bands.len() <= 1 {
            for (k, band) in bands.into_iter().enumerate() {
                job(k, band);
            }
            return;
        }
        use rayon::prelude::*;
        bands.into_par_iter().enumerate().with_max_len(1).for_each(|(k, band)| job(k, band));
    }
}

/// Rows per band of [`Renderer::in_bands`]; a multiple of [`BLOCK`].
pub const BAND_ROWS: usize = 2 * BLOCK;

/// Columns per tile of what a [`Canvas`] records as drawn; a multiple of `2 * BLOCK` (the
/// coarse blocks), and of the detector windows' alignment in `air`.
pub const TILE_COLS: usize = 16;

/// Motion blur, exposure and noise, then quantization to 8 bits, row by row. The response
/// is linear (as machine-vision cameras are), so a half-covered pixel is half-way grey and
/// edges are where the geometry puts them. Noise is seeded per row, so any thread count
/// gives the same image.
pub(crate) struct Sensor {
    pub(crate) w: usize,
    pub(crate) h: usize,
    /// Where each blur tap samples, relative to the pixel (nearest pixel along the blur).
    pub(crate) offsets: Vec<(isize, isize)>,
    pub(crate) sigma: f32,
    pub(crate) gain: f32,
    /// Linear values above this saturate.
    pub(crate) white: f32,
    pub(crate) seed: u64,
}

impl Sensor {
    pub(crate) fn new(k: &CameraIntrinsics, fx: &Effects) -> Sensor {
        // Image motion during the exposure from the camera's rotation (small-angle):
        // rotation about camera y moves the image along u, about x along v.
        let du = -k.fx * fx.angular_velocity_cam.y * fx.exposure_time_s;
        let dv = k.fy * fx.angular_velocity_cam.x * fx.exposure_time_s;
        let blur_len = du.hypot(dv);
        let taps = if blur_len > 0.5 { (blur_len.ceil() as usize + 1).min(32) } else { 1 };
        let offsets = (0..taps)
            .map(|t| {
                let s = if taps == 1 { 0.0 } else { t as f64 / (taps - 1) as f64 - 0.5 };
                ((s * du + 0.5).floor() as isize, (s * dv + 0.5).floor() as isize)
            })
            .collect();
        Sensor {
            w: k.width as usize,
            h: k.height as usize,
            offsets,
            sigma: fx.noise_sigma as f32,
            gain: fx.exposure as f32 * 255.0,
            white: 1.0 / fx.exposure.max(1e-6) as f32,
            seed: fx.seed,
        }
    }

    /// Pixels `span.0..span.1` of row `v` of the 8-bit image into `out` (RGB, the whole
    /// row) and, if given, their luma into `luma`, from the linear rows `row_of(sv)` (asked
    /// only for the rows the blur reaches, read only where it reaches) and the noise `table`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn expose_row<'a>(
        &self,
        table: &[f32],
        v: usize,
        span: (usize, usize),
        row_of: &dyn Fn(usize) -> &'a [[f32; 4]],
        blurred: &mut Vec<[f32; 4]>,
        out: &mut [u8],
        luma: Option<&mut [u8]>,
    ) {
        let (w, h) = (self.w, self.h);
        // The row's noise: a stretch of the table from a seeded start.
        let mut rng = common::rng::SplitMix64::new(self.seed ^ (v as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let start = (rng.next_u64() % (table.len() - w + 1) as u64) as usize;
        let noise = &table[start..start + w];
        let (sigma, gain, white) = (self.sigma, self.gain, self.white);
        // Four lanes at once (the fourth, depth, is computed and dropped): one vector
        // operation each instead of three scalar ones.
        let expose = |px: &mut [u8], q: &[f32; 4], n: f32| {
            let n = n * sigma;
            // A comparison rather than `f32::min`, whose NaN rule costs instructions.
            let g: [u8; 4] = std::array::from_fn(|ch| quantize(if q[ch] < white { q[ch] } else { white } * gain + n));
            px.copy_from_slice(&g[..3]);
            g
        };
        let (a, b) = (span.0.min(w), span.1.min(w));
        // The span's pixels from their linear values.
        let write = |src: &[[f32; 4]], out: &mut [u8], luma: Option<&mut [u8]>| {
            let pixels = out[3 * a..3 * b].chunks_exact_mut(3).zip(&noise[a..b]).zip(&src[a..b]);
            match luma {
                Some(luma) => {
                    for (((px, n), q), y) in pixels.zip(luma[a..b].iter_mut()) {
                        let g = expose(px, q, *n);
                        *y = common::camera::luma(g[0], g[1], g[2]);
                    }
                }
                None => {
                    for ((px, n), q) in pixels {
                        expose(px, q, *n);
                    }
                }
            }
        };
        if let [(0, 0)] = self.offsets[..] {
            write(row_of(v), out, luma);
            return;
        }
        let inv_taps = 1.0 / self.offsets.len() as f32;
        blurred.clear();
        blurred.resize(w, [0.0; 4]);
        let add = |acc: &mut [f32; 4], q: &[f32; 4]| {
            for ch in 0..4 {
                acc[ch] += q[ch] * inv_taps;
            }
        };
        for &(ou, ov) in &self.offsets {
            let src = row_of((v as isize + ov).clamp(0, h as isize - 1) as usize);
            // Pixel u reads u + ou, clamped into the row: the pixels in `lo..hi` need no
            // clamping (and their loop vectorizes); only the span is summed.
            let lo = ((-ou).clamp(0, w as isize) as usize).clamp(a, b);
            let hi = ((w as isize - ou).clamp(0, w as isize) as usize).clamp(lo, b);
            for acc in &mut blurred[a..lo] {
                add(acc, &src[0]);
            }
            let from = (lo as isize + ou).max(0) as usize;
            for (acc, q) in blurred[lo..hi].iter_mut().zip(&src[from..]) {
                add(acc, q);
            }
            for acc in &mut blurred[hi..b] {
                add(acc, &src[w - 1]);
            }
        }
        write(blurred, out, luma);
    }
}
