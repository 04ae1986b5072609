//! The gate pass's legs: its altitude law and the gate's axis held while the tag is seen.

use super::*;

/// The pass's altitude law: the climb slows near the pass altitude (so it does not overshoot
/// into the opening's top bar) and the forward leg steers back to it on the height estimate.
#[test]
fn the_pass_climbs_to_its_altitude_and_holds_it_through_the_gate() {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (2.8, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (3.5, step(FLY, 1.2, View::Nothing), "pass-climb"),
        (3.7, step(FLY, 1.45, View::Nothing), "pass-climb"),
        (3.9, step(FLY, 1.49, View::Nothing), "pass-wait"),
        (4.6, step(FLY, 1.6, View::Nothing), "pass-forward"),
        (4.9, step(FLY, 1.4, View::Nothing), "pass-forward"),
    ]);
    let (_, outs) = run(mission_with(params(), true), &rows);
    let down = |k: usize| outs[k].setpoint.expect("sp").down_m_s;
    let n = outs.len();
    let (far, near) = (down(n - 5), down(n - 4));
    assert!(far < near && near < 0.0, "the climb slows as it nears 1.5 m: {far} then {near}");
    assert!(down(n - 2) > 0.0, "0.1 m too high in the forward leg: down, not {}", down(n - 2));
    assert!(down(n - 1) < 0.0, "0.1 m too low: up, not {}", down(n - 1));
    assert!(outs[n - 1].setpoint.expect("sp").forward_m_s > 0.0);
}

/// While the tag is still in view during the climb, its centroid steers the vehicle back
/// onto the gate's axis; once out of view, the climb is straight up.
#[test]
fn the_climb_holds_the_gate_axis_while_the_tag_is_seen() {
    let mut rows = to_search();
    rows.extend([
        (2.1, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (2.8, step(FLY, 1.0, View::AtGoal(0)), "track"),
        (3.3, step(FLY, 1.0, View::AtGoal(0)), "pass-climb"),
        (3.4, step(FLY, 1.1, View::FarLeft(0)), "pass-climb"),
        (3.5, step(FLY, 1.2, View::Nothing), "pass-climb"),
    ]);
    let (_, outs) = run(mission_with(params(), true), &rows);
    let n = outs.len();
    let seen = outs[n - 2].setpoint.expect("sp");
    assert!(seen.right_m_s < 0.0 && seen.down_m_s < 0.0, "tag on the left while climbing: left and up, {seen:?}");
    let blind = outs[n - 1].setpoint.expect("sp");
    assert_eq!(blind.right_m_s, 0.0, "{blind:?}");
}
