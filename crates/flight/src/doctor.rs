//! `air doctor`: what goes wrong minutes before a flight, checked in order, one line each
//! with ok / warn / FAIL and the fix.
//!
//! The judgement of what was found (PX4's parameters, a camera's frames) is pure and
//! tested here; the probes that find it (the PX4 link, the camera) are small and run
//! against `sim px4` and rendered frames in `crates/air/tests/doctor.rs`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use groundlink::px4;
use groundlink::transport::{self, Deframer};
use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_LONG_DATA, MavAutopilot, MavCmd, MavMessage, MavSeverity, PARAM_REQUEST_READ_DATA,
};
use serde::Serialize;

use common::config::Config;
use common::link::LinkAddress;

use crate::px4_link::{COMPANION_COMPONENT, companion_heartbeat};

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Ok,
    Warn,
    Fail,
}

impl Verdict {
    fn word(self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Warn => "warn",
            Verdict::Fail => "FAIL",
        }
    }
}

/// One checked thing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Line {
    /// What was checked ("config", "camera", "PX4 COM_OF_LOSS_T").
    pub check: String,
    pub verdict: Verdict,
    /// What was found, and what it means for this mission.
    pub found: String,
    /// What to do about it (empty when ok).
    pub fix: String,
}

/// The doctor's findings, in the order checked.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Report {
    pub lines: Vec<Line>,
}

impl Report {
    fn push(&mut self, check: impl Into<String>, verdict: Verdict, found: impl Into<String>, fix: impl Into<String>) {
        self.lines.push(Line { check: check.into(), verdict, found: found.into(), fix: fix.into() });
    }
    pub fn ok(&mut self, check: impl Into<String>, found: impl Into<String>) {
        self.push(check, Verdict::Ok, found, "");
    }
    pub fn warn(&mut self, check: impl Into<String>, found: impl Into<String>, fix: impl Into<String>) {
        self.push(check, Verdict::Warn, found, fix);
    }
    pub fn fail(&mut self, check: impl Into<String>, found: impl Into<String>, fix: impl Into<String>) {
        self.push(check, Verdict::Fail, found, fix);
    }

    /// The worst verdict (ok for an empty report).
    pub fn worst(&self) -> Verdict {
        let rank = |v: Verdict| match v {
            Verdict::Ok => 0,
            Verdict::Warn => 1,
            Verdict::Fail => 2,
        };
        self.lines.iter().map(|l| l.verdict).max_by_key(|v| rank(*v)).unwrap_or(Verdict::Ok)
    }

    /// One line per check: `ok   config: ...`, then `     fix: ...` under a warn or FAIL.
    pub fn text(&self) -> String {
        let mut out = String::new();
        for l in &self.lines {
            let _ = writeln!(out, "{:<4} {}: {}", l.verdict.word(), l.check, l.found);
            if !l.fix.is_empty() {
                let _ = writeln!(out, "     fix: {}", l.fix);
            }
        }
        let (w, f) = (self.count(Verdict::Warn), self.count(Verdict::Fail));
        let _ = writeln!(out, "doctor: {} checks, {w} warn, {f} FAIL", self.lines.len());
        out
    }

    fn count(&self, v: Verdict) -> usize {
        self.lines.iter().filter(|l| l.verdict == v).count()
    }

    /// The one-line summary the ground station shows (short: a STATUSTEXT holds 50
    /// bytes): the worst verdict and the first check that has it.
    pub fn verdict_line(&self) -> String {
        let worst = self.worst();
        match self.lines.iter().find(|l| l.verdict == worst && worst != Verdict::Ok) {
            Some(l) => format!("doctor {}: {}", worst.word(), l.check),
            None => format!("doctor ok: {} checks", self.lines.len()),
        }
    }

