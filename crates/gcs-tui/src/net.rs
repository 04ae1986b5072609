//! The ground station's end of the link: one UDP socket toward `air`, signed with the
//! shared key. A GCS HEARTBEAT goes out every second whether or not anyone answers, which is
//! how `air` learns where the ground station is and how "no link" keeps trying.
//!
//! [`Session`] is the link without a socket (codec, peer, heartbeat clock): bytes in, bytes
//! out, so the same code serves the binary's tokio socket ([`Link`]) and a test's plain
//! one.

use std::net::SocketAddr;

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

/// The address to bind for talking to `target`: any port, same IP family.
pub fn bind_address(target: SocketAddr) -> &'static str {
    if target.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }
}

/// The link's state and rules, without a socket.
pub struct Session {
    target: SocketAddr,
    codec: Codec,
    next_heartbeat_s: f64,
}

impl Session {
    /// `key`: `None` is `--insecure`.
    pub fn new(target: SocketAddr, key: Option<[u8; 32]>) -> Session {
        // Each ground station signs on its own link id (air's is 1), so two of them at once
        // are two signing streams, and neither one's timestamps look like replays of the other's.
        let link_id = 2 + (std::process::id() % 253) as u8;
        let codec = match key {
            Some(k) => Codec::signed(k, link_id, GCS_SYSTEM, GCS_COMPONENT),
            None => Codec::insecure(GCS_SYSTEM, GCS_COMPONENT),
        };
        Session { target, codec, next_heartbeat_s: 0.0 }
    }

    /// Where `air` is.
    pub fn target(&self) -> SocketAddr {
        self.target
    }

    /// One datagram received from `from`: decoded into the app (anything not from `air`'s
    /// address is ignored); returns whether the app changed.
    pub fn on_datagram(&mut self, bytes: &[u8], from: SocketAddr, now_s: f64, app: &mut App) -> bool {
        if from != self.target {
            return false;
        }
        let mut changed = false;
        for frame in self.codec.decode(bytes) {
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
        changed
    }

    /// The heartbeat's bytes, once a second.
    pub fn heartbeat_due(&mut self, now_s: f64) -> Option<Vec<u8>> {
        if now_s < self.next_heartbeat_s {
            return None;
        }
        self.next_heartbeat_s = now_s + 1.0;
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        Some(self.codec.encode(&hb.into()))
    }

    /// A command's bytes (attempt 0 first, then retransmissions).
    pub fn command(&mut self, c: GroundCommand, attempt: u8) -> Vec<u8> {
        self.codec.encode(&c.to_message(VEHICLE_SYSTEM, groundlink::AIR_COMPONENT, attempt).into())
    }
}

/// The session on a tokio UDP socket: what the binary's event loop awaits.
pub struct Link {
    socket: tokio::net::UdpSocket,
    pub session: Session,
}

impl Link {
    /// Binds the socket (inside a tokio runtime). `key`: `None` is `--insecure`.
    pub async fn open(target: SocketAddr, key: Option<[u8; 32]>) -> Result<Link> {
        let socket = tokio::net::UdpSocket::bind(bind_address(target)).await.context("opening a UDP socket")?;
        Ok(Link { socket, session: Session::new(target, key) })
    }

    /// The next datagram and its sender.
    pub async fn recv(&self, buf: &mut [u8]) -> std::io::Result<(usize, SocketAddr)> {
        self.socket.recv_from(buf).await
    }

    /// Sends bytes to `air`. Nobody listening yet is normal: keep trying.
    pub async fn send(&self, bytes: &[u8]) {
        let _ = self.socket.send_to(bytes, self.session.target()).await;
    }
}
