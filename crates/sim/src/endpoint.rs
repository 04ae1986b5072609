//! The real-time MAVLink endpoint: the simulated PX4 behind a real wire.
//!
//! The codec is the `mavlink` crate's; the wire is any of `groundlink::transport`'s (UDP,
//! TCP or a serial port, the same transports `air` flies on), so one read may carry
//! several frames or part of one and nothing blocks the physics: each loop turn reads what
//! has arrived (waiting at most a few milliseconds), advances the vehicle to the wall clock
//! in 2 ms steps, and sends the replies and the telemetry that fell due. With `udpin` it
//! answers every peer that has sent it something (as PX4 SITL does on 14540); with
//! `udpout` it sends to one address; with `tcpin` it serves one client at a time.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use groundlink::transport::{self, Deframer, Transport, TransportError};
use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;

use common::link::LinkAddress;

use crate::px4::Px4Sim;

/// Physics step of the endpoint, s.
pub const PHYSICS_DT_S: f64 = 0.002;

/// Counters of one endpoint run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EndpointStats {
    pub received: u64,
    pub sent: u64,
    /// Bytes that were not part of a valid frame (line noise, a corrupted frame).
    pub skipped_bytes: u64,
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

/// A PX4-like vehicle on a MAVLink wire.
pub struct Endpoint {
    wire: Box<dyn Transport>,
    frames: Deframer,
    sequence: u8,
    pub stats: EndpointStats,
    /// Messages it refuses pass neither way (see [`Endpoint::set_filter`]).
    filter: Option<LinkFilter>,
}

/// Why the endpoint could not open.
pub type EndpointError = TransportError;

type Result<T> = std::result::Result<T, EndpointError>;

impl Endpoint {
    /// Opens the wire the address names (`udpin:`, `udpout:`, `tcpin:`, `tcpout:`,
    /// `serial:`).
    pub fn open(address: &LinkAddress) -> Result<Endpoint> {
        Ok(Endpoint {
            wire: transport::open(address)?,
            frames: Deframer::default(),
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

    /// The bound local address (none on a serial port).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.wire.local_addr()
    }

    /// Reads what has arrived and hands each whole frame to the autopilot.
    fn receive(&mut self, px4: &mut Px4Sim) {
        // A failed read (a serial adapter unplugged) is a silent link to the vehicle, as
        // on the real one: the companion's messages stop arriving.
        let _ = self.wire.read(self.frames.buffer());
        while let Some((header, msg)) = self.frames.next_message() {
            self.stats.received += 1;
            if self.passes(Direction::In, &msg) {
                px4.handle(&header, &msg);
            }
        }
        self.stats.skipped_bytes = self.frames.skipped_bytes;
    }

    fn send(&mut self, header: MavHeader, msg: &MavMessage) {
        if !self.passes(Direction::Out, msg) {
            return;
        }
        let header = MavHeader { sequence: self.sequence, ..header };
        self.sequence = self.sequence.wrapping_add(1);
        if let Some(bytes) = transport::encode(header, msg)
            && matches!(self.wire.write(&bytes), Ok(true))
        {
            self.stats.sent += 1;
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
            // No sleep: the next read waits for bytes, at most `transport::READ_WAIT`.
        }
    }
}