    /// What a ground station is told when it connects: the verdict, then each warn and
    /// FAIL line ("check: found", cut to a STATUSTEXT by the link), at their severities.
    pub fn greeting(&self) -> Vec<(MavSeverity, String)> {
        let severity = |v: Verdict| match v {
            Verdict::Ok => MavSeverity::MAV_SEVERITY_INFO,
            Verdict::Warn => MavSeverity::MAV_SEVERITY_WARNING,
            Verdict::Fail => MavSeverity::MAV_SEVERITY_CRITICAL,
        };
        let mut out = vec![(severity(self.worst()), self.verdict_line())];
        for l in self.lines.iter().filter(|l| l.verdict != Verdict::Ok) {
            out.push((severity(l.verdict), format!("{}: {}", l.check, l.found)));
        }
        out
    }
}

/// What the PX4 probe heard.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Px4Facts {
    pub system: u8,
    pub component: u8,
    pub autopilot: String,
    /// AUTOPILOT_VERSION's firmware version, "1.15.4" (none if it did not answer).
    pub firmware: Option<String>,
    /// The parameters that answered, as numbers (integers decoded from PX4's byte-wise
    /// encoding).
    pub params: BTreeMap<String, f64>,
}

/// The parameters the doctor reads (EKF2_AID_MASK for PX4 before v1.14, which had no
/// EKF2_OF_CTRL / EKF2_EV_CTRL).
pub const PARAMS: &[&str] = &[
    "COM_OF_LOSS_T",
    "COM_OBL_RC_ACT",
    "COM_RC_OVERRIDE",
    "EKF2_OF_CTRL",
    "EKF2_EV_CTRL",
    "EKF2_AID_MASK",
    "MAV_0_CONFIG",
    "MAV_0_MODE",
    "MAV_1_CONFIG",
    "MAV_1_MODE",
    "MAV_2_CONFIG",
    "MAV_2_MODE",
];

/// Listens on `address` for an autopilot's heartbeat for at most `timeout`, then asks for
/// AUTOPILOT_VERSION and reads [`PARAMS`] (each asked up to three times). `Ok(None)`: no
/// autopilot was heard.
pub fn probe_px4(address: &LinkAddress, timeout: Duration) -> Result<Option<Px4Facts>> {
    let mut wire = transport::open(address).with_context(|| format!("cannot open {address}"))?;
    let mut frames = Deframer::default();
    let mut seq = 0u8;
    let mut send = |wire: &mut Box<dyn transport::Transport>, msg: &MavMessage| {
        let header = MavHeader { system_id: 1, component_id: COMPANION_COMPONENT, sequence: seq };
        seq = seq.wrapping_add(1);
        if let Some(b) = transport::encode(header, msg) {
            let _ = wire.write(&b);
        }
    };
    let start = Instant::now();
    let mut facts: Option<Px4Facts> = None;
    let mut heard_at = start;
    let mut last_beat = start - Duration::from_secs(2);
    let mut asked: BTreeMap<&str, (u32, Instant)> = BTreeMap::new();
    let mut version_asks = 0u32;
    loop {
        let now = Instant::now();
        if now - last_beat >= Duration::from_secs(1) {
            send(&mut wire, &companion_heartbeat());
            last_beat = now;
        }
        let _ = wire.read(frames.buffer());
        while let Some((h, msg)) = frames.next_message() {
            match (&msg, facts.as_mut()) {
                (MavMessage::HEARTBEAT(hb), None) if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID => {
                    facts = Some(Px4Facts {
                        system: u8::try_from(h.system_id).unwrap_or(u8::MAX),
                        component: h.component_id,
                        autopilot: format!("{:?}", hb.autopilot).trim_start_matches("MAV_AUTOPILOT_").to_string(),
                        ..Default::default()
                    });
                    heard_at = Instant::now();
                }
                (MavMessage::AUTOPILOT_VERSION(v), Some(f)) => {
                    let [major, minor, patch, _] = v.flight_sw_version.to_be_bytes();
                    f.firmware = Some(format!("{major}.{minor}.{patch}"));
                }
                (MavMessage::PARAM_VALUE(p), Some(f)) => {
                    f.params.insert(px4::param_name(&p.param_id), px4::param_number(p.param_value, p.param_type));
                }
                _ => {}
            }
        }
        let Some(f) = facts.as_ref() else {
            if now - start >= timeout {
                return Ok(None);
            }
            continue;
        };
        let target = (f.system, f.component);
        let now = Instant::now();
        if f.firmware.is_none() && version_asks < 3 && now - heard_at >= Duration::from_millis(300) * version_asks {
            version_asks += 1;
            send(&mut wire, &request_version(target));
        }
        let mut pending = false;
        for name in PARAMS {
            if f.params.contains_key(*name) {
                continue;
            }
            let (tries, at) = asked.get(name).copied().unwrap_or((0, now - Duration::from_secs(1)));
            if tries < 3 {
                pending = true;
                if now - at >= Duration::from_millis(400) {
                    send(&mut wire, &read_param(target, name));
                    asked.insert(name, (tries + 1, now));
                }
            } else if now - at < Duration::from_millis(400) {
                pending = true;
            }
        }
        let version_pending = f.firmware.is_none() && (version_asks < 3 || now - heard_at < Duration::from_secs(1));
        if !pending && !version_pending {
            return Ok(facts);
        }
    }
}

