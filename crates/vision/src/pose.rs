//! Tag pose from its detected corners (feature `opencv`).

use opencv::core::{Mat, Point2f, Point3f, Vector};
use opencv::prelude::*;
use serde::Serialize;

use common::camera::CameraIntrinsics;

use crate::detect::Detection;
use crate::error::{Error, Result};

/// Tag pose in the camera frame: the tag frame is x right, y down, z into the tag.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TagPose {
    pub translation_m: [f64; 3],
    pub rotation: [[f64; 3]; 3],
    pub distance_m: f64,
}

/// Tag pose from its corners with OpenCV's IPPE_SQUARE solver, with lens distortion.
pub fn tag_pose(d: &Detection, cam: &CameraIntrinsics, tag_size_m: f64) -> Result<TagPose> {
    let cv = Error::opencv;
    let h = (tag_size_m / 2.0) as f32;
    // IPPE_SQUARE's object order with y down matches the detector's BL, BR, TR, TL.
    let object: Vector<Point3f> = Vector::from_iter([
        Point3f::new(-h, h, 0.0),
        Point3f::new(h, h, 0.0),
        Point3f::new(h, -h, 0.0),
        Point3f::new(-h, -h, 0.0),
    ]);
    let image: Vector<Point2f> = d.corners_px.iter().map(|c| Point2f::new(c[0] as f32, c[1] as f32)).collect();
    let k = Mat::from_slice_2d(&[[cam.fx, 0.0, cam.cx], [0.0, cam.fy, cam.cy], [0.0, 0.0, 1.0]])
        .map_err(cv("camera matrix"))?;
    let coefficients = cam.distortion.to_array();
    let dist = Mat::from_slice(&coefficients).map_err(cv("distortion"))?;
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    let ok = opencv::calib3d::solve_pnp(
        &object,
        &image,
        &k,
        &dist,
        &mut rvec,
        &mut tvec,
        false,
        opencv::calib3d::SOLVEPNP_IPPE_SQUARE,
    )
    .map_err(cv("solvePnP"))?;
    if !ok {
        return Err(Error::Detector(format!("pose estimation failed for tag {}", d.id)));
    }
    let mut r = Mat::default();
    opencv::calib3d::rodrigues_def(&rvec, &mut r).map_err(cv("Rodrigues"))?;
    let at = |i: i32| tvec.at::<f64>(i).copied().map_err(cv("reading the translation"));
    let t = [at(0)?, at(1)?, at(2)?];
    let mut rot = [[0.0; 3]; 3];
    for (i, row) in rot.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = *r.at_2d::<f64>(i as i32, j as i32).map_err(cv("reading the rotation"))?;
        }
    }
    Ok(TagPose { translation_m: t, rotation: rot, distance_m: (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt() })
}
