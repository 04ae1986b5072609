//! The simulated PX4's parameters over MAVLink's parameter protocol: the handful `air
//! doctor` reads, with PX4's names, types and defaults (PX4 v1.15's parameter reference:
//! `commander_params.yaml`, `ekf2/params_*.yaml`, `mavlink/module.yaml`), read with
//! PARAM_REQUEST_READ (by name or index) or PARAM_REQUEST_LIST and written with PARAM_SET,
//! each answered with PARAM_VALUE as PX4 answers: integers encoded byte-wise in the float
//! field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), a name it does not have left
//! unanswered.
//!
//! Two of them drive the simulation: COM_OF_LOSS_T is the offboard-loss timeout the
//! failsafe waits, and COM_OBL_RC_ACT picks its action (4, Land, lands; every other value
//! holds position, which is what Position mode, PX4's default 0, does without sticks).

use mavlink::dialects::common::{
    AUTOPILOT_VERSION_DATA, COMMAND_LONG_DATA, MavCmd, MavMessage, MavParamType, MavProtocolCapability,
    PARAM_VALUE_DATA,
};
use mavlink::types::CharArray;

use super::{OffboardLossAction, Px4Params, Px4Sim};

/// The firmware version AUTOPILOT_VERSION reports: PX4 v1.15.4, release (PX4's encoding:
/// major, minor, patch, then 255 for a release build).
pub const FIRMWARE_VERSION: (u8, u8, u8) = (1, 15, 4);
/// AUTOPILOT_VERSION's message id, as MAV_CMD_REQUEST_MESSAGE names it.
const AUTOPILOT_VERSION_ID: f32 = 148.0;

/// One parameter's value, in PX4's type for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    Int(i32),
    Float(f32),
}

impl ParamValue {
    /// The value in PARAM_VALUE's float field, and its type: integers byte-wise, as PX4.
    pub fn wire(self) -> (f32, MavParamType) {
        match self {
            ParamValue::Int(i) => (f32::from_le_bytes(i.to_le_bytes()), MavParamType::MAV_PARAM_TYPE_INT32),
            ParamValue::Float(f) => (f, MavParamType::MAV_PARAM_TYPE_REAL32),
        }
    }

    /// The value as a number, for messages and the simulation.
    pub fn as_f64(self) -> f64 {
        match self {
            ParamValue::Int(i) => f64::from(i),
            ParamValue::Float(f) => f64::from(f),
        }
    }
}

/// PX4 v1.15's defaults for the parameters the simulated PX4 keeps.
const DEFAULTS: &[(&str, ParamValue)] = &[
    // Offboard loss: timeout, s, and action (0 Position, 1 Altitude, 2 Stabilized,
    // 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm).
    ("COM_OF_LOSS_T", ParamValue::Float(1.0)),
    ("COM_OBL_RC_ACT", ParamValue::Int(0)),
    // Stick override: bit 0 in auto modes, bit 1 in offboard.
    ("COM_RC_OVERRIDE", ParamValue::Int(1)),
    // Manual control input (3: RC or MAVLink, the first valid source).
    ("COM_RC_IN_MODE", ParamValue::Int(3)),
    ("COM_DISARM_LAND", ParamValue::Float(2.0)),
    // EKF2 aiding: optical flow on, external vision off (bits: 0 horizontal position,
    // 1 vertical position, 2 velocity, 3 yaw), GNSS bits (0 lon/lat, 1 altitude, 2 3D
    // velocity).
    ("EKF2_OF_CTRL", ParamValue::Int(1)),
    ("EKF2_EV_CTRL", ParamValue::Int(0)),
    ("EKF2_GPS_CTRL", ParamValue::Int(7)),
    // MAVLink instances: 0 on TELEM 1 (101), 1 disabled; modes 0 Normal, 2 Onboard.
    ("MAV_0_CONFIG", ParamValue::Int(101)),
    ("MAV_0_MODE", ParamValue::Int(0)),
    ("MAV_1_CONFIG", ParamValue::Int(0)),
    ("MAV_1_MODE", ParamValue::Int(2)),
    ("MAV_2_CONFIG", ParamValue::Int(0)),
    ("MAV_2_MODE", ParamValue::Int(0)),
    ("SER_TEL2_BAUD", ParamValue::Int(921600)),
    ("MPC_LAND_SPEED", ParamValue::Float(0.7)),
];

/// Why a `NAME=VALUE` setting was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParamError {
    #[error("--param `{0}`: expected NAME=VALUE, for example COM_OF_LOSS_T=10")]
    Syntax(String),
    #[error("--param `{name}`: the simulated PX4 has no parameter {name}; it has {known}")]
    Unknown { name: String, known: String },
    #[error("--param `{name}={value}`: {name} is an integer parameter; give a whole number")]
    NotInteger { name: String, value: String },
    #[error("--param `{name}={value}`: not a number")]
    NotNumber { name: String, value: String },
}

