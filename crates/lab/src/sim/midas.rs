//! A depth source for the simulator that looks like MiDaS to the avoidance logic: the
//! renderer's metric depth turned into *relative inverse depth* with an unknown per-frame
//! scale and shift, blurred and noisy, at the network's resolution.
//!
//! The nominal scale puts the paper's raw threshold tau = 900 at about 1.5 m, which is
//! where MiDaS small's raw output put near obstacles in the paper's setup.

use common::rng::{SplitMix64, approx_normal_from};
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
    /// Buffers kept from map to map (a map's worth of fresh pages costs more than the
    /// arithmetic on them).
    scratch: Scratch,
}

/// [`MidasLike::map_raw`]'s working buffers.
#[derive(Debug, Clone, Default)]
struct Scratch {
    inverse: Vec<f32>,
    rows: Vec<f32>,
    blurred: Vec<f32>,
    draws: Vec<u32>,
}

impl MidasLike {
    pub fn new(params: MidasLikeParams, seed: u64) -> MidasLike {
        MidasLike { params, rng: SplitMix64::new(seed), scratch: Scratch::default() }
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
        let Scratch { inverse, rows, blurred, draws } = &mut self.scratch;
        if (width, height) == (p.width, p.height) {
            inverse.clear();
            inverse.extend((0..width * height).map(inv));
        } else {
            *inverse = resize_bilinear_with(width, height, 1, p.width, p.height, inv);
        }
        box_blur_into(inverse, p.width, p.height, p.blur_radius, rows, blurred);
        let scale = p.nominal_scale * (1.0 + self.rng.uniform(-p.scale_jitter, p.scale_jitter));
        let shift = self.rng.uniform(-p.shift_jitter, p.shift_jitter);
        draws.resize(blurred.len(), 0);
        self.rng.approx_normal_draws(draws);
        let data = blurred
            .iter()
            .zip(draws.iter())
            .map(|(v, d)| ((f64::from(*v) * scale) * (1.0 + p.noise * approx_normal_from(*d)) + shift) as f32)
            .collect();
        DepthMap { width: p.width, height: p.height, data }
    }
}

impl flight::depth::DepthEngine for MidasLike {
    fn describe(&self) -> String {
        "MiDaS-like depth from the simulator's depth buffer".into()
    }

    fn infer(&mut self, frame: &vision::camera::Frame) -> Result<Option<DepthMap>, flight::depth::DepthError> {
        Ok(frame.depth_m.as_ref().map(|d| self.map_raw(d, frame.width, frame.height)))
    }
}

/// Separable box blur with clamped borders: a running sum along each row, then each
/// column, so the cost does not grow with the radius.
#[cfg(test)]
fn box_blur(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let (mut rows, mut out) = (Vec::new(), Vec::new());
    box_blur_into(src, w, h, r, &mut rows, &mut out);
    out
}

/// [`box_blur`] into `out`, with `rows` for the rows' pass (both resized to fit).
fn box_blur_into(src: &[f32], w: usize, h: usize, r: usize, rows: &mut Vec<f32>, out: &mut Vec<f32>) {
    if r == 0 || w == 0 || h == 0 {
        out.clear();
        out.extend_from_slice(src);
        return;
    }
    let n = (2 * r + 1) as f64;
    // Along each row: a running sum, started over the window at the row's first sample,
    // adding the sample entering and taking off the one leaving.
    rows.resize(w * h, 0.0);
    for (line, out) in src.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        let at = |k: isize| f64::from(line[k.clamp(0, w as isize - 1) as usize]);
        let mut sum: f64 = (-(r as isize)..=r as isize).map(at).sum();
        for (i, o) in out.iter_mut().enumerate() {
            *o = (sum / n) as f32;
            sum += at(i as isize + r as isize + 1) - at(i as isize - r as isize);
        }
    }
    blur_columns(rows, w, h, r, out);
}

/// Each column of `src` (`w` x `h`, row-major) blurred with clamped borders: a running sum
/// per column, started over the window at its first row, adding the row entering and
/// taking off the one leaving. All columns step down one row at a time, side by side, so
/// the loop reads memory in order and vectorizes.
fn blur_columns(src: &[f32], w: usize, h: usize, r: usize, out: &mut Vec<f32>) {
    let n = (2 * r + 1) as f64;
    let row = |k: isize| &src[k.clamp(0, h as isize - 1) as usize * w..][..w];
    let mut sum: Vec<f64> = (0..w).map(|x| (-(r as isize)..=r as isize).map(|k| f64::from(row(k)[x])).sum()).collect();
    out.resize(w * h, 0.0);
    for y in 0..h {
        let (enter, leave) = (row(y as isize + r as isize + 1), row(y as isize - r as isize));
        for (((o, s), a), b) in out[y * w..(y + 1) * w].iter_mut().zip(&mut sum).zip(enter).zip(leave) {
            *o = (*s / n) as f32;
            *s += f64::from(*a) - f64::from(*b);
        }
    }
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

    /// The blur computes the same numbers, bit for bit, as one running sum at a time along
    /// each row and then each column (the flights measured before the lanes were added).
    #[test]
    fn box_blur_lanes_change_no_bit() {
        let one_at_a_time = |src: &[f32], w: usize, h: usize, r: usize| {
            let n = (2 * r + 1) as f64;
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
        };
        let mut rng = common::rng::SplitMix64::new(4);
        for (w, h, r) in [(256, 256, 2), (13, 7, 3), (5, 19, 1), (1, 1, 2)] {
            let src: Vec<f32> = (0..w * h).map(|_| (1.0 / (0.1 + 10.0 * rng.next_f64())) as f32).collect();
            let bits = |v: Vec<f32>| v.into_iter().map(f32::to_bits).collect::<Vec<_>>();
            assert_eq!(bits(box_blur(&src, w, h, r)), bits(one_at_a_time(&src, w, h, r)), "{w}x{h} r {r}");
        }
    }
}
