//! Movers in the picture: a person is drawn in the RGB image and the depth buffer where the
//! simulator has them, moves with them, and swings its legs as it walks.

use nalgebra::Vector3;

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;
use sim::arena::Arena;
use sim::lockstep::SimCamera;
use sim::movers::{Mover, MoverKind, MoverSet, PathMode};

fn empty_room() -> Arena {
    let mut a = Arena::paper_default();
    a.gates.clear();
    a.obstacles.clear();
    a
}

fn person() -> Mover {
    Mover { mode: PathMode::BackAndForth, ..Mover::walking(MoverKind::Person, [2.0, -1.0], [2.0, 1.0], 1.0) }
}

/// The frame seen from 1 m up at the origin, looking north, with the movers at `t`.
fn frame_at(set: &MoverSet, t: f64) -> sim::lockstep::Frame {
    let k = CameraIntrinsics::d435i_640x480();
    let mut cam = SimCamera::new(k, &empty_room(), CameraMount::default(), 1);
    cam.noise_sigma = 0.0;
    cam.exposure_wander = 0.0;
    cam.set_movers(set.poses(t));
    cam.capture_at(Vector3::new(0.0, 0.0, -1.0), [0.0; 3], Vector3::zeros(), t, 0)
}

fn depth_at(f: &sim::lockstep::Frame, u: usize, v: usize) -> f32 {
    f.canvas.depth.data[v * f.canvas.depth.width + u]
}

#[test]
fn a_person_is_drawn_where_they_are_and_moves_with_them() {
    let mut set = MoverSet::new(&[person()]);
    set.update(0.0, [0.0, 0.0]);
    // At t = 1 s the person is on the camera's axis, 2 m ahead: the torso's near side at
    // about 2 - 0.2 m at the image centre (row 240 looks level, at 1 m: the torso).
    let on_axis = frame_at(&set, 1.0);
    let z = depth_at(&on_axis, 320, 240);
    assert!((z - 1.8).abs() < 0.05, "torso at {z} m");
    // Without the person the room's far wall is there.
    let nobody = frame_at(&MoverSet::default(), 1.0);
    assert!(depth_at(&nobody, 320, 240) > 5.0);
    assert_ne!(on_axis.canvas.rgb.data, nobody.canvas.rgb.data, "the RGB image shows them");
    // Half a second later they have walked 0.5 m east: the centre sees past them.
    let later = frame_at(&set, 1.5);
    assert!(depth_at(&later, 320, 240) > 5.0, "walked out of the centre");
    let moved = (0..640).filter(|&u| depth_at(&later, u, 240) < 2.5).map(|u| u as f64).sum::<f64>();
    let n = (0..640).filter(|&u| depth_at(&later, u, 240) < 2.5).count() as f64;
    assert!(moved / n > 320.0 + 60.0, "and are drawn to the right of it: column {}", moved / n);
}

#[test]
fn the_legs_swing_as_the_person_walks() {
    let mut set = MoverSet::new(&[person()]);
    set.update(0.0, [0.0, 0.0]);
    // Two instants a quarter stride apart, the body at nearly the same place: the rows
    // through the legs (below the hips, 0.91 m, so below the image centre) differ.
    let legs = |t: f64| {
        let f = frame_at(&set, t);
        let v = 330;
        (0..640).map(|u| depth_at(&f, u, v) < 2.5).collect::<Vec<_>>()
    };
    let quarter = sim::movers::STRIDE_M / 4.0;
    assert_ne!(legs(1.0), legs(1.0 + quarter / 1.0), "the legs move");
}

#[test]
fn an_arena_file_with_a_bad_mover_names_the_field() {
    let text = format!(
        "{}\n[[movers]]\nfrom_m = [2.0, -1.0]\nto_m = [2.0, 9.0]\nspeed_m_s = 1.0\n",
        sim::arena::DEFAULT_ARENA_TOML
    );
    let err = Arena::from_toml_str(&text, "arena.toml").expect_err("outside the room").to_string();
    assert!(err.contains("movers[0].to_m"), "{err}");
    let text = text.replace("to_m = [2.0, 9.0]", "to_m = [2.0, 1.0]").replace("speed_m_s = 1.0", "speed_m_s = -1");
    let err = Arena::from_toml_str(&text, "arena.toml").expect_err("negative speed").to_string();
    assert!(err.contains("movers[0].speed_m_s"), "{err}");
}
