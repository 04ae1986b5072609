//! Calibrating a depth network's map on the floor, frame by frame.
//!
//! A monocular network's output is inverse depth up to an unknown scale and shift, and both
//! change from frame to frame (MiDaS is trained to be right only up to them). A fixed raw
//! threshold then marks obstacles at a distance that wanders with the picture. But every
//! frame of a drone flying a room shows the floor, and where the floor is in the picture
//! is known: the camera's height (the downward range sensor) and its attitude give the
//! floor's true depth at every pixel below the horizon. Fitting the map's values there
//! against the floor's true inverse depth gives the frame's scale and shift; the map
//! rescaled by them reads [`CALIBRATED_SCALE`] / z everywhere, the units the paper's
//! tau = 900 was set in (900 marks 1.5 m), so every other rule (the threshold, the gate
//! plane's margin) applies as it does to an exact map.
//!
//! Obstacles standing on the floor, and walls met before the floor, are nearer than the
//! floor they hide: their pixels lie above the floor's line, never below it. The fit
//! starts from the floor's lower envelope (a low quantile of each distance band), so that
//! an obstacle hiding most of the floor does not bend it, and then trims what lies farther
//! from the line than the floor's own spread (three rounds).

use nalgebra::{Matrix3, Vector3};

use crate::camera::CameraIntrinsics;

/// What a calibrated map reads at depth z: `CALIBRATED_SCALE / z` (so tau = 900 marks 1.5 m,
/// as on the simulator's MiDaS-like source).
pub const CALIBRATED_SCALE: f64 = 1350.0;

/// The floor's pixels are those whose floor depth lies in this range, m.
const FLOOR_RANGE_M: (f64, f64) = (0.4, 8.0);
/// At least this share of the map's pixels must be floor that fits, or the frame has no
/// calibration.
const MIN_FLOOR_SHARE: f64 = 0.04;

/// Where the floor is in a frame: the camera's lens (the full frame's intrinsics), its
/// orientation in the level frame (x forward along the heading, z down) and its height.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorView {
    pub intrinsics: CameraIntrinsics,
    /// Camera vectors to the level frame: `tilt.r_level_body() * mount.r_body_cam()`.
    pub r_level_cam: Matrix3<f64>,
    /// Height of the camera above the floor, m.
    pub height_m: f64,
}

/// One frame's fit: `raw = scale / z + shift` on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorFit {
    pub scale: f64,
    pub shift: f64,
    /// Floor pixels the final fit used.
    pub pixels: usize,
    /// Their RMS residual, raw units.
    pub rms: f64,
}

/// Why a frame could not be calibrated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FloorError {
    #[error("no floor in view: {pixels} floor pixels of {total} (height {height_m:.2} m)")]
    TooLittleFloor { pixels: usize, total: usize, height_m: f64 },
    #[error("the map does not grow toward the near floor (scale {scale:.3}): not inverse depth")]
    NotInverseDepth { scale: f64 },
}

impl FloorView {
    /// The floor's inverse depth (1 / z, z along the optical axis) at each pixel of a
    /// `width` x `height` map of the whole frame, or 0 where the pixel does not see the
    /// floor within [`FLOOR_RANGE_M`].
    pub fn floor_inverse_depth(&self, width: usize, height: usize) -> Vec<f64> {
        let k = self.intrinsics.resized(width as u32, height as u32);
        let mut out = vec![0.0; width * height];
        if self.height_m.is_nan() || self.height_m <= 0.05 {
            return out;
        }
        for v in 0..height {
            for u in 0..width {
                let ray = Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
                let down = (self.r_level_cam * ray).z;
                if down <= 1e-6 {
                    continue;
                }
                // The ray's point at optical depth t is t * ray; it meets the floor when its
                // downward coordinate is the height.
                let z = self.height_m / down;
                if (FLOOR_RANGE_M.0..=FLOOR_RANGE_M.1).contains(&z) {
                    out[v * width + u] = 1.0 / z;
                }
            }
        }
        out
    }

