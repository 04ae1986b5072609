//! The renderer fools the real detector: the AprilTag C library finds the rendered tags,
//! and its corners lie within half a pixel of the projected ground truth.

use nalgebra::Vector3;

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use sim::arena::Arena;
use sim::render::{CameraPose, Effects, Renderer};

struct Detected {
    id: usize,
    corners: [[f64; 2]; 4],
}

fn detect(gray: &[u8], w: usize, h: usize) -> Vec<Detected> {
    let mut det =
        apriltag::DetectorBuilder::new().add_family_bits(apriltag::Family::tag_36h11(), 1).build().expect("detector");
    det.set_decimation(1.0);
    det.set_refine_edges(true);
    let mut img = apriltag::Image::zeros_with_stride(w, h, w).expect("image");
    img.as_slice_mut().copy_from_slice(gray);
    // The C library puts pixel centres at +0.5 (its origin is the top-left corner of the
    // top-left pixel); OpenCV, the camera model and this renderer put them at integers.
    det.detect(&img)
        .into_iter()
        .map(|d| Detected { id: d.id(), corners: d.corners().map(|[u, v]| [u - 0.5, v - 0.5]) })
        .collect()
}

/// A camera `distance` m in front of gate 0's tag, `bearing` rad around it, looking at it.
fn pose_facing_tag(arena: &Arena, distance: f64, bearing: f64, yaw_error: f64) -> CameraPose {
    let g = &arena.gates[0];
    let c = g.tag_centre_world();
    let (n, u, _) = g.axes();
    // Stand back along -n, swung by the bearing toward +u.
    let p = c - n * (distance * bearing.cos()) + u * (distance * bearing.sin());
    let to_tag = c - p;
    let yaw = to_tag.y.atan2(to_tag.x) + yaw_error;
    CameraPose::from_body(p, 0.0, 0.0, yaw, &CameraMount::default())
}

#[test]
fn rendered_tags_are_found_with_subpixel_corners() {
    let arena = Arena::paper_default();
    let cam = CameraIntrinsics::d435i_640x480();
    let renderer = Renderer::new(cam.clone(), &arena);
    let truth = arena.gates[0].tag_corners_world();
    let mut errors = Vec::new();
    let mut missed = Vec::new();
    let mut seed = 0;
    let mut signed = (0.0, 0.0);
    for distance in [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0] {
        for bearing_deg in [-45.0f64, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0] {
            seed += 1;
            let pose = pose_facing_tag(&arena, distance, bearing_deg.to_radians(), 0.05);
            let fx = Effects { noise_sigma: 2.0, seed, ..Effects::default() };
            let (rgb, _) = renderer.render(&pose, &fx);
            let dets = detect(&rgb.to_gray(), rgb.width, rgb.height);
            let Some(d) = dets.iter().find(|d| d.id == arena.gates[0].tag.id as usize) else {
                missed.push((distance, bearing_deg));
                continue;
            };
            for (k, p) in truth.iter().enumerate() {
                let (u, v) = cam.project(&pose.to_camera(p)).expect("in front");
                let e = ((d.corners[k][0] - u).powi(2) + (d.corners[k][1] - v).powi(2)).sqrt();
                signed.0 += d.corners[k][0] - u;
                signed.1 += d.corners[k][1] - v;
                errors.push(e);
            }
        }
    }
    assert!(missed.is_empty(), "tag not found at (distance m, bearing deg) {missed:?}");
    eprintln!("mean signed error du {:.3} dv {:.3}", signed.0 / errors.len() as f64, signed.1 / errors.len() as f64);
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let p90 = errors[errors.len() * 9 / 10];
    eprintln!(
        "corner error over {} corners: median {median:.3} px, p90 {p90:.3} px, max {:.3} px",
        errors.len(),
        errors[errors.len() - 1]
    );
    assert!(median < 0.5, "median corner error {median:.3} px");
}

#[test]
fn depth_buffer_is_z_depth() {
    let arena = Arena::paper_default();
    let cam = CameraIntrinsics::d435i_640x480();
    let renderer = Renderer::new(cam, &arena);
    let pose = pose_facing_tag(&arena, 2.0, 0.0, 0.0);
    let (_, depth) = renderer.render(&pose, &Effects::default());
    // The image centre looks at the tag centre, 2 m away minus nothing: exactly 2 m.
    let centre = depth.data[240 * 640 + 320];
    assert!((centre - 2.0).abs() < 1e-3, "centre depth {centre}");
    let expected_floor = Vector3::new(0.0, 0.0, 0.0);
    let _ = expected_floor;
    assert!(depth.data.iter().all(|d| d.is_finite() && *d > 0.0), "the room encloses every ray");
}

