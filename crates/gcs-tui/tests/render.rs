//! Render tests with ratatui's TestBackend: the main screen, the help overlay, the confirm
//! prompt, "no link", NO_COLOR and a terminal too small. Snapshots live in
//! tests/snapshots/*.txt; after an intended change of the screen, regenerate them with
//! `UPDATE_SNAPSHOTS=1 cargo test -p gcs-tui --test render` and review the diff.

use mavlink::dialects::common::{
    ATTITUDE_DATA, EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavLandedState, MavMessage,
    MavModeFlag, MavSeverity, STATUSTEXT_DATA, SYS_STATUS_DATA,
};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::buffer::Buffer;
use ratatui::style::Color;

use gcs_tui::app::{App, Key};
use gcs_tui::ui::{Theme, draw};
use groundlink::dialect::ibvs_drone::{
    IBVS_AVOIDANCE_DATA, IBVS_LINK_STATS_DATA, IBVS_MISSION_STATUS_DATA, IbvsAvoidDecision, IbvsMissionState,
    MavMessage as Ibvs,
};
use groundlink::{AIR_COMPONENT, AUTOPILOT_COMPONENT, GroundMessage};

/// A ground station that has watched 10 s of a mission tracking tag 0 with a LEFT obstacle.
fn flying_app(signed: bool) -> App {
    let mut app = App::new("udp:127.0.0.1:14600", signed);
    let mut seqs = [0u8; 256];
    let mut feed = |app: &mut App, t: f64, comp: u8, m: GroundMessage| {
        let seq = &mut seqs[usize::from(comp)];
        app.on_message(t, comp, *seq, &m);
        *seq = seq.wrapping_add(1);
    };
    let texts = [(20, "takeoff"), (45, "tracking tag 0"), (70, "avoid: LOCKED (LEFT)")];
    for i in 0..=100 {
        let t = f64::from(i) * 0.1;
        let k = (-0.3 * t).exp() as f32;
        let status = IBVS_MISSION_STATUS_DATA {
            time_boot_ms: (t * 1000.0) as u32,
            elapsed_ms: (t * 1000.0) as u32,
            error: [0.2 * k, -0.1 * k, 0.05 * k, 0.3 * k],
            error_norm: 0.38 * k,
            command: [0.3, -0.1, 0.0, 0.05],
            target_id: 0,
            state: IbvsMissionState::IBVS_MISSION_STATE_TRACK,
            gate: 1,
            gate_count: 2,
            tracking: 1,
            waiting_for_start: 0,
        };
        feed(&mut app, t, AIR_COMPONENT, Ibvs::IBVS_MISSION_STATUS(status).into());
        let avoid = IBVS_AVOIDANCE_DATA {
            time_boot_ms: (t * 1000.0) as u32,
            centroid_x: 0.25,
            centroid_y: 0.6,
            white_fraction: 0.18,
            depth_rate_hz: 10.0,
            camera_rate_hz: 30.0,
            decision: IbvsAvoidDecision::IBVS_AVOID_DECISION_LEFT,
            locked: 1,
        };
        feed(&mut app, t, AIR_COMPONENT, Ibvs::IBVS_AVOIDANCE(avoid).into());
        if i % 10 == 0 {
            let hb = HEARTBEAT_DATA {
                base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                custom_mode: groundlink::px4::custom_mode(6, 0),
                ..Default::default()
            };
            feed(&mut app, t, AUTOPILOT_COMPONENT, MavMessage::HEARTBEAT(hb).into());
            feed(&mut app, t, AIR_COMPONENT, MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()).into());
            let sys = SYS_STATUS_DATA { voltage_battery: 16_300, battery_remaining: 87, ..Default::default() };
            feed(&mut app, t, AUTOPILOT_COMPONENT, MavMessage::SYS_STATUS(sys).into());
            let ext =
                EXTENDED_SYS_STATE_DATA { landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR, ..Default::default() };
            feed(&mut app, t, AUTOPILOT_COMPONENT, MavMessage::EXTENDED_SYS_STATE(ext).into());
            let stats = IBVS_LINK_STATS_DATA {
                ground_rx_ok: i,
                ground_rx_bad_signature: 2,
                setpoint_rate_hz: 30.0,
                autopilot_heartbeat_age_ms: 400,
                ..Default::default()
            };
            feed(&mut app, t, AIR_COMPONENT, Ibvs::IBVS_LINK_STATS(stats).into());
        }
        let pos = LOCAL_POSITION_NED_DATA { z: -1.2, ..Default::default() };
        feed(&mut app, t, AUTOPILOT_COMPONENT, MavMessage::LOCAL_POSITION_NED(pos).into());
        let att = ATTITUDE_DATA { roll: 0.05, pitch: -0.1, yaw: 0.3, ..Default::default() };
        feed(&mut app, t, AUTOPILOT_COMPONENT, MavMessage::ATTITUDE(att).into());
        for (_, text) in texts.iter().filter(|(at, _)| *at == i) {
            let st = STATUSTEXT_DATA { severity: MavSeverity::MAV_SEVERITY_INFO, text: (*text).into() };
            feed(&mut app, t, AIR_COMPONENT, MavMessage::STATUSTEXT(st).into());
        }
    }
    app
}

fn render(app: &App, now_s: f64, theme: Theme, w: u16, h: u16) -> Buffer {
    let mut t = Terminal::new(TestBackend::new(w, h)).expect("test terminal");
    t.draw(|f| draw(f, app, now_s, theme)).expect("draw");
    t.backend().buffer().clone()
}

