//! The detector wrapper on simulator frames: the right ids, and corners within half a
//! pixel of the projected ground truth (median over a sweep of poses).

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use sim::arena::Arena;
use sim::render::{CameraPose, Effects, Renderer};
use vision::detect::{DetectorConfig, TagDetector, Window};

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

/// Detection in a window around a tag's last box finds it where the whole frame does (to a
/// tenth of a pixel, a fraction of what sensor noise moves a corner: the C library fits
/// its quads in the window's coordinates and orders their points by them), and reads
/// nothing outside the window.
#[test]
fn a_window_around_the_tag_finds_what_the_whole_frame_finds() {
    let arena = Arena::paper_default();
    let cam = CameraIntrinsics::d435i_640x480();
    let renderer = Renderer::new(cam.clone(), &arena);
    let mut det = TagDetector::new(DetectorConfig::default()).expect("detector");
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut compared = 0;
    for (k, (distance, bearing_deg)) in [(1.2, 0.0), (2.0, -25.0), (3.0, 30.0), (4.0, 10.0)].into_iter().enumerate() {
        let pose = facing(&arena, 0, distance, f64::to_radians(bearing_deg));
        let (rgb, _) = renderer.render(&pose, &Effects { noise_sigma: 2.0, seed: 40 + k as u64, ..Effects::default() });
        let mut gray = rgb.to_gray();
        let whole = det.detect(&gray, w, h, &[]);
        let Some(tag) = whole.iter().find(|d| d.id == arena.gates[0].tag.id) else { panic!("tag at {distance} m") };
        let window = Window::around(tag, 48.0, 16, w, h);
        assert!(!window.is_whole(w, h) && window.u0.is_multiple_of(16) && window.v0.is_multiple_of(16), "{window:?}");
        // Pixels outside the window are never read: spoil them.
        for (v, row) in gray.chunks_mut(w).enumerate() {
            for (u, g) in row.iter_mut().enumerate() {
                if !(window.u0..window.u1).contains(&u) || !(window.v0..window.v1).contains(&v) {
                    *g = if (u / 7 + v / 5) % 2 == 0 { 0 } else { 255 };
                }
            }
        }
        let inside = det.detect_in(&gray, w, h, window, &[tag.id]);
        assert_eq!(inside.len(), 1, "at {distance} m, {bearing_deg} deg: {inside:?}");
        let d = &inside[0];
        assert_eq!((d.id, d.hamming), (tag.id, tag.hamming));
        assert!(
            (d.decision_margin - tag.decision_margin).abs() < 2.0,
            "{} vs {}",
            d.decision_margin,
            tag.decision_margin
        );
        for (a, b) in d.corners_px.iter().zip(&tag.corners_px) {
            let off = (a[0] - b[0]).hypot(a[1] - b[1]);
            assert!(off < 0.1, "at {distance} m, {bearing_deg} deg: {a:?} vs {b:?}");
        }
        compared += 1;
    }
    assert_eq!(compared, 4);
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
