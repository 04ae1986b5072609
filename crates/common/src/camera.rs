//! Pinhole camera with OpenCV's radial-tangential ("plumb bob") distortion.
//!
//! # Conventions
//! - Camera optical frame (OpenCV): x right, y down, z forward.
//! - Pixel coordinates (u, v), origin at the centre of the top-left pixel.
//! - Normalized image coordinates (x, y) = (X/Z, Y/Z) of an undistorted ray.
//! - Distortion coefficients in OpenCV order `[k1, k2, p1, p2, k3]`.
//!
//! Intrinsics are read from and written to the two YAML dialects robotics tools use:
//! OpenCV `cv::FileStorage` YAML (`%YAML:1.0`, `!!opencv-matrix`) and ROS `camera_info`
//! YAML. Both name the same fields (`image_width`, `camera_matrix`, `distortion_coefficients`),
//! so one reader accepts either.

use nalgebra::Vector3;
use yaml_rust2::{Yaml, YamlLoader};

/// Luma (BT.601) of an RGB8 image, as a camera driver's grey conversion gives it: what the
/// AprilTag detector is fed everywhere in the project.
pub fn rgb_to_luma(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3).map(|p| luma(p[0], p[1], p[2])).collect()
}

/// Luma (BT.601, rounded) of one RGB pixel.
#[inline]
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((u32::from(r) * 299 + u32::from(g) * 587 + u32::from(b) * 114 + 500) / 1000) as u8
}

/// Errors from reading or checking intrinsics. `Display` names the field and the fix.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("not valid YAML: {0}")]
    Yaml(String),
    #[error(
        "missing field `{field}`: a camera file needs image_width, image_height, camera_matrix and distortion_coefficients"
    )]
    MissingField { field: &'static str },
    #[error("field `{field}`: {reason}")]
    BadField { field: &'static str, reason: String },
}

/// Radial-tangential distortion, OpenCV order and meaning.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// No distortion.
    pub const NONE: Distortion = Distortion { k1: 0.0, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 };

    /// Coefficients in OpenCV order `[k1, k2, p1, p2, k3]`.
    pub fn to_array(self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// From OpenCV order; 4 coefficients (k3 = 0) are accepted too.
    pub fn from_slice(d: &[f64]) -> Option<Distortion> {
        match d.len() {
            4 | 5 => Some(Distortion { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d.get(4).copied().unwrap_or(0.0) }),
            _ => None,
        }
    }

    /// Applies the distortion to an undistorted normalized point.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Inverts [`Distortion::distort`] by fixed-point iteration (as OpenCV's
    /// `undistortPoints` does), stopping when a step moves less than 1e-12.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..100 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            let (nx, ny) = ((xd - dx) / radial, (yd - dy) / radial);
            let step = (nx - x).abs() + (ny - y).abs();
            (x, y) = (nx, ny);
            if step < 1e-12 {
                break;
            }
        }
        (x, y)
    }
}

/// Intrinsics of one camera: image size, focal lengths and principal point in pixels,
/// distortion. Skew is zero, as OpenCV's calibration assumes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraIntrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub distortion: Distortion,
}

impl CameraIntrinsics {
    /// A RealSense D435i-like colour camera at 640x480 (55 deg horizontal field of view:
    /// the colour stream's published 69 deg is for its 16:9 modes) with mild barrel
    /// distortion: the simulator's default.
    pub fn d435i_640x480() -> CameraIntrinsics {
        CameraIntrinsics {
            width: 640,
            height: 480,
            fx: 615.0,
            fy: 615.0,
            cx: 320.0,
            cy: 240.0,
            distortion: Distortion { k1: 0.08, k2: -0.16, p1: 0.0005, p2: -0.0004, k3: 0.05 },
        }
    }

    /// The horizontal field of view of the pinhole model, rad: 2 atan(width / 2 fx).
    pub fn hfov_rad(&self) -> f64 {
        2.0 * (f64::from(self.width) / (2.0 * self.fx)).atan()
    }

    /// Checks what a calibration file can get wrong.
    pub fn validate(&self) -> Result<(), CameraError> {
        let bad = |field, reason: &str| Err(CameraError::BadField { field, reason: reason.into() });
        if self.width == 0 || self.height == 0 {
            return bad("image_width", "image size must be positive");
        }
        if !(self.fx.is_finite() && self.fy.is_finite() && self.fx > 0.0 && self.fy > 0.0) {
            return bad("camera_matrix", "fx and fy (entries 0 and 4) must be positive pixels");
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return bad("camera_matrix", "cx and cy (entries 2 and 5) must be finite");
        }
        if self.distortion.to_array().iter().any(|c| !c.is_finite()) {
            return bad("distortion_coefficients", "coefficients must be finite numbers");
        }
        Ok(())
    }

