//! Datagrams in and out: MAVLink 2 framing, signing on the way out, CRC, signature and
//! replay checks on the way in, and a count of everything rejected.
//!
//! One datagram carries one or more frames. With a key, only signed frames whose
//! signature matches and whose timestamp is newer than the last one from the same
//! (link, system, component) stream are accepted (the replay rule of the MAVLink signing
//! specification, implemented by `mavlink_core::SigningData`).

use mavlink_core::{
    MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message, SigningConfig, SigningData, consts,
};

use crate::message::GroundMessage;

/// Why a frame was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// Not signed (or MAVLink 1) while a key is required.
    Unsigned,
    /// Signed with another key, or a replayed (old) timestamp.
    BadSignature,
    /// Not a MAVLink 2 frame with a valid CRC, or a message this link does not know.
    Malformed,
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Rejection::Unsigned => "unsigned packet",
            Rejection::BadSignature => "bad signature (wrong key) or replayed packet",
            Rejection::Malformed => "not a valid MAVLink 2 frame",
        })
    }
}

/// What went through the codec.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub rx_ok: u32,
    pub rx_unsigned: u32,
    pub rx_bad_signature: u32,
    pub rx_malformed: u32,
    pub tx: u32,
}

impl Counters {
    /// Every rejected frame.
    pub fn rx_rejected(&self) -> u32 {
        self.rx_unsigned + self.rx_bad_signature + self.rx_malformed
    }

    fn count(&mut self, r: Rejection) {
        match r {
            Rejection::Unsigned => self.rx_unsigned += 1,
            Rejection::BadSignature => self.rx_bad_signature += 1,
            Rejection::Malformed => self.rx_malformed += 1,
        }
    }
}

/// One end of the ground link.
pub struct Codec {
    signing: Option<SigningData>,
    system: u8,
    component: u8,
    /// One sequence per sending component, so a receiver can count losses per stream.
    sequences: [u8; 256],
    pub counters: Counters,
}

impl Codec {
    /// Signs everything it sends and accepts only frames signed with `key`.
    /// `link_id` tells this end's signing stream apart from the other's.
    pub fn signed(key: [u8; 32], link_id: u8, system: u8, component: u8) -> Codec {
        let config = SigningConfig::new(key, link_id, true, false);
        Codec {
            signing: Some(SigningData::from_config(config)),
            system,
            component,
            sequences: [0; 256],
            counters: Counters::default(),
        }
    }

    /// No signing at all (`--insecure`): sends unsigned, accepts anything well formed.
    pub fn insecure(system: u8, component: u8) -> Codec {
        Codec { signing: None, system, component, sequences: [0; 256], counters: Counters::default() }
    }

    pub fn is_signed(&self) -> bool {
        self.signing.is_some()
    }

    /// Encodes one message as this end's component.
    pub fn encode(&mut self, msg: &GroundMessage) -> Vec<u8> {
        let component = self.component;
        self.encode_as(component, msg)
    }

    /// Encodes one message with another component id of the same system (air relays the
    /// autopilot's messages as component 1).
    pub fn encode_as(&mut self, component: u8, msg: &GroundMessage) -> Vec<u8> {
        let seq = &mut self.sequences[usize::from(component)];
        let header = MavHeader { system_id: self.system.into(), component_id: component, sequence: *seq };
        *seq = seq.wrapping_add(1);
        let mut bytes = Vec::with_capacity(64);
        // Writing into a Vec cannot fail, and every message fits a frame.
        let _ = mavlink_core::write_v2_msg_signed(&mut bytes, header, msg, self.signing.as_ref());
        self.counters.tx += 1;
        bytes
    }

    /// Decodes every frame of a datagram; rejected frames are counted and returned as errors.
    pub fn decode(&mut self, datagram: &[u8]) -> Vec<Result<(MavHeader, GroundMessage), Rejection>> {
        let mut reader = MavlinkReader::new(datagram);
        let mut out = Vec::new();
        while let Ok(raw) = reader.read_any_raw_message::<GroundMessage>() {
            let r = self.check(&raw);
            match &r {
                Ok(_) => self.counters.rx_ok += 1,
                Err(e) => self.counters.count(*e),
            }
            out.push(r);
        }
        if out.is_empty() && !datagram.is_empty() {
            self.counters.count(Rejection::Malformed);
            out.push(Err(Rejection::Malformed));
        }
        out
    }

