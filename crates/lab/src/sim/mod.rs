//! `air sim`: the simulator's parts that the runtime drives as values, and
//! the lockstep loop.
//!
//! | module | what it holds |
//! |---|---|
//! | [`px4`] | the simulated PX4 on its own thread behind UDP, with ground truth ([`flight::runtime::TruthProbe`]) |
//! | [`camera`] | the simulated camera as a [`vision::camera::CameraSource`] |
//! | [`midas`] | MiDaS-like depth from the renderer's depth buffer, as a [`flight::depth::DepthEngine`] |
//! | [`lockstep`] | the mission in simulated time, with fault injection |
//! | [`live_faults`] | fault injection in the real-time simulation |
//!
//! [`sketch`] draws an arena for the recording's 3D view.

pub mod camera;
mod exec;
pub mod live_faults;
pub mod lockstep;
pub mod midas;
pub mod px4;

use flight::recording::SceneSketch;

/// A simulated vehicle's true pose (x, y, z, yaw; world NED, m and rad) and velocity (NED,
/// m/s, and yaw rate, rad/s), as telemetry rows carry them.
pub fn truth_of(v: &sim::vehicle::Vehicle) -> ([f64; 4], [f64; 4]) {
    let (roll, pitch, yaw) = v.euler();
    let (p, vel, rates) = (v.body.position, v.body.velocity, v.body.rates);
    // Yaw rate from the body rates (ZYX Euler: psi' = (q sin(phi) + r cos(phi)) / cos(theta)).
    let yaw_rate = (rates.y * roll.sin() + rates.z * roll.cos()) / pitch.cos();
    ([p.x, p.y, p.z, yaw], [vel.x, vel.y, vel.z, yaw_rate])
}

/// The movers as telemetry rows carry them for the recording: x, y, radius, height.
pub fn mover_sketch(poses: &[sim::movers::MoverPose]) -> Vec<[f64; 4]> {
    poses.iter().map(|m| [m.position_m[0], m.position_m[1], m.radius_m, m.height_m]).collect()
}

/// The arena as the recording's 3D view draws it: room, gate frames, tags, cylinders.
pub fn sketch(arena: &sim::arena::Arena) -> SceneSketch {
    let r = &arena.room;
    let v3 = |v: nalgebra::Vector3<f64>| [v.x, v.y, v.z];
    SceneSketch {
        room: ([r.x_m[0], r.y_m[0], 0.0], [r.x_m[1], r.y_m[1], -r.height_m]),
        boxes: arena
            .gates
            .iter()
            .flat_map(|g| g.frame_parts().map(|(centre, half)| (v3(centre), half, g.yaw_rad)))
            .collect(),
        tags: arena.gates.iter().map(|g| (g.tag.id, g.tag_corners_world().map(v3))).collect(),
        cylinders: arena.obstacles.iter().map(|c| (c.position_m, c.radius_m, c.height_m)).collect(),
    }
}
