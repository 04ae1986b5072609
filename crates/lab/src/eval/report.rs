//! The evaluation report (`air eval report results.jsonl --out report/`): completion rates
//! with 95 % Wilson intervals by variant and by arena feature, the paper's comparison, the
//! causes of failure, the failed runs with their folders, and SVG plots.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};

use crate::eval::run::ResultLine;

/// The 95 % Wilson score interval of k successes in n trials, as fractions.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p, z) = (n as f64, k as f64 / n as f64, 1.96_f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Reads a results file; the error names the line that does not parse.
pub fn read_results(path: &Path) -> Result<Vec<ResultLine>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        out.push(
            serde_json::from_str(line).with_context(|| format!("{}:{}: not a results line", path.display(), i + 1))?,
        );
    }
    if out.is_empty() {
        bail!("{}: no results (fly some with `air eval run`)", path.display());
    }
    Ok(out)
}

/// One row of counts.
#[derive(Debug, Default, Clone, Copy)]
struct Tally {
    n: usize,
    completed: usize,
    collisions: usize,
    lost: usize,
    timeout: usize,
}

impl Tally {
    fn add(&mut self, r: &ResultLine) {
        self.n += 1;
        self.completed += usize::from(r.completed());
        self.collisions += usize::from(r.collisions > 0);
        self.lost += usize::from(r.outcome == "lost target");
        self.timeout += usize::from(r.outcome == "timeout");
    }

    fn of<'a>(rows: impl IntoIterator<Item = &'a ResultLine>) -> Tally {
        let mut t = Tally::default();
        rows.into_iter().for_each(|r| t.add(r));
        t
    }

    fn cells(&self) -> String {
        let (lo, hi) = wilson(self.completed, self.n);
        let rate = if self.n == 0 { 0.0 } else { 100.0 * self.completed as f64 / self.n as f64 };
        format!(
            "{} | {} | {rate:.1} % | {:.1}–{:.1} % | {} | {} | {} | {}",
            self.n,
            self.completed,
            100.0 * lo,
            100.0 * hi,
            self.collisions,
            self.lost,
            self.timeout,
            (self.n - self.completed).saturating_sub(self.collisions + self.lost + self.timeout)
        )
    }
}

const HEADER: &str = "| n | completed | rate | 95 % Wilson | collisions | lost tag | timeout | other |";
const RULE: &str = "|---|---|---|---|---|---|---|---|";

fn bearing_bucket(deg: f64) -> &'static str {
    match deg {
        d if d < 20.0 => "0–20°",
        d if d < 40.0 => "20–40°",
        d if d < 60.0 => "40–60°",
        _ => "60° and more",
    }
}

/// Rows of `results` grouped by `key`, one table row per group.
fn table_by(results: &[&ResultLine], title: &str, key: impl Fn(&ResultLine) -> String) -> String {
    let mut groups: BTreeMap<String, Vec<&ResultLine>> = BTreeMap::new();
    for r in results {
        groups.entry(key(r)).or_default().push(r);
    }
    let mut s = format!("| {title} {}\n|---{RULE}\n", &HEADER[1..]);
    for (k, rows) in &groups {
        let _ = writeln!(s, "| {k} | {} |", Tally::of(rows.iter().copied()).cells());
    }
    s
}

/// A texture family, marked when the committed depth network never saw it.
fn texture_label(family: &str) -> String {
    match family {
        "" => "(not recorded)".into(),
        "camo" => "camo (held out of training)".into(),
        f => format!("{f} (trained on)"),
    }
}

