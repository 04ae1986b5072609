//! The real-time MAVLink endpoint: the simulated PX4 behind a real UDP socket.
//!
//! The codec is the `mavlink` crate's; the transport is a plain `UdpSocket`, so one
//! datagram may carry several frames and nothing blocks the physics: each loop turn reads
//! what has arrived, advances the vehicle to the wall clock in 2 ms steps, and sends the
//! replies and the telemetry that fell due. With `udpin` it answers every peer that has
//! sent it something (as PX4 SITL does on 14540); with `udpout` it sends to one address.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};

use common::link::LinkAddress;

use crate::px4::Px4Sim;

/// Physics step of the endpoint, s.
pub const PHYSICS_DT_S: f64 = 0.002;

/// Counters of one endpoint run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EndpointStats {
    pub received: u64,
    pub sent: u64,
    pub bad_datagrams: u64,
}

/// Which way a message goes through the endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the companion to the autopilot.
    In,
    /// From the autopilot to the companion.
    Out,
}

/// Decides whether a message passes (true) or is lost (false): fault injection.
pub type LinkFilter = Box<dyn FnMut(Direction, &MavMessage) -> bool + Send>;

/// A PX4-like vehicle on a UDP socket.
pub struct Endpoint {
    socket: UdpSocket,
    fixed_peer: Option<SocketAddr>,
    peers: Vec<SocketAddr>,
    sequence: u8,
    pub stats: EndpointStats,
    /// Messages it refuses pass neither way (see [`Endpoint::set_filter`]).
    filter: Option<LinkFilter>,
}

/// Why the endpoint could not open.
#[derive(Debug, thiserror::Error)]
pub enum EndpointError {
    #[error(transparent)]
    Address(#[from] groundlink::AddressError),
    #[error("cannot {what} (is another simulator running?)")]
    Socket {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the simulator serves UDP only; use udpin:HOST:PORT or udpout:HOST:PORT")]
    NotUdp,
}

type Result<T> = std::result::Result<T, EndpointError>;

fn socket_error(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> EndpointError {
    let what = what.into();
    move |source| EndpointError::Socket { what, source }
}

impl Endpoint {
    /// Opens the socket for `udpin:` (bind) or `udpout:` (send to).
    pub fn open(address: &LinkAddress) -> Result<Endpoint> {
        let (socket, fixed_peer) = match address {
            LinkAddress::UdpIn { host, port } => {
                let a = groundlink::resolve(host, *port)?;
                (UdpSocket::bind(a).map_err(socket_error(format!("listen on {address}")))?, None)
            }
            LinkAddress::UdpOut { host, port } => {
                let a = groundlink::resolve(host, *port)?;
                let bind = if a.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
                (UdpSocket::bind(bind).map_err(socket_error("open a UDP socket"))?, Some(a))
            }
            LinkAddress::Serial { .. } => return Err(EndpointError::NotUdp),
        };
        socket.set_nonblocking(true).map_err(socket_error("make the socket non-blocking"))?;
        Ok(Endpoint {
            socket,
            fixed_peer,
            peers: Vec::new(),
            sequence: 0,
            stats: EndpointStats::default(),
            filter: None,
        })
    }

    /// Loses every message, either way, for which `filter` says false (a link outage, a
    /// missing heartbeat); the rest pass as before.
    pub fn set_filter(&mut self, filter: LinkFilter) {
        self.filter = Some(filter);
    }

    fn passes(&mut self, direction: Direction, msg: &MavMessage) -> bool {
        self.filter.as_mut().is_none_or(|f| f(direction, msg))
    }

    /// The bound local address.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        self.socket.local_addr().map_err(socket_error("read the local address"))
    }

    /// Reads every datagram waiting and hands each frame to the autopilot.
    fn receive(&mut self, px4: &mut Px4Sim) {
        let mut buf = [0u8; 2048];
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => {
                    if self.fixed_peer.is_none() && !self.peers.contains(&from) {
                        self.peers.push(from);
                        if self.peers.len() > 8 {
                            self.peers.remove(0);
                        }
                    }
                    let mut reader = MavlinkReader::new(&buf[..n]);
                    let mut any = false;
                    while let Ok((header, msg)) = reader.read_message::<MavMessage>(MavlinkVersion::V2) {
                        any = true;
                        self.stats.received += 1;
                        if self.passes(Direction::In, &msg) {
                            px4.handle(&header, &msg);
                        }
                    }
                    if !any {
                        self.stats.bad_datagrams += 1;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // ICMP "port unreachable" from a peer that went away shows up here: ignore.
                Err(_) => break,
            }
        }
    }

    fn send(&mut self, header: MavHeader, msg: &MavMessage) {
        if !self.passes(Direction::Out, msg) {
            return;
        }
        let mut out = Vec::with_capacity(280);
        let header = MavHeader { sequence: self.sequence, ..header };
        self.sequence = self.sequence.wrapping_add(1);
        if mavlink::write_v2_msg(&mut out, header, msg).is_err() {
            return;
        }
        let targets: Vec<SocketAddr> = self.fixed_peer.into_iter().chain(self.peers.iter().copied()).collect();
        for t in targets {
            if self.socket.send_to(&out, t).is_ok() {
                self.stats.sent += 1;
            }
        }
    }

    /// Runs the vehicle in real time until `stop` returns true (checked every loop turn)
    /// or `duration` passes. `on_event` sees every STATUSTEXT the autopilot emits.
    pub fn run(
        &mut self,
        px4: &mut Px4Sim,
        duration: Option<Duration>,
        mut stop: impl FnMut(&mut Px4Sim) -> bool,
        mut on_event: impl FnMut(&str),
    ) {
        let start = Instant::now();
        loop {
            self.receive(px4);
            let wall = start.elapsed().as_secs_f64();
            while px4.now_s() + PHYSICS_DT_S <= wall {
                px4.step(PHYSICS_DT_S);
                let header = px4.mav_header();
                for m in px4.drain_outbox().iter().chain(px4.due_telemetry().iter()) {
                    if let MavMessage::STATUSTEXT(t) = m {
                        on_event(t.text.to_str().unwrap_or("").trim_end_matches('\0'));
                    }
                    self.send(header, m);
                }
            }
            // Acks for commands received this turn go out at once.
            let header = px4.mav_header();
            for m in px4.drain_outbox() {
                if let MavMessage::STATUSTEXT(t) = &m {
                    on_event(t.text.to_str().unwrap_or("").trim_end_matches('\0'));
                }
                self.send(header, &m);
            }
            if stop(px4) || duration.is_some_and(|d| start.elapsed() >= d) {
                break;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}
