//! Drawing the screen from an [`App`]. Works from 80x24 up; below that it says how much
//! room it needs. With `color: false` (NO_COLOR) emphasis is bold/reversed only.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as CanvasLine, Points, Rectangle};
use ratatui::widgets::{Axis, Block, Chart, Clear, Dataset, GraphType, Paragraph, Wrap};

use groundlink::GroundCommand;
use groundlink::status::{decision_name, state_name};

use crate::app::{App, HISTORY_S, Overlay};

/// The smallest terminal the layout is made for.
pub const MIN_WIDTH: u16 = 80;
pub const MIN_HEIGHT: u16 = 24;

/// Colours, or none.
#[derive(Debug, Clone, Copy)]
pub struct Theme {
    pub color: bool,
}

impl Theme {
    fn fg(self, c: Color) -> Style {
        if self.color { Style::default().fg(c) } else { Style::default() }
    }

    /// Something the operator must notice: red, or reversed without colour.
    fn alarm(self) -> Style {
        if self.color {
            Style::default().fg(Color::Red).add_modifier(Modifier::BOLD)
        } else {
            Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD)
        }
    }

    fn good(self) -> Style {
        self.fg(Color::Green)
    }

    fn dim(self) -> Style {
        if self.color { Style::default().fg(Color::DarkGray) } else { Style::default().add_modifier(Modifier::DIM) }
    }
}

fn age(t: Option<f64>, now_s: f64) -> String {
    match t {
        Some(t) => format!("{:.1} s", (now_s - t).max(0.0)),
        None => "never".into(),
    }
}

fn title(name: &str, t: Option<f64>, now_s: f64, theme: Theme) -> Line<'static> {
    match t {
        Some(t) if App::stale(t, now_s) => Line::from(vec![
            Span::raw(format!(" {name} ")),
            Span::styled(format!("STALE {:.0} s ", now_s - t), theme.alarm()),
        ]),
        _ => Line::from(format!(" {name} ")),
    }
}

/// Draws the whole screen.
pub fn draw(f: &mut Frame, app: &App, now_s: f64, theme: Theme) {
    let area = f.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let msg = format!(
            "gcs-tui needs {MIN_WIDTH}x{MIN_HEIGHT}; this terminal is {}x{}.\nx or space still aborts, q quits.",
            area.width, area.height
        );
        f.render_widget(Paragraph::new(msg).wrap(Wrap { trim: true }), area);
        return;
    }
    let [top, middle, events, footer] =
        Layout::vertical([Constraint::Length(6), Constraint::Length(10), Constraint::Min(3), Constraint::Length(1)])
            .areas(area);
    let [link, vehicle, mission] =
        Layout::horizontal([Constraint::Length(24), Constraint::Length(22), Constraint::Min(32)]).areas(top);
    let [chart, avoid] = Layout::horizontal([Constraint::Min(40), Constraint::Length(32)]).areas(middle);
    draw_link(f, link, app, now_s, theme);
    draw_vehicle(f, vehicle, app, now_s, theme);
    draw_mission(f, mission, app, now_s, theme);
    draw_chart(f, chart, app, now_s, theme);
    draw_avoidance(f, avoid, app, now_s, theme);
    draw_events(f, events, app, theme);
    draw_footer(f, footer, app, theme);
    match app.overlay {
        Overlay::None => {}
        Overlay::Help => draw_help(f, area),
        Overlay::Confirm(c) => draw_confirm(f, area, c, None, theme),
        Overlay::ConfirmPastFail(c) => draw_confirm(f, area, c, app.doctor_fail.as_deref(), theme),
    }
}

fn draw_link(f: &mut Frame, area: Rect, app: &App, now_s: f64, theme: Theme) {
    let mut lines = Vec::new();
    if app.linked(now_s) {
        lines.push(Line::from(vec![
            Span::styled("linked ", theme.good()),
            Span::raw(format!("rx {}", age(app.last_rx_s, now_s))),
        ]));
    } else {
        lines.push(Line::from(Span::styled("no link (trying)", theme.alarm())));
    }
    lines.push(if app.signed {
        Line::from(vec![Span::styled("signed", theme.good()), Span::raw(format!("  loss {:.1}%", app.loss() * 100.0))])
    } else {
        Line::from(vec![
            Span::styled("UNSIGNED", theme.alarm()),
            Span::raw(format!(" loss {:.1}%", app.loss() * 100.0)),
        ])
    });
    let rejected = app.air_stats.as_ref().map_or(String::from("-"), |(_, s)| {
        (s.ground_rx_unsigned + s.ground_rx_bad_signature + s.ground_rx_malformed).to_string()
    });
    lines.push(Line::from(format!("rej air {rejected} here {}", app.rx.rx_rejected())));
    lines.push(Line::from(format!("air hb {}", age(app.air_heartbeat_s, now_s))));
    let t = Block::bordered().title(Line::from(format!(" Link {} ", app.target.trim_start_matches("udp:"))));
    f.render_widget(Paragraph::new(lines).block(t), area);
}

