//! `air depth-threshold`: the raw threshold τ that makes a given depth network mark an
//! obstacle nearer than a wanted distance.
//!
//! A MiDaS-like network outputs relative inverse depth: near its training distribution,
//! `raw ≈ a / z + b` for some scale `a > 0` and shift `b` (the paper's eq. 10 aligns them
//! per image). From a few images of an obstacle at known distances `z_i`, with the median
//! raw value `v_i` over the obstacle, the least-squares fit of `v = a / z + b` gives the
//! threshold for a wanted distance `z*`: `τ = a / z* + b`. The paper's τ = 900 was found by
//! hand this way for MiDaS small on its camera; this does it for any model and camera.

use std::fmt::Write as _;

use anyhow::{Result, bail};

use vision::depth::DepthMap;

/// A region of the map, as fractions of its width and height: left, top, width, height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl std::str::FromStr for Roi {
    type Err = String;

    /// `X,Y,W,H` in [0, 1], the box inside the image.
    fn from_str(s: &str) -> Result<Roi, String> {
        let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| {
            format!("--roi `{s}`: expected X,Y,W,H as fractions of the image, for example 0.45,0.35,0.1,0.3")
        })?;
        let [x, y, w, h] = v[..] else {
            return Err(format!("--roi `{s}`: expected four numbers X,Y,W,H"));
        };
        if !(w > 0.0 && h > 0.0 && x >= 0.0 && y >= 0.0 && x + w <= 1.0 + 1e-9 && y + h <= 1.0 + 1e-9) {
            return Err(format!(
                "--roi `{s}`: the box must lie inside the image (0 <= X, X + W <= 1, W > 0, same for Y, H)"
            ));
        }
        Ok(Roi { x, y, w, h })
    }
}

impl Default for Roi {
    /// A small box in the image's centre, where an obstacle held in front of the camera is.
    fn default() -> Self {
        Roi { x: 0.45, y: 0.35, w: 0.1, h: 0.3 }
    }
}

/// The median of the map over `roi` (NaN when the box holds no pixel).
pub fn roi_median(map: &DepthMap, roi: Roi) -> f64 {
    let (w, h) = (map.width as f64, map.height as f64);
    let (c0, c1) = ((roi.x * w).floor() as usize, ((roi.x + roi.w) * w).ceil() as usize);
    let (r0, r1) = ((roi.y * h).floor() as usize, ((roi.y + roi.h) * h).ceil() as usize);
    let mut v: Vec<f32> = (r0..r1.min(map.height))
        .flat_map(|r| (c0..c1.min(map.width)).map(move |c| (r, c)))
        .map(|(r, c)| map.data[r * map.width + c])
        .filter(|x| x.is_finite())
        .collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f32::total_cmp);
    f64::from(v[v.len() / 2])
}

/// One image's contribution: the obstacle's distance and the map's median over it.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub name: String,
    pub distance_m: f64,
    pub raw: f64,
}

/// The fit `raw = a / z + b` and the threshold it gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    pub a: f64,
    pub b: f64,
    pub wanted_m: f64,
    pub threshold: f64,
    /// Root-mean-square of the fit's residuals, raw units.
    pub rms: f64,
}

/// Fits `raw = a / z + b` to the samples and evaluates it at `wanted_m`.
pub fn fit(samples: &[Sample], wanted_m: f64) -> Result<Fit> {
    if !(wanted_m > 0.0 && wanted_m.is_finite()) {
        bail!("--distance-m = {wanted_m} must be a positive distance in metres");
    }
    let mut distances: Vec<f64> = samples.iter().map(|s| s.distance_m).collect();
    distances.sort_by(f64::total_cmp);
    distances.dedup_by(|a, b| (*a - *b).abs() < 1e-3);
    if distances.len() < 2 {
        bail!(
            "the fit needs images at two distances or more (it has {}): the scale and the shift of a relative depth map are both unknown",
            distances.len()
        );
    }
    if let Some(s) = samples.iter().find(|s| !s.raw.is_finite()) {
        bail!("{}: the map holds no finite value in the box (--roi)", s.name);
    }
    let n = samples.len() as f64;
    let xs: Vec<f64> = samples.iter().map(|s| 1.0 / s.distance_m).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / n, samples.iter().map(|s| s.raw).sum::<f64>() / n);
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let sxy: f64 = xs.iter().zip(samples).map(|(x, s)| (x - mx) * (s.raw - my)).sum();
    let a = sxy / sxx;
    let b = my - a * mx;
    if a.is_nan() || a <= 0.0 {
        bail!(
            "the map does not grow as the obstacle comes nearer (raw = {a:.1} / z + {b:.1}): the model's output is not inverse depth (larger is nearer), or the box (--roi) misses the obstacle"
        );
    }
    let rms = (xs.iter().zip(samples).map(|(x, s)| (a * x + b - s.raw).powi(2)).sum::<f64>() / n).sqrt();
    Ok(Fit { a, b, wanted_m, threshold: a / wanted_m + b, rms })
}