    fn check(&self, raw: &MAVLinkMessageRaw) -> Result<(MavHeader, GroundMessage), Rejection> {
        let MAVLinkMessageRaw::V2(frame) = raw else {
            // MAVLink 1 has no signature.
            return if self.signing.is_some() { Err(Rejection::Unsigned) } else { Err(Rejection::Malformed) };
        };
        if let Some(signing) = &self.signing {
            if frame.incompatibility_flags() & consts::v2::IFLAG_SIGNED == 0 {
                return Err(Rejection::Unsigned);
            }
            if !signing.verify_signature(frame) {
                return Err(Rejection::BadSignature);
            }
        }
        let msg = GroundMessage::parse(MavlinkVersion::V2, frame.message_id(), frame.payload())
            .map_err(|_| Rejection::Malformed)?;
        let header =
            MavHeader { system_id: frame.system_id(), component_id: frame.component_id(), sequence: frame.sequence() };
        Ok((header, msg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};

    use crate::dialect::ibvs_drone::{IBVS_MISSION_STATUS_DATA, IbvsMissionState, MavMessage as Ibvs};

    fn heartbeat() -> GroundMessage {
        GroundMessage::Std(MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
    }

    #[test]
    fn signed_frames_round_trip_with_the_right_key() {
        let key = [7u8; 32];
        let mut air = Codec::signed(key, 1, 1, 191);
        let mut gcs = Codec::signed(key, 2, 255, 190);
        let status = GroundMessage::Ibvs(Ibvs::IBVS_MISSION_STATUS(IBVS_MISSION_STATUS_DATA {
            target_id: 1,
            gate: 2,
            gate_count: 2,
            error: [0.1, -0.2, 0.3, 0.0],
            state: IbvsMissionState::IBVS_MISSION_STATE_TRACK,
            ..Default::default()
        }));
        for msg in [heartbeat(), status] {
            let bytes = air.encode(&msg);
            assert_eq!(bytes[2] & consts::v2::IFLAG_SIGNED, 1, "signed flag");
            let got = gcs.decode(&bytes);
            assert_eq!(got.len(), 1);
            let (h, m) = got[0].clone().expect("accepted");
            assert_eq!((h.system_id, h.component_id), (1, 191));
            assert_eq!(m, msg);
        }
        assert_eq!(gcs.counters, Counters { rx_ok: 2, ..Default::default() });
    }

    #[test]
    fn wrong_key_unsigned_replayed_and_garbage_are_rejected_and_counted() {
        let mut air = Codec::signed([1u8; 32], 1, 1, 191);
        let mut intruder = Codec::signed([2u8; 32], 2, 255, 190);
        let mut plain = Codec::insecure(255, 190);
        let mut gcs = Codec::signed([1u8; 32], 2, 255, 190);

        assert_eq!(air.decode(&intruder.encode(&heartbeat())), vec![Err(Rejection::BadSignature)]);
        assert_eq!(air.decode(&plain.encode(&heartbeat())), vec![Err(Rejection::Unsigned)]);
        let good = gcs.encode(&heartbeat());
        assert!(air.decode(&good)[0].is_ok());
        assert_eq!(air.decode(&good), vec![Err(Rejection::BadSignature)], "the same frame again is a replay");
        assert_eq!(air.decode(b"\xfd\x09garbage"), vec![Err(Rejection::Malformed)]);
        let mut flipped = gcs.encode(&heartbeat());
        let n = flipped.len();
        flipped[n - 1] ^= 0xff; // last byte of the signature
        assert_eq!(air.decode(&flipped), vec![Err(Rejection::BadSignature)]);
        assert_eq!(air.counters, Counters { rx_ok: 1, rx_unsigned: 1, rx_bad_signature: 3, rx_malformed: 1, tx: 0 });
        assert_eq!(air.counters.rx_rejected(), 5);
    }

    #[test]
    fn insecure_ends_talk_unsigned() {
        let mut a = Codec::insecure(1, 191);
        let mut b = Codec::insecure(255, 190);
        let bytes = a.encode(&heartbeat());
        assert_eq!(bytes[2] & consts::v2::IFLAG_SIGNED, 0);
        assert!(b.decode(&bytes)[0].is_ok());
        assert!(!b.is_signed());
    }
}
