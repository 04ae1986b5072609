//! One byte transport for MAVLink, whatever the wire: UDP, TCP or a serial port.
//!
//! The protocol logic (`flight::px4_link`, the simulated PX4's endpoint) sees only
//! [`Transport`]: bytes in, bytes out, never a wait longer than a few milliseconds. What
//! arrives goes through a [`Deframer`], which finds whole MAVLink frames in a datagram or
//! in a byte stream cut anywhere (a UART delivers a frame in pieces, or two frames in one
//! read), so the same code reads all three.
//!
//! | address | what it does |
//! |---|---|
//! | `udpin:HOST:PORT` | binds HOST:PORT, answers whoever sent (PX4 SITL's side of 14540) |
//! | `udpout:HOST:PORT` | sends to HOST:PORT from an ephemeral port |
//! | `tcpout:HOST:PORT` | connects to a MAVLink TCP server, and again when it drops |
//! | `tcpin:HOST:PORT` | listens and serves one client at a time (the simulator's side) |
//! | `serial:DEVICE:BAUD` | a UART (TELEM2 at 921600 on `/dev/ttyTHS1`) or a USB adapter, 8N1, no flow control |

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};

use common::link::LinkAddress;

use crate::AddressError;

/// How long one [`Transport::read`] may wait for bytes.
pub const READ_WAIT: Duration = Duration::from_millis(2);
/// How many UDP peers a `udpin` transport answers at once (the newest are kept).
const MAX_UDP_PEERS: usize = 8;
/// How often a dropped `tcpout` connection is tried again.
const TCP_RETRY: Duration = Duration::from_secs(1);
/// How long one try to connect again may take.
const TCP_RECONNECT_WAIT: Duration = Duration::from_millis(250);

/// Bytes in and out over one wire.
pub trait Transport: Send {
    /// Appends what has arrived to `into`, waiting at most [`READ_WAIT`]; returns how many
    /// bytes came (0: nothing yet). An error means the wire itself failed.
    fn read(&mut self, into: &mut Vec<u8>) -> io::Result<usize>;
    /// Sends `bytes` (whole frames) to the peer. `Ok(false)`: no peer to send to yet
    /// (`udpin` before anyone spoke, `tcpin` before a client connected).
    fn write(&mut self, bytes: &[u8]) -> io::Result<bool>;
    /// What the transport is, for messages: the address it was opened with.
    fn describe(&self) -> String;
    /// The local socket address (a `udpin` or `tcpin` opened on port 0 says which port it
    /// got); none on a serial port.
    fn local_addr(&self) -> Option<SocketAddr> {
        None
    }
}

/// Why a transport could not open.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error(transparent)]
    Address(#[from] AddressError),
    #[error("cannot {what} for {address}: {source}{hint}")]
    Open {
        what: &'static str,
        address: String,
        hint: &'static str,
        #[source]
        source: io::Error,
    },
    #[error(
        "cannot open {address}: {device} does not exist (on a Jetson, TELEM2 is usually /dev/ttyTHS1; a USB adapter /dev/ttyUSB0 or /dev/ttyACM0)"
    )]
    NoDevice { address: String, device: String },
}

