//! The autopilot's rules, checked message by message in simulated time.

use super::*;
use mavlink::Message as _;
use mavlink::dialects::common::{MavAutopilot, MavModeFlag, MavSysStatusSensor, MavType};

const DT: f64 = 0.002;

struct Bench {
    px4: Px4Sim,
    gcs: MavHeader,
    acks: Vec<(MavCmd, MavResult)>,
    texts: Vec<String>,
}

impl Bench {
    fn new() -> Bench {
        let mut arena = Arena::paper_default();
        arena.gates.clear();
        arena.obstacles.clear();
        Bench {
            px4: Px4Sim::new(arena, VehicleParams::default(), Px4Params::default()),
            gcs: MavHeader { system_id: 1, component_id: 191, sequence: 0 },
            acks: vec![],
            texts: vec![],
        }
    }

    fn send(&mut self, msg: MavMessage) {
        self.px4.handle(&self.gcs, &msg);
        self.collect();
    }

    fn collect(&mut self) {
        for m in self.px4.drain_outbox() {
            match m {
                MavMessage::COMMAND_ACK(a) => self.acks.push((a.command, a.result)),
                MavMessage::STATUSTEXT(t) => {
                    self.texts.push(t.text.to_str().unwrap_or("").trim_end_matches('\0').to_string())
                }
                _ => {}
            }
        }
    }

    fn last_ack(&self) -> MavResult {
        self.acks.last().map(|a| a.1).expect("an ack")
    }

    /// Runs `seconds`, streaming `setpoint` at 30 Hz when given.
    fn run(&mut self, seconds: f64, setpoint: Option<(f32, f32, f32, f32)>) {
        let steps = (seconds / DT).round() as usize;
        for k in 0..steps {
            if let Some((f, r, d, y)) = setpoint
                && k % 17 == 0
            {
                self.send(body_velocity_setpoint(1, f, r, d, y));
            }
            self.px4.step(DT);
            self.collect();
        }
    }

    fn arm(&mut self) {
        self.send(command_long(1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }

    fn offboard(&mut self) {
        self.send(command_long(1, MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }
}

#[test]
fn heartbeat_speaks_px4() {
    let b = Bench::new();
    let MavMessage::HEARTBEAT(hb) = b.px4.heartbeat() else { panic!("heartbeat") };
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(hb.custom_mode, 3 << 16, "POSCTL");
    assert!(!hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(FlightMode::Offboard.custom_mode(), 6 << 16);
    assert_eq!(FlightMode::Land.custom_mode(), (4 << 16) | (6 << 24));
}

#[test]
fn arming_is_refused_until_the_estimator_is_ready() {
    let mut b = Bench::new();
    b.arm();
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert!(b.texts.iter().any(|t| t.contains("estimator")), "{:?}", b.texts);
    b.run(2.1, None);
    b.arm();
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
    assert!(b.px4.armed);
    // Armed on the ground without taking off: PX4 disarms by itself.
    b.run(10.5, None);
    assert!(!b.px4.armed);
}

#[test]
fn offboard_is_accepted_as_soon_as_setpoints_arrive_as_on_px4() {
    let mut b = Bench::new();
    b.run(2.5, None);
    b.offboard();
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_TEMPORARILY_REJECTED, "no stream");
    assert!(b.texts.iter().any(|t| t.contains("Switching to Offboard is currently not available")), "{:?}", b.texts);
    // One setpoint, as MAVSDK sends before offboard.start(): PX4 accepts.
    b.send(body_velocity_setpoint(1, 0.0, 0.0, 0.0, 0.0));
    b.offboard();
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(b.px4.mode, FlightMode::Offboard);
}

#[test]
fn a_stricter_autopilot_wants_a_second_of_setpoints_first() {
    let mut b = Bench::new();
    b.px4.params.offboard_min_stream_s = 1.0;
    b.run(2.5, None);
    b.run(0.6, Some((0.0, 0.0, 0.0, 0.0)));
    b.offboard();
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_TEMPORARILY_REJECTED, "0.6 s of stream");
    b.run(0.5, Some((0.0, 0.0, 0.0, 0.0)));
    b.offboard();
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(b.px4.mode, FlightMode::Offboard);
}

#[test]
fn sys_status_reports_armable_once_the_estimator_is_ready() {
    let mut b = Bench::new();
    let prearm = |b: &Bench| {
        let MavMessage::SYS_STATUS(s) = b.px4.telemetry("SYS_STATUS") else { panic!("SYS_STATUS") };
        assert!(s.onboard_control_sensors_present.contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK));
        s.onboard_control_sensors_health.contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK)
    };
    assert!(!prearm(&b), "estimator warming up");
    b.run(2.1, None);
    assert!(prearm(&b));
}

#[test]
fn flies_body_velocity_in_offboard_and_rotates_by_yaw_only() {
    let mut b = Bench::new();
    b.run(2.5, Some((0.0, 0.0, 0.0, 0.0)));
    b.arm();
    b.offboard();
    assert_eq!(b.acks.iter().map(|a| a.1).collect::<Vec<_>>(), vec![MavResult::MAV_RESULT_ACCEPTED; 2]);
    b.run(3.0, Some((0.0, 0.0, -0.5, 0.0)));
    assert!(b.px4.vehicle.altitude_m() > 1.0, "climbed to {}", b.px4.vehicle.altitude_m());
    // Turn to face east, then "forward" must move east.
    b.run(std::f64::consts::FRAC_PI_2 / 0.5, Some((0.0, 0.0, 0.0, 0.5)));
    b.run(1.5, Some((0.0, 0.0, 0.0, 0.0)));
    let yaw = b.px4.vehicle.euler().2;
    assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 0.15, "yaw {yaw}");
    let p0 = b.px4.vehicle.body.position;
    b.run(2.0, Some((1.0, 0.0, 0.0, 0.0)));
    let d = b.px4.vehicle.body.position - p0;
    assert!(d.y > 1.2 && d.y < 2.1 && d.x.abs() < 0.3, "moved {d:?}");
    assert!((b.px4.vehicle.body.velocity.y - 1.0).abs() < 0.1, "tracks 1 m/s east");
    assert!(b.px4.vehicle.collisions.is_empty());
}