fn request_version((system, component): (u8, u8)) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: system,
        target_component: component,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: 148.0,
        ..Default::default()
    })
}

fn read_param((system, component): (u8, u8), name: &str) -> MavMessage {
    MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: system,
        target_component: component,
        param_id: px4::param_id(name),
    })
}

/// The fastest the mission flies, m/s (what a setpoint left standing can carry it at).
fn top_speed(config: &Config) -> f64 {
    let s = &config.ibvs.saturation;
    [s.forward_m_s, s.lateral_m_s, config.mission.pass_speed_m_s, config.mission.relocate_speed_m_s]
        .into_iter()
        .fold(0.0, f64::max)
}

/// Judges what the probe heard, for a mission flown over `link`.
pub fn judge_px4(facts: &Px4Facts, link: &LinkAddress, config: &Config, report: &mut Report) {
    report.ok(
        "PX4 heard",
        format!(
            "{} autopilot, system {} component {}, firmware {}",
            facts.autopilot,
            facts.system,
            facts.component,
            facts.firmware.as_deref().unwrap_or("not reported")
        ),
    );
    if facts.autopilot != "PX4" {
        report.warn(
            "PX4 autopilot",
            format!("the autopilot says it is {}, not PX4", facts.autopilot),
            "air speaks PX4's offboard protocol (modes, COM_OF_LOSS_T); fly it on PX4",
        );
    }
    let p = |name: &str| facts.params.get(name).copied();
    let speed = top_speed(config);
    match p("COM_OF_LOSS_T") {
        None => report.warn(
            "PX4 COM_OF_LOSS_T",
            "not answered",
            "read it by hand (QGroundControl, Parameters): it must be 1 s or less",
        ),
        Some(t) if t > 2.0 => report.fail(
            "PX4 COM_OF_LOSS_T",
            format!(
                "{t:.1} s: if air stops, PX4 flies its last setpoint for {t:.1} s before the offboard failsafe, up to {:.1} m at {speed:.1} m/s",
                t * speed
            ),
            "param set COM_OF_LOSS_T 1 (PX4's default; the README's PX4 section)",
        ),
        Some(t) if t > 1.0 => report.warn(
            "PX4 COM_OF_LOSS_T",
            format!("{t:.1} s: up to {:.1} m flown on a stale setpoint before the failsafe", t * speed),
            "param set COM_OF_LOSS_T 1",
        ),
        Some(t) if t < 0.2 => report.warn(
            "PX4 COM_OF_LOSS_T",
            format!("{t:.2} s: shorter than a few setpoint periods; one late packet triggers the failsafe"),
            "param set COM_OF_LOSS_T 0.5 (or 1, PX4's default)",
        ),
        Some(t) => report.ok(
            "PX4 COM_OF_LOSS_T",
            format!("{t:.1} s: at most {:.1} m on a stale setpoint before the failsafe", t * speed),
        ),
    }
    judge_loss_action(p("COM_OBL_RC_ACT"), report);
    match p("COM_RC_OVERRIDE") {
        None => report.ok("PX4 COM_RC_OVERRIDE", "not in this PX4: a pilot takes over with the mode switch"),
        Some(v) if (v as i64) & 2 != 0 => {
            report.ok("PX4 COM_RC_OVERRIDE", format!("{v:.0}: moving the sticks takes over from offboard"))
        }
        Some(v) => report.ok(
            "PX4 COM_RC_OVERRIDE",
            format!("{v:.0}: sticks do not take over in offboard; a pilot takes over with the mode switch"),
        ),
    }
    judge_aiding(p("EKF2_OF_CTRL"), p("EKF2_EV_CTRL"), p("EKF2_AID_MASK"), report);
    judge_mavlink_ports(facts, link, report);
}

