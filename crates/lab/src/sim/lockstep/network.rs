//! The lockstep loop's depth network and its referee: the network of `--depth-model` on
//! the rendered frame, and the avoidance manoeuvres counted (and judged false or not) by
//! the simulator's truth.

use std::time::Instant;

use anyhow::Result;

use common::supervisor::Supervisor;
use sim::arena::Arena;

use super::World;
use super::frames::Developing;

/// The depth network of `--depth-model`, through ONNX Runtime as `air run` loads it.
#[cfg(feature = "onnx")]
pub(super) fn load_network(config: &vision::depth::DepthConfig) -> Result<Box<dyn flight::depth::DepthEngine>> {
    Ok(Box::new(vision::onnx::DepthNet::load(config)?))
}

#[cfg(not(feature = "onnx"))]
pub(super) fn load_network(config: &vision::depth::DepthConfig) -> Result<Box<dyn flight::depth::DepthEngine>> {
    anyhow::bail!(
        "--depth-model {}: this build has no ONNX Runtime (build air with its default features)",
        config.model.display()
    )
}

/// Half-width of the view in which a cylinder justifies an avoidance manoeuvre, rad (half
/// the simulated camera's 55° field of view, and a margin of 0.22 rad).
const FALSE_MANOEUVRE_HALF_VIEW_RAD: f64 = 0.7;
/// The distance within which it does, m (from the vehicle to the cylinder's surface).
const FALSE_MANOEUVRE_RANGE_M: f64 = 2.0;

/// Whether a manoeuvre begun at this true pose had nothing to avoid: no cylinder whose
/// surface is within [`FALSE_MANOEUVRE_RANGE_M`] and whose centre is within
/// [`FALSE_MANOEUVRE_HALF_VIEW_RAD`] of the heading.
fn false_manoeuvre(arena: &Arena, position: &nalgebra::Vector3<f64>, yaw: f64) -> bool {
    !arena.obstacles.iter().any(|c| {
        let (dx, dy) = (c.position_m[0] - position.x, c.position_m[1] - position.y);
        let bearing =
            (dy.atan2(dx) - yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        dx.hypot(dy) - c.radius_m <= FALSE_MANOEUVRE_RANGE_M && bearing.abs() <= FALSE_MANOEUVRE_HALF_VIEW_RAD
    })
}

/// Counts the avoidance manoeuvres begun in this step, and those begun with nothing to
/// avoid by the simulator's truth.
pub(super) fn count_manoeuvres(world: &mut World, sup: &Supervisor, arena: &Arena) {
    let locked = sup.mission().lock_state().is_locked();
    if locked && !world.was_locked {
        world.manoeuvres += 1;
        let v = &world.ls.px4.vehicle;
        if false_manoeuvre(arena, &v.body.position, v.euler().2) {
            world.false_manoeuvres += 1;
        }
    }
    world.was_locked = locked;
}

/// The depth network's map of the frame, when one is flown on (an inference error counts
/// as a rejected map and gives an empty map, which the detector refuses); `None` for the
/// simulator's source.
pub(super) fn network_map(world: &mut World, frame: &mut Developing) -> Option<vision::depth::DepthMap> {
    let net = world.net.as_mut()?;
    frame.camera.develop(frame.frame);
    let c = &frame.frame.canvas;
    let view = vision::camera::Frame {
        sequence: frame.frame.sequence,
        time_s: 0.0,
        width: c.rgb.width,
        height: c.rgb.height,
        rgb: c.rgb.data.clone(),
        luma: None,
        depth_m: None,
    };
    let t0 = Instant::now();
    let map = net.infer(&view);
    world.inference_ms.push(t0.elapsed().as_secs_f64() * 1000.0);
    match map {
        Ok(Some(map)) => Some(map),
        Ok(None) | Err(_) => Some(vision::depth::DepthMap { width: 0, height: 0, data: Vec::new() }),
    }
}