fn draw_vehicle(f: &mut Frame, area: Rect, app: &App, now_s: f64, theme: Theme) {
    let v = &app.vehicle;
    let block = Block::bordered().title(title("Vehicle", v.heartbeat_s, now_s, theme));
    if v.heartbeat_s.is_none() {
        f.render_widget(Paragraph::new("no autopilot heard").style(theme.dim()).block(block), area);
        return;
    }
    let armed = if v.armed { Span::styled("ARMED", theme.alarm()) } else { Span::styled("disarmed", theme.good()) };
    let battery = match (v.battery_pct, v.battery_v) {
        (Some(p), Some(volt)) => format!("bat {p}% {volt:.1} V"),
        (None, Some(volt)) => format!("bat {volt:.1} V"),
        _ => "bat -".into(),
    };
    // (+ 0.0 turns -0.00 into 0.00)
    let alt = v.altitude_m.map_or("alt -".into(), |a| format!("alt {:.2} m", (a * 100.0).round() / 100.0 + 0.0));
    let ground = match v.landed {
        Some(true) => " ground",
        Some(false) => " air",
        None => "",
    };
    let lines = vec![
        Line::from(vec![armed, Span::raw(format!(" {}", groundlink::px4::mode_name(v.custom_mode)))]),
        Line::from(battery),
        Line::from(format!("{alt}{ground}")),
        Line::from(format!("r {:+.0} p {:+.0} y {:+.0} deg", v.roll_deg, v.pitch_deg, v.yaw_deg)),
    ];
    f.render_widget(Paragraph::new(lines).block(block), area);
}

fn draw_mission(f: &mut Frame, area: Rect, app: &App, now_s: f64, theme: Theme) {
    let block = Block::bordered().title(title("Mission", app.status.as_ref().map(|s| s.0), now_s, theme));
    let Some((_, s)) = &app.status else {
        f.render_widget(Paragraph::new("no mission status yet").style(theme.dim()).block(block), area);
        return;
    };
    let gate = if s.gate > 0 { format!("gate {}/{}", s.gate, s.gate_count) } else { format!("gates {}", s.gate_count) };
    let target = if s.target_id >= 0 { format!("tag {}", s.target_id) } else { "tag -".into() };
    let first = vec![
        Span::styled(state_name(s.state).to_string(), Style::default().add_modifier(Modifier::BOLD)),
        Span::raw(format!("  {gate}  {target}")),
    ];
    let second = if s.waiting_for_start == 1 {
        Line::from(Span::styled("waiting for start: press s", theme.fg(Color::Yellow)))
    } else {
        let err = if s.error_norm.is_finite() { format!("|e| {:.3}", s.error_norm) } else { "|e| -".into() };
        Line::from(format!("{err}  t {:.1} s", f64::from(s.elapsed_ms) / 1000.0))
    };
    let lines = vec![
        Line::from(first),
        second,
        Line::from(format!("v {:+.2} {:+.2} {:+.2} r {:+.2}", s.command[0], s.command[1], s.command[2], s.command[3])),
        Line::from(match &app.air_stats {
            Some((_, l)) => {
                let hb = if l.autopilot_heartbeat_age_ms == u32::MAX {
                    "never".to_string()
                } else {
                    format!("{:.1} s", f64::from(l.autopilot_heartbeat_age_ms) / 1000.0)
                };
                format!("setpoints {:.0} Hz  PX4 hb {hb}", l.setpoint_rate_hz)
            }
            None => String::new(),
        }),
    ];
    f.render_widget(Paragraph::new(lines).block(block), area);
}

const SERIES: [(&str, Color, Marker, &str); 5] = [
    ("xn", Color::Cyan, Marker::Dot, "."),
    ("yn", Color::Magenta, Marker::Block, "#"),
    ("an", Color::Yellow, Marker::Bar, "|"),
    ("yaw", Color::Blue, Marker::HalfBlock, "="),
    ("|e|", Color::White, Marker::Braille, ":"),
];