fn judge_loss_action(v: Option<f64>, report: &mut Report) {
    const CHECK: &str = "PX4 COM_OBL_RC_ACT";
    let Some(v) = v else {
        return report.warn(CHECK, "not answered (a PX4 that renamed it?)", "check the offboard loss action by hand");
    };
    let fix = "param set COM_OBL_RC_ACT 5 (Hold) or 4 (Land)";
    match v as i64 {
        0 => report.ok(CHECK, "0, Position: on offboard loss PX4 holds position on its flow estimate"),
        4 => report.ok(CHECK, "4, Land: on offboard loss PX4 lands where it is"),
        5 => report.ok(CHECK, "5, Hold: on offboard loss PX4 holds position"),
        1 => report.warn(CHECK, "1, Altitude: on offboard loss PX4 holds height only and drifts", fix),
        2 => report.warn(CHECK, "2, Stabilized: on offboard loss PX4 holds attitude only and drifts", fix),
        3 => report.warn(
            CHECK,
            "3, Return: needs a global position, which a GPS-denied vehicle lacks; PX4 falls back to Land",
            fix,
        ),
        6 => report.fail(CHECK, "6, Terminate: on offboard loss PX4 cuts the motors; the vehicle falls", fix),
        7 => report.fail(CHECK, "7, Disarm: on offboard loss PX4 stops the motors in the air", fix),
        other => report.warn(CHECK, format!("{other}: a value this PX4 version may not know"), fix),
    }
}

fn judge_aiding(of: Option<f64>, ev: Option<f64>, aid_mask: Option<f64>, report: &mut Report) {
    const CHECK: &str = "PX4 EKF2 aiding";
    let fix = "param set EKF2_OF_CTRL 1 with a flow sensor and range finder, or EKF2_EV_CTRL 5 with a VIO camera";
    let (flow, vision) = match (of, ev, aid_mask) {
        (None, None, Some(mask)) => {
            let m = mask as i64;
            (m & 2 != 0, m & (8 | 256) != 0)
        }
        (None, None, None) => {
            return report.warn(CHECK, "EKF2_OF_CTRL, EKF2_EV_CTRL not answered", fix);
        }
        (of, ev, _) => (of.is_some_and(|v| v >= 1.0), ev.is_some_and(|v| (v as i64) & (1 | 4) != 0)),
    };
    match (flow, vision) {
        (true, true) => report.ok(CHECK, "optical flow and external vision fused: velocity without GPS"),
        (true, false) => report.ok(CHECK, "optical flow fused (EKF2_OF_CTRL): velocity without GPS"),
        (false, true) => report.ok(CHECK, "external vision fused (EKF2_EV_CTRL): velocity without GPS"),
        (false, false) => report.fail(
            CHECK,
            "neither optical flow nor external vision is fused: without GPS PX4 has no local position and refuses offboard",
            fix,
        ),
    }
}

/// PX4's MAV_x_CONFIG port names.
fn port_name(config: i64) -> String {
    match config {
        0 => "disabled".into(),
        101 => "TELEM 1".into(),
        102 => "TELEM 2".into(),
        103 => "TELEM 3".into(),
        104 => "TELEM/SERIAL 4".into(),
        201 => "GPS 1".into(),
        202 => "GPS 2".into(),
        300 => "Radio controller".into(),
        1000 => "Ethernet".into(),
        other => format!("port {other}"),
    }
}

