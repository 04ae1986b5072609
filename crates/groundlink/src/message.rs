//! One MAVLink message set for the ground link: the standard `common` dialect plus the
//! project dialect, decoded by message id.

use mavlink::dialects::common::MavMessage as Std;
use mavlink_core::error::ParserError;
use mavlink_core::{MavlinkVersion, Message};

use crate::dialect::ibvs_drone::MavMessage as Ibvs;

/// A message on the ground link. (Values live for one send or one receive; boxing the
/// larger variant would buy nothing.)
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum GroundMessage {
    /// A standard message (HEARTBEAT, COMMAND_LONG, STATUSTEXT, ...).
    Std(Std),
    /// One of the project dialect's messages.
    Ibvs(Ibvs),
}

fn is_ibvs(id: u32) -> bool {
    Ibvs::all_ids().contains(&id)
}

impl Message for GroundMessage {
    fn message_id(&self) -> u32 {
        match self {
            GroundMessage::Std(m) => m.message_id(),
            GroundMessage::Ibvs(m) => m.message_id(),
        }
    }

    fn message_name(&self) -> &'static str {
        match self {
            GroundMessage::Std(m) => m.message_name(),
            GroundMessage::Ibvs(m) => m.message_name(),
        }
    }

    fn target_system_id(&self) -> Option<u8> {
        match self {
            GroundMessage::Std(m) => m.target_system_id(),
            GroundMessage::Ibvs(m) => m.target_system_id(),
        }
    }

    fn target_component_id(&self) -> Option<u8> {
        match self {
            GroundMessage::Std(m) => m.target_component_id(),
            GroundMessage::Ibvs(m) => m.target_component_id(),
        }
    }

    fn target_system_id_mut(&mut self) -> Option<&mut u8> {
        match self {
            GroundMessage::Std(m) => m.target_system_id_mut(),
            GroundMessage::Ibvs(m) => m.target_system_id_mut(),
        }
    }

    fn target_component_id_mut(&mut self) -> Option<&mut u8> {
        match self {
            GroundMessage::Std(m) => m.target_component_id_mut(),
            GroundMessage::Ibvs(m) => m.target_component_id_mut(),
        }
    }

    fn ser(&self, version: MavlinkVersion, bytes: &mut [u8]) -> usize {
        match self {
            GroundMessage::Std(m) => m.ser(version, bytes),
            GroundMessage::Ibvs(m) => m.ser(version, bytes),
        }
    }

    fn parse(version: MavlinkVersion, msgid: u32, payload: &[u8]) -> Result<Self, ParserError> {
        if is_ibvs(msgid) {
            Ibvs::parse(version, msgid, payload).map(GroundMessage::Ibvs)
        } else {
            Std::parse(version, msgid, payload).map(GroundMessage::Std)
        }
    }

    fn message_id_from_name(name: &str) -> Option<u32> {
        Ibvs::message_id_from_name(name).or_else(|| Std::message_id_from_name(name))
    }

    fn default_message_from_id(id: u32) -> Option<Self> {
        if is_ibvs(id) {
            Ibvs::default_message_from_id(id).map(GroundMessage::Ibvs)
        } else {
            Std::default_message_from_id(id).map(GroundMessage::Std)
        }
    }

    fn extra_crc(id: u32) -> u8 {
        if is_ibvs(id) { Ibvs::extra_crc(id) } else { Std::extra_crc(id) }
    }
}

impl From<Std> for GroundMessage {
    fn from(m: Std) -> Self {
        GroundMessage::Std(m)
    }
}

impl From<Ibvs> for GroundMessage {
    fn from(m: Ibvs) -> Self {
        GroundMessage::Ibvs(m)
    }
}
