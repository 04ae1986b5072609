//! PX4's side of MAVLink, in one place: component ids, flight modes as HEARTBEAT.custom_mode
//! carries them (main mode in bits 16..24, sub mode in bits 24..32), the force-disarm
//! magic number, and the setpoint type mask. `air`'s PX4 link, the simulated PX4 and the
//! ground station all take them from here.

use mavlink::dialects::common::PositionTargetTypemask;

/// PX4's autopilot component (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT: u8 = 1;
/// The companion computer's component (MAV_COMP_ID_ONBOARD_COMPUTER); PX4 takes offboard
/// setpoints from it.
pub const COMPANION_COMPONENT: u8 = 191;
/// PX4's magic number for a forced disarm in MAV_CMD_COMPONENT_ARM_DISARM's param2.
pub const FORCE_DISARM: f32 = 21196.0;

/// Metres per degree of latitude and longitude in a simulator's SIM_STATE: `sim px4`
/// sends the arena's NED position as latitude and longitude around 0°, 0° on a flat
/// earth of WGS-84's equatorial radius (north = lat · this, east = lon · this).
pub const SIM_STATE_M_PER_DEG: f64 = 6_378_137.0 * std::f64::consts::PI / 180.0;

/// PX4's main modes (`px4_custom_mode.h`).
pub mod main_mode {
    pub const MANUAL: u8 = 1;
    pub const ALTCTL: u8 = 2;
    pub const POSCTL: u8 = 3;
    pub const AUTO: u8 = 4;
    pub const ACRO: u8 = 5;
    pub const OFFBOARD: u8 = 6;
    pub const STABILIZED: u8 = 7;
    pub const RATTITUDE: u8 = 8;
}

/// PX4's AUTO sub modes (`px4_custom_mode.h`).
pub mod auto_mode {
    pub const READY: u8 = 1;
    pub const TAKEOFF: u8 = 2;
    pub const LOITER: u8 = 3;
    pub const MISSION: u8 = 4;
    pub const RTL: u8 = 5;
    pub const LAND: u8 = 6;
    pub const FOLLOW: u8 = 8;
    pub const PRECLAND: u8 = 9;
}

/// SET_POSITION_TARGET_LOCAL_NED's type mask for velocity and yaw rate only (1479):
/// position, acceleration and yaw ignored.
pub fn velocity_yaw_rate_mask() -> PositionTargetTypemask {
    PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
}

/// The main mode in `custom_mode`.
pub fn main_of(custom_mode: u32) -> u8 {
    ((custom_mode >> 16) & 0xff) as u8
}

/// The sub mode in `custom_mode`.
pub fn sub_of(custom_mode: u32) -> u8 {
    ((custom_mode >> 24) & 0xff) as u8
}

/// `custom_mode` from PX4's main and sub mode.
pub fn custom_mode(main: u8, sub: u8) -> u32 {
    (u32::from(main) << 16) | (u32::from(sub) << 24)
}

/// "OFFBOARD", "AUTO.LAND", ... from `custom_mode`.
pub fn mode_name(custom_mode: u32) -> String {
    let (main, sub) = (main_of(custom_mode), sub_of(custom_mode));
    let main_name = match main {
        1 => "MANUAL",
        2 => "ALTCTL",
        3 => "POSCTL",
        4 => "AUTO",
        5 => "ACRO",
        6 => "OFFBOARD",
        7 => "STABILIZED",
        8 => "RATTITUDE",
        0 => return "-".into(),
        _ => return format!("mode {main}.{sub}"),
    };
    if main != 4 {
        return main_name.into();
    }
    let sub_name = match sub {
        1 => "READY",
        2 => "TAKEOFF",
        3 => "LOITER",
        4 => "MISSION",
        5 => "RTL",
        6 => "LAND",
        8 => "FOLLOW",
        9 => "PRECLAND",
        _ => return format!("AUTO.{sub}"),
    };
    format!("AUTO.{sub_name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_px4_modes() {
        assert_eq!(mode_name(custom_mode(6, 0)), "OFFBOARD");
        assert_eq!(mode_name(custom_mode(4, 6)), "AUTO.LAND");
        assert_eq!(mode_name(custom_mode(4, 3)), "AUTO.LOITER");
        assert_eq!(mode_name(0), "-");
        assert_eq!(mode_name(custom_mode(42, 1)), "mode 42.1");
    }

    #[test]
    fn the_setpoint_mask_is_pxs_velocity_and_yaw_rate_mask() {
        assert_eq!(velocity_yaw_rate_mask().bits(), 1479);
    }
}

/// A parameter name as MAVLink's parameter messages carry it: 16 bytes, NUL-padded (no
/// NUL when 16 long).
pub fn param_id(name: &str) -> mavlink::types::CharArray<16> {
    let mut bytes = [0u8; 16];
    for (b, c) in bytes.iter_mut().zip(name.bytes()) {
        *b = c;
    }
    mavlink::types::CharArray::new(bytes)
}

/// The name in a 16-byte parameter id field.
pub fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    let bytes: &[u8] = id.as_ref();
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// A PARAM_VALUE's number as PX4 means it: integer types are encoded byte-wise in the
/// float field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), REAL32 is the float.
pub fn param_number(value: f32, kind: mavlink::dialects::common::MavParamType) -> f64 {
    match kind {
        mavlink::dialects::common::MavParamType::MAV_PARAM_TYPE_REAL32 => f64::from(value),
        _ => f64::from(i32::from_le_bytes(value.to_le_bytes())),
    }
}

#[cfg(test)]
mod param_tests {
    use super::*;

    #[test]
    fn parameter_names_and_values_round_trip() {
        assert_eq!(param_name(&param_id("COM_OF_LOSS_T")), "COM_OF_LOSS_T");
        assert_eq!(param_name(&param_id("ABCDEFGHIJKLMNOP")), "ABCDEFGHIJKLMNOP");
        let int = f32::from_le_bytes(101i32.to_le_bytes());
        assert_eq!(param_number(int, mavlink::dialects::common::MavParamType::MAV_PARAM_TYPE_INT32), 101.0);
        assert_eq!(param_number(0.5, mavlink::dialects::common::MavParamType::MAV_PARAM_TYPE_REAL32), 0.5);
    }
}