/// The parameter table, in PX4's order of its own (the order above, which indexes it).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    values: Vec<(&'static str, ParamValue)>,
}

impl Default for Params {
    fn default() -> Self {
        Params { values: DEFAULTS.to_vec() }
    }
}

impl Params {
    /// PX4's defaults, with the simulation's own settings where it has them.
    pub fn of(p: &Px4Params) -> Params {
        let mut t = Params::default();
        t.set("COM_OF_LOSS_T", ParamValue::Float(p.com_of_loss_t_s as f32));
        if p.offboard_loss_action == OffboardLossAction::Land {
            t.set("COM_OBL_RC_ACT", ParamValue::Int(4));
        }
        t.set("COM_DISARM_LAND", ParamValue::Float(p.disarm_land_s as f32));
        t.set("MPC_LAND_SPEED", ParamValue::Float(p.land_speed_m_s as f32));
        t
    }

    /// The value of `name`, if the table has it.
    pub fn get(&self, name: &str) -> Option<ParamValue> {
        self.values.iter().find(|(n, _)| *n == name).map(|&(_, v)| v)
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.values.iter().position(|(n, _)| *n == name)
    }

    /// Sets `name` from PARAM_SET's float field, read in the parameter's own type (an
    /// integer byte-wise, as PX4 reads it); returns its index, or `None` for an unknown
    /// name (PX4 ignores those).
    pub fn set_from_wire(&mut self, name: &str, raw: f32) -> Option<usize> {
        let i = self.index_of(name)?;
        self.values[i].1 = match self.values[i].1 {
            ParamValue::Int(_) => ParamValue::Int(i32::from_le_bytes(raw.to_le_bytes())),
            ParamValue::Float(_) => ParamValue::Float(raw),
        };
        Some(i)
    }

    /// Sets `name` to a value in its own type (the simulation's own settings).
    pub fn set(&mut self, name: &str, value: ParamValue) {
        if let Some(i) = self.index_of(name) {
            self.values[i].1 = value;
        }
    }

    /// Applies one `NAME=VALUE` from the command line.
    pub fn apply(&mut self, setting: &str) -> Result<(), ParamError> {
        let (name, value) = setting.split_once('=').ok_or_else(|| ParamError::Syntax(setting.into()))?;
        let (name, value) = (name.trim(), value.trim());
        let i = self.index_of(name).ok_or_else(|| ParamError::Unknown {
            name: name.into(),
            known: self.values.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
        })?;
        self.values[i].1 = match self.values[i].1 {
            ParamValue::Int(_) => ParamValue::Int(
                value.parse().map_err(|_| ParamError::NotInteger { name: name.into(), value: value.into() })?,
            ),
            ParamValue::Float(_) => ParamValue::Float(
                value
                    .parse::<f32>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| ParamError::NotNumber { name: name.into(), value: value.into() })?,
            ),
        };
        Ok(())
    }

    /// How many parameters there are.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when there are none (never, for PX4's table).
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The PARAM_VALUE of parameter `index`.
    pub fn value_message(&self, index: usize) -> Option<PARAM_VALUE_DATA> {
        let &(name, value) = self.values.get(index)?;
        let (param_value, param_type) = value.wire();
        Some(PARAM_VALUE_DATA {
            param_value,
            param_count: self.values.len() as u16,
            param_index: index as u16,
            param_id: name_field(name),
            param_type,
        })
    }

    /// The index a PARAM_REQUEST_READ asks for: by name when `index` is -1, else by index.
    pub fn find(&self, index: i16, id: &CharArray<16>) -> Option<usize> {
        if index >= 0 {
            let i = index as usize;
            return (i < self.values.len()).then_some(i);
        }
        self.index_of(&name_of(id))
    }
}

impl Px4Sim {
    /// PARAM_REQUEST_READ, PARAM_REQUEST_LIST and PARAM_SET, answered as PX4 answers them.
    pub(super) fn on_param_message(&mut self, msg: &MavMessage) {
        let me = |target: u8| target == 0 || target == self.params.system_id;
        match msg {
            MavMessage::PARAM_REQUEST_READ(r) if me(r.target_system) => {
                if let Some(m) =
                    self.parameters.find(r.param_index, &r.param_id).and_then(|i| self.parameters.value_message(i))
                {
                    self.outbox.push(MavMessage::PARAM_VALUE(m));
                }
            }
            MavMessage::PARAM_REQUEST_LIST(r) if me(r.target_system) => {
                for i in 0..self.parameters.len() {
                    if let Some(m) = self.parameters.value_message(i) {
                        self.outbox.push(MavMessage::PARAM_VALUE(m));
                    }
                }
            }
            MavMessage::PARAM_SET(s) if me(s.target_system) => {
                let name = name_of(&s.param_id);
                if let Some(i) = self.parameters.set_from_wire(&name, s.param_value) {
                    self.follow_parameters();
                    if let Some(m) = self.parameters.value_message(i) {
                        self.outbox.push(MavMessage::PARAM_VALUE(m));
                    }
                }
            }
            _ => {}
        }
    }