fn text(buf: &Buffer) -> String {
    let a = buf.area;
    let mut s = String::new();
    for y in 0..a.height {
        let line: String = (0..a.width).map(|x| buf[(x, y)].symbol().to_string()).collect();
        s.push_str(line.trim_end());
        s.push('\n');
    }
    s
}

fn check_snapshot(name: &str, got: &str) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots").join(format!("{name}.txt"));
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, got).expect("write snapshot");
        return;
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|_| panic!("no snapshot {}: run with UPDATE_SNAPSHOTS=1", path.display()));
    assert!(got == want, "{name} changed; got:\n{got}\nwant:\n{want}\n(UPDATE_SNAPSHOTS=1 to accept)");
}

const COLOR: Theme = Theme { color: true };
const PLAIN: Theme = Theme { color: false };

#[test]
fn main_screen() {
    let app = flying_app(true);
    let buf = render(&app, 10.05, COLOR, 80, 24);
    let t = text(&buf);
    check_snapshot("main", &t);
    for want in [
        "linked",
        "loss 0.0%",
        "ARMED OFFBOARD",
        "track  gate 1/2  tag 0",
        "LEFT",
        "LOCKED",
        "signed",
        "rej air 2",
        "alt 1.20 m air",
        "y +17 deg",
        "setpoints 30 Hz  PX4 hb 0.4 s",
        "air hb 0.1 s",
    ] {
        assert!(t.contains(want), "main screen shows {want:?}:\n{t}");
    }
}

#[test]
fn help_overlay() {
    let mut app = flying_app(true);
    app.on_key(Key::Char('?'), 10.0);
    let t = text(&render(&app, 10.05, COLOR, 80, 24));
    check_snapshot("help", &t);
    assert!(t.contains("ABORT: stop the mission and land"), "{t}");
}

#[test]
fn confirm_prompt() {
    let mut app = flying_app(true);
    app.on_key(Key::Char('K'), 10.0);
    let t = text(&render(&app, 10.05, COLOR, 80, 24));
    check_snapshot("confirm_kill", &t);
    assert!(t.contains("KILL: force disarm now?"), "{t}");
}

#[test]
fn no_link_and_stale_data_are_marked() {
    let fresh = App::new("udp:10.0.0.2:14600", true);
    let t = text(&render(&fresh, 5.0, COLOR, 80, 24));
    check_snapshot("no_link", &t);
    assert!(t.contains("no link (trying)") && t.contains("no autopilot heard"), "{t}");

    let app = flying_app(true);
    let t = text(&render(&app, 14.0, COLOR, 80, 24));
    assert!(t.contains("no link") && t.contains("Vehicle STALE"), "{t}");
}

#[test]
fn insecure_is_red_and_no_color_has_no_colour() {
    let app = flying_app(false);
    let buf = render(&app, 10.05, COLOR, 80, 24);
    let t = text(&buf);
    let (x, y) = (0..24u16)
        .flat_map(|y| (0..80u16).map(move |x| (x, y)))
        .find(|&(x, y)| {
            buf[(x, y)].symbol() == "U" && t.lines().nth(y as usize).is_some_and(|l| l.contains("UNSIGNED"))
        })
        .expect("UNSIGNED on screen");
    assert_eq!(buf[(x, y)].fg, Color::Red, "UNSIGNED in red");

    let plain = render(&app, 10.05, PLAIN, 80, 24);
    for cell in plain.content() {
        assert!(matches!(cell.fg, Color::Reset) && matches!(cell.bg, Color::Reset), "NO_COLOR: {cell:?}");
    }
    assert!(text(&plain).contains("UNSIGNED"));
}

#[test]
fn resizes_and_explains_a_terminal_too_small() {
    let app = flying_app(true);
    let t = text(&render(&app, 10.05, COLOR, 60, 20));
    assert!(t.contains("needs 80x24; this terminal is 60x20"), "{t}");
    let big = text(&render(&app, 10.05, COLOR, 140, 45));
    assert!(big.contains("track  gate 1/2  tag 0") && big.lines().count() == 45, "{big}");
}

/// The avoidance panel names the rule that acts, once `air` says (IBVS_AVOIDANCE_MODE): a
/// yield to a mover stands out; an older `air` that sends none shows nothing more.
#[test]
fn the_avoidance_panel_shows_a_yield_to_a_mover() {
    use groundlink::dialect::ibvs_drone::{IBVS_AVOIDANCE_MODE_DATA, IbvsAvoidMode, IbvsAvoidMotion};
    let mut app = flying_app(true);
    assert!(!text(&render(&app, 10.05, COLOR, 80, 24)).contains("YIELD"));
    let mode = IBVS_AVOIDANCE_MODE_DATA {
        time_boot_ms: 10_000,
        yield_time_s: 1.5,
        mode: IbvsAvoidMode::IBVS_AVOID_MODE_YIELD,
        motion: IbvsAvoidMotion::IBVS_AVOID_MOTION_CROSSING,
    };
    app.on_message(10.0, AIR_COMPONENT, 200, &Ibvs::IBVS_AVOIDANCE_MODE(mode).into());
    let screen = text(&render(&app, 10.05, COLOR, 80, 24));
    assert!(screen.contains("LOCKED  YIELD (crossing"), "{screen}");
}