/// PX4's MAV_x_MODE names.
fn mode_name(mode: i64) -> &'static str {
    match mode {
        0 => "Normal",
        1 => "Custom",
        2 => "Onboard",
        3 => "OSD",
        4 => "Magic",
        5 => "Config",
        7 => "Minimal",
        8 => "External Vision",
        10 => "Gimbal",
        11 => "Onboard Low Bandwidth",
        _ => "another mode",
    }
}

fn judge_mavlink_ports(facts: &Px4Facts, link: &LinkAddress, report: &mut Report) {
    const CHECK: &str = "PX4 MAVLink ports";
    let instances: Vec<(usize, i64, i64)> = (0..3)
        .filter_map(|i| {
            let c = facts.params.get(&format!("MAV_{i}_CONFIG"))?;
            let m = facts.params.get(&format!("MAV_{i}_MODE")).copied().unwrap_or(0.0);
            Some((i, *c as i64, m as i64))
        })
        .collect();
    let list = instances
        .iter()
        .map(|&(i, c, m)| {
            if c == 0 {
                format!("MAV_{i} disabled")
            } else {
                format!("MAV_{i} on {} in {}", port_name(c), mode_name(m))
            }
        })
        .collect::<Vec<_>>()
        .join(", ");
    if instances.is_empty() {
        return report.warn(CHECK, "MAV_x_CONFIG not answered", "check MAV_1_CONFIG and MAV_1_MODE by hand");
    }
    let serial = matches!(link, LinkAddress::Serial { .. });
    if !serial {
        return report.ok(CHECK, format!("link over {link} (Ethernet or SITL), no serial port needed; {list}"));
    }
    let on_serial: Vec<&(usize, i64, i64)> = instances.iter().filter(|(_, c, _)| (101..=104).contains(c)).collect();
    match on_serial.iter().find(|(_, _, m)| *m == 2) {
        Some((i, c, _)) => report
            .ok(CHECK, format!("MAV_{i} serves {} in Onboard mode, as a companion link wants; {list}", port_name(*c))),
        None => report.warn(
            CHECK,
            format!("no serial instance in Onboard mode: Normal streams fewer messages, at lower rates; {list}"),
            "param set MAV_1_CONFIG 102 (TELEM 2), MAV_1_MODE 2 (Onboard), SER_TEL2_BAUD 921600, then reboot PX4",
        ),
    }
}

/// What a camera delivered during the doctor's look at it.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFacts {
    pub frames: usize,
    pub seconds: f64,
    pub width: usize,
    pub height: usize,
    /// Share of pixels at 250 or more in the last frame's luma.
    pub saturated: f64,
    /// Mean luma of the last frame, 0..=255.
    pub mean_luma: f64,
}