    /// Makes the simulation follow the parameters it simulates (after a PARAM_SET or a
    /// `--param` on the command line).
    pub fn follow_parameters(&mut self) {
        if let Some(v) = self.parameters.get("COM_OF_LOSS_T") {
            self.params.com_of_loss_t_s = v.as_f64().max(0.0);
        }
        if let Some(v) = self.parameters.get("COM_OBL_RC_ACT") {
            self.params.offboard_loss_action =
                if v.as_f64() == 4.0 { OffboardLossAction::Land } else { OffboardLossAction::Hold };
        }
        if let Some(v) = self.parameters.get("COM_DISARM_LAND") {
            self.params.disarm_land_s = v.as_f64();
        }
        if let Some(v) = self.parameters.get("MPC_LAND_SPEED") {
            self.params.land_speed_m_s = v.as_f64().max(0.1);
        }
    }
}

/// True for the two ways a companion asks for AUTOPILOT_VERSION (MAVSDK and older
/// ground stations still send the superseded MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES).
#[allow(deprecated)]
pub fn asks_for_version(cmd: &COMMAND_LONG_DATA) -> bool {
    match cmd.command {
        MavCmd::MAV_CMD_REQUEST_MESSAGE => cmd.param1 == AUTOPILOT_VERSION_ID,
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => cmd.param1 >= 0.5,
        _ => false,
    }
}

/// AUTOPILOT_VERSION as PX4 fills it: firmware version, MAVLink 2, offboard setpoints,
/// COMMAND_INT, missions, parameters encoded byte-wise.
pub fn autopilot_version() -> MavMessage {
    let (major, minor, patch) = FIRMWARE_VERSION;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        uid: 0x1B5D_0000_0000_0001,
        flight_sw_version: u32::from_be_bytes([major, minor, patch, 255]),
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: *b"sim-px4\0",
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
    })
}

pub use groundlink::px4::{param_id as name_field, param_name as name_of};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_travel_byte_wise_and_floats_as_floats() {
        let p = Params::default();
        let i = p.find(-1, &name_field("MAV_0_CONFIG")).expect("MAV_0_CONFIG");
        let m = p.value_message(i).unwrap();
        assert_eq!(m.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
        assert_eq!(i32::from_le_bytes(m.param_value.to_le_bytes()), 101);
        let m = p.value_message(p.find(-1, &name_field("COM_OF_LOSS_T")).unwrap()).unwrap();
        assert_eq!((m.param_value, m.param_type), (1.0, MavParamType::MAV_PARAM_TYPE_REAL32));
        assert_eq!(usize::from(m.param_count), p.len());
        assert_eq!(name_of(&m.param_id), "COM_OF_LOSS_T");
    }

    #[test]
    fn set_reads_the_wire_in_the_parameters_own_type() {
        let mut p = Params::default();
        let raw = f32::from_le_bytes(4i32.to_le_bytes());
        assert!(p.set_from_wire("COM_OBL_RC_ACT", raw).is_some());
        assert_eq!(p.get("COM_OBL_RC_ACT"), Some(ParamValue::Int(4)));
        assert!(p.set_from_wire("NOT_A_PARAM", 1.0).is_none());
    }

    #[test]
    fn command_line_settings_are_checked() {
        let mut p = Params::default();
        p.apply("COM_OF_LOSS_T=10").unwrap();
        assert_eq!(p.get("COM_OF_LOSS_T"), Some(ParamValue::Float(10.0)));
        p.apply("EKF2_OF_CTRL = 0").unwrap();
        assert_eq!(p.get("EKF2_OF_CTRL"), Some(ParamValue::Int(0)));
        for (bad, want) in [
            ("COM_OF_LOSS_T", "expected NAME=VALUE"),
            ("COM_OF_LOSS=1", "no parameter COM_OF_LOSS; it has COM_OF_LOSS_T"),
            ("MAV_1_CONFIG=1.5", "integer parameter"),
            ("COM_OF_LOSS_T=soon", "not a number"),
        ] {
            assert!(p.apply(bad).unwrap_err().to_string().contains(want), "{bad}");
        }
    }
}