/// Avoidance manoeuvres, and the false ones (begun with no cylinder within 2 m ahead by the
/// simulator's truth), by variant and texture family, within the assumptions.
fn manoeuvre_section(results: &[ResultLine]) -> String {
    let mut md = String::from(
        "\n## Avoidance manoeuvres by texture family, within the assumptions\n\nA manoeuvre is false when it began with no cylinder's surface within 2 m of the vehicle and within 40° of its heading (simulator's truth).\n\n| variant | texture family | flights | manoeuvres | false | flights with a false one |\n|---|---|---|---|---|---|\n",
    );
    let mut groups: BTreeMap<(String, String), Vec<&ResultLine>> = BTreeMap::new();
    for r in results.iter().filter(|r| r.within_assumptions && r.variant.starts_with("avoidance")) {
        groups.entry((r.variant.clone(), texture_label(&r.texture))).or_default().push(r);
    }
    for ((v, t), rows) in &groups {
        let manoeuvres: u64 = rows.iter().map(|r| r.avoidance_manoeuvres).sum();
        let false_ones: u64 = rows.iter().map(|r| r.false_manoeuvres).sum();
        let flights = rows.iter().filter(|r| r.false_manoeuvres > 0).count();
        let _ = writeln!(md, "| {v} | {t} | {} | {manoeuvres} | {false_ones} | {flights} |", rows.len());
    }
    md
}

/// A mover's group for the report: its path, kind and speed band.
fn mover_group(r: &ResultLine) -> String {
    match &r.mover {
        None => "no mover".into(),
        Some(m) => {
            let band = match m.speed_m_s {
                v if v < 0.6 => "slow (< 0.6 m/s)",
                v if v < 1.0 => "0.6-1.0 m/s",
                _ => "walking (>= 1.0 m/s)",
            };
            format!("{} {}, {band}", m.kind, m.path)
        }
    }
}

/// Moving obstacles: completion by mover group and variant, within the assumptions, and
/// the clearance kept and the time held.
fn mover_section(results: &[ResultLine]) -> String {
    let rows: Vec<&ResultLine> = results.iter().filter(|r| r.within_assumptions).collect();
    let mut md = String::from("\n## Moving obstacles, within the assumptions\n\n");
    md.push_str(&table_by(&rows, "variant, mover |", |r| format!("{}, {}", r.variant, mover_group(r))));
    md.push_str("\nBy how long the mover was in the camera's view (55°, within 3 m) before the vehicle's closest approach to it, by the simulator's truth: a mover on a collision course at constant bearing outside the view is never seen by a forward camera.\n\n");
    let movers: Vec<&ResultLine> = rows.iter().copied().filter(|r| r.mover.is_some()).collect();
    md.push_str(&table_by(&movers, "variant, mover in view |", |r| {
        let seen = match r.mover_in_view_s {
            Some(s) if s >= 1.0 => "1 s or more",
            Some(_) => "under 1 s",
            None => "(not recorded)",
        };
        format!("{}, {seen}", r.variant)
    }));
    md.push_str(
        "\nClearance to the mover is the smallest distance between the vehicle's collision sphere and the mover's body at each instant (simulator's truth); time held is the time the mission spent yielding to movers and waiting at blocked gates.\n\n| variant | mover | flights | hit the mover | clearance, median | clearance under 0.2 m | time held, mean |\n|---|---|---|---|---|---|---|\n",
    );
    let mut groups: BTreeMap<(String, String), Vec<&ResultLine>> = BTreeMap::new();
    for r in &rows {
        groups.entry((r.variant.clone(), mover_group(r))).or_default().push(r);
    }
    for ((v, g), rs) in &groups {
        let hit = rs
            .iter()
            .filter(|r| r.failure_cause.contains("(mover)") || r.failure_cause.contains("moving cylinder"))
            .count();
        let mut c: Vec<f64> = rs.iter().filter_map(|r| r.min_mover_clearance_m).collect();
        c.sort_by(f64::total_cmp);
        let median = c.get(c.len() / 2).map_or("-".to_string(), |m| format!("{m:.2} m"));
        let close = c.iter().filter(|&&x| x < 0.2).count();
        let held = rs.iter().map(|r| r.yield_time_s).sum::<f64>() / rs.len().max(1) as f64;
        let _ = writeln!(md, "| {v} | {g} | {} | {hit} | {median} | {close} | {held:.1} s |", rs.len());
    }
    md
}