fn draw_chart(f: &mut Frame, area: Rect, app: &App, now_s: f64, theme: Theme) {
    // The title is the legend: each name in its series' colour (or with its marker).
    let mut head = vec![Span::raw(" IBVS error ")];
    for (name, color, _, glyph) in SERIES {
        if theme.color {
            head.push(Span::styled(format!("{name} "), theme.fg(color)));
        } else {
            head.push(Span::raw(format!("{name}{glyph} ")));
        }
    }
    if let Some((t, _, _)) = app.history.back()
        && App::stale(*t, now_s)
    {
        head.push(Span::styled(format!("last {:.0} s ago ", now_s - t), theme.alarm()));
    }
    let block = Block::bordered().title(Line::from(head));
    if app.history.is_empty() {
        f.render_widget(Paragraph::new("no target tracked yet").style(theme.dim()).block(block), area);
        return;
    }
    let series: Vec<Vec<(f64, f64)>> = (0..SERIES.len())
        .map(|k| app.history.iter().map(|(t, e, n)| (t - now_s, if k < 4 { e[k] } else { *n })).collect())
        .collect();
    let peak =
        app.history.iter().flat_map(|(_, e, n)| e.iter().copied().chain([*n])).fold(0.05f64, |m, v| m.max(v.abs()));
    let datasets = SERIES
        .iter()
        .zip(&series)
        .map(|((_, color, marker, _), data)| {
            Dataset::default()
                .graph_type(GraphType::Line)
                .marker(if theme.color { Marker::Braille } else { *marker })
                .style(theme.fg(*color))
                .data(data)
        })
        .collect();
    let chart = Chart::new(datasets)
        .block(block)
        .x_axis(Axis::default().bounds([-HISTORY_S, 0.0]).labels(["-20 s", "now"]))
        .y_axis(Axis::default().bounds([-peak, peak]).labels([format!("{:+.2}", -peak), format!("{peak:+.2}")]));
    f.render_widget(chart, area);
}

fn draw_avoidance(f: &mut Frame, area: Rect, app: &App, now_s: f64, theme: Theme) {
    let block = Block::bordered().title(title("Avoidance", app.avoidance.as_ref().map(|a| a.0), now_s, theme));
    let Some((_, a)) = &app.avoidance else {
        f.render_widget(Paragraph::new("no depth result yet").style(theme.dim()).block(block), area);
        return;
    };
    let inner = block.inner(area);
    f.render_widget(block, area);
    let [head, canvas_area] = Layout::vertical([Constraint::Length(2), Constraint::Min(3)]).areas(inner);
    let lock =
        if a.locked == 1 { Span::styled("LOCKED", theme.alarm()) } else { Span::styled("UNLOCKED", theme.good()) };
    use groundlink::dialect::ibvs_drone::IbvsAvoidMode as Mode;
    let (mode, motion, mode_style) = match app.avoidance_mode.as_ref().map(|m| &m.1) {
        Some(m) => {
            let alarm = matches!(m.mode, Mode::IBVS_AVOID_MODE_YIELD | Mode::IBVS_AVOID_MODE_GATE_WAIT);
            let name = groundlink::status::motion_name(m.motion);
            (groundlink::status::mode_name(m.mode), name, if alarm { theme.alarm() } else { theme.dim() })
        }
        None => ("", "", theme.dim()),
    };
    let head_lines = vec![
        Line::from(vec![
            Span::raw(format!("{:<7}", decision_name(a.decision))),
            lock,
            Span::raw("  "),
            Span::styled(mode, mode_style),
            Span::raw(if motion.is_empty() { String::new() } else { format!(" ({motion})") }),
        ]),
        Line::from(format!(
            "white {:.2} depth {:.0} cam {:.0} Hz",
            a.white_fraction, a.depth_rate_hz, a.camera_rate_hz
        )),
    ];
    f.render_widget(Paragraph::new(head_lines), head);
    let (cx, cy, white) = (f64::from(a.centroid_x), f64::from(a.centroid_y), f64::from(a.white_fraction));
    let point_style = theme.fg(Color::Red);
    let frame_style = theme.dim();
    let canvas =
        Canvas::default().marker(Marker::Braille).x_bounds([0.0, 1.0]).y_bounds([0.0, 1.0]).paint(move |ctx| {
            // The image outline and its left / centre / right thirds.
            ctx.draw(&Rectangle {
                x: 0.0,
                y: 0.0,
                width: 1.0,
                height: 1.0,
                color: frame_style.fg.unwrap_or(Color::Reset),
            });
            for x in [1.0 / 3.0, 2.0 / 3.0] {
                ctx.draw(&CanvasLine { x1: x, y1: 0.0, x2: x, y2: 1.0, color: frame_style.fg.unwrap_or(Color::Reset) });
            }
            if cx.is_finite() && cy.is_finite() {
                // Image v grows downwards, the canvas y upwards. The cross grows with the area.
                let (x, y) = (cx, 1.0 - cy);
                let r = 0.04 + 0.25 * white.sqrt();
                let c = point_style.fg.unwrap_or(Color::Reset);
                ctx.draw(&CanvasLine { x1: x - r, y1: y, x2: x + r, y2: y, color: c });
                ctx.draw(&CanvasLine { x1: x, y1: y - r, x2: x, y2: y + r, color: c });
                ctx.draw(&Points { coords: &[(x, y)], color: c });
            }
        });
    f.render_widget(canvas, canvas_area);
}