    /// The same camera's image resized to `width` x `height` (what a network that takes a
    /// resized frame sees): pixel centres map as image resizing maps them, `(u + 0.5) * s - 0.5`
    /// per axis, and the lens is unchanged (distortion acts on normalized coordinates).
    pub fn resized(&self, width: u32, height: u32) -> CameraIntrinsics {
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        CameraIntrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            distortion: self.distortion,
        }
    }

    /// Row-major 3x3 camera matrix K.
    pub fn k_matrix(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// Projects a point in the camera frame to distorted pixels; `None` behind the camera.
    pub fn project(&self, p_cam: &Vector3<f64>) -> Option<(f64, f64)> {
        if p_cam.z <= 1e-9 {
            return None;
        }
        Some(self.normalized_to_pixel(p_cam.x / p_cam.z, p_cam.y / p_cam.z))
    }

    /// Undistorted normalized coordinates to distorted pixels.
    pub fn normalized_to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        let (xd, yd) = self.distortion.distort(x, y);
        (self.fx * xd + self.cx, self.fy * yd + self.cy)
    }

    /// Distorted pixels to undistorted normalized coordinates (K⁻¹ then undistortion).
    pub fn pixel_to_normalized(&self, u: f64, v: f64) -> (f64, f64) {
        let xd = (u - self.cx) / self.fx;
        let yd = (v - self.cy) / self.fy;
        self.distortion.undistort(xd, yd)
    }

    /// Reads OpenCV FileStorage YAML or ROS camera_info YAML.
    pub fn from_yaml_str(text: &str) -> Result<CameraIntrinsics, CameraError> {
        // OpenCV writes "%YAML:1.0", which YAML 1.2 parsers reject as a directive.
        let cleaned: String =
            text.lines().filter(|l| !l.trim_start().starts_with("%YAML")).collect::<Vec<_>>().join("\n");
        let docs = YamlLoader::load_from_str(&cleaned).map_err(|e| CameraError::Yaml(e.to_string()))?;
        let doc = docs.first().ok_or(CameraError::MissingField { field: "image_width" })?;

        let width = read_size(doc, "image_width")?;
        let height = read_size(doc, "image_height")?;
        let k = read_matrix(doc, &["camera_matrix", "K", "cameraMatrix"], "camera_matrix")?;
        if k.len() != 9 {
            return Err(CameraError::BadField {
                field: "camera_matrix",
                reason: format!("needs 9 numbers (3x3), found {}", k.len()),
            });
        }
        if let Some(model) = doc["distortion_model"].as_str()
            && model != "plumb_bob"
            && model != "rational_polynomial"
        {
            return Err(CameraError::BadField {
                field: "distortion_model",
                reason: format!("`{model}` is not supported; use plumb_bob (k1 k2 p1 p2 k3)"),
            });
        }
        let d = read_matrix(doc, &["distortion_coefficients", "D", "distCoeffs"], "distortion_coefficients")?;
        // rational_polynomial has 8 coefficients; only its first five are plumb_bob's.
        let d5: Vec<f64> = if d.len() > 5 && d[5..].iter().all(|c| *c == 0.0) { d[..5].to_vec() } else { d };
        let distortion = Distortion::from_slice(&d5).ok_or_else(|| CameraError::BadField {
            field: "distortion_coefficients",
            reason: format!("needs 4 or 5 numbers (k1 k2 p1 p2 [k3]), found {}", d5.len()),
        })?;
        let cam = CameraIntrinsics { width, height, fx: k[0], fy: k[4], cx: k[2], cy: k[5], distortion };
        cam.validate()?;
        Ok(cam)
    }

    /// OpenCV FileStorage YAML, as `cv::FileStorage` writes and reads it.
    pub fn to_opencv_yaml(&self) -> String {
        format!(
            "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {} ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ {} ]\n",
            self.width,
            self.height,
            join_floats(&self.k_matrix()),
            join_floats(&self.distortion.to_array()),
        )
    }

    /// ROS `camera_info` YAML (as camera_calibration_parsers writes it).
    pub fn to_ros_yaml(&self, camera_name: &str) -> String {
        let p = [self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0];
        format!(
            "image_width: {}\nimage_height: {}\ncamera_name: {}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            self.width,
            self.height,
            camera_name,
            join_floats(&self.k_matrix()),
            join_floats(&self.distortion.to_array()),
            join_floats(&p),
        )
    }
}

fn join_floats(v: &[f64]) -> String {
    // `{:?}` prints the shortest string that round-trips, always with a decimal point.
    v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", ")
}

fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Integer(i) => Some(*i as f64),
        Yaml::Real(s) | Yaml::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    }
}

fn read_size(doc: &Yaml, field: &'static str) -> Result<u32, CameraError> {
    let y = &doc[field];
    if y.is_badvalue() {
        return Err(CameraError::MissingField { field });
    }
    match number(y) {
        Some(v) if v >= 1.0 && v.fract() == 0.0 && v <= 65535.0 => Ok(v as u32),
        _ => Err(CameraError::BadField { field, reason: "must be a positive whole number of pixels".into() }),
    }
}

