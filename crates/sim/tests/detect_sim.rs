//! The detector wrapper on simulator frames: the right ids, and corners within half a
//! pixel of the projected ground truth (median over a sweep of poses).

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use sim::arena::Arena;
use sim::render::{CameraPose, Effects, Renderer};
use vision::detect::{DetectorConfig, TagDetector};

fn facing(arena: &Arena, gate: usize, distance: f64, bearing: f64) -> CameraPose {
    let g = &arena.gates[gate];
    let c = g.tag_centre_world();
    let (n, u, _) = g.axes();
    let p = c - n * (distance * bearing.cos()) + u * (distance * bearing.sin());
    let to = c - p;
    CameraPose::from_body(p, 0.0, 0.0, to.y.atan2(to.x), &CameraMount::default())
}

#[test]
fn ids_and_subpixel_corners_on_rendered_frames() {
    // The cylinders would hide tag 1 from some of these poses; this test is about the tags.
    let mut arena = Arena::paper_default();
    arena.obstacles.clear();
    let cam = CameraIntrinsics::d435i_640x480();
    let renderer = Renderer::new(cam.clone(), &arena);
    let mut det = TagDetector::new(DetectorConfig::full_resolution()).expect("detector");
    let mut errors = vec![];
    let mut seed = 10;
    for gate in 0..2 {
        let id = arena.gates[gate].tag.id;
        let truth = arena.gates[gate].tag_corners_world();
        for distance in [1.0, 2.0, 3.0, 4.0] {
            for bearing_deg in [-40.0f64, -20.0, 0.0, 20.0, 40.0] {
                seed += 1;
                let pose = facing(&arena, gate, distance, bearing_deg.to_radians());
                let (rgb, _) = renderer.render(&pose, &Effects { noise_sigma: 2.0, seed, ..Effects::default() });
                let dets = det.detect(&rgb.to_gray(), rgb.width, rgb.height, &[]);
                let d = dets
                    .iter()
                    .find(|d| d.id == id)
                    .unwrap_or_else(|| panic!("tag {id} at {distance} m, {bearing_deg} deg"));
                assert!(dets.iter().all(|d| [0, 1].contains(&d.id)), "only the arena's ids");
                for (k, p) in truth.iter().enumerate() {
                    let (u, v) = cam.project(&pose.to_camera(p)).expect("in front");
                    errors.push(((d.corners_px[k][0] - u).powi(2) + (d.corners_px[k][1] - v).powi(2)).sqrt());
                }
                // Filtering keeps only the asked ids.
                let other = 1 - id;
                assert!(det.detect(&rgb.to_gray(), rgb.width, rgb.height, &[other]).iter().all(|d| d.id == other));
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    eprintln!("{} corners: median {median:.3} px, max {:.3} px", errors.len(), errors[errors.len() - 1]);
    assert!(median < 0.5, "median corner error {median} px");
}

#[test]
fn bad_detector_settings_are_refused() {
    for (cfg, want) in [
        (DetectorConfig { decimation: 0.5, ..DetectorConfig::default() }, "decimation"),
        (DetectorConfig { family: "tag16h5".into(), ..DetectorConfig::default() }, "only tag36h11"),
        (DetectorConfig { max_hamming: 3, ..DetectorConfig::default() }, "max_hamming"),
    ] {
        let e = TagDetector::new(cfg).expect_err(want).to_string();
        assert!(e.contains(want), "{e}");
    }
}
