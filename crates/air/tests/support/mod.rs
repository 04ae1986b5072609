//! What the ground-link tests share: a ground station driven by `gcs_tui`'s own state
//! machine and link session (`gcs_tui::net::Session`), on a plain non-blocking socket
//! instead of the binary's tokio one, the terminal left out.
// Each test file that includes this uses part of it.
#![allow(dead_code)]

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::Command;

use gcs_tui::app::{App, Key};
use gcs_tui::net::{Session, bind_address};
use groundlink::dialect::ibvs_drone::IbvsMissionState;
use tests::{Killed, free_udp_port};

pub struct Client {
    pub app: App,
    pub session: Session,
    socket: UdpSocket,
}

impl Client {
    pub fn new(addr: SocketAddr, key: [u8; 32]) -> Client {
        let socket = UdpSocket::bind(bind_address(addr)).expect("socket");
        socket.set_nonblocking(true).expect("non-blocking");
        Client { app: App::new(&format!("udp:{addr}"), true), session: Session::new(addr, Some(key)), socket }
    }

    fn send(&self, bytes: &[u8]) {
        let _ = self.socket.send_to(bytes, self.session.target());
    }

    /// What the binary's event loop does, once: everything received, the heartbeat when
    /// due, the retries, the tick.
    pub fn pump(&mut self, now: f64) {
        let mut buf = [0u8; 2048];
        while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
            self.session.on_datagram(&buf[..n], from, now, &mut self.app);
        }
        if let Some(hb) = self.session.heartbeat_due(now) {
            self.send(&hb);
        }
        for (c, attempt) in self.app.due_retries(now) {
            let bytes = self.session.command(c, attempt);
            self.send(&bytes);
        }
        self.app.tick(now);
    }

    pub fn key(&mut self, k: char, now: f64) {
        if let Some(c) = self.app.on_key(Key::Char(k), now) {
            let bytes = self.session.command(c, 0);
            self.send(&bytes);
        }
    }

    pub fn saw(&self, text: &str) -> bool {
        self.app.events.iter().any(|e| e.text.contains(text))
    }

    pub fn state(&self) -> Option<IbvsMissionState> {
        self.app.status.as_ref().map(|(_, s)| s.state)
    }
}

/// `air sim --wait-for-gcs` on a free loopback port, with a signing key (and a second,
/// wrong one) in `dir`; its output goes to `dir/air.log`, its run folder to `dir/run`.
pub struct LiveAir {
    pub air: Killed,
    pub addr: SocketAddr,
    pub key: [u8; 32],
    pub wrong: [u8; 32],
    pub json: PathBuf,
}

impl LiveAir {
    pub fn spawn(dir: &Path, max_time_s: u32) -> LiveAir {
        let (key_path, wrong_path) = (dir.join("ground.key"), dir.join("wrong.key"));
        groundlink::key::write_key(&key_path, true).expect("key");
        groundlink::key::write_key(&wrong_path, true).expect("key");
        let key = groundlink::key::read_key(&key_path).expect("key");
        let wrong = groundlink::key::read_key(&wrong_path).expect("key");
        let addr: SocketAddr = format!("127.0.0.1:{}", free_udp_port()).parse().expect("addr");
        let log = std::fs::File::create(dir.join("air.log")).expect("log");
        let json = dir.join("summary.json");
        let child = Command::new(env!("CARGO_BIN_EXE_air"))
            .args(["sim", "--wait-for-gcs", "--headless", "--max-time-s", &max_time_s.to_string()])
            .args(["--ground", &addr.to_string()])
            .arg("--key")
            .arg(&key_path)
            .arg("--run-dir")
            .arg(dir.join("run"))
            .arg("--summary-json")
            .arg(&json)
            .stdout(log.try_clone().expect("log"))
            .stderr(log)
            .spawn()
            .expect("air sim");
        LiveAir { air: Killed(child), addr, key, wrong, json }
    }
}
