//! `air report RUN_DIR [RUN_DIR ...] --out DIR`: the paper's figures of one or more runs,
//! as PNG and SVG (plotters): the top view of the trajectories with the arena's gates, tags
//! and cylinders (the runs overlaid, e.g. with and without avoidance), commanded against
//! measured velocity and yaw rate with the mission's phases shaded, the IBVS error, and the
//! avoidance decisions on the timeline.
//!
//! A run folder gives `telemetry.csv` (columns by name, so older folders without some
//! columns still draw what they have) and, from the simulator, `arena.toml`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;

use sim::arena::Arena;

/// One run folder's telemetry.
pub struct Run {
    pub name: String,
    pub dir: PathBuf,
    columns: HashMap<String, Vec<String>>,
    pub arena: Option<Arena>,
    /// The legend's name for it (default: the folder's name and whether it avoided).
    pub label: Option<String>,
}

impl Run {
    /// Reads a run folder; errors name the file and what is missing.
    pub fn read(dir: &Path) -> Result<Run> {
        let path = dir.join("telemetry.csv");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("{}: cannot read it (is {} a run folder?)", path.display(), dir.display()))?;
        let mut lines = text.lines();
        let Some(header) = lines.next() else { bail!("{}: empty (no header line)", path.display()) };
        let names: Vec<&str> = header.split(',').collect();
        if !names.contains(&"time_s") || !names.contains(&"state") {
            bail!("{}: the header has no time_s or state column: not an air telemetry file", path.display());
        }
        let mut columns: HashMap<String, Vec<String>> = names.iter().map(|n| (n.to_string(), Vec::new())).collect();
        for line in lines {
            let cells: Vec<&str> = line.split(',').collect();
            // A line cut short by a kill is dropped; every kept row has every column.
            if cells.len() != names.len() {
                continue;
            }
            for (n, c) in names.iter().zip(cells) {
                if let Some(v) = columns.get_mut(*n) {
                    v.push(c.to_string());
                }
            }
        }
        let arena_path = dir.join("arena.toml");
        let arena = if arena_path.exists() {
            let t = std::fs::read_to_string(&arena_path)
                .with_context(|| format!("cannot read {}", arena_path.display()))?;
            Some(Arena::from_toml_str(&t, &arena_path.display().to_string())?)
        } else {
            None
        };
        let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned());
        Ok(Run { name, dir: dir.to_path_buf(), columns, arena, label: None })
    }

    pub fn rows(&self) -> usize {
        self.columns.get("time_s").map_or(0, Vec::len)
    }

    /// A numeric column (`NaN` where empty); `None` when the file has no such column.
    pub fn numbers(&self, name: &str) -> Option<Vec<f64>> {
        self.columns.get(name).map(|v| v.iter().map(|c| c.parse().unwrap_or(f64::NAN)).collect())
    }

    pub fn text(&self, name: &str) -> Vec<String> {
        self.columns.get(name).cloned().unwrap_or_default()
    }

    /// The legend's name: the given label, or the folder's name with "avoidance" when a
    /// manoeuvre was LOCKED in it.
    fn label(&self) -> String {
        if let Some(l) = &self.label {
            return l.clone();
        }
        if self.text("lock").iter().any(|l| l == "LOCKED") {
            format!("{} (avoidance)", self.name)
        } else {
            self.name.clone()
        }
    }
}

/// How much the servo's commands change from one control step to the next while the first
/// gate's tag is tracked (`track`, gate 1): what an airframe feels as shaking. Differences are
/// taken between consecutive rows (one per camera frame) that are both in that phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chatter {
    /// Pairs of consecutive rows measured.
    pub steps: usize,
    /// RMS and largest change of the lateral (right) velocity command, m/s.
    pub right_rms_m_s: f64,
    pub right_max_m_s: f64,
    /// RMS and largest change of the yaw-rate command, rad/s.
    pub yaw_rate_rms_rad_s: f64,
    pub yaw_rate_max_rad_s: f64,
}

impl std::fmt::Display for Chatter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "command change per frame while tracking gate 1 ({} steps): right RMS {:.4} m/s (max {:.3}), yaw rate RMS {:.4} rad/s (max {:.3})",
            self.steps, self.right_rms_m_s, self.right_max_m_s, self.yaw_rate_rms_rad_s, self.yaw_rate_max_rad_s
        )
    }
}

