//! The operator's commands and their encoding: standard COMMAND_LONG values, acknowledged
//! with COMMAND_ACK; a refusal's reason follows as a STATUSTEXT.

use mavlink::dialects::common::{COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult};

pub use crate::px4::FORCE_DISARM;

/// What the ground station can ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroundCommand {
    /// Arm on the ground (the mission must be idle).
    Arm,
    /// Start the mission: arm if needed, OFFBOARD, take off, fly the plan.
    Start,
    /// Stop the mission and land. Always accepted, idempotent.
    Abort,
    /// Land now.
    Land,
    /// Force disarm, whatever the vehicle is doing (the motors stop).
    Kill,
}

impl GroundCommand {
    pub const ALL: [GroundCommand; 5] =
        [GroundCommand::Arm, GroundCommand::Start, GroundCommand::Abort, GroundCommand::Land, GroundCommand::Kill];

    pub fn name(self) -> &'static str {
        match self {
            GroundCommand::Arm => "arm",
            GroundCommand::Start => "start",
            GroundCommand::Abort => "abort",
            GroundCommand::Land => "land",
            GroundCommand::Kill => "kill",
        }
    }

    /// The MAV_CMD and parameters that carry it.
    fn encoding(self) -> (MavCmd, [f32; 2]) {
        match self {
            GroundCommand::Arm => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0]),
            GroundCommand::Kill => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, FORCE_DISARM]),
            GroundCommand::Start => (MavCmd::MAV_CMD_MISSION_START, [0.0, 0.0]),
            GroundCommand::Abort => (MavCmd::MAV_CMD_USER_1, [0.0, 0.0]),
            GroundCommand::Land => (MavCmd::MAV_CMD_NAV_LAND, [0.0, 0.0]),
        }
    }

    /// The COMMAND_LONG for the vehicle; `attempt` counts retransmissions (0 first).
    pub fn to_message(self, target_system: u8, target_component: u8, attempt: u8) -> MavMessage {
        let (command, [param1, param2]) = self.encoding();
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command,
            param1,
            param2,
            target_system,
            target_component,
            confirmation: attempt,
            ..Default::default()
        })
    }

    /// Reads a COMMAND_LONG; `Err` carries what was asked for when it is not one of ours.
    pub fn from_command_long(c: &COMMAND_LONG_DATA) -> Result<GroundCommand, MavCmd> {
        match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if c.param1 >= 0.5 => Ok(GroundCommand::Arm),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if c.param2 == FORCE_DISARM => Ok(GroundCommand::Kill),
            MavCmd::MAV_CMD_MISSION_START => Ok(GroundCommand::Start),
            MavCmd::MAV_CMD_USER_1 => Ok(GroundCommand::Abort),
            MavCmd::MAV_CMD_NAV_LAND => Ok(GroundCommand::Land),
            other => Err(other),
        }
    }

    /// Which command an ACK answers (arm and kill share a MAV_CMD: `kill_outstanding` says
    /// which one was asked).
    pub fn from_ack(command: MavCmd, kill_outstanding: bool) -> Option<GroundCommand> {
        match command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if kill_outstanding => Some(GroundCommand::Kill),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => Some(GroundCommand::Arm),
            MavCmd::MAV_CMD_MISSION_START => Some(GroundCommand::Start),
            MavCmd::MAV_CMD_USER_1 => Some(GroundCommand::Abort),
            MavCmd::MAV_CMD_NAV_LAND => Some(GroundCommand::Land),
            _ => None,
        }
    }

    /// The acknowledgement of this command.
    pub fn ack(self, accepted: bool) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: self.encoding().0,
            result: if accepted { MavResult::MAV_RESULT_ACCEPTED } else { MavResult::MAV_RESULT_DENIED },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_survives_its_encoding() {
        for c in GroundCommand::ALL {
            let MavMessage::COMMAND_LONG(m) = c.to_message(1, 191, 0) else { panic!("not a COMMAND_LONG") };
            assert_eq!(GroundCommand::from_command_long(&m), Ok(c));
            let MavMessage::COMMAND_ACK(a) = c.ack(true) else { panic!("not an ACK") };
            assert_eq!(GroundCommand::from_ack(a.command, c == GroundCommand::Kill), Some(c));
        }
        let disarm = COMMAND_LONG_DATA { command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ..Default::default() };
        assert!(GroundCommand::from_command_long(&disarm).is_err(), "a plain disarm is not a kill");
    }
}