/// Judges the camera against the intrinsics it will be flown with.
pub fn judge_camera(
    facts: &CameraFacts,
    source: &str,
    intrinsics_size: (u32, u32),
    intrinsics_name: &str,
    expected_hz: f64,
    report: &mut Report,
) {
    let (iw, ih) = (intrinsics_size.0 as usize, intrinsics_size.1 as usize);
    if facts.frames == 0 {
        return report.fail(
            "camera",
            format!("{source} opened but gave no frame in {:.0} s", facts.seconds),
            "check the device (v4l2-ctl --list-devices), the cable, and that no other program holds it",
        );
    }
    if (facts.width, facts.height) != (iw, ih) {
        report.fail(
            "camera size",
            format!(
                "{source} gives {}x{} images but the intrinsics ({intrinsics_name}) are for {iw}x{ih}",
                facts.width, facts.height
            ),
            format!(
                "set the camera to {iw}x{ih}, or calibrate it at {}x{} with `calib intrinsics`",
                facts.width, facts.height
            ),
        );
    } else {
        report.ok("camera size", format!("{source}: {}x{}, as the intrinsics", facts.width, facts.height));
    }
    let rate = if facts.seconds > 0.0 { (facts.frames.saturating_sub(1)) as f64 / facts.seconds } else { 0.0 };
    if facts.frames >= 3 && rate < 0.8 * expected_hz {
        report.warn(
            "camera rate",
            format!("{rate:.1} frames/s, {expected_hz:.0} expected (runtime.camera_rate_hz)"),
            "lower the resolution or exposure time, or set runtime.camera_rate_hz to what the camera gives",
        );
    } else if facts.frames >= 3 {
        report.ok("camera rate", format!("{rate:.1} frames/s ({expected_hz:.0} expected)"));
    } else {
        report.ok("camera rate", format!("a finite source: {} frame(s)", facts.frames));
    }
    if facts.saturated > 0.25 {
        report.warn(
            "camera exposure",
            format!("{:.0} % of the image saturated", facts.saturated * 100.0),
            "lower the exposure or gain; a tag's white border must not bloom into its bits",
        );
    } else if facts.mean_luma < 25.0 {
        report.warn(
            "camera exposure",
            format!("mean brightness {:.0} of 255: too dark", facts.mean_luma),
            "raise the exposure or light the room",
        );
    } else {
        report.ok(
            "camera exposure",
            format!("mean brightness {:.0} of 255, {:.1} % saturated", facts.mean_luma, facts.saturated * 100.0),
        );
    }
}