    /// Fits the map's values on the floor: `raw = scale / z + shift`, trimmed of what
    /// stands on it.
    pub fn fit(&self, map: &[f32], width: usize, height: usize) -> Result<FloorFit, FloorError> {
        let floor = self.floor_inverse_depth(width, height);
        let mut points: Vec<(f64, f64)> =
            floor.iter().zip(map).filter(|(x, _)| **x > 0.0).map(|(x, y)| (*x, f64::from(*y))).collect();
        let total = width * height;
        let too_little = |pixels: usize| FloorError::TooLittleFloor { pixels, total, height_m: self.height_m };
        let enough = ((total as f64 * MIN_FLOOR_SHARE).ceil() as usize).max(8);
        if points.len() < enough {
            return Err(too_little(points.len()));
        }
        let mut line =
            lower_envelope(&points).or_else(|| least_squares(&points)).ok_or_else(|| too_little(points.len()))?;
        for _ in 0..3 {
            // The floor's own spread, from the points below the line: what stands on the
            // floor lies above it, however much of the floor it hides.
            let mut below: Vec<f64> =
                points.iter().map(|(x, y)| y - (line.0 * x + line.1)).filter(|r| *r <= 0.0).map(f64::abs).collect();
            if below.is_empty() {
                break;
            }
            below.sort_by(f64::total_cmp);
            let mad = below[below.len() / 2].max(1e-9);
            points.retain(|(x, y)| (y - (line.0 * x + line.1)).abs() <= TRIM_MADS * mad);
            if points.len() < enough {
                return Err(too_little(points.len()));
            }
            line = least_squares(&points).ok_or_else(|| too_little(points.len()))?;
        }
        let (scale, shift) = line;
        if scale.is_nan() || scale <= 0.0 {
            return Err(FloorError::NotInverseDepth { scale });
        }
        let rms =
            (points.iter().map(|(x, y)| (y - (scale * x + shift)).powi(2)).sum::<f64>() / points.len() as f64).sqrt();
        Ok(FloorFit { scale, shift, pixels: points.len(), rms })
    }
}

impl FloorFit {
    /// The map in calibrated units: `CALIBRATED_SCALE * (raw - shift) / scale`.
    pub fn apply(&self, map: &mut [f32]) {
        let k = CALIBRATED_SCALE / self.scale;
        for v in map.iter_mut() {
            *v = ((f64::from(*v) - self.shift) * k) as f32;
        }
    }
}

/// The floor fits of the last `window_s`, and the one applied: the fit of the median
/// scale among them. One frame's fit is poorly conditioned (the floor in view spans
/// inverse depths of 0.125-0.5 /m, and an obstacle at 1 m reads at 1.0, twice as far out
/// of it), and in flight on the project's network one map in ten read a cylinder at
/// under a third of its inverse depth, or below zero, after its own fit. Consecutive
/// frames see nearly the same room, so their fits should agree; the median of a few
/// throws out the odd one. It also carries the calibration through a frame or two whose
/// floor could not be fitted (the vehicle close to a wall or a cylinder filling the lower
/// image), which had ended flights on a depth stall.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorCalibrator {
    /// How long a fit is kept, s (0: each frame on its own fit, as before this filter).
    pub window_s: f64,
    fits: std::collections::VecDeque<(f64, FloorFit)>,
}

impl FloorCalibrator {
    pub fn new(window_s: f64) -> FloorCalibrator {
        FloorCalibrator { window_s: window_s.max(0.0), fits: Default::default() }
    }

    /// The fit to apply to the map of a frame captured at `time_s` whose own fit is
    /// `fit`: the median-scale fit of those within `window_s`, this one included; this
    /// frame's error only when no fit is that recent.
    pub fn calibrate(&mut self, time_s: f64, fit: Result<FloorFit, FloorError>) -> Result<FloorFit, FloorError> {
        if self.fits.back().is_some_and(|(t, _)| *t > time_s) {
            self.fits.clear(); // a new flight, or a clock that went back
        }
        while self.fits.front().is_some_and(|(t, _)| time_s - t > self.window_s) {
            self.fits.pop_front();
        }
        let error = match fit {
            Ok(f) => {
                self.fits.push_back((time_s, f));
                None
            }
            Err(e) => Some(e),
        };
        let mut kept: Vec<FloorFit> = self.fits.iter().map(|(_, f)| *f).collect();
        if kept.is_empty() {
            return Err(error.unwrap_or(FloorError::TooLittleFloor { pixels: 0, total: 0, height_m: f64::NAN }));
        }
        let mid = kept.len() / 2;
        Ok(*kept.select_nth_unstable_by(mid, |a, b| a.scale.total_cmp(&b.scale)).1)
    }
}

/// The floor's pixels are binned by the floor's inverse depth into this many bins...
const ENVELOPE_BINS: usize = 16;
/// ...and in each this quantile of the map's values stands for the floor.
const ENVELOPE_QUANTILE: f64 = 0.2;
/// The fit keeps the points within this many median absolute residuals of the line (the
/// residuals of the points below it: the floor's own spread).
const TRIM_MADS: f64 = 3.0;

