//! What the simulated autopilot sends: its telemetry streams at PX4's rates, its
//! HEARTBEAT, and the messages a companion sends it (for tests and the lockstep harness).

use mavlink::MavHeader;
use mavlink::dialects::common::{
    ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, BATTERY_STATUS_DATA, COMMAND_LONG_DATA, EXTENDED_SYS_STATE_DATA,
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavBatteryFunction, MavBatteryType, MavCmd, MavFrame,
    MavLandedState, MavMessage, MavModeFlag, MavState, MavSysStatusSensor, MavType, MavVtolState,
    SET_POSITION_TARGET_LOCAL_NED_DATA, SIM_STATE_DATA, SYS_STATUS_DATA,
};

use super::{FlightMode, Px4Sim, STREAMS};
use groundlink::px4::SIM_STATE_M_PER_DEG;

impl Px4Sim {
    /// Telemetry due at the current time, at each stream's rate.
    pub fn due_telemetry(&mut self) -> Vec<MavMessage> {
        let now = self.now_s;
        let mut out = Vec::new();
        for (i, (name, rate)) in STREAMS.iter().enumerate() {
            if now + 1e-9 >= self.next_stream_s[i] {
                self.next_stream_s[i] = (self.next_stream_s[i] + 1.0 / rate).max(now);
                out.push(self.telemetry(name));
            }
        }
        out
    }

    /// Header for messages from this autopilot.
    pub fn mav_header(&self) -> MavHeader {
        self.header()
    }

    /// One telemetry message by name: what the estimator believes, but for SIM_STATE
    /// (the truth).
    pub fn telemetry(&self, name: &str) -> MavMessage {
        let b = &self.vehicle.nav();
        let rates = self.vehicle.body.rates;
        let (roll, pitch, yaw) = b.euler();
        let t_ms = (self.now_s * 1000.0) as u32;
        match name {
            "HEARTBEAT" => self.heartbeat(),
            "ATTITUDE" => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: t_ms,
                roll: roll as f32,
                pitch: pitch as f32,
                yaw: yaw as f32,
                rollspeed: rates.x as f32,
                pitchspeed: rates.y as f32,
                yawspeed: rates.z as f32,
            }),
            "SIM_STATE" => sim_state(&self.vehicle.body),
            "ATTITUDE_QUATERNION" => {
                let q = b.attitude.quaternion();
                MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: t_ms,
                    q1: q.w as f32,
                    q2: q.i as f32,
                    q3: q.j as f32,
                    q4: q.k as f32,
                    rollspeed: rates.x as f32,
                    pitchspeed: rates.y as f32,
                    yawspeed: rates.z as f32,
                })
            }
            "LOCAL_POSITION_NED" => {
                // Relative to the takeoff point, as PX4's local origin is.
                let o = self.arena.takeoff.position_m;
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: t_ms,
                    x: (b.position.x - o[0]) as f32,
                    y: (b.position.y - o[1]) as f32,
                    z: b.position.z as f32,
                    vx: b.velocity.x as f32,
                    vy: b.velocity.y as f32,
                    vz: b.velocity.z as f32,
                })
            }
            "EXTENDED_SYS_STATE" => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: if !self.armed || self.vehicle.landed {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND
                } else if self.mode == FlightMode::Land {
                    MavLandedState::MAV_LANDED_STATE_LANDING
                } else {
                    MavLandedState::MAV_LANDED_STATE_IN_AIR
                },
            }),
            "SYS_STATUS" => {
                let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_OPTICAL_FLOW
                    | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
                // As PX4: the pre-arm bit is healthy while arming would be accepted
                // (MAVSDK's `health().is_armable`); armed, it stays as it was.
                let mut health = sensors;
                if !self.armed && self.arming_refusal().is_some() {
                    health.remove(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);
                }
                MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                    onboard_control_sensors_present: sensors,
                    onboard_control_sensors_enabled: sensors,
                    onboard_control_sensors_health: health,
                    load: 350,
                    voltage_battery: (self.battery_voltage() * 1000.0) as u16,
                    current_battery: (self.battery_current_a() * 100.0) as i16,
                    battery_remaining: self.battery_remaining_pct(),
                    ..SYS_STATUS_DATA::default()
                })
            }
            _ => {
                let cell_mv = (self.battery_voltage() * 1000.0 / 4.0) as u16;
                let mut voltages = [u16::MAX; 10];
                voltages[..4].fill(cell_mv);
                MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                    current_consumed: self.used_mah as i32,
                    energy_consumed: -1,
                    temperature: i16::MAX,
                    voltages,
                    current_battery: (self.battery_current_a() * 100.0) as i16,
                    id: 0,
                    battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                    mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                    battery_remaining: self.battery_remaining_pct(),
                })
            }
        }
    }

    fn battery_current_a(&self) -> f64 {
        if !self.armed {
            0.5
        } else if self.vehicle.landed {
            2.0
        } else {
            16.0
        }
    }

    fn battery_remaining_pct(&self) -> i8 {
        (100.0 * (1.0 - self.used_mah / super::BATTERY_MAH)).clamp(0.0, 100.0) as i8
    }

    fn battery_voltage(&self) -> f64 {
        16.8 - 2.4 * (self.used_mah / super::BATTERY_MAH).min(1.0)
    }

    /// The autopilot's HEARTBEAT.
    pub fn heartbeat(&self) -> MavMessage {
        let mut flags = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        flags |= match self.mode {
            FlightMode::Position => {
                MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            }
            FlightMode::Offboard => {
                MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
            }
            _ => {
                MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED
            }
        };
        if self.armed {
            flags |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: flags,
            system_status: if self.vehicle.crashed {
                MavState::MAV_STATE_EMERGENCY
            } else if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }
}

