//! The IBVS goal from a capture taken with the drone at the wanted pose in front of a tag:
//! z* (the distance of the tag plane along the camera axis, from the tag pose), a* (the
//! tag's area in undistorted normalized coordinates), and the full q*.
//!
//! The capture is assumed level (the virtual level camera is the real one): take it with
//! the drone on a stand, or level.

use std::path::Path;

use anyhow::{Context, Result, bail};

use common::camera::CameraIntrinsics;
use common::ibvs::{DesiredFeatures, features, upright};
use common::moments::Moments;
use vision::capture::read_image;
use vision::detect::{DetectorConfig, TagDetector};
use vision::pose::tag_pose;

/// The goal measured from one capture.
#[derive(Debug, Clone, PartialEq)]
pub struct Desired {
    pub tag_id: u32,
    pub z_star_m: f64,
    pub a_star: f64,
    pub xg_star: f64,
    pub yg_star: f64,
    /// q* = [xn, yn, an, yaw] at the goal.
    pub q_star: [f64; 4],
    pub distance_m: f64,
    /// Quarter turns clockwise of the printed tag against the AprilTag library's image of
    /// it (2 for OpenCV's aruco), found from the capture with the camera held level.
    pub turned_quarters: u8,
}

/// Measures the goal of tag `id` (or the only tag) in `image`.
pub fn measure(image: &Path, cam: &CameraIntrinsics, tag_size_m: f64, id: Option<u32>) -> Result<Desired> {
    if !(tag_size_m > 0.0 && tag_size_m < 10.0) {
        bail!("--tag-size = {tag_size_m} must be the black square's edge in metres");
    }
    let img = read_image(image)?;
    if (img.width as u32, img.height as u32) != (cam.width, cam.height) {
        bail!(
            "{}: {}x{} but the intrinsics are for {}x{}",
            image.display(),
            img.width,
            img.height,
            cam.width,
            cam.height
        );
    }
    let gray: Vec<u8> = common::camera::rgb_to_luma(&img.rgb);
    let mut det = TagDetector::new(DetectorConfig::full_resolution())?;
    let dets = det.detect(&gray, img.width, img.height, &id.into_iter().collect::<Vec<_>>());
    let d = match (dets.len(), id) {
        (0, Some(i)) => bail!("{}: tag {i} not found", image.display()),
        (0, None) => bail!("{}: no tag found", image.display()),
        (1, _) => &dets[0],
        (_, Some(_)) => &dets[0],
        (n, None) => bail!("{}: {n} tags seen; pick one with --id", image.display()),
    };
    let pose = tag_pose(d, cam, tag_size_m).context("tag pose")?;
    // Normal distance of the tag plane: n · t with n the tag's z axis in the camera frame.
    let n = [pose.rotation[0][2], pose.rotation[1][2], pose.rotation[2][2]];
    let t = pose.translation_m;
    let z_star = (n[0] * t[0] + n[1] * t[1] + n[2] * t[2]).abs();
    // In the upright order, as `air` reads gate tags: a tag printed turned (OpenCV's aruco
    // draws tag36h11 turned 180°) gives the same goal as one printed the AprilTag way.
    let (corners, turned_quarters) = upright(&d.corners_px.map(|c| cam.pixel_to_normalized(c[0], c[1])));
    let m = Moments::of_polygon(&corners);
    let (xg, yg) = m.centroid().context("degenerate tag")?;
    let goal = DesiredFeatures { z_star_m: z_star, a_star: m.m00, xg_star: xg, yg_star: yg };
    let s = features(&corners, &goal).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(Desired {
        tag_id: d.id,
        z_star_m: z_star,
        a_star: m.m00,
        xg_star: xg,
        yg_star: yg,
        q_star: [s.q[0], s.q[1], s.q[2], s.q[3]],
        distance_m: pose.distance_m,
        turned_quarters,
    })
}

impl Desired {
    /// A snippet for `[[mission.gates]]`.
    pub fn toml(&self, tag_size_m: f64) -> String {
        let turn = match self.turned_quarters {
            0 => String::new(),
            q => format!(
                "# the tag is printed turned {}° against the AprilTag library's image of it{}; read upright, as air reads it\n",
                90 * u32::from(q),
                if q == 2 { " (as OpenCV's aruco draws tag36h11)" } else { "" }
            ),
        };
        format!(
            "{turn}# tag {} seen {:.3} m away; q* = [xn {:+.5}, yn {:+.5}, an {:.5}, yaw {:+.5}]\ntag_id = {}\ntag_size_m = {}\nz_star_m = {:.4}\na_star = {:.6}\nxg_star = {:.5}\nyg_star = {:.5}\n",
            self.tag_id,
            self.distance_m,
            self.q_star[0],
            self.q_star[1],
            self.q_star[2],
            self.q_star[3],
            self.tag_id,
            tag_size_m,
            self.z_star_m,
            self.a_star,
            self.xg_star,
            self.yg_star
        )
    }
}
