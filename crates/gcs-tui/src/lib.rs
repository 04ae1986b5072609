//! The terminal ground station's parts: the state and keys ([`app`]), the screen ([`ui`])
//! and the signed link to `air` ([`net`]). `main.rs` only wires them to a terminal.

pub mod app;
pub mod net;
pub mod ui;