/// Adaptive sampling (interpolating blocks whose corners see one surface patch) against
/// tracing every pixel, over views along the default mission: the tags come out the same
/// (identical detections), the rest of the image within a grey level on average, depth
/// within a fraction of a percent.
#[test]
fn adaptive_sampling_matches_tracing_every_pixel() {
    let arena = Arena::paper_default();
    let cam = CameraIntrinsics::d435i_640x480();
    let mut exact = Renderer::new(cam.clone(), &arena);
    exact.adaptive = false;
    let fast = Renderer::new(cam, &arena);
    let mut poses: Vec<CameraPose> = [1.0, 2.0, 3.5].iter().map(|d| pose_facing_tag(&arena, *d, 0.3, 0.05)).collect();
    // Toward the cylinders and gate 2 after gate 1, and a turn to a wall.
    for (x, y, yaw) in [(4.0, 0.0, 0.0), (4.2, -0.3, 0.4), (5.5, 0.4, -0.2), (2.0, 0.0, 1.6)] {
        poses.push(CameraPose::from_body(Vector3::new(x, y, -1.2), 0.0, 0.0, yaw, &CameraMount::default()));
    }
    for (k, pose) in poses.iter().enumerate() {
        let fx = Effects { noise_sigma: 0.0, seed: k as u64, ..Effects::default() };
        let ((a, da), (b, db)) = (exact.render(pose, &fx), fast.render(pose, &fx));
        let (ga, gb) = (a.to_gray(), b.to_gray());
        let diffs: Vec<f64> = ga.iter().zip(&gb).map(|(p, q)| (f64::from(*p) - f64::from(*q)).abs()).collect();
        let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
        assert!(mean < 1.0, "pose {k}: mean grey difference {mean:.3}");
        let mut rel: Vec<f64> = da
            .data
            .iter()
            .zip(&db.data)
            .filter(|(p, _)| p.is_finite())
            .map(|(p, q)| (f64::from(*p) - f64::from(*q)).abs() / f64::from(*p))
            .collect();
        rel.sort_by(f64::total_cmp);
        let p99 = rel[rel.len() * 99 / 100];
        assert!(p99 < 0.005, "pose {k}: depth p99 relative difference {p99:.5}");
        let (ta, tb) = (detect(&ga, a.width, a.height), detect(&gb, b.width, b.height));
        assert_eq!(ta.len(), tb.len(), "pose {k}");
        if k < 3 {
            assert!(!ta.is_empty(), "pose {k} faces the tag");
        }
        eprintln!("pose {k}: mean grey difference {mean:.3}, depth p99 relative {p99:.5}, {} tags", ta.len());
        for (p, q) in ta.iter().zip(&tb) {
            assert_eq!((p.id, p.corners), (q.id, q.corners), "pose {k}: the tag is traced pixel by pixel");
        }
    }
}

/// Every texture family draws a different picture of the same room (the surfaces change,
/// the depth does not), and in each the real detector still finds gate 0's tag from 1.5
/// and 3 m with its corners within a pixel: the families change how the room looks to a
/// depth network, not what the mission can see.
#[test]
fn every_texture_family_keeps_the_tag_readable() {
    use sim::arena::TextureFamily;
    let cam = CameraIntrinsics::d435i_640x480();
    let mut pictures = Vec::new();
    for family in TextureFamily::ALL {
        let mut arena = Arena::paper_default();
        arena.look.family = family;
        let renderer = Renderer::new(cam.clone(), &arena);
        let truth = arena.gates[0].tag_corners_world();
        for (k, distance) in [1.5, 3.0].into_iter().enumerate() {
            let pose = pose_facing_tag(&arena, distance, 0.2, 0.1);
            let fx = Effects { noise_sigma: 2.0, seed: 5 + k as u64, ..Effects::default() };
            let (rgb, depth) = renderer.render(&pose, &fx);
            let dets = detect(&rgb.to_gray(), rgb.width, rgb.height);
            let d = dets
                .iter()
                .find(|d| d.id == arena.gates[0].tag.id as usize)
                .unwrap_or_else(|| panic!("{family}: tag not found from {distance} m"));
            for (c, t) in d.corners.iter().zip(truth.iter()) {
                let (u, v) = cam.project(&pose.to_camera(t)).expect("in front");
                let err = (c[0] - u).hypot(c[1] - v);
                assert!(err < 1.0, "{family} at {distance} m: corner off by {err:.2} px");
            }
            if k == 0 {
                pictures.push((family, rgb.data, depth.data));
            }
        }
    }
    for (a, b) in pictures.iter().zip(pictures.iter().skip(1)) {
        let differ = a.1.iter().zip(&b.1).filter(|(x, y)| x.abs_diff(**y) > 20).count();
        assert!(differ > a.1.len() / 10, "{} and {} look alike ({differ} values differ)", a.0, b.0);
        // The same geometry (up to the renderer's interpolation inside blocks of pixels,
        // which follows the texture's detail).
        let near = a.2.iter().zip(&b.2).filter(|(x, y)| (*x - *y).abs() <= 0.02 * x.abs()).count();
        assert!(near * 1000 >= a.2.len() * 995, "{} and {}: only {near} of {} depths agree", a.0, b.0, a.2.len());
    }
}