/// The fault matrix: flights with a fault, by fault kind and onset, and by variant.
fn fault_section(faulted: &[&ResultLine]) -> String {
    let mut md = String::from("\n## Faults\n\n");
    md.push_str("Each arena flown once per fault of the matrix (`air eval run --fault-matrix FILE`); ");
    md.push_str("onset in seconds after takeoff.\n\n");
    md.push_str(&table_by(faulted, "fault, variant |", |r| format!("`{}`, {}", r.fault, r.variant)));
    md.push('\n');
    md.push_str(&table_by(faulted, "fault kind |", |r| r.fault.split(['@', '=']).next().unwrap_or("").to_string()));
    md.push_str("\n| fault | outcome | flights |\n|---|---|---|\n");
    let mut outcomes: BTreeMap<(String, String), usize> = BTreeMap::new();
    for r in faulted {
        let what = if r.failsafes.is_empty() {
            r.outcome.clone()
        } else {
            format!("{} ({})", r.outcome, r.failsafes.join(", "))
        };
        *outcomes.entry((r.fault.clone(), what)).or_default() += 1;
    }
    for ((f, o), n) in &outcomes {
        let _ = writeln!(md, "| `{f}` | {o} | {n} |");
    }
    md
}

/// For each cases folder the results came from (and that has a `generation.toml`): the
/// gate counts and cylinders per leg drawn from the spec beside those written and those
/// flown, and the placements the checks rejected.
fn distribution_section(results: &[ResultLine]) -> String {
    let mut dirs: Vec<&str> = results.iter().map(|r| r.cases_dir.as_str()).filter(|d| !d.is_empty()).collect();
    dirs.sort_unstable();
    dirs.dedup();
    let mut md = String::new();
    for dir in dirs {
        let Ok(Some(g)) = super::read_generation(Path::new(dir)) else { continue };
        let flown: Vec<&ResultLine> = results.iter().filter(|r| r.cases_dir == dir).collect();
        let arenas = |f: &dyn Fn(&ResultLine) -> bool| {
            let mut a: Vec<&str> = flown.iter().filter(|r| f(r)).map(|r| r.arena.as_str()).collect();
            a.sort_unstable();
            a.dedup();
            a.len()
        };
        let rejected: u64 = g.rejected.values().sum();
        let _ = writeln!(
            md,
            "\n### Drawn and flown: `{dir}`\n\n{} seeds drawn, {} written, {} infeasible; {rejected} of {} placements rejected ({:.0} %): {}.\n",
            g.seeds[1].saturating_sub(g.seeds[0]),
            g.written,
            g.infeasible.len(),
            g.placements_tried,
            100.0 * rejected as f64 / g.placements_tried.max(1) as f64,
            g.rejected.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
        );
        md.push_str("| gates | drawn | written | flown |\n|---|---|---|---|\n");
        for (k, drawn) in &g.drawn_gates {
            let n: usize = k.parse().unwrap_or(0);
            let written = g.written_gates.get(k).copied().unwrap_or(0);
            let _ = writeln!(md, "| {n} | {drawn} | {written} | {} |", arenas(&|r| r.gates == n));
        }
        md.push_str("\n| cylinders on a leg | drawn | written |\n|---|---|---|\n");
        for (k, drawn) in &g.drawn_leg_cylinders {
            let written = g.written_leg_cylinders.get(k).copied().unwrap_or(0);
            let _ = writeln!(md, "| {} | {drawn} | {written} |", k.parse::<usize>().unwrap_or(0));
        }
        for why in &g.infeasible {
            let _ = writeln!(md, "\n- infeasible: {why}");
        }
    }
    if !md.is_empty() {
        md.insert_str(0, "## The distribution drawn and the one flown\n");
        md.push('\n');
    }
    md
}