/// [`Chatter`] from a run's columns: state, gate (1-based), right and yaw-rate commands.
pub fn chatter(state: &[String], gate: &[f64], right: &[f64], yaw_rate: &[f64]) -> Option<Chatter> {
    let tracking = |k: usize| state.get(k).is_some_and(|s| s == "track") && gate.get(k) == Some(&1.0);
    let (mut n, mut sr, mut mr, mut sy, mut my) = (0usize, 0.0, 0.0f64, 0.0, 0.0f64);
    for k in 1..state.len().min(right.len()).min(yaw_rate.len()) {
        if !(tracking(k - 1) && tracking(k)) {
            continue;
        }
        let (dr, dy) = (right[k] - right[k - 1], yaw_rate[k] - yaw_rate[k - 1]);
        if !(dr.is_finite() && dy.is_finite()) {
            continue;
        }
        n += 1;
        sr += dr * dr;
        sy += dy * dy;
        mr = mr.max(dr.abs());
        my = my.max(dy.abs());
    }
    (n > 0).then(|| Chatter {
        steps: n,
        right_rms_m_s: (sr / n as f64).sqrt(),
        right_max_m_s: mr,
        yaw_rate_rms_rad_s: (sy / n as f64).sqrt(),
        yaw_rate_max_rad_s: my,
    })
}

impl Run {
    /// The run's [`Chatter`]; `None` when it never tracked gate 1's tag.
    pub fn chatter(&self) -> Option<Chatter> {
        let col = |n: &str| self.numbers(n).unwrap_or_default();
        chatter(&self.text("state"), &col("gate"), &col("cmd_right_m_s"), &col("cmd_yaw_rate_rad_s"))
    }
}

/// The figures written for a set of runs.
pub fn write(runs: &[Run], out: &Path) -> Result<Vec<PathBuf>> {
    if runs.is_empty() {
        bail!("no run folders given");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    load_font()?;
    let mut written = Vec::new();
    let mut both = |name: &str,
                    w: u32,
                    h: u32,
                    draw: &dyn Fn(DrawingArea<SVGBackend, Shift>) -> Result<()>,
                    draw_png: &dyn Fn(DrawingArea<BitMapBackend, Shift>) -> Result<()>|
     -> Result<()> {
        let svg = out.join(format!("{name}.svg"));
        draw(SVGBackend::new(&svg, (w, h)).into_drawing_area())?;
        let png = out.join(format!("{name}.png"));
        draw_png(BitMapBackend::new(&png, (w, h)).into_drawing_area())?;
        written.extend([png, svg]);
        Ok(())
    };
    both("top-view", 900, 700, &|a| top_view(a, runs), &|a| top_view(a, runs))?;
    for (k, run) in runs.iter().enumerate() {
        let prefix = if runs.len() == 1 { String::new() } else { format!("{}-", k + 1) };
        both(&format!("{prefix}velocity"), 1000, 900, &|a| velocity(a, run), &|a| velocity(a, run))?;
        both(&format!("{prefix}ibvs-error"), 1000, 400, &|a| ibvs_error(a, run), &|a| ibvs_error(a, run))?;
        both(&format!("{prefix}avoidance"), 1000, 300, &|a| avoidance(a, run), &|a| avoidance(a, run))?;
    }
    Ok(written)
}

/// Text in PNGs needs a font file: DejaVu Sans from Debian's fonts-dejavu-core (which
/// scripts/setup.sh installs), or one named by AIR_REPORT_FONT.
fn load_font() -> Result<()> {
    static LOADED: std::sync::OnceLock<std::result::Result<(), String>> = std::sync::OnceLock::new();
    LOADED
        .get_or_init(|| {
            let candidates = std::env::var("AIR_REPORT_FONT").into_iter().map(PathBuf::from).chain(
                ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/TTF/DejaVuSans.ttf"]
                    .into_iter()
                    .map(PathBuf::from),
            );
            for p in candidates {
                if let Ok(bytes) = std::fs::read(&p) {
                    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                    return plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                        .map_err(|_| format!("{}: not a font plotters can read", p.display()));
                }
            }
            Err("no font for the PNG figures: install Debian's fonts-dejavu-core (scripts/setup.sh does), or set \
                 AIR_REPORT_FONT to a .ttf file"
                .into())
        })
        .clone()
        .map_err(anyhow::Error::msg)
}

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing a figure: {e:?}")
}

