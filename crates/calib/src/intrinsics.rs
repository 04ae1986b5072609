//! Intrinsics from views of an AprilTag grid: detection, OpenCV's calibration
//! (pinhole + radial-tangential), outlier views rejected, and a report.

use std::path::Path;

use anyhow::{Context, Result, bail};
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;

use crate::layout::{self, Choice, Detections};
use common::camera::{CameraIntrinsics, Distortion};
use vision::board::{Board, Layout};
use vision::camera::list_images;
use vision::capture::read_image;
use vision::detect::{DetectorConfig, TagDetector};

/// One usable view: board points and where they were seen.
#[derive(Debug, Clone)]
pub struct View {
    pub name: String,
    pub object: Vec<[f64; 3]>,
    pub image: Vec<[f64; 2]>,
}

/// What a calibration found.
#[derive(Debug, Clone)]
pub struct Calibration {
    pub camera: CameraIntrinsics,
    /// sqrt(mean squared reprojection residual) over every kept corner, pixels.
    pub rms_px: f64,
    /// (view name, RMS px, kept).
    pub per_view: Vec<(String, f64, bool)>,
    /// Share of an 8x6 grid over the image that holds at least one corner.
    pub coverage: f64,
    /// Standard deviations of fx, fy, cx, cy, k1, k2, p1, p2, k3.
    pub std_dev: [f64; 9],
    /// Every kept corner's residual (du, dv), pixels, and its position.
    pub residuals: Vec<Residual>,
    pub image_size: (u32, u32),
}

/// What [`collect_views`] found: the usable views, the image size and the board's layout.
#[derive(Debug, Clone)]
pub struct Collected {
    pub views: Vec<View>,
    pub size: (u32, u32),
    pub layout: Choice,
    /// Tags left out because the image edge cut them.
    pub cut_tags: usize,
}

/// Detects the board in every image of `dir`, finds how the board was printed (or takes
/// `layout` from the board file, see [`crate::layout`]) and pairs each corner seen with
/// its board point. `progress(done, total)` is called per image; unreadable images are
/// reported in `warnings` and skipped.
pub fn collect_views(
    dir: &Path,
    board: &Board,
    layout: Option<Layout>,
    progress: &mut dyn FnMut(usize, usize),
    warnings: &mut Vec<String>,
) -> Result<Collected> {
    let files = list_images(dir)?;
    if files.is_empty() {
        bail!("{}: no images (png, jpg, bmp, pgm, ppm, tif): capture some with `calib capture`", dir.display());
    }
    let mut det = TagDetector::new(DetectorConfig { min_decision_margin: 30.0, ..DetectorConfig::full_resolution() })?;
    let mut size: Option<(u32, u32)> = None;
    let mut seen = Vec::new();
    let mut foreign_ids = std::collections::BTreeSet::new();
    let mut cut_tags = 0;
    for (i, f) in files.iter().enumerate() {
        progress(i + 1, files.len());
        let img = match read_image(f) {
            Ok(img) => img,
            Err(e) => {
                warnings.push(format!("{e:#}"));
                continue;
            }
        };
        let s = (img.width as u32, img.height as u32);
        match size {
            None => size = Some(s),
            Some(first) if first != s => {
                warnings.push(format!(
                    "{}: {}x{} differs from the first image's {}x{}; skipped",
                    f.display(),
                    s.0,
                    s.1,
                    first.0,
                    first.1
                ));
                continue;
            }
            _ => {}
        }
        let gray: Vec<u8> = common::camera::rgb_to_luma(&img.rgb);
        let mut view = Detections { name: f.display().to_string(), tags: vec![] };
        for d in det.detect(&gray, img.width, img.height, &[]) {
            if !inside(&d.corners_px, img.width, img.height) {
                // A tag the image edge cuts is found with the edge for its corner.
                cut_tags += 1;
            } else if board.ids().contains(&d.id) {
                view.tags.push((d.id, d.corners_px));
            } else {
                foreign_ids.insert(d.id);
            }
        }
        // Four tags per view, or every tag of a smaller board (a single tag gives 4 points).
        if view.tags.len() >= 4.min((board.rows * board.cols) as usize) {
            seen.push(view);
        } else if !view.tags.is_empty() {
            warnings.push(format!(
                "{}: only {} board tags seen; skipped (4 or more are needed)",
                f.display(),
                view.tags.len()
            ));
        }
    }
    if seen.is_empty() && !foreign_ids.is_empty() {
        let ids = board.ids();
        bail!(
            "the board file does not match the images: it has ids {}..={}, the images show {:?}; check rows, cols and first_id",
            ids.start,
            ids.end - 1,
            foreign_ids
        );
    }
    if !foreign_ids.is_empty() {
        warnings.push(format!(
            "tags not on the board were ignored: ids {foreign_ids:?} (is the board file's rows/cols right?)"
        ));
    }
    let size = size.unwrap_or((0, 0));
    let diagonal = f64::from(size.0).hypot(f64::from(size.1));
    let layout = layout::choose(board, &seen, layout, diagonal, warnings)?;
    let views = seen
        .iter()
        .map(|d| {
            let mut view = View { name: d.name.clone(), object: vec![], image: vec![] };
            for (id, corners) in &d.tags {
                if let Some(obj) = board.tag_corners_in(*id, layout.layout) {
                    for k in 0..4 {
                        view.object.push([obj[k].x, obj[k].y, obj[k].z]);
                        view.image.push(corners[k]);
                    }
                }
            }
            view
        })
        .collect();
    Ok(Collected { views, size, layout, cut_tags })
}

