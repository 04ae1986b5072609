//! The ground station's end of the link: one UDP socket toward `air`, signed with the
//! shared key. A GCS HEARTBEAT goes out every second whether or not anyone answers, which is
//! how `air` learns where the ground station is and how "no link" keeps trying.

use std::net::{SocketAddr, UdpSocket};

use anyhow::{Context, Result};
use mavlink::dialects::common::{HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType};

use groundlink::{Codec, GCS_COMPONENT, GCS_SYSTEM, GroundCommand, VEHICLE_SYSTEM};

use crate::app::App;

/// Parses `udp:HOST:PORT`.
pub fn parse_connect(text: &str) -> Result<SocketAddr> {
    let rest = text
        .strip_prefix("udp:")
        .with_context(|| format!("--connect {text}: expected udp:HOST:PORT (e.g. udp:127.0.0.1:14600)"))?;
    groundlink::parse_socket_addr(rest).with_context(|| format!("--connect {text}"))
}

/// The socket, the codec and the heartbeat clock.
pub struct Link {
    socket: UdpSocket,
    target: SocketAddr,
    codec: Codec,
    next_heartbeat_s: f64,
}

impl Link {
    /// `key`: `None` is `--insecure`.
    pub fn open(target: SocketAddr, key: Option<[u8; 32]>) -> Result<Link> {
        let bind = if target.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
        let socket = UdpSocket::bind(bind).context("opening a UDP socket")?;
        socket.set_nonblocking(true)?;
        // Each ground station signs on its own link id (air's is 1), so two of them at once
        // are two signing streams, and neither one's timestamps look like replays of the other's.
        let link_id = 2 + (std::process::id() % 253) as u8;
        let codec = match key {
            Some(k) => Codec::signed(k, link_id, GCS_SYSTEM, GCS_COMPONENT),
            None => Codec::insecure(GCS_SYSTEM, GCS_COMPONENT),
        };
        Ok(Link { socket, target, codec, next_heartbeat_s: 0.0 })
    }

    /// Receives everything waiting and sends the heartbeat when due; returns whether the
    /// app changed.
    pub fn poll(&mut self, now_s: f64, app: &mut App) -> bool {
        let mut changed = false;
        let mut buf = [0u8; 2048];
        while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
            if from != self.target {
                continue;
            }
            for frame in self.codec.decode(&buf[..n]) {
                changed = true;
                match frame {
                    Ok((h, msg)) if h.system_id == u32::from(VEHICLE_SYSTEM) => {
                        app.on_message(now_s, h.component_id, h.sequence, &msg)
                    }
                    Ok(_) => {}
                    Err(r) => app.on_rejected(r, now_s),
                }
            }
            app.rx = self.codec.counters;
        }
        if now_s >= self.next_heartbeat_s {
            self.next_heartbeat_s = now_s + 1.0;
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            });
            self.send(hb);
        }
        changed
    }

    /// Sends a command (attempt 0 first, then retransmissions).
    pub fn send_command(&mut self, c: GroundCommand, attempt: u8) {
        self.send(c.to_message(VEHICLE_SYSTEM, groundlink::AIR_COMPONENT, attempt));
    }

    fn send(&mut self, m: MavMessage) {
        let bytes = self.codec.encode(&m.into());
        // Nobody listening yet is normal: keep trying.
        let _ = self.socket.send_to(&bytes, self.target);
    }
}