const COLOURS: [RGBColor; 4] =
    [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

/// Finite (x, y) pairs.
fn pairs(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect()
}

fn bounds(points: impl Iterator<Item = (f64, f64)>) -> Option<((f64, f64), (f64, f64))> {
    let mut b: Option<((f64, f64), (f64, f64))> = None;
    for (x, y) in points {
        let ((x0, x1), (y0, y1)) = b.unwrap_or(((x, x), (y, y)));
        b = Some(((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))));
    }
    b
}

/// Top view, east to the right and north up: trajectories (truth, else PX4's position),
/// gates (their frame across the opening), tags and cylinders.
fn top_view<DB: DrawingBackend>(area: DrawingArea<DB, Shift>, runs: &[Run]) -> Result<()> {
    area.fill(&WHITE).map_err(plot_err)?;
    // World (north x, east y) to plot (east, north).
    let tracks: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            let (n, e) = (r.numbers("truth_x_m").unwrap_or_default(), r.numbers("truth_y_m").unwrap_or_default());
            pairs(&e, &n)
        })
        .collect();
    let arena = runs.iter().find_map(|r| r.arena.as_ref());
    let mut extent: Vec<(f64, f64)> = tracks.iter().flatten().copied().collect();
    if let Some(a) = arena {
        extent.extend(a.gates.iter().map(|g| (g.position_m[1], g.position_m[0])));
        extent.extend(a.obstacles.iter().map(|o| (o.position_m[1], o.position_m[0])));
    }
    let Some(((e0, e1), (n0, n1))) = bounds(extent.into_iter()) else {
        bail!("{}: no trajectory (no truth_x_m/truth_y_m values) and no arena.toml to draw", runs[0].dir.display());
    };
    // Equal scales: pad the shorter side.
    let (ce, cn, half) = ((e0 + e1) / 2.0, (n0 + n1) / 2.0, ((e1 - e0).max(n1 - n0) / 2.0 + 0.8).max(1.0));
    let mut chart = ChartBuilder::on(&area)
        .caption("Top view (north up)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((ce - half * 1.25)..(ce + half * 1.25), (cn - half)..(cn + half))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc("east, m").y_desc("north, m").draw().map_err(plot_err)?;
    if let Some(a) = arena {
        for g in &a.gates {
            let (c, s) = (g.yaw_rad.cos(), g.yaw_rad.sin());
            // The opening runs across the heading (n = (c, s), u = (-s, c)).
            let w = g.opening_width_m / 2.0 + g.frame_thickness_m;
            let (p, q) = (
                [g.position_m[0] - s * w, g.position_m[1] + c * w],
                [g.position_m[0] + s * w, g.position_m[1] - c * w],
            );
            chart
                .draw_series(LineSeries::new([(p[1], p[0]), (q[1], q[0])], ShapeStyle::from(&BLACK).stroke_width(4)))
                .map_err(plot_err)?;
            chart
                .draw_series([Text::new(
                    format!("tag {}", g.tag.id),
                    (g.position_m[1], g.position_m[0]),
                    ("sans-serif", 13),
                )])
                .map_err(plot_err)?;
        }
        for o in &a.obstacles {
            let pts: Vec<(f64, f64)> = (0..=32)
                .map(|k| {
                    let t = k as f64 / 32.0 * std::f64::consts::TAU;
                    (o.position_m[1] + o.radius_m * t.sin(), o.position_m[0] + o.radius_m * t.cos())
                })
                .collect();
            chart.draw_series([Polygon::new(pts, RGBColor(120, 120, 120).filled())]).map_err(plot_err)?;
        }
    }
    for (k, (run, track)) in runs.iter().zip(&tracks).enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(track.iter().copied(), ShapeStyle::from(&colour).stroke_width(2)))
            .map_err(plot_err)?
            .label(run.label())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.8)).draw().map_err(plot_err)?;
    area.present().map_err(plot_err)
}