/// Whether every corner lies at least [`EDGE_MARGIN_PX`] inside the image: the detector
/// also finds tags the image edge cuts, with a corner on the edge pixels away from the
/// true one, and one such corner spoils a view.
fn inside(corners: &[[f64; 2]; 4], width: usize, height: usize) -> bool {
    let m = EDGE_MARGIN_PX;
    corners.iter().all(|c| c[0] >= m && c[1] >= m && c[0] <= width as f64 - 1.0 - m && c[1] <= height as f64 - 1.0 - m)
}

const EDGE_MARGIN_PX: f64 = 2.0;

fn to_cv(views: &[View]) -> (Vector<Vector<Point3f>>, Vector<Vector<Point2f>>) {
    let obj = views
        .iter()
        .map(|v| v.object.iter().map(|p| Point3f::new(p[0] as f32, p[1] as f32, p[2] as f32)).collect())
        .collect();
    let img = views.iter().map(|v| v.image.iter().map(|p| Point2f::new(p[0] as f32, p[1] as f32)).collect()).collect();
    (obj, img)
}

struct Solved {
    camera: CameraIntrinsics,
    rvecs: Vector<Mat>,
    tvecs: Vector<Mat>,
    std_dev: [f64; 9],
}

fn solve(views: &[View], size: (u32, u32)) -> Result<Solved> {
    let (obj, img) = to_cv(views);
    let mut k = Mat::default();
    let mut d = Mat::default();
    let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let (mut sdi, mut sde, mut pve) = (Mat::default(), Mat::default(), Mat::default());
    let criteria = TermCriteria::new(TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32, 100, 1e-12)?;
    opencv::calib3d::calibrate_camera_extended(
        &obj,
        &img,
        Size::new(size.0 as i32, size.1 as i32),
        &mut k,
        &mut d,
        &mut rvecs,
        &mut tvecs,
        &mut sdi,
        &mut sde,
        &mut pve,
        0,
        criteria,
    )
    .context("OpenCV calibrateCamera failed (too few or degenerate views?)")?;
    let kv = |r: i32, c: i32| -> Result<f64> { Ok(*k.at_2d::<f64>(r, c)?) };
    let dv: Vec<f64> = (0..d.total() as i32).map(|i| d.at::<f64>(i).copied()).collect::<Result<_, _>>()?;
    let mut std_dev = [0.0; 9];
    for (i, s) in std_dev.iter_mut().enumerate() {
        if (i as i32) < sdi.rows() {
            *s = *sdi.at::<f64>(i as i32)?;
        }
    }
    let camera = CameraIntrinsics {
        width: size.0,
        height: size.1,
        fx: kv(0, 0)?,
        fy: kv(1, 1)?,
        cx: kv(0, 2)?,
        cy: kv(1, 2)?,
        distortion: Distortion::from_slice(&dv[..5.min(dv.len())]).unwrap_or_default(),
    };
    Ok(Solved { camera, rvecs, tvecs, std_dev })
}

/// A corner's residual (du, dv) and where it was seen, pixels.
pub type Residual = ([f64; 2], [f64; 2]);

/// Residuals of each view under the solved camera, with our own camera model.
fn residuals(views: &[View], s: &Solved) -> Result<Vec<Vec<Residual>>> {
    let mut out = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let mut r = Mat::default();
        opencv::calib3d::rodrigues_def(&s.rvecs.get(i)?, &mut r)?;
        let t = s.tvecs.get(i)?;
        let rm = nalgebra::Matrix3::from_fn(|a, b| r.at_2d::<f64>(a as i32, b as i32).copied().unwrap_or(0.0));
        let tv = nalgebra::Vector3::new(*t.at::<f64>(0)?, *t.at::<f64>(1)?, *t.at::<f64>(2)?);
        let mut res = Vec::new();
        for (o, p) in v.object.iter().zip(&v.image) {
            let pc = rm * nalgebra::Vector3::new(o[0], o[1], o[2]) + tv;
            let (u, w) = s.camera.project(&pc).unwrap_or((f64::NAN, f64::NAN));
            res.push(([p[0] - u, p[1] - w], *p));
        }
        out.push(res);
    }
    Ok(out)
}