/// Which flight software flew the results: one line per build, and a warning when a batch
/// was flown by more than one.
fn builds_section(results: &[ResultLine]) -> String {
    let mut builds: BTreeMap<&str, usize> = BTreeMap::new();
    for r in results {
        *builds.entry(if r.build.is_empty() { "(not recorded)" } else { r.build.as_str() }).or_default() += 1;
    }
    let mut md = String::new();
    if builds.len() > 1 {
        md.push_str("**Warning: these results were flown by more than one build of the flight software.**\n\n");
    }
    md.push_str("| flown by | flights |\n|---|---|\n");
    for (b, n) in &builds {
        let _ = writeln!(md, "| {b} | {n} |");
    }
    let mismatches = results.iter().filter(|r| r.outcome == "belief mismatch").count();
    let _ = writeln!(md, "\nBelief and truth disagreed in {mismatches} of {} flights.\n", results.len());
    md
}

/// The report's Markdown; the plots are written into `out` when given.
pub fn report(all_results: &[ResultLine], out: Option<&Path>) -> Result<String> {
    // A flight on the true state is its own variant: "avoidance, true state" beside
    // "avoidance" (on the estimator). Lines from before the estimator flew on the truth.
    let labelled: Vec<ResultLine> = all_results
        .iter()
        .map(|r| {
            let mut r = r.clone();
            if !r.estimator {
                r.variant = format!("{}, true state", r.variant);
            }
            // A flight on a depth network is its own variant beside the oracle's.
            if !r.depth.is_empty() && r.depth != "oracle" {
                r.variant = format!("{}, {}", r.variant, r.depth);
            }
            r
        })
        .collect();
    let all_results = &labelled[..];
    let faulted: Vec<&ResultLine> = all_results.iter().filter(|r| !r.fault.is_empty()).collect();
    let clean: Vec<ResultLine> = all_results.iter().filter(|r| r.fault.is_empty()).cloned().collect();
    if clean.is_empty() {
        let mut md = String::from("# Evaluation under faults\n\n");
        let _ = writeln!(md, "{} flights, each with one fault.", faulted.len());
        md.push_str(&fault_section(&faulted));
        return Ok(md);
    }
    let results = &clean[..];
    let mut md = String::from("# Evaluation\n\n");
    let variants: Vec<String> = {
        let mut v: Vec<String> = results.iter().map(|r| r.variant.clone()).collect();
        v.sort();
        v.dedup();
        v
    };
    let arenas = {
        let mut a: Vec<&str> = results.iter().map(|r| r.arena.as_str()).collect();
        a.sort();
        a.dedup();
        a.len()
    };
    let _ = writeln!(md, "{} flights over {arenas} arenas; variants: {}.\n", results.len(), variants.join(", "));
    md.push_str(
        "A flight counts as completed by the simulator's truth: it flew through every gate's opening in order, touched nothing, and the mission ended `completed`. A flight whose software believes it flew other gates than the simulator saw is a `belief mismatch`, whatever it believed.\n\n",
    );
    md.push_str(&builds_section(results));
    md.push_str(&distribution_section(results));
    md.push_str("## By variant\n\n");
    let all: Vec<&ResultLine> = results.iter().collect();
    md.push_str(&table_by(&all, "variant, arenas |", |r| {
        format!("{}, {}", r.variant, if r.within_assumptions { "within the assumptions" } else { "beyond them" })
    }));
    md.push_str("\n## The paper's comparison: arenas with obstacles, within the assumptions\n\n");
    // Only arenas flown by every variant, so that the rows compare the same arenas.
    let flown_by_all =
        |arena: &str| variants.iter().all(|v| results.iter().any(|r| r.arena == arena && &r.variant == v));
    let compared: Vec<&ResultLine> =
        results.iter().filter(|r| r.obstacles > 0 && r.within_assumptions && flown_by_all(&r.arena)).collect();
    let _ = writeln!(md, "The arenas flown by every variant ({} flights).\n", compared.len());
    md.push_str(&table_by(&compared, "variant |", |r| r.variant.clone()));
    for v in &variants {
        let rows: Vec<&ResultLine> = results.iter().filter(|r| &r.variant == v && r.within_assumptions).collect();
        let _ = writeln!(md, "\n## {v}, within the assumptions, by arena feature\n");
        md.push_str(&table_by(&rows, "gates |", |r| r.gates.to_string()));
        md.push('\n');
        md.push_str(&table_by(&rows, "cylinders |", |r| r.obstacles.to_string()));
        md.push('\n');
        md.push_str(&table_by(&rows, "largest bearing |", |r| bearing_bucket(r.max_bearing_deg).into()));
        md.push('\n');
        md.push_str(&table_by(&rows, "depth rate |", |r| format!("{} Hz", r.depth_rate_hz)));
        if rows.iter().any(|r| !r.texture.is_empty()) {
            md.push('\n');
            md.push_str(&table_by(&rows, "texture family |", |r| texture_label(&r.texture)));
        }
    }
    if results.iter().any(|r| !r.texture.is_empty()) {
        md.push_str(&manoeuvre_section(results));
    }
    if results.iter().any(|r| r.mover.is_some()) {
        md.push_str(&mover_section(results));
    }
    md.push_str("\n## Why flights failed\n\n| variant | cause | flights |\n|---|---|---|\n");
    let mut causes: BTreeMap<(String, String), usize> = BTreeMap::new();
    for r in results.iter().filter(|r| !r.completed()) {
        *causes.entry((r.variant.clone(), r.failure_cause.clone())).or_default() += 1;
    }
    for ((v, c), n) in &causes {
        let _ = writeln!(md, "| {v} | {c} | {n} |");
    }
    md.push_str("\n## Failed flights\n\n| arena | variant | within | outcome | cause | run folder |\n|---|---|---|---|---|---|\n");
    let mut failed: Vec<&ResultLine> = results.iter().filter(|r| !r.completed()).collect();
    failed.sort_by(|a, b| (&a.arena, &a.variant).cmp(&(&b.arena, &b.variant)));
    for r in failed {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | `{}` |",
            r.arena, r.variant, r.within_assumptions, r.outcome, r.failure_cause, r.run_dir
        );
    }
    if !faulted.is_empty() {
        md.push_str(&fault_section(&faulted));
    }
    if let Some(dir) = out {
        md.push_str(&plots(results, &variants, dir)?);
    }
    Ok(md)
}