fn read_matrix(doc: &Yaml, names: &[&str], field: &'static str) -> Result<Vec<f64>, CameraError> {
    let node = names.iter().map(|n| &doc[*n]).find(|y| !y.is_badvalue()).ok_or(CameraError::MissingField { field })?;
    let data = match node {
        Yaml::Array(_) => node,
        _ => &node["data"],
    };
    let items = data
        .as_vec()
        .ok_or_else(|| CameraError::BadField { field, reason: "expected a `data: [...]` list of numbers".into() })?;
    items
        .iter()
        .enumerate()
        .map(|(i, y)| {
            number(y).ok_or_else(|| CameraError::BadField { field, reason: format!("entry {i} is not a number") })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pixel of the resized image sees the ray the original sees where resizing samples.
    #[test]
    fn resized_pixels_see_the_rays_resizing_samples() {
        let k = CameraIntrinsics::d435i_640x480();
        let small = k.resized(256, 256);
        for (u, v) in [(0.0, 0.0), (17.0, 203.0), (255.0, 255.0), (128.3, 40.9)] {
            let (su, sv) = ((u + 0.5) * 640.0 / 256.0 - 0.5, (v + 0.5) * 480.0 / 256.0 - 0.5);
            let (a, b) = (small.pixel_to_normalized(u, v), k.pixel_to_normalized(su, sv));
            assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12, "({u}, {v}): {a:?} vs {b:?}");
        }
        assert_eq!(k.resized(640, 480), k);
    }

    /// The field of view is the pinhole's: the edge columns' rays are half of it off the
    /// axis (the simulated camera's is 55°, not the colour stream's 16:9 figure of 69°).
    #[test]
    fn the_field_of_view_is_the_edge_columns_rays() {
        let k = CameraIntrinsics { distortion: Distortion::default(), ..CameraIntrinsics::d435i_640x480() };
        let (x, _) = k.pixel_to_normalized(0.0, k.cy);
        assert!((k.hfov_rad() / 2.0 - x.abs().atan()).abs() < 1e-9);
        assert!((k.hfov_rad().to_degrees() - 54.98).abs() < 0.01, "{}", k.hfov_rad().to_degrees());
    }

    #[test]
    fn undistort_inverts_distort_across_the_image() {
        let cam = CameraIntrinsics::d435i_640x480();
        for i in 0..=20 {
            for j in 0..=20 {
                let u = i as f64 * 32.0;
                let v = j as f64 * 24.0;
                let (x, y) = cam.pixel_to_normalized(u, v);
                let (u2, v2) = cam.normalized_to_pixel(x, y);
                assert!((u - u2).abs() < 1e-6 && (v - v2).abs() < 1e-6, "({u},{v}) -> ({u2},{v2})");
            }
        }
    }

    #[test]
    fn project_centre_and_behind() {
        let cam = CameraIntrinsics::d435i_640x480();
        let (u, v) = cam.project(&Vector3::new(0.0, 0.0, 2.0)).expect("in front");
        assert_eq!((u, v), (320.0, 240.0));
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn opencv_yaml_round_trip() {
        let cam = CameraIntrinsics::d435i_640x480();
        let back = CameraIntrinsics::from_yaml_str(&cam.to_opencv_yaml()).expect("parse");
        assert_eq!(cam, back);
    }

    #[test]
    fn ros_yaml_round_trip() {
        let cam = CameraIntrinsics::d435i_640x480();
        let back = CameraIntrinsics::from_yaml_str(&cam.to_ros_yaml("d435i")).expect("parse");
        assert_eq!(cam, back);
    }

    #[test]
    fn reads_what_opencv_writes() {
        // Verbatim layout of cv::FileStorage output, including "0." literals and line breaks.
        let text = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 6.1234500000000003e+02, 0., 3.2e+02, 0.,\n       6.1e+02, 2.4e+02, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n   data: [ 1.0e-01, -2.0e-01, 0., 0., 0. ]\n";
        let cam = CameraIntrinsics::from_yaml_str(text).expect("parse");
        assert_eq!(cam.fx, 612.345);
        assert_eq!(cam.cy, 240.0);
        assert_eq!(cam.distortion.k2, -0.2);
    }

    #[test]
    fn errors_name_the_field() {
        let e = CameraIntrinsics::from_yaml_str("image_width: 640\nimage_height: 480\n").unwrap_err();
        assert_eq!(e, CameraError::MissingField { field: "camera_matrix" });
        let e = CameraIntrinsics::from_yaml_str(
            "image_width: 640\nimage_height: 480\ncamera_matrix: {data: [1, 0, 2]}\ndistortion_coefficients: {data: [0,0,0,0,0]}\n",
        )
        .unwrap_err();
        assert!(e.to_string().contains("camera_matrix") && e.to_string().contains("9 numbers"), "{e}");
        let e = CameraIntrinsics::from_yaml_str(
            "image_width: 640\nimage_height: 480\ncamera_matrix: {data: [-5, 0, 320, 0, 600, 240, 0, 0, 1]}\ndistortion_coefficients: {data: [0,0,0,0,0]}\n",
        )
        .unwrap_err();
        assert!(e.to_string().contains("fx"), "{e}");
        let e = CameraIntrinsics::from_yaml_str("a: [").unwrap_err();
        assert!(matches!(e, CameraError::Yaml(_)));
    }
}
