//! `gcs-tui`: the terminal ground station. Parses the command line, opens the link and
//! the terminal, and runs the loop on tokio: terminal events (crossterm's event stream),
//! datagrams from `air` and a tick in one `select!`, redraw at most 10 times a second.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use crossterm::event::{self, Event, EventStream, KeyCode, KeyEventKind, KeyModifiers};
use futures_util::StreamExt;
use ratatui::DefaultTerminal;
use tokio::time::MissedTickBehavior;

use gcs_tui::app::{App, Key};
use gcs_tui::net::{Link, parse_connect};
use gcs_tui::ui::{Theme, draw};

/// Terminal ground station for the IBVS drone, usable over SSH: arm, start, abort and land
/// missions, and watch the link, the vehicle, the mission, the IBVS error and the obstacle
/// avoidance (decision, LOCK state, obstacle centroid).
///
/// Keys: ? help, q quit, a arm (confirm), s start, x or space abort, l land, K kill (confirm).
/// Honours NO_COLOR.
#[derive(Debug, Parser)]
#[command(name = "gcs-tui", version, about, long_about)]
struct Cli {
    /// Address of the drone's ground link, udp:HOST:PORT (`air` prints it when it starts).
    #[arg(long, default_value = "udp:127.0.0.1:14600")]
    connect: String,
    /// Shared 32-byte MAVLink 2 signing key (written by `air keygen`)
    /// [default: ~/.config/ibvs-drone/ground.key].
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// Talk without message signing (shown in red); `air` must run with --insecure too.
    #[arg(long, conflicts_with = "key")]
    insecure: bool,
}

fn key_of(k: event::KeyEvent) -> Key {
    match k.code {
        KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => Key::CtrlC,
        KeyCode::Char(c) => Key::Char(c),
        KeyCode::Esc => Key::Esc,
        _ => Key::Other,
    }
}

async fn run(cli: &Cli) -> Result<()> {
    let target = parse_connect(&cli.connect)?;
    let key = if cli.insecure {
        None
    } else {
        let path = cli.key.clone().unwrap_or_else(groundlink::key::default_key_path);
        Some(groundlink::key::read_key(&path).context("gcs-tui needs the key air uses (--key FILE, or --insecure)")?)
    };
    let mut link = Link::open(target, key).await?;
    let mut app = App::new(&cli.connect, key.is_some());
    let theme = Theme { color: std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty()) };
    // ratatui::try_init installs a panic hook that restores the terminal first.
    let mut terminal = ratatui::try_init().context("cannot set up the terminal (is this a TTY?)")?;
    let result = event_loop(&mut terminal, &mut link, &mut app, theme).await;
    ratatui::restore();
    result
}

/// One `select!` over the terminal's events, the link's datagrams and a 20 Hz tick; after
/// each, the heartbeat, the command retries and the redraw (on change at most 10 Hz, and
/// twice a second anyway for the ages).
async fn event_loop(terminal: &mut DefaultTerminal, link: &mut Link, app: &mut App, theme: Theme) -> Result<()> {
    let t0 = Instant::now();
    let mut events = EventStream::new();
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut buf = [0u8; 2048];
    let mut last_draw: Option<f64> = None;
    let mut dirty = true;
    while !app.quit {
        tokio::select! {
            event = events.next() => match event {
                Some(Ok(Event::Key(k))) if k.kind == KeyEventKind::Press => {
                    if let Some(c) = app.on_key(key_of(k), t0.elapsed().as_secs_f64()) {
                        let bytes = link.session.command(c, 0);
                        link.send(&bytes).await;
                    }
                    dirty = true;
                    last_draw = None; // answer a key at once
                }
                Some(Ok(Event::Resize(..))) => {
                    terminal.autoresize()?;
                    last_draw = None;
                }
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e).context("reading the terminal"),
                None => return Ok(()),
            },
            got = link.recv(&mut buf) => {
                // A failed receive (an ICMP error, say) is not the link's end: keep listening.
                if let Ok((n, from)) = got {
                    dirty |= link.session.on_datagram(&buf[..n], from, t0.elapsed().as_secs_f64(), app);
                }
            },
            _ = tick.tick() => {}
        }
        let now = t0.elapsed().as_secs_f64();
        if let Some(hb) = link.session.heartbeat_due(now) {
            link.send(&hb).await;
        }
        for (c, attempt) in app.due_retries(now) {
            let bytes = link.session.command(c, attempt);
            link.send(&bytes).await;
            dirty = true;
        }
        app.tick(now);
        let since = last_draw.map_or(f64::INFINITY, |t| now - t);
        if (dirty && since >= 0.1) || since >= 0.5 {
            terminal.draw(|f| draw(f, app, now, theme))?;
            last_draw = Some(now);
            dirty = false;
        }
    }
    Ok(())
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gcs-tui: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