fn rms(r: &[Residual]) -> f64 {
    (r.iter().map(|(d, _)| d[0] * d[0] + d[1] * d[1]).sum::<f64>() / r.len().max(1) as f64).sqrt()
}

/// Calibrates: solve, drop views with an RMS over 3x the median (and over 1 px), solve
/// again, and check the board geometry against the residuals.
pub fn calibrate(views: &[View], size: (u32, u32), min_views: usize) -> Result<Calibration> {
    if views.len() < min_views {
        bail!(
            "only {} usable views; at least {min_views} are needed: capture the board at more distances and angles",
            views.len()
        );
    }
    if views.len() < 8 {
        eprintln!(
            "calib: warning: {} views is few; 20 or more spread over the image give stable intrinsics",
            views.len()
        );
    }
    let first = solve(views, size)?;
    let res = residuals(views, &first)?;
    let per: Vec<f64> = res.iter().map(|r| rms(r)).collect();
    let mut sorted = per.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let keep: Vec<bool> = per.iter().map(|e| !(*e > 3.0 * median && *e > 1.0)).collect();
    let kept: Vec<View> = views.iter().zip(&keep).filter(|(_, k)| **k).map(|(v, _)| v.clone()).collect();
    let solved = if kept.len() < views.len() && kept.len() >= min_views { solve(&kept, size)? } else { first };
    let used: Vec<View> = if kept.len() >= min_views { kept } else { views.to_vec() };
    let res = residuals(&used, &solved)?;
    let all: Vec<Residual> = res.iter().flatten().copied().collect();
    let total_rms = rms(&all);
    if total_rms.is_nan() || total_rms > 2.0 {
        bail!(
            "reprojection RMS {total_rms:.2} px: the board geometry does not match the images; check tag_size_m, spacing, rows and cols in the board file"
        );
    }
    let mut per_view = Vec::new();
    let mut used_iter = res.iter();
    for (v, k) in views.iter().zip(&keep) {
        let e = if *k || used.len() == views.len() {
            used_iter.next().map_or(f64::NAN, |r| rms(r))
        } else {
            per[per_view.len()]
        };
        per_view.push((v.name.clone(), e, *k || used.len() == views.len()));
    }
    let (gx, gy) = (8usize, 6usize);
    let mut cells = vec![false; gx * gy];
    for (_, p) in &all {
        let i = ((p[0] / size.0 as f64) * gx as f64).floor().clamp(0.0, (gx - 1) as f64) as usize;
        let j = ((p[1] / size.1 as f64) * gy as f64).floor().clamp(0.0, (gy - 1) as f64) as usize;
        cells[j * gx + i] = true;
    }
    let coverage = cells.iter().filter(|c| **c).count() as f64 / cells.len() as f64;
    Ok(Calibration {
        camera: solved.camera,
        rms_px: total_rms,
        per_view,
        coverage,
        std_dev: solved.std_dev,
        residuals: all,
        image_size: size,
    })
}

/// The PNG report: coverage map (left), per-view RMS bars (middle), residual scatter (right).
pub fn write_report(c: &Calibration, path: &Path) -> Result<()> {
    let (pw, ph) = (960usize, 320usize);
    let mut img = vision::image::RgbImage { width: pw, height: ph, data: vec![255; pw * ph * 3] };
    let mut put = |x: i64, y: i64, rgb: [u8; 3]| {
        if x >= 0 && y >= 0 && (x as usize) < pw && (y as usize) < ph {
            let i = (y as usize * pw + x as usize) * 3;
            img.data[i..i + 3].copy_from_slice(&rgb);
        }
    };
    // Panel frames.
    for p in 0..3 {
        let x0 = p as i64 * 320 + 10;
        for x in x0..x0 + 300 {
            put(x, 10, [0, 0, 0]);
            put(x, 309, [0, 0, 0]);
        }
        for y in 10..310 {
            put(x0, y, [0, 0, 0]);
            put(x0 + 299, y, [0, 0, 0]);
        }
    }
    // Coverage: every corner as a dot, scaled into the panel.
    let (w, h) = (c.image_size.0 as f64, c.image_size.1 as f64);
    let s = (298.0 / w).min(298.0 / h);
    for (_, p) in &c.residuals {
        put(11 + (p[0] * s) as i64, 11 + (p[1] * s) as i64, [30, 90, 200]);
    }
    // Per-view RMS bars (scale: 1 px = full height), red when the view was dropped.
    let n = c.per_view.len().max(1);
    let bw = (296 / n).max(1) as i64;
    for (i, (_, e, kept)) in c.per_view.iter().enumerate() {
        let hgt = ((e.min(1.0)) * 296.0) as i64;
        for x in 0..bw.max(1) - if bw > 2 { 1 } else { 0 } {
            for y in 0..hgt {
                put(332 + i as i64 * bw + x, 308 - y, if *kept { [60, 160, 60] } else { [200, 40, 40] });
            }
        }
    }
    // Residual scatter: ±1 px across the panel.
    for (d, _) in &c.residuals {
        put(650 + 150 + (d[0] * 148.0) as i64, 160 + (d[1] * 148.0) as i64, [120, 40, 160]);
    }
    for k in -148..=148 {
        put(800 + k, 160, [180, 180, 180]);
        put(800, 160 + k, [180, 180, 180]);
    }
    Ok(img.write_png(path)?)
}