/// Opens the transport an address names.
pub fn open(address: &LinkAddress) -> Result<Box<dyn Transport>, TransportError> {
    let text = address.to_string();
    let fail = |what: &'static str, hint: &'static str| {
        let address = text.clone();
        move |source| TransportError::Open { what, address, hint, source }
    };
    Ok(match address {
        LinkAddress::UdpIn { host, port } => {
            let at = crate::resolve(host, *port)?;
            let socket = UdpSocket::bind(at).map_err(fail("listen", " (is another program on that port?)"))?;
            socket.set_read_timeout(Some(READ_WAIT)).map_err(fail("set the read timeout", ""))?;
            Box::new(Udp { socket, fixed_peer: None, peers: Vec::new(), text })
        }
        LinkAddress::UdpOut { host, port } => {
            let to = crate::resolve(host, *port)?;
            let bind = if to.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
            let socket = UdpSocket::bind(bind).map_err(fail("open a UDP socket", ""))?;
            socket.set_read_timeout(Some(READ_WAIT)).map_err(fail("set the read timeout", ""))?;
            Box::new(Udp { socket, fixed_peer: Some(to), peers: Vec::new(), text })
        }
        LinkAddress::TcpOut { host, port } => {
            let to = crate::resolve(host, *port)?;
            let stream = TcpStream::connect_timeout(&to, Duration::from_secs(2))
                .map_err(fail("connect", " (is the MAVLink TCP server running and listening there?)"))?;
            Box::new(Tcp { stream: Some(prepare(stream)?), listener: None, to: Some(to), retry_at: None, text })
        }
        LinkAddress::TcpIn { host, port } => {
            let at = crate::resolve(host, *port)?;
            let listener = TcpListener::bind(at).map_err(fail("listen", " (is another program on that port?)"))?;
            listener.set_nonblocking(true).map_err(fail("make the listener non-blocking", ""))?;
            Box::new(Tcp { stream: None, listener: Some(listener), to: None, retry_at: None, text })
        }
        LinkAddress::Serial { device, baud } => {
            if !std::path::Path::new(device).exists() {
                return Err(TransportError::NoDevice { address: text, device: device.clone() });
            }
            let port = serialport::new(device, *baud)
                .data_bits(serialport::DataBits::Eight)
                .parity(serialport::Parity::None)
                .stop_bits(serialport::StopBits::One)
                .flow_control(serialport::FlowControl::None)
                .timeout(READ_WAIT)
                .open()
                .map_err(|e| TransportError::Open {
                    what: "open the serial port",
                    address: text.clone(),
                    hint: " (is this user in the dialout group, and no other program holding the port?)",
                    source: e.into(),
                })?;
            Box::new(Serial { port, text })
        }
    })
}

fn prepare(stream: TcpStream) -> Result<TcpStream, TransportError> {
    let _ = stream.set_nodelay(true);
    stream.set_read_timeout(Some(READ_WAIT)).map_err(|source| TransportError::Open {
        what: "set the read timeout",
        address: stream.peer_addr().map(|a| a.to_string()).unwrap_or_default(),
        hint: "",
        source,
    })?;
    Ok(stream)
}

fn is_quiet(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted)
}

struct Udp {
    socket: UdpSocket,
    fixed_peer: Option<SocketAddr>,
    peers: Vec<SocketAddr>,
    text: String,
}

impl Transport for Udp {
    fn read(&mut self, into: &mut Vec<u8>) -> io::Result<usize> {
        let mut buf = [0u8; 2048];
        let mut total = 0;
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => {
                    if self.fixed_peer.is_none() && !self.peers.contains(&from) {
                        self.peers.push(from);
                        if self.peers.len() > MAX_UDP_PEERS {
                            self.peers.remove(0);
                        }
                    }
                    into.extend_from_slice(&buf[..n]);
                    total += n;
                    // Everything already waiting, without a second wait.
                    self.socket.set_nonblocking(true)?;
                }
                // ICMP "port unreachable" from a peer that went away shows up as an error
                // on the next read: not a failure of this socket.
                Err(e) if is_quiet(&e) || e.kind() == io::ErrorKind::ConnectionRefused => break,
                Err(e) => {
                    self.socket.set_nonblocking(false)?;
                    return Err(e);
                }
            }
        }
        self.socket.set_nonblocking(false)?;
        Ok(total)
    }

    fn write(&mut self, bytes: &[u8]) -> io::Result<bool> {
        let mut sent = false;
        for to in self.fixed_peer.iter().chain(self.peers.iter()) {
            match self.socket.send_to(bytes, to) {
                Ok(_) => sent = true,
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(e),
            }
        }
        Ok(sent)
    }

    fn describe(&self) -> String {
        self.text.clone()
    }

    fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }
}

struct Tcp {
    stream: Option<TcpStream>,
    /// `tcpin`: where the next client is accepted from.
    listener: Option<TcpListener>,
    /// `tcpout`: where a dropped connection is made again.
    to: Option<SocketAddr>,
    retry_at: Option<Instant>,
    text: String,
}

impl Tcp {
    /// Makes sure there is a connection if one can be had now, without waiting.
    fn connect(&mut self) {
        if self.stream.is_some() {
            return;
        }
        if let Some(listener) = &self.listener {
            if let Ok((s, _)) = listener.accept() {
                let _ = s.set_nonblocking(false);
                self.stream = prepare(s).ok();
            }
        } else if let Some(to) = self.to
            && self.retry_at.is_none_or(|t| Instant::now() >= t)
        {
            self.retry_at = Some(Instant::now() + TCP_RETRY);
            // Long enough for a handshake over a radio or Wi-Fi link; the link is down anyway
            // while this waits.
            if let Ok(s) = TcpStream::connect_timeout(&to, TCP_RECONNECT_WAIT) {
                self.stream = prepare(s).ok();
            }
        }
    }
}