/// The mission's phases as (start, end, colour) spans, for shading.
fn phases(run: &Run) -> Vec<(f64, f64, RGBColor)> {
    let t = run.numbers("time_s").unwrap_or_default();
    let states = run.text("state");
    let colour = |s: &str| match s {
        "search" => Some(RGBColor(255, 240, 200)),
        "track" => Some(RGBColor(220, 240, 255)),
        "avoid" => Some(RGBColor(255, 215, 215)),
        s if s.starts_with("pass") => Some(RGBColor(220, 255, 220)),
        _ => None,
    };
    let mut spans: Vec<(f64, f64, RGBColor)> = Vec::new();
    for (k, s) in states.iter().enumerate() {
        let (Some(c), Some(&t0)) = (colour(s), t.get(k)) else { continue };
        let t1 = t.get(k + 1).copied().unwrap_or(t0);
        match spans.last_mut() {
            Some(last) if last.2 == c && (last.1 - t0).abs() < 1e-6 => last.1 = t1,
            _ => spans.push((t0, t1, c)),
        }
    }
    spans
}

/// Commanded body velocity against measured (PX4's NED velocity turned into the body's
/// heading by the true yaw, or PX4's yaw rate directly), four panels.
fn velocity<DB: DrawingBackend>(area: DrawingArea<DB, Shift>, run: &Run) -> Result<()> {
    area.fill(&WHITE).map_err(plot_err)?;
    let t = run.numbers("time_s").unwrap_or_default();
    let col = |n: &str| run.numbers(n).unwrap_or_else(|| vec![f64::NAN; t.len()]);
    let (vn, ve, vd, yr) = (col("vel_n_m_s"), col("vel_e_m_s"), col("vel_d_m_s"), col("yaw_rate_rad_s"));
    let yaw = col("truth_yaw_rad");
    let forward: Vec<f64> = (0..t.len()).map(|k| vn[k] * yaw[k].cos() + ve[k] * yaw[k].sin()).collect();
    let right: Vec<f64> = (0..t.len()).map(|k| -vn[k] * yaw[k].sin() + ve[k] * yaw[k].cos()).collect();
    let panels = [
        ("forward, m/s", col("cmd_forward_m_s"), forward),
        ("right, m/s", col("cmd_right_m_s"), right),
        ("down, m/s", col("cmd_down_m_s"), vd),
        ("yaw rate, rad/s", col("cmd_yaw_rate_rad_s"), yr),
    ];
    let (title, rest) = area.split_vertically(36);
    title
        .draw_text(
            &format!("{}: commanded (red) and measured (blue)", run.label()),
            &("sans-serif", 18).into_text_style(&title),
            (10, 8),
        )
        .map_err(plot_err)?;
    let spans = phases(run);
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0).max(t.first().copied().unwrap_or(0.0) + 1.0),
    );
    for (panel, (name, cmd, measured)) in rest.split_evenly((4, 1)).into_iter().zip(panels) {
        let cmd_pts = pairs(&t, &cmd);
        let meas_pts = pairs(&t, &measured);
        let (lo, hi) = bounds(cmd_pts.iter().chain(&meas_pts).copied()).map_or((-1.0, 1.0), |(_, y)| y);
        let pad = ((hi - lo) * 0.1).max(0.05);
        let mut chart = ChartBuilder::on(&panel)
            .margin(6)
            .x_label_area_size(28)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
            .map_err(plot_err)?;
        chart.configure_mesh().y_desc(name).x_desc("time, s").draw().map_err(plot_err)?;
        chart
            .draw_series(spans.iter().map(|(a, b, c)| Rectangle::new([(*a, lo - pad), (*b, hi + pad)], c.filled())))
            .map_err(plot_err)?;
        chart.draw_series(LineSeries::new(meas_pts, BLUE.stroke_width(2))).map_err(plot_err)?;
        chart.draw_series(LineSeries::new(cmd_pts, RED.stroke_width(1))).map_err(plot_err)?;
    }
    area.present().map_err(plot_err)
}