/// A fisheye (equidistant) calibration: K and k1..k4 of OpenCV's `cv::fisheye` model.
#[derive(Debug, Clone, PartialEq)]
pub struct FisheyeCalibration {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k: [f64; 4],
    /// RMS reprojection error as OpenCV reports it, pixels.
    pub rms_px: f64,
    pub image_size: (u32, u32),
}

/// Calibrates with OpenCV's fisheye model. `cv::fisheye::calibrate`'s own initialisation
/// fails on many planar-target data sets (OpenCV issue 23962, "fabs(norm_u1) > 0"), so it
/// starts from the pinhole solution's K instead (CALIB_USE_INTRINSIC_GUESS).
pub fn calibrate_fisheye(views: &[View], size: (u32, u32), min_views: usize) -> Result<FisheyeCalibration> {
    let guess = calibrate(views, size, min_views)?.camera;
    let to_mat3 = |v: &View| -> opencv::Result<Mat> {
        let pts: Vector<opencv::core::Point3d> =
            v.object.iter().map(|p| opencv::core::Point3d::new(p[0], p[1], p[2])).collect();
        Mat::from_exact_iter(pts.into_iter())?.reshape(3, 1)?.try_clone()
    };
    let to_mat2 = |v: &View| -> opencv::Result<Mat> {
        let pts: Vector<opencv::core::Point2d> =
            v.image.iter().map(|p| opencv::core::Point2d::new(p[0], p[1])).collect();
        Mat::from_exact_iter(pts.into_iter())?.reshape(2, 1)?.try_clone()
    };
    let obj: Vector<Mat> = views.iter().map(to_mat3).collect::<opencv::Result<_>>()?;
    let img: Vector<Mat> = views.iter().map(to_mat2).collect::<opencv::Result<_>>()?;
    let mut k = Mat::from_slice_2d(&[[guess.fx, 0.0, guess.cx], [0.0, guess.fy, guess.cy], [0.0, 0.0, 1.0]])?;
    let mut d = Mat::from_slice(&[0.0f64; 4])?.try_clone()?;
    let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let criteria = TermCriteria::new(TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32, 100, 1e-10)?;
    let flags = opencv::calib3d::Fisheye_CALIB_USE_INTRINSIC_GUESS
        | opencv::calib3d::Fisheye_CALIB_RECOMPUTE_EXTRINSIC
        | opencv::calib3d::Fisheye_CALIB_FIX_SKEW;
    let rms = opencv::calib3d::calibrate(
        &obj,
        &img,
        Size::new(size.0 as i32, size.1 as i32),
        &mut k,
        &mut d,
        &mut rvecs,
        &mut tvecs,
        flags,
        criteria,
    )
    .context("OpenCV fisheye::calibrate failed (try more views, or the pinhole model)")?;
    let kv = |r: i32, c: i32| -> Result<f64> { Ok(*k.at_2d::<f64>(r, c)?) };
    let mut coeffs = [0.0; 4];
    for (i, c) in coeffs.iter_mut().enumerate() {
        *c = *d.at::<f64>(i as i32)?;
    }
    Ok(FisheyeCalibration {
        fx: kv(0, 0)?,
        fy: kv(1, 1)?,
        cx: kv(0, 2)?,
        cy: kv(1, 2)?,
        k: coeffs,
        rms_px: rms,
        image_size: size,
    })
}

impl FisheyeCalibration {
    /// OpenCV FileStorage YAML with `distortion_model: fisheye` (k1..k4).
    pub fn to_opencv_yaml(&self) -> String {
        format!(
            "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\ndistortion_model: fisheye\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {:?}, 0., {:?}, 0., {:?}, {:?}, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 4\n   dt: d\n   data: [ {:?}, {:?}, {:?}, {:?} ]\n",
            self.image_size.0,
            self.image_size.1,
            self.fx,
            self.cx,
            self.fy,
            self.cy,
            self.k[0],
            self.k[1],
            self.k[2],
            self.k[3]
        )
    }
}