impl Transport for Tcp {
    fn read(&mut self, into: &mut Vec<u8>) -> io::Result<usize> {
        self.connect();
        let Some(stream) = self.stream.as_mut() else {
            std::thread::sleep(READ_WAIT);
            return Ok(0);
        };
        let mut buf = [0u8; 4096];
        match stream.read(&mut buf) {
            // The peer closed: wait for (tcpin) or make (tcpout) the next connection.
            Ok(0) => {
                self.stream = None;
                Ok(0)
            }
            Ok(n) => {
                into.extend_from_slice(&buf[..n]);
                Ok(n)
            }
            Err(e) if is_quiet(&e) => Ok(0),
            Err(_) => {
                self.stream = None;
                Ok(0)
            }
        }
    }

    fn write(&mut self, bytes: &[u8]) -> io::Result<bool> {
        self.connect();
        let Some(stream) = self.stream.as_mut() else { return Ok(false) };
        if stream.write_all(bytes).is_err() {
            self.stream = None;
            return Ok(false);
        }
        Ok(true)
    }

    fn describe(&self) -> String {
        self.text.clone()
    }

    fn local_addr(&self) -> Option<SocketAddr> {
        match (&self.listener, &self.stream) {
            (Some(l), _) => l.local_addr().ok(),
            (None, Some(s)) => s.local_addr().ok(),
            (None, None) => None,
        }
    }
}

struct Serial {
    port: Box<dyn serialport::SerialPort>,
    text: String,
}

impl Transport for Serial {
    fn read(&mut self, into: &mut Vec<u8>) -> io::Result<usize> {
        let mut buf = [0u8; 4096];
        match self.port.read(&mut buf) {
            Ok(n) => {
                into.extend_from_slice(&buf[..n]);
                Ok(n)
            }
            Err(e) if is_quiet(&e) => Ok(0),
            Err(e) => Err(e),
        }
    }

    fn write(&mut self, bytes: &[u8]) -> io::Result<bool> {
        self.port.write_all(bytes)?;
        Ok(true)
    }

    fn describe(&self) -> String {
        self.text.clone()
    }
}

/// MAVLink 1 and 2 start-of-frame markers.
const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// MAVLink 2's incompatibility flag for a signed frame (13 more bytes at the end).
const SIGNED: u8 = 0x01;

/// Finds whole MAVLink frames in bytes that arrive in arbitrary pieces.
///
/// Bytes before a start marker, and frames whose checksum fails, are skipped and counted;
/// a frame cut at the end of a read waits for the rest. MAVLink 1 frames are read too
/// (some radios and old firmware still send them).
#[derive(Debug, Default)]
pub struct Deframer {
    buffer: Vec<u8>,
    /// Frames read whole with a good checksum.
    pub frames: u64,
    /// Bytes thrown away: noise between frames, or frames that failed their checksum.
    pub skipped_bytes: u64,
}

impl Deframer {
    /// The buffer to append arrived bytes to (as [`Transport::read`] does).
    pub fn buffer(&mut self) -> &mut Vec<u8> {
        &mut self.buffer
    }

    /// The next whole, valid message in what has arrived, or `None` until more comes.
    pub fn next_message(&mut self) -> Option<(MavHeader, MavMessage)> {
        loop {
            let start = self.buffer.iter().position(|&b| b == STX_V1 || b == STX_V2);
            let Some(start) = start else {
                self.skip(self.buffer.len());
                return None;
            };
            self.skip(start);
            let b = &self.buffer;
            let (needed, version) = match b[0] {
                STX_V2 if b.len() >= 3 => {
                    (12 + usize::from(b[1]) + if b[2] & SIGNED != 0 { 13 } else { 0 }, MavlinkVersion::V2)
                }
                STX_V1 if b.len() >= 2 => (8 + usize::from(b[1]), MavlinkVersion::V1),
                _ => return None,
            };
            if b.len() < needed {
                return None;
            }
            let mut reader = MavlinkReader::new(&b[..needed]);
            match reader.read_message::<MavMessage>(version) {
                Ok(found) => {
                    self.buffer.drain(..needed);
                    self.frames += 1;
                    return Some(found);
                }
                // A bad checksum, or a marker that was payload: resynchronise one byte on.
                Err(_) => self.skip(1),
            }
        }
    }

    fn skip(&mut self, n: usize) {
        self.buffer.drain(..n);
        self.skipped_bytes += n as u64;
    }
}