/// The IBVS feature error (e_xn, e_yn, e_an, e_yaw) over time, phases shaded.
fn ibvs_error<DB: DrawingBackend>(area: DrawingArea<DB, Shift>, run: &Run) -> Result<()> {
    area.fill(&WHITE).map_err(plot_err)?;
    let t = run.numbers("time_s").unwrap_or_default();
    let names = ["e_xn", "e_yn", "e_an", "e_yaw"];
    let series: Vec<Vec<(f64, f64)>> = names.iter().map(|n| pairs(&t, &run.numbers(n).unwrap_or_default())).collect();
    let (lo, hi) = bounds(series.iter().flatten().copied()).map_or((-1.0, 1.0), |(_, y)| y);
    let (t0, t1) = (t.first().copied().unwrap_or(0.0), t.last().copied().unwrap_or(1.0));
    let mut chart = ChartBuilder::on(&area)
        .caption(format!("{}: IBVS error", run.label()), ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(t0..t1.max(t0 + 1.0), (lo - 0.05)..(hi + 0.05))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc("time, s").y_desc("error").draw().map_err(plot_err)?;
    let spans = phases(run);
    chart
        .draw_series(spans.iter().map(|(a, b, c)| Rectangle::new([(*a, lo - 0.05), (*b, hi + 0.05)], c.filled())))
        .map_err(plot_err)?;
    for (k, (name, s)) in names.iter().zip(series).enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(s.iter().map(|p| Circle::new(*p, 1, colour.filled())))
            .map_err(plot_err)?
            .label(*name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, colour.filled()));
    }
    chart.configure_series_labels().border_style(BLACK).background_style(WHITE.mix(0.8)).draw().map_err(plot_err)?;
    area.present().map_err(plot_err)
}

/// The depth decisions (CLEAR, LEFT, CENTER, RIGHT) as points, with the LOCKED spans shaded.
fn avoidance<DB: DrawingBackend>(area: DrawingArea<DB, Shift>, run: &Run) -> Result<()> {
    area.fill(&WHITE).map_err(plot_err)?;
    let t = run.numbers("time_s").unwrap_or_default();
    let decisions = run.text("decision");
    let locks = run.text("lock");
    let (t0, t1) = (t.first().copied().unwrap_or(0.0), t.last().copied().unwrap_or(1.0));
    let levels = ["CLEAR", "LEFT", "CENTER", "RIGHT"];
    let mut chart = ChartBuilder::on(&area)
        .caption(format!("{}: depth decisions, LOCKED shaded", run.label()), ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(70)
        .build_cartesian_2d(t0..t1.max(t0 + 1.0), -0.5f64..3.5f64)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_labels(4)
        .y_label_formatter(&|y| levels.get(y.round() as usize).copied().unwrap_or("").to_string())
        .draw()
        .map_err(plot_err)?;
    let locked: Vec<(f64, f64)> =
        t.windows(2).zip(&locks).filter(|(_, l)| *l == "LOCKED").map(|(w, _)| (w[0], w[1])).collect();
    chart
        .draw_series(
            locked.iter().map(|(a, b)| Rectangle::new([(*a, -0.5), (*b, 3.5)], RGBColor(255, 215, 215).filled())),
        )
        .map_err(plot_err)?;
    let points = t.iter().zip(&decisions).filter_map(|(t, d)| {
        levels.iter().position(|l| l == d).map(|k| Circle::new((*t, k as f64), 3, COLOURS[k % COLOURS.len()].filled()))
    });
    chart.draw_series(points).map_err(plot_err)?;
    area.present().map_err(plot_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chatter_counts_only_consecutive_tracking_rows_of_gate_one() {
        let state: Vec<String> = ["search", "track", "track", "track", "avoid", "track"].map(String::from).to_vec();
        let gate = [1.0, 1.0, 1.0, 1.0, 1.0, 2.0];
        let right = [5.0, 0.1, -0.1, 0.1, 9.0, -9.0];
        let yaw = [0.0, 0.0, 0.0, 0.3, 0.0, 0.0];
        let c = chatter(&state, &gate, &right, &yaw).expect("two steps");
        assert_eq!(c.steps, 2);
        assert!((c.right_rms_m_s - 0.2).abs() < 1e-12, "{c:?}");
        assert!((c.right_max_m_s - 0.2).abs() < 1e-12);
        assert!((c.yaw_rate_rms_rad_s - (0.09f64 / 2.0).sqrt()).abs() < 1e-12);
        assert!((c.yaw_rate_max_rad_s - 0.3).abs() < 1e-12);
        assert_eq!(chatter(&state[..1], &gate, &right, &yaw), None);
    }
}