/// The line through the floor's lower envelope: the points binned by x (the floor's
/// inverse depth, so by distance), each bin's [`ENVELOPE_QUANTILE`] of y, and the
/// least-squares line through those, weighted by the bins' sizes. What stands on the floor
/// (a cylinder, a gate's panel, a wall met before the floor) is nearer than the floor it
/// hides, so it reads above the floor's line and never below; near a gate or a cylinder it
/// can hide most of the floor's pixels in the lower image, and a fit through all the points
/// (or one trimmed symmetrically about it) then follows the obstacle instead: a scale near
/// zero or below it, which amplifies everything else. A low quantile of each distance band
/// is the floor's as long as a fifth of the band is floor. `None` with fewer than three
/// bins of at least four points.
fn lower_envelope(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let (lo, hi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, _)| (a.min(*x), b.max(*x)));
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let mut bins: Vec<Vec<(f64, f64)>> = vec![Vec::new(); ENVELOPE_BINS];
    for &(x, y) in points {
        let k = (((x - lo) / (hi - lo)) * ENVELOPE_BINS as f64) as usize;
        bins[k.min(ENVELOPE_BINS - 1)].push((x, y));
    }
    let mut weighted = Vec::new();
    for bin in bins.iter_mut().filter(|b| b.len() >= 4) {
        let mx = bin.iter().map(|p| p.0).sum::<f64>() / bin.len() as f64;
        let q = ((bin.len() - 1) as f64 * ENVELOPE_QUANTILE).round() as usize;
        let y = *bin.iter().map(|p| p.1).collect::<Vec<f64>>().select_nth_unstable_by(q, f64::total_cmp).1;
        weighted.push((mx, y, bin.len() as f64));
    }
    if weighted.len() < 3 {
        return None;
    }
    let w: f64 = weighted.iter().map(|p| p.2).sum();
    let (mx, my) = weighted.iter().fold((0.0, 0.0), |(a, b), (x, y, n)| (a + x * n / w, b + y * n / w));
    let (sxx, sxy) =
        weighted.iter().fold((0.0, 0.0), |(a, b), (x, y, n)| (a + n * (x - mx).powi(2), b + n * (x - mx) * (y - my)));
    (sxx > 1e-12).then(|| (sxy / sxx, my - sxy / sxx * mx))
}

