//! What a simulated camera in another process draws from: `sim px4` reports PX4's belief in
//! LOCAL_POSITION_NED and ATTITUDE, and the truth in SIM_STATE, which the companion's PX4
//! link keeps apart (`AutopilotState::sim_truth`, read only by `air run --camera sim`).

use flight::px4_link::{LinkParams, Px4Link};
use nalgebra::{UnitQuaternion, Vector3};
use sim::arena::Arena;
use sim::estimator::{Estimator, EstimatorParams};
use sim::px4::{Px4Params, Px4Sim};

#[test]
fn sim_state_carries_the_truth_and_local_position_the_estimate() {
    let mut px4 = Px4Sim::new(Arena::paper_default(), Default::default(), Px4Params::default());
    // An estimate that has drifted: 20 s along north at 1 m/s with a 5 % scale error and
    // a heading drift, then the true body where that flight ended.
    let params = EstimatorParams { scale_error: 0.05, yaw_drift_rad_s: 0.005, ..EstimatorParams::default() };
    let mut estimator = Estimator::new(params, 3);
    let mut body = px4.vehicle.body;
    body.velocity = Vector3::new(1.0, 0.0, 0.0);
    body.attitude = UnitQuaternion::identity();
    body.position = Vector3::new(0.0, 0.0, -1.2);
    for _ in 0..10_000 {
        body.position += body.velocity * 0.002;
        estimator.update(0.002, &body, false);
    }
    px4.vehicle.body = body;
    px4.vehicle.estimator = estimator;

    let mut link = Px4Link::new(LinkParams::default());
    for name in ["SIM_STATE", "LOCAL_POSITION_NED", "ATTITUDE"] {
        link.on_message(0.0, 1, &px4.telemetry(name));
    }
    let truth = link.autopilot.sim_truth.expect("SIM_STATE decoded");
    let origin = px4.arena.takeoff.position_m;
    for k in 0..3 {
        let o = if k < 2 { origin[k] } else { 0.0 };
        assert!(
            (truth.position_ned[k] - body.position[k]).abs() < 0.01,
            "truth {:?} against {}",
            truth.position_ned,
            body.position
        );
        let believed = link.autopilot.position_ned[k] + o;
        let real = body.position[k];
        if k == 0 {
            assert!(
                believed - real > 0.5,
                "the estimate believes about 1 m more of the 20 m: {believed} against {real}"
            );
        }
    }
    assert!(link.autopilot.yaw_rad > 0.05, "the estimate's heading drifted: {}", link.autopilot.yaw_rad);
    assert!(truth.rpy_rad[2].abs() < 1e-6, "the true heading did not: {:?}", truth.rpy_rad);
}
