//! What the ground-link tests share: a ground station driven by `gcs_tui`'s own state
//! machine and link code, the terminal left out.

use std::net::SocketAddr;

use gcs_tui::app::{App, Key};
use gcs_tui::net::Link;
use groundlink::dialect::ibvs_drone::IbvsMissionState;

pub struct Client {
    pub app: App,
    pub link: Link,
}

impl Client {
    pub fn new(addr: SocketAddr, key: [u8; 32]) -> Client {
        Client { app: App::new(&format!("udp:{addr}"), true), link: Link::open(addr, Some(key)).expect("socket") }
    }

    pub fn pump(&mut self, now: f64) {
        self.link.poll(now, &mut self.app);
        for (c, attempt) in self.app.due_retries(now) {
            self.link.send_command(c, attempt);
        }
        self.app.tick(now);
    }

    pub fn key(&mut self, k: char, now: f64) {
        if let Some(c) = self.app.on_key(Key::Char(k), now) {
            self.link.send_command(c, 0);
        }
    }

    pub fn saw(&self, text: &str) -> bool {
        self.app.events.iter().any(|e| e.text.contains(text))
    }

    pub fn state(&self) -> Option<IbvsMissionState> {
        self.app.status.as_ref().map(|(_, s)| s.state)
    }
}