fn draw_events(f: &mut Frame, area: Rect, app: &App, theme: Theme) {
    let rows = area.height.saturating_sub(2) as usize;
    let start = app.events.len().saturating_sub(rows);
    let lines: Vec<Line> = app
        .events
        .iter()
        .skip(start)
        .map(|e| {
            let style = if e.warning { theme.fg(Color::Yellow).add_modifier(Modifier::BOLD) } else { Style::default() };
            Line::from(vec![
                Span::styled(format!("{:7.1} ", e.time_s), theme.dim()),
                Span::styled(e.text.clone(), style),
            ])
        })
        .collect();
    f.render_widget(Paragraph::new(lines).block(Block::bordered().title(" Events ")), area);
}

fn draw_footer(f: &mut Frame, area: Rect, app: &App, theme: Theme) {
    let mut spans = vec![Span::raw(" ? help  a arm  s start  x/space ABORT  l land  K kill  q quit")];
    let pending = app.pending();
    if !pending.is_empty() {
        let names: Vec<&str> = pending.iter().map(|c| c.name()).collect();
        spans.push(Span::styled(format!("  waiting: {}", names.join(",")), theme.fg(Color::Yellow)));
    }
    f.render_widget(Paragraph::new(Line::from(spans)), area);
}

fn centered(area: Rect, width: u16, height: u16) -> Rect {
    let w = width.min(area.width);
    let h = height.min(area.height);
    Rect { x: area.x + (area.width - w) / 2, y: area.y + (area.height - h) / 2, width: w, height: h }
}

fn draw_help(f: &mut Frame, area: Rect) {
    let text = vec![
        Line::from("  ?          this help (? or Esc closes)"),
        Line::from("  a          arm on the ground (asks y/n)"),
        Line::from("  s          start the mission: arm, OFFBOARD, take off, fly"),
        Line::from("  x, space   ABORT: stop the mission and land (no prompt)"),
        Line::from("  l          land now"),
        Line::from("  K          KILL: force disarm, motors stop (asks y/n)"),
        Line::from("  q, Ctrl-C  quit (the vehicle carries on)"),
        Line::from(""),
        Line::from("  Commands wait for air's ACK and are sent again up to 3 times."),
        Line::from("  STALE marks data older than 1.5 s; 'no link' after 3 s."),
    ];
    let r = centered(area, 68, text.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(Paragraph::new(text).block(Block::bordered().title(" Help ")), r);
}

/// The y/n question before a dangerous command; `past_fail`: the second question, after a
/// FAIL of `air doctor`, with its line.
fn draw_confirm(f: &mut Frame, area: Rect, c: GroundCommand, past_fail: Option<&str>, theme: Theme) {
    let what = match c {
        GroundCommand::Kill => "KILL: force disarm now? The motors stop and the vehicle falls.",
        GroundCommand::Arm => "Arm the vehicle on the ground?",
        _ => "Send this command?",
    };
    let mut text = vec![Line::from(Span::styled(format!(" {what}"), theme.alarm()))];
    if let Some(fail) = past_fail {
        text.push(Line::from(Span::styled(format!(" {fail}"), theme.alarm())));
        text.push(Line::from(" The pre-flight check FAILED. Arm anyway? (second confirmation)"));
    }
    text.push(Line::from(""));
    text.push(Line::from("  y  yes, send it        any other key: cancel"));
    let r = centered(area, 66, text.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(Paragraph::new(text).block(Block::bordered().title(format!(" Confirm {} ", c.name()))), r);
}