#[test]
fn losing_the_stream_in_offboard_triggers_the_failsafe_after_com_of_loss_t() {
    let mut b = Bench::new();
    b.run(2.5, Some((0.0, 0.0, 0.0, 0.0)));
    b.arm();
    b.offboard();
    b.run(3.0, Some((0.0, 0.0, -0.5, 0.0)));
    b.run(0.9, None);
    assert_eq!(b.px4.mode, FlightMode::Offboard, "still within COM_OF_LOSS_T");
    b.run(0.2, None);
    assert_eq!(b.px4.mode, FlightMode::Loiter);
    assert_eq!(b.px4.offboard_failsafes, 1);
    assert!(b.texts.iter().any(|t| t.contains("offboard signal lost")));
    let MavMessage::HEARTBEAT(hb) = b.px4.heartbeat() else { panic!() };
    assert_eq!(hb.custom_mode, (4 << 16) | (3 << 24), "AUTO.LOITER");
    // It holds position.
    let p = b.px4.vehicle.body.position;
    b.run(2.0, None);
    assert!((b.px4.vehicle.body.position - p).norm() < 0.3);
}

#[test]
fn disarm_in_the_air_needs_force_and_landing_disarms() {
    let mut b = Bench::new();
    b.run(2.5, Some((0.0, 0.0, 0.0, 0.0)));
    b.arm();
    b.offboard();
    b.run(3.0, Some((0.0, 0.0, -0.5, 0.0)));
    b.send(command_long(1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]));
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_DENIED);
    assert!(b.px4.armed);
    b.send(command_long(1, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]));
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
    b.run(6.0, None);
    assert!(b.px4.vehicle.landed);
    assert!(!b.px4.armed, "disarmed after landing");
    let mut k = Bench::new();
    k.run(2.5, Some((0.0, 0.0, 0.0, 0.0)));
    k.arm();
    k.offboard();
    k.run(3.0, Some((0.0, 0.0, -0.5, 0.0)));
    k.send(command_long(1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, FORCE_DISARM, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(k.last_ack(), MavResult::MAV_RESULT_ACCEPTED);
    assert!(!k.px4.armed);
}

#[test]
fn unsupported_frames_and_commands_are_refused_not_ignored_silently() {
    let mut b = Bench::new();
    b.send(command_long(1, MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_UNSUPPORTED);
    b.send(command_long(1, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]));
    assert_eq!(b.last_ack(), MavResult::MAV_RESULT_TEMPORARILY_REJECTED, "takeoff while disarmed");
    let MavMessage::SET_POSITION_TARGET_LOCAL_NED(mut sp) = body_velocity_setpoint(1, 1.0, 0.0, 0.0, 0.0) else {
        panic!()
    };
    sp.coordinate_frame = MavFrame::MAV_FRAME_GLOBAL;
    b.send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp));
    assert_eq!(b.px4.ignored_setpoints, 1);
}

#[test]
fn telemetry_streams_at_their_rates() {
    let mut b = Bench::new();
    let mut counts = std::collections::BTreeMap::new();
    for _ in 0..(2.0 / DT) as usize {
        b.px4.step(DT);
        for m in b.px4.due_telemetry() {
            *counts.entry(m.message_name()).or_insert(0) += 1;
        }
    }
    let get = |n: &str| counts.get(n).copied().unwrap_or(0);
    assert!((2..=3).contains(&get("HEARTBEAT")), "{counts:?}");
    assert!((99..=101).contains(&get("ATTITUDE")), "{counts:?}");
    assert!((59..=61).contains(&get("LOCAL_POSITION_NED")), "{counts:?}");
    assert!((9..=11).contains(&get("EXTENDED_SYS_STATE")), "{counts:?}");
}