/// One message as MAVLink 2 bytes.
pub fn encode(header: MavHeader, msg: &MavMessage) -> Option<Vec<u8>> {
    let mut bytes = Vec::with_capacity(280);
    mavlink::write_v2_msg(&mut bytes, header, msg).ok()?;
    Some(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState, MavType};

    fn heartbeat(seq: u8) -> Vec<u8> {
        let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        });
        encode(MavHeader { system_id: 1, component_id: 1, sequence: seq }, &msg).unwrap()
    }

    #[test]
    fn frames_cut_anywhere_and_run_together_are_all_read() {
        let mut stream = Vec::new();
        for s in 0..5 {
            stream.extend(heartbeat(s));
        }
        for cut in 1..stream.len() {
            let mut d = Deframer::default();
            let mut seqs = Vec::new();
            for piece in [&stream[..cut], &stream[cut..]] {
                d.buffer().extend_from_slice(piece);
                while let Some((h, _)) = d.next_message() {
                    seqs.push(h.sequence);
                }
            }
            assert_eq!(seqs, vec![0, 1, 2, 3, 4], "cut at {cut}");
            assert_eq!(d.skipped_bytes, 0);
        }
    }

    #[test]
    fn noise_and_a_corrupted_frame_are_skipped_and_counted() {
        let mut stream = vec![0x00, 0x42, STX_V2, 0x01];
        let mut bad = heartbeat(7);
        let last = bad.len() - 1;
        bad[last] ^= 0xFF;
        stream.extend(bad);
        stream.extend(heartbeat(8));
        let mut d = Deframer::default();
        d.buffer().extend_from_slice(&stream);
        let (h, msg) = d.next_message().expect("the good frame after the bad one");
        assert_eq!(h.sequence, 8);
        assert!(matches!(msg, MavMessage::HEARTBEAT(_)));
        assert!(d.next_message().is_none());
        assert!(d.skipped_bytes > 4, "{}", d.skipped_bytes);
        assert_eq!(d.frames, 1);
    }

    #[test]
    fn udp_and_tcp_carry_frames_both_ways() {
        // Two ends of each wire on loopback: the listening side learns its peer from
        // the first bytes it hears and answers it.
        for (listen, connect) in [("udpin", "udpout"), ("tcpin", "tcpout")] {
            let probe = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            let port = probe.local_addr().unwrap().port();
            drop(probe);
            let mut server = open(&format!("{listen}:127.0.0.1:{port}").parse().unwrap()).unwrap();
            assert!(!server.write(&heartbeat(0)).unwrap(), "{listen}: no peer yet");
            let mut client = open(&format!("{connect}:127.0.0.1:{port}").parse().unwrap()).unwrap();
            let deadline = Instant::now() + Duration::from_secs(3);
            let mut at_server = Deframer::default();
            while at_server.next_message().is_none() {
                assert!(Instant::now() < deadline, "{listen} heard nothing");
                client.write(&heartbeat(1)).unwrap();
                server.read(at_server.buffer()).unwrap();
            }
            let mut at_client = Deframer::default();
            while at_client.next_message().is_none() {
                assert!(Instant::now() < deadline, "{connect} heard no answer");
                assert!(server.write(&heartbeat(2)).unwrap());
                client.read(at_client.buffer()).unwrap();
            }
        }
    }

    #[test]
    fn tcpout_connects_again_when_the_server_comes_back() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let mut client = open(&format!("tcpout:127.0.0.1:{port}").parse().unwrap()).unwrap();
        let (first, _) = listener.accept().unwrap();
        // The server goes away: the client sees the end of the stream.
        drop(first);
        drop(listener);
        let mut sink = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(3);
        while !client.write(&heartbeat(0)).is_ok_and(|sent| !sent) {
            assert!(Instant::now() < deadline, "the client never noticed the server left");
            let _ = client.read(&mut sink);
        }
        // It comes back on the same port: within a retry period the client is connected.
        let listener = std::net::TcpListener::bind(("127.0.0.1", port)).unwrap();
        listener.set_nonblocking(true).unwrap();
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            assert!(Instant::now() < deadline, "no new connection");
            let _ = client.write(&heartbeat(1));
            if listener.accept().is_ok() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    #[test]
    fn a_missing_serial_device_names_the_usual_ones() {
        let e = open(&"serial:/dev/ttyNOPE9:921600".parse().unwrap()).err().unwrap().to_string();
        assert!(e.contains("/dev/ttyNOPE9 does not exist") && e.contains("/dev/ttyTHS1"), "{e}");
    }
}