/// The plots, as SVG files in `dir`; returns the Markdown that shows them.
fn plots(results: &[ResultLine], variants: &[String], dir: &Path) -> Result<String> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let rate = |rows: &[&ResultLine]| {
        if rows.is_empty() { 0.0 } else { rows.iter().filter(|r| r.completed()).count() as f64 / rows.len() as f64 }
    };
    let mut md = String::from("\n## Plots\n\n");
    let mut by = |name: &str, title: &str, key: &dyn Fn(&ResultLine) -> String| -> Result<()> {
        let mut bars = Vec::new();
        let mut keys: Vec<String> = results.iter().map(key).collect();
        keys.sort();
        keys.dedup();
        for k in &keys {
            for v in variants {
                let rows: Vec<&ResultLine> = results.iter().filter(|r| &key(r) == k && &r.variant == v).collect();
                bars.push((format!("{k} {v}"), rate(&rows), rows.len()));
            }
        }
        let file = format!("{name}.svg");
        std::fs::write(dir.join(&file), bar_chart(title, &bars, "completed"))
            .with_context(|| format!("cannot write {}", dir.join(&file).display()))?;
        let _ = writeln!(md, "![{title}]({file})\n");
        Ok(())
    };
    by("success-by-bearing", "Completion by largest bearing", &|r| bearing_bucket(r.max_bearing_deg).into())?;
    by("success-by-depth-rate", "Completion by depth rate", &|r| format!("{} Hz", r.depth_rate_hz))?;
    let histogram = |name: &str, title: &str, values: Vec<f64>, step: f64| -> Result<String> {
        let mut counts: BTreeMap<i64, usize> = BTreeMap::new();
        for v in &values {
            *counts.entry((v / step).floor() as i64).or_default() += 1;
        }
        let max = values.len().max(1) as f64;
        let bars: Vec<(String, f64, usize)> =
            counts.iter().map(|(b, n)| (format!("{:.1}", *b as f64 * step), *n as f64 / max, *n)).collect();
        let file = format!("{name}.svg");
        std::fs::write(dir.join(&file), bar_chart(title, &bars, "share of flights"))
            .with_context(|| format!("cannot write {}", dir.join(&file).display()))?;
        Ok(format!("![{title}]({file})\n\n"))
    };
    let clearances: Vec<f64> = results.iter().filter_map(|r| r.min_obstacle_clearance_m).filter(|c| *c < 5.0).collect();
    md.push_str(&histogram("clearance", "Smallest obstacle clearance, m", clearances, 0.1)?);
    let times: Vec<f64> = results.iter().filter(|r| r.completed()).map(|r| r.flight_time_s).collect();
    md.push_str(&histogram("flight-time", "Flight time of completed flights, s", times, 10.0)?);
    Ok(md)
}