/// Share of saturated pixels and the mean of a luma image.
pub fn exposure(luma: &[u8]) -> (f64, f64) {
    if luma.is_empty() {
        return (0.0, 0.0);
    }
    let n = luma.len() as f64;
    let sat = luma.iter().filter(|&&v| v >= 250).count() as f64 / n;
    let mean = luma.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    (sat, mean)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts(params: &[(&str, f64)]) -> Px4Facts {
        Px4Facts {
            system: 1,
            component: 1,
            autopilot: "PX4".into(),
            firmware: Some("1.15.4".into()),
            params: params.iter().map(|(n, v)| (n.to_string(), *v)).collect(),
        }
    }

    fn px4_defaults() -> Vec<(&'static str, f64)> {
        vec![
            ("COM_OF_LOSS_T", 1.0),
            ("COM_OBL_RC_ACT", 0.0),
            ("COM_RC_OVERRIDE", 1.0),
            ("EKF2_OF_CTRL", 1.0),
            ("EKF2_EV_CTRL", 0.0),
            ("MAV_0_CONFIG", 101.0),
            ("MAV_0_MODE", 0.0),
            ("MAV_1_CONFIG", 0.0),
            ("MAV_1_MODE", 2.0),
        ]
    }

    fn judged(params: &[(&str, f64)], link: &str) -> Report {
        let mut r = Report::default();
        judge_px4(&facts(params), &link.parse().unwrap(), &Config::default(), &mut r);
        r
    }

    fn line<'a>(r: &'a Report, check: &str) -> &'a Line {
        r.lines.iter().find(|l| l.check == check).unwrap_or_else(|| panic!("no {check} in {}", r.text()))
    }

    #[test]
    fn px4_s_defaults_over_udp_are_all_ok() {
        let r = judged(&px4_defaults(), "udpin:0.0.0.0:14540");
        assert_eq!(r.worst(), Verdict::Ok, "{}", r.text());
        assert!(r.verdict_line().starts_with("doctor ok"), "{}", r.verdict_line());
    }

    #[test]
    fn a_long_offboard_loss_timeout_fails_and_says_how_far_it_flies() {
        let mut p = px4_defaults();
        p[0].1 = 10.0;
        let r = judged(&p, "udpin:0.0.0.0:14540");
        let l = line(&r, "PX4 COM_OF_LOSS_T");
        assert_eq!(l.verdict, Verdict::Fail);
        assert!(l.found.contains("10.0 s") && l.found.contains("10.0 m at 1.0 m/s"), "{}", l.found);
        assert!(l.fix.contains("COM_OF_LOSS_T 1"), "{}", l.fix);
        assert_eq!(r.verdict_line(), "doctor FAIL: PX4 COM_OF_LOSS_T");
        let g = r.greeting();
        assert_eq!(g[0], (MavSeverity::MAV_SEVERITY_CRITICAL, "doctor FAIL: PX4 COM_OF_LOSS_T".to_string()));
        assert!(g[1].1.starts_with("PX4 COM_OF_LOSS_T: 10.0 s"), "{g:?}");
        p[0].1 = 1.5;
        assert_eq!(line(&judged(&p, "udpin:0.0.0.0:14540"), "PX4 COM_OF_LOSS_T").verdict, Verdict::Warn);
    }

    #[test]
    fn loss_actions_that_drop_the_vehicle_fail() {
        for (v, want) in
            [(0.0, Verdict::Ok), (3.0, Verdict::Warn), (4.0, Verdict::Ok), (6.0, Verdict::Fail), (7.0, Verdict::Fail)]
        {
            let mut p = px4_defaults();
            p[1].1 = v;
            assert_eq!(line(&judged(&p, "udpin:0.0.0.0:14540"), "PX4 COM_OBL_RC_ACT").verdict, want, "{v}");
        }
    }

    #[test]
    fn no_gps_denied_aiding_fails_and_older_px4_s_mask_is_read() {
        let mut p = px4_defaults();
        p[3].1 = 0.0;
        assert_eq!(line(&judged(&p, "udpin:0.0.0.0:14540"), "PX4 EKF2 aiding").verdict, Verdict::Fail);
        p[4].1 = 5.0;
        assert_eq!(line(&judged(&p, "udpin:0.0.0.0:14540"), "PX4 EKF2 aiding").verdict, Verdict::Ok);
        let old = [("EKF2_AID_MASK", 2.0)];
        assert_eq!(line(&judged(&old, "udpin:0.0.0.0:14540"), "PX4 EKF2 aiding").verdict, Verdict::Ok);
        let old = [("EKF2_AID_MASK", 1.0)];
        assert_eq!(line(&judged(&old, "udpin:0.0.0.0:14540"), "PX4 EKF2 aiding").verdict, Verdict::Fail);
    }

    #[test]
    fn a_serial_link_wants_an_onboard_instance_on_a_telem_port() {
        let r = judged(&px4_defaults(), "serial:/dev/ttyTHS1:921600");
        let l = line(&r, "PX4 MAVLink ports");
        assert_eq!(l.verdict, Verdict::Warn, "{}", r.text());
        assert!(l.fix.contains("MAV_1_CONFIG 102"), "{}", l.fix);
        let mut p = px4_defaults();
        p[7].1 = 102.0;
        let l = judged(&p, "serial:/dev/ttyTHS1:921600");
        assert_eq!(line(&l, "PX4 MAVLink ports").verdict, Verdict::Ok, "{}", l.text());
    }

    #[test]
    fn a_camera_of_another_size_fails_naming_both() {
        let f = CameraFacts { frames: 30, seconds: 1.0, width: 640, height: 480, saturated: 0.0, mean_luma: 120.0 };
        let mut r = Report::default();
        judge_camera(&f, "/dev/video0", (1280, 720), "cam.yaml", 30.0, &mut r);
        let l = line(&r, "camera size");
        assert_eq!(l.verdict, Verdict::Fail);
        assert!(l.found.contains("640x480") && l.found.contains("1280x720"), "{}", l.found);
        let f = CameraFacts { mean_luma: 10.0, ..f };
        let mut r = Report::default();
        judge_camera(&f, "/dev/video0", (640, 480), "cam.yaml", 30.0, &mut r);
        assert_eq!(line(&r, "camera exposure").verdict, Verdict::Warn);
        assert_eq!(line(&r, "camera rate").verdict, Verdict::Ok, "{}", r.text());
    }

    #[test]
    fn exposure_counts_saturation_and_brightness() {
        assert_eq!(exposure(&[255, 255, 0, 0]), (0.5, 127.5));
        assert_eq!(exposure(&[]), (0.0, 0.0));
    }
}
