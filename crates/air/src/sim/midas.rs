//! A depth source for the simulator that looks like MiDaS to the avoidance logic: the
//! renderer's metric depth turned into *relative inverse depth* with an unknown per-frame
//! scale and shift, blurred and noisy, at the network's resolution.
//!
//! The nominal scale puts the paper's raw threshold tau = 900 at about 1.5 m, which is
//! where MiDaS small's raw output put near obstacles in the paper's setup.

use common::rng::SplitMix64;
use vision::image::DepthImage;

use vision::depth::{DepthMap, resize_bilinear_with};

/// How MiDaS-like the output is.
#[derive(Debug, Clone, PartialEq)]
pub struct MidasLikeParams {
    /// Output size (MiDaS small: 256x256).
    pub width: usize,
    pub height: usize,
    /// Inverse depth to output units: `d = scale / z + shift`.
    pub nominal_scale: f64,
    /// Per-frame relative scale change, uniform in [-x, x].
    pub scale_jitter: f64,
    /// Per-frame shift, uniform in [-x, x] output units.
    pub shift_jitter: f64,
    /// Box blur radius, output pixels.
    pub blur_radius: usize,
    /// Multiplicative noise, standard deviation.
    pub noise: f64,
}

impl Default for MidasLikeParams {
    fn default() -> Self {
        MidasLikeParams {
            width: 256,
            height: 256,
            nominal_scale: 1350.0,
            scale_jitter: 0.08,
            shift_jitter: 15.0,
            blur_radius: 2,
            noise: 0.02,
        }
    }
}

/// Produces MiDaS-like maps from metric depth, seeded.
#[derive(Debug, Clone)]
pub struct MidasLike {
    pub params: MidasLikeParams,
    rng: SplitMix64,
}

impl MidasLike {
    pub fn new(params: MidasLikeParams, seed: u64) -> MidasLike {
        MidasLike { params, rng: SplitMix64::new(seed) }
    }

    /// One map from one depth buffer (metres along the optical axis).
    pub fn map(&mut self, depth: &DepthImage) -> DepthMap {
        self.map_raw(&depth.data, depth.width, depth.height)
    }

    /// The same from a borrowed depth buffer (metres, row-major `width` x `height`).
    pub fn map_raw(&mut self, depth_m: &[f32], width: usize, height: usize) -> DepthMap {
        let p = &self.params;
        // Inverse depth, resized: computed at the samples only (a buffer drawn at the
        // network's size, as lockstep draws it, needs no resizing).
        let inv = |k: usize| 1.0 / depth_m[k].clamp(0.1, 100.0);
        let small = if (width, height) == (p.width, p.height) {
            (0..width * height).map(inv).collect()
        } else {
            resize_bilinear_with(width, height, 1, p.width, p.height, inv)
        };
        let blurred = box_blur(&small, p.width, p.height, p.blur_radius);
        let scale = p.nominal_scale * (1.0 + self.rng.uniform(-p.scale_jitter, p.scale_jitter));
        let shift = self.rng.uniform(-p.shift_jitter, p.shift_jitter);
        let data = blurred
            .iter()
            .map(|v| ((f64::from(*v) * scale) * (1.0 + p.noise * self.rng.approx_normal()) + shift) as f32)
            .collect();
        DepthMap { width: p.width, height: p.height, data }
    }
}

impl crate::depth::DepthEngine for MidasLike {
    fn describe(&self) -> String {
        "MiDaS-like depth from the simulator's depth buffer".into()
    }

    fn infer(&mut self, frame: &vision::camera::Frame) -> anyhow::Result<Option<DepthMap>> {
        Ok(frame.depth_m.as_ref().map(|d| self.map_raw(d, frame.width, frame.height)))
    }
}

/// Separable box blur with clamped borders: a running sum along each row, then each
/// column, so the cost does not grow with the radius.
fn box_blur(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    if r == 0 || w == 0 || h == 0 {
        return src.to_vec();
    }
    let n = (2 * r + 1) as f64;
    // One line of `len` samples `stride` apart from `first`, into `out` the same way.
    let line = |src: &[f32], out: &mut [f32], first: usize, stride: usize, len: usize| {
        let at = |k: isize| f64::from(src[first + k.clamp(0, len as isize - 1) as usize * stride]);
        let mut sum: f64 = (-(r as isize)..=r as isize).map(at).sum();
        for i in 0..len {
            out[first + i * stride] = (sum / n) as f32;
            sum += at(i as isize + r as isize + 1) - at(i as isize - r as isize);
        }
    };
    let mut rows = vec![0f32; w * h];
    for y in 0..h {
        line(src, &mut rows, y * w, 1, w);
    }
    let mut out = vec![0f32; w * h];
    for x in 0..w {
        line(&rows, &mut out, x, w, h);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The running-sum blur gives the mean over the clamped window at every pixel.
    #[test]
    fn box_blur_is_the_clamped_window_mean() {
        let (w, h, r) = (13, 7, 2);
        let mut rng = common::rng::SplitMix64::new(9);
        let src: Vec<f32> = (0..w * h).map(|_| rng.next_f64() as f32).collect();
        let at =
            |x: isize, y: isize| src[(y.clamp(0, h as isize - 1) as usize) * w + x.clamp(0, w as isize - 1) as usize];
        let out = box_blur(&src, w, h, r);
        for y in 0..h as isize {
            for x in 0..w as isize {
                let mut sum = 0.0;
                for dy in -(r as isize)..=r as isize {
                    for dx in -(r as isize)..=r as isize {
                        sum += f64::from(at(x + dx, y + dy));
                    }
                }
                let want = sum / ((2 * r + 1) * (2 * r + 1)) as f64;
                let got = f64::from(out[y as usize * w + x as usize]);
                assert!((got - want).abs() < 1e-5, "({x}, {y}): {got} vs {want}");
            }
        }
        assert_eq!(box_blur(&src, w, h, 0), src);
    }
}