/// A plain SVG bar chart: one bar per (label, value in [0, 1], count).
fn bar_chart(title: &str, bars: &[(String, f64, usize)], axis: &str) -> String {
    let (w, h, left, bottom, top) = (760.0, 360.0, 60.0, 110.0, 40.0);
    let plot_h = h - bottom - top;
    let step = (w - left - 20.0) / bars.len().max(1) as f64;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{left}\" y=\"24\" font-size=\"15\">{title}</text>\n"
    );
    for k in 0..=4 {
        let y = top + plot_h * (1.0 - f64::from(k) / 4.0);
        let _ = writeln!(
            s,
            "<line x1=\"{left}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}%</text>",
            w - 20.0,
            left - 6.0,
            y + 4.0,
            k * 25
        );
    }
    for (i, (label, v, n)) in bars.iter().enumerate() {
        let x = left + step * i as f64 + step * 0.15;
        let bh = plot_h * v.clamp(0.0, 1.0);
        let colour = if label.contains("ibvs-only") { "#d9822b" } else { "#2b7bd9" };
        let _ = writeln!(
            s,
            "<rect x=\"{x:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{bh:.1}\" fill=\"{colour}\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{n}</text>",
            top + plot_h - bh,
            step * 0.7,
            x + step * 0.35,
            top + plot_h - bh - 4.0
        );
        let _ = writeln!(
            s,
            "<text transform=\"translate({:.1},{:.1}) rotate(40)\">{label}</text>",
            x + step * 0.2,
            top + plot_h + 14.0
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"14\" y=\"{:.1}\" transform=\"rotate(-90 14 {:.1})\">{axis}</text>",
        top + plot_h / 2.0,
        top + plot_h / 2.0
    );
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_of_all_successes_stays_below_one_hundred_percent_at_the_low_end() {
        let (lo, hi) = wilson(200, 200);
        assert!((lo - 0.9812).abs() < 1e-3, "{lo}");
        assert_eq!(hi, 1.0);
    }

    #[test]
    fn wilson_of_half_is_symmetric() {
        let (lo, hi) = wilson(50, 100);
        assert!((lo + hi - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_bar_chart_is_an_svg_document() {
        let svg = bar_chart("t", &[("a".into(), 0.5, 2)], "x");
        assert!(svg.starts_with("<svg"));
    }
}