/// The least-squares line `y = a x + b` through the points, if they are not all at one x.
fn least_squares(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (sxx, sxy) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + (x - mx).powi(2), b + (x - mx) * (y - my)));
    (sxx > 1e-12).then(|| (sxy / sxx, my - sxy / sxx * mx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{CameraMount, Tilt};

    fn view(height_m: f64, pitch_rad: f64) -> FloorView {
        let tilt = Tilt { roll_rad: 0.0, pitch_rad };
        FloorView {
            intrinsics: CameraIntrinsics::d435i_640x480(),
            r_level_cam: tilt.r_level_body() * CameraMount::default().r_body_cam(),
            height_m,
        }
    }

    /// A level camera 1 m up sees the floor in the lower half only, nearer toward the
    /// bottom, and the bottom row's centre at the depth the geometry gives.
    #[test]
    fn the_floor_is_below_the_horizon_and_nearer_toward_the_bottom() {
        let (w, h) = (64, 48);
        let v = view(1.0, 0.0);
        let floor = v.floor_inverse_depth(w, h);
        assert!(floor[..w * h / 2].iter().all(|x| *x == 0.0), "floor above the horizon");
        let column: Vec<f64> = (h / 2 + 1..h).map(|r| floor[r * w + w / 2]).filter(|x| *x > 0.0).collect();
        assert!(column.windows(2).all(|p| p[1] > p[0]), "{column:?}");
        let k = v.intrinsics.resized(w as u32, h as u32);
        let want = ((h - 1) as f64 - k.cy) / k.fy; // 1 / z = down / height
        assert!((floor[(h - 1) * w + w / 2] - want).abs() < 1e-9);
    }

    /// An affine map of the floor's inverse depth, with a cylinder-like block standing on
    /// it (much nearer) and noise, gives back the scale and shift, and the calibrated map
    /// reads CALIBRATED_SCALE / z on the floor.
    #[test]
    fn the_fit_recovers_scale_and_shift_despite_an_obstacle() {
        let (w, h) = (128, 96);
        let v = view(1.1, 0.05);
        let floor = v.floor_inverse_depth(w, h);
        let (scale, shift) = (37.0, -12.0);
        let mut rng = crate::rng::SplitMix64::new(3);
        let mut map: Vec<f32> = floor
            .iter()
            .map(|x| {
                let inv = if *x > 0.0 { *x } else { 0.2 };
                (scale * inv + shift + 0.2 * rng.normal()) as f32
            })
            .collect();
        // An obstacle at 0.8 m over a fifth of the width, down to the floor.
        for r in h / 3..h {
            for c in 2 * w / 5..3 * w / 5 {
                map[r * w + c] = (scale / 0.8 + shift) as f32;
            }
        }
        let fit = v.fit(&map, w, h).expect("fits");
        assert!((fit.scale - scale).abs() < 0.5, "{fit:?}");
        assert!((fit.shift - shift).abs() < 0.3, "{fit:?}");
        let mut calibrated = map.clone();
        fit.apply(&mut calibrated);
        let k = (h - 2) * w + 5;
        let want = CALIBRATED_SCALE * floor[k];
        assert!((f64::from(calibrated[k]) - want).abs() < 0.03 * want, "{} vs {want}", calibrated[k]);
    }

    /// Close to a gate's panel or a cylinder, what stands on the floor hides most of the
    /// floor's pixels in the lower image: the fit still follows the floor, not the obstacle.
    #[test]
    fn the_fit_follows_the_floor_when_an_obstacle_hides_most_of_it() {
        let (w, h) = (128, 96);
        let v = view(1.0, 0.0);
        let floor = v.floor_inverse_depth(w, h);
        let (scale, shift) = (300.0, 40.0);
        let mut rng = crate::rng::SplitMix64::new(9);
        let mut map: Vec<f32> = floor
            .iter()
            .map(|x| (scale * if *x > 0.0 { *x } else { 0.1 } + shift + 2.0 * rng.normal()) as f32)
            .collect();
        // A panel 0.7 m away across 70 % of the width, from the horizon down to the floor
        // it stands on: it hides the floor beyond 0.7 m, not the floor before it.
        for r in h / 2..h {
            for c in 15 * w / 100..85 * w / 100 {
                if floor[r * w + c] < 1.0 / 0.7 {
                    map[r * w + c] = (scale / 0.7 + shift + 2.0 * rng.normal()) as f32;
                }
            }
        }
        let fit = v.fit(&map, w, h).expect("fits");
        assert!((fit.scale - scale).abs() < 0.05 * scale, "{fit:?}");
        assert!((fit.shift - shift).abs() < 10.0, "{fit:?}");
    }

    /// A camera with no floor in view (on the ground, or pitched far up) has no fit, and a
    /// map that shrinks toward the near floor is not inverse depth.
    #[test]
    fn no_floor_or_a_depth_map_is_refused() {
        let (w, h) = (64, 48);
        let map = vec![1.0f32; w * h];
        assert!(matches!(view(0.0, 0.0).fit(&map, w, h), Err(FloorError::TooLittleFloor { .. })));
        assert!(matches!(view(1.0, 0.9).fit(&map, w, h), Err(FloorError::TooLittleFloor { .. })));
        let v = view(1.0, 0.0);
        let depth: Vec<f32> =
            v.floor_inverse_depth(w, h).iter().map(|x| if *x > 0.0 { (1.0 / x) as f32 } else { 9.0 }).collect();
        assert!(matches!(v.fit(&depth, w, h), Err(FloorError::NotInverseDepth { .. })));
    }

    fn fit(scale: f64) -> FloorFit {
        FloorFit { scale, shift: -scale / 10.0, pixels: 100, rms: 1.0 }
    }

    /// The odd frame's fit is outvoted by its neighbours, a lost floor is carried through
    /// while a fit is recent, and not longer.
    #[test]
    fn the_calibrator_takes_the_median_and_holds_through_short_losses() {
        let lost = FloorError::TooLittleFloor { pixels: 3, total: 100, height_m: 1.0 };
        let mut c = FloorCalibrator::new(0.6);
        assert_eq!(c.calibrate(0.0, Ok(fit(40.0))), Ok(fit(40.0)));
        assert_eq!(c.calibrate(0.1, Ok(fit(42.0))), Ok(fit(42.0)));
        // A wild fit is not applied: the median of 40, 42, 5 is 40.
        assert_eq!(c.calibrate(0.2, Ok(fit(5.0))), Ok(fit(40.0)));
        // No floor: the recent fits still calibrate...
        assert_eq!(c.calibrate(0.5, Err(lost)), Ok(fit(40.0)));
        // ...until none is within the window.
        assert_eq!(c.calibrate(0.85, Err(lost)), Err(lost));
        // Without a window each frame stands alone, as before.
        let mut alone = FloorCalibrator::new(0.0);
        alone.calibrate(0.0, Ok(fit(40.0))).expect("fits");
        assert_eq!(alone.calibrate(0.1, Ok(fit(5.0))), Ok(fit(5.0)));
        assert_eq!(alone.calibrate(0.2, Err(lost)), Err(lost));
        // A clock that goes back starts again.
        assert_eq!(c.calibrate(0.0, Ok(fit(7.0))), Ok(fit(7.0)));
    }
}