/// The true state as SIM_STATE: the arena's NED position as latitude and longitude
/// around 0°, 0° (flat: north = lat · [`SIM_STATE_M_PER_DEG`], east likewise; floats,
/// which near 0° resolve far below a millimetre), height above the floor as `alt`, true
/// attitude, rates and velocity.
pub fn sim_state(b: &crate::vehicle::RigidBody) -> MavMessage {
    let q = b.attitude.quaternion();
    let (roll, pitch, yaw) = b.attitude.euler_angles();
    MavMessage::SIM_STATE(SIM_STATE_DATA {
        q1: q.w as f32,
        q2: q.i as f32,
        q3: q.j as f32,
        q4: q.k as f32,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        xacc: b.acceleration.x as f32,
        yacc: b.acceleration.y as f32,
        zacc: b.acceleration.z as f32,
        xgyro: b.rates.x as f32,
        ygyro: b.rates.y as f32,
        zgyro: b.rates.z as f32,
        lat: (b.position.x / SIM_STATE_M_PER_DEG) as f32,
        lon: (b.position.y / SIM_STATE_M_PER_DEG) as f32,
        alt: (-b.position.z) as f32,
        std_dev_horz: 0.0,
        std_dev_vert: 0.0,
        vn: b.velocity.x as f32,
        ve: b.velocity.y as f32,
        vd: b.velocity.z as f32,
    })
}

/// A setpoint as a companion computer sends it: BODY_NED velocity and yaw rate
/// (type_mask 1479). For tests and for the in-process harness.
#[allow(deprecated)] // frame 8, see on_setpoint
pub fn body_velocity_setpoint(target_system: u8, forward: f32, right: f32, down: f32, yaw_rate: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
        vx: forward,
        vy: right,
        vz: down,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: 0.0,
        yaw_rate,
        type_mask: groundlink::px4::velocity_yaw_rate_mask(),
        target_system,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_BODY_NED,
    })
}

/// A COMMAND_LONG to the autopilot.
pub fn command_long(target_system: u8, command: MavCmd, params: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
        command,
        target_system,
        target_component: 1,
        confirmation: 0,
    })
}