/// What the command prints: each sample, the fit, and the config lines.
pub fn report(samples: &[Sample], f: &Fit, model: &str) -> String {
    let mut out = String::new();
    for s in samples {
        let _ = writeln!(
            out,
            "{:<32} obstacle at {:5.2} m: median raw {:9.2} (fit {:9.2})",
            s.name,
            s.distance_m,
            s.raw,
            f.a / s.distance_m + f.b
        );
    }
    let _ = writeln!(
        out,
        "fit: raw = {:.1} / z {:+.1} over {} images, RMS {:.1} raw units ({:.1} % of the threshold)",
        f.a,
        f.b,
        samples.len(),
        f.rms,
        100.0 * f.rms / f.threshold.abs().max(1e-9)
    );
    let _ = writeln!(out, "# {model}: an obstacle nearer than {:.2} m is marked", f.wanted_m);
    let _ = writeln!(out, "[avoidance.mask.threshold]\nraw = {:.1}", f.threshold);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(a: f64, b: f64, at: &[f64]) -> Vec<Sample> {
        at.iter().map(|&z| Sample { name: format!("{z} m"), distance_m: z, raw: a / z + b }).collect()
    }

    #[test]
    fn an_exact_inverse_depth_map_gives_its_own_threshold() {
        let f = fit(&samples(1350.0, 0.0, &[0.8, 1.0, 2.0, 3.0]), 1.5).unwrap();
        assert!((f.threshold - 900.0).abs() < 1e-6, "{f:?}");
        assert!(f.rms < 1e-6);
        let f = fit(&samples(2.0, 0.3, &[1.0, 4.0]), 2.0).unwrap();
        assert!((f.threshold - 1.3).abs() < 1e-9, "{f:?}");
        let text = report(&samples(2.0, 0.3, &[1.0, 4.0]), &f, "m.onnx");
        assert!(text.ends_with("[avoidance.mask.threshold]\nraw = 1.3\n"), "{text}");
    }

    #[test]
    fn what_cannot_be_fitted_says_why() {
        let e = fit(&samples(1.0, 0.0, &[1.5, 1.5]), 1.5).unwrap_err().to_string();
        assert!(e.contains("two distances or more"), "{e}");
        let e = fit(&samples(-5.0, 100.0, &[1.0, 2.0, 3.0]), 1.5).unwrap_err().to_string();
        assert!(e.contains("not inverse depth"), "{e}");
        assert!(fit(&samples(1.0, 0.0, &[1.0, 2.0]), 0.0).is_err());
    }

    #[test]
    fn roi_median_reads_the_box_and_rois_parse() {
        let map = DepthMap { width: 4, height: 2, data: vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0] };
        assert_eq!(roi_median(&map, Roi { x: 0.5, y: 0.0, w: 0.5, h: 1.0 }), 6.0);
        assert_eq!("0.1,0.2,0.3,0.4".parse::<Roi>(), Ok(Roi { x: 0.1, y: 0.2, w: 0.3, h: 0.4 }));
        assert!("0.8,0,0.3,1".parse::<Roi>().unwrap_err().contains("inside the image"));
        assert!("1,2".parse::<Roi>().unwrap_err().contains("four numbers"));
    }
}
