//! Seeded arenas from a [`Spec`], each checked to be flyable, with the mission file a
//! person laying out the course would write (tag ids and sizes, the side to search).
//!
//! An arena's course: take off facing the first gate; after passing gate k the vehicle is
//! about 1 m beyond it (the pass flies 2.2 m from 1.2 m in front), facing along the gate;
//! the next gate stands `distance` away at `bearing` from that heading, yawed a little off
//! the line it is approached on. Cylinders stand on the legs between gates.
//!
//! Flyable means: every tag is in plain sight (no cylinder on the line) from where its
//! search starts; no cylinder is near a gate or its approach and pass corridor; cylinders
//! leave a gap the vehicle fits through between them; gates stand apart and off each
//! other's legs.
//!
//! The distribution flown is the one written down: a case first draws its [`Layout`] (how
//! many gates, which leg leaves the assumptions, how many cylinders on each leg) and keeps
//! it; only the placement (distances, bearings, yaws, where the cylinders stand) is drawn
//! again when a check fails. Redrawing the whole course instead rejected about 78 % of
//! draws, mostly those with more gates and more cylinders, so 5-gate courses and legs with
//! 3 cylinders were rare in what was flown. A layout that no placement in [`ATTEMPTS`]
//! satisfies is reported as infeasible (the case is left out and named), never replaced by
//! an easier one; every case records how many placements it tried and why they failed.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use common::config::Config;
use common::mission::{GatePlan, SearchHint};
use common::rng::SplitMix64;
use sim::arena::{Arena, Cylinder, Gate, Light, Room, TagSpec, Takeoff};
use sim::estimator::EstimatorParams;

use crate::eval::spec::{DepthTiming, EstimatorSpec, Range, Spec};

/// Where the vehicle is after passing a gate, along its heading, m.
const EXIT_BEYOND_M: f64 = 1.0;
/// Where the vehicle converges in front of a gate's tag (z*), m.
const APPROACH_M: f64 = 1.2;
/// Clearance kept around the approach-and-pass corridor of each gate, m (plus radius).
const CORRIDOR_CLEAR_M: f64 = 0.4;
/// Smallest gap between two cylinders, m.
const GAP_M: f64 = 0.9;
/// How many placements of a layout are tried before it is called infeasible.
pub const ATTEMPTS: u32 = 1000;

/// The conditions of a case besides its arena and mission, and what describes it in a
/// report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    pub name: String,
    pub seed: u64,
    /// Every leg within the paper's assumptions (next tag within `distance_m` and
    /// `bearing_deg` of the spec).
    pub within_assumptions: bool,
    pub gates: usize,
    pub obstacles: usize,
    /// Cylinders on each leg between gates (leg k: to gate k + 1).
    #[serde(default)]
    pub obstacles_per_leg: Vec<usize>,
    /// The largest bearing of a next tag from the exit heading, degrees.
    pub max_bearing_deg: f64,
    /// The largest distance from an exit to the next gate, m.
    pub max_distance_m: f64,
    pub depth_rate_hz: f64,
    pub depth_latency_s: f64,
    pub wind_m_s: [f64; 2],
    pub gust_sigma_m_s: f64,
    pub noise_sigma: f64,
    /// Placements tried before this one passed the checks (1: the first did).
    #[serde(default)]
    pub placements_tried: u32,
    /// The arena's texture family.
    #[serde(default)]
    pub texture: sim::arena::TextureFamily,
    /// Its moving obstacle, if any (kind, speed, path).
    #[serde(default)]
    pub mover: Option<crate::eval::movers::MoverCase>,
}

/// One generated case: arena, mission, conditions, and the placements its layout rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    pub case: Case,
    pub arena: Arena,
    pub mission: Config,
    /// Rejected placements, by the check that failed.
    pub rejected: std::collections::BTreeMap<&'static str, u32>,
}

/// What a case draws first and keeps, whatever its placement: the features the spec draws
/// uniformly and a report splits results by.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    pub gates: usize,
    /// The leg (1-based: the leg to gate k + 1) beyond the assumptions, if any.
    pub beyond_leg: Option<usize>,
    /// Cylinders on each leg between gates (leg k: to gate k + 1).
    pub cylinders: Vec<usize>,
}

impl Layout {
    fn draw(rng: &mut SplitMix64, spec: &Spec) -> Layout {
        let gates = draw_int(rng, spec.gates);
        let beyond_leg =
            (gates > 1 && rng.next_f64() < spec.beyond_share).then(|| 1 + (rng.next_u64() as usize) % (gates - 1));
        let cylinders = (1..gates).map(|_| draw_int(rng, spec.obstacles)).collect();
        Layout { gates, beyond_leg, cylinders }
    }

    pub fn obstacles(&self) -> usize {
        self.cylinders.iter().sum()
    }
}

/// Why a seed has no case: its layout has no flyable placement.
#[derive(Debug, Clone, PartialEq)]
pub struct Infeasible {
    pub seed: u64,
    pub layout: Layout,
    pub rejected: std::collections::BTreeMap<&'static str, u32>,
}

impl std::fmt::Display for Infeasible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let l = &self.layout;
        write!(
            f,
            "seed {}: the spec's draw of {} gates with cylinders {:?} per leg{} has no flyable placement in {ATTEMPTS} tries ({:?}); it is left out, not replaced by an easier one (widen distance_m, obstacle_offset_m or obstacle_along, or narrow gates or obstacles)",
            self.seed,
            l.gates,
            l.cylinders,
            l.beyond_leg.map_or(String::new(), |k| format!(", leg {k} beyond the assumptions")),
            self.rejected
        )
    }
}

fn draw(rng: &mut SplitMix64, r: Range) -> f64 {
    if r[1] > r[0] { rng.uniform(r[0], r[1]) } else { r[0] }
}

fn draw_int(rng: &mut SplitMix64, r: [u32; 2]) -> usize {
    let span = u64::from(r[1] - r[0] + 1);
    (u64::from(r[0]) + rng.next_u64() % span) as usize
}

fn sign(rng: &mut SplitMix64) -> f64 {
    if rng.next_u64() & 1 == 0 { -1.0 } else { 1.0 }
}

/// Distance from point p to segment a-b, in the plane.
fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
}

fn ahead(p: [f64; 2], yaw: f64, d: f64) -> [f64; 2] {
    [p[0] + d * yaw.cos(), p[1] + d * yaw.sin()]
}

/// A gate as the default arena builds them, with its tag.
fn gate(position_m: [f64; 2], yaw_rad: f64, tag: TagSpec) -> Gate {
    Gate {
        position_m,
        yaw_rad,
        opening_width_m: 1.0,
        opening_bottom_m: 1.35,
        opening_height_m: 0.8,
        frame_thickness_m: 0.06,
        tag,
    }
}

/// The course's legs: where each search starts, and the gates.
struct Course {
    gates: Vec<Gate>,
    /// Where the search for gate k starts (the takeoff point for gate 0).
    starts: Vec<[f64; 2]>,
    hints: Vec<SearchHint>,
    max_bearing_deg: f64,
    max_distance_m: f64,
    within: bool,
}

fn course(rng: &mut SplitMix64, spec: &Spec, layout: &Layout) -> Course {
    let (n, beyond_leg) = (layout.gates, layout.beyond_leg);
    let mut ids: Vec<u32> = Vec::new();
    while ids.len() < n {
        let id = (rng.next_u64() % 587) as u32;
        if !ids.contains(&id) {
            ids.push(id);
        }
    }
    let tag = |rng: &mut SplitMix64, id: u32| TagSpec {
        id,
        size_m: spec.tag_sizes_m[(rng.next_u64() as usize) % spec.tag_sizes_m.len()],
        centre_height_m: draw(rng, spec.tag_height_m),
        offset_m: 0.0,
    };
    let first = [draw(rng, spec.first_distance_m), draw(rng, spec.first_offset_m)];
    let first_yaw = draw(rng, spec.gate_yaw_deg).to_radians() / 2.0;
    let mut c = Course {
        gates: vec![gate(first, first_yaw, tag(rng, ids[0]))],
        starts: vec![[0.0, 0.0]],
        hints: vec![SearchHint::Unknown],
        max_bearing_deg: (first[1].atan2(first[0])).to_degrees().abs(),
        max_distance_m: (first[0].powi(2) + first[1].powi(2)).sqrt(),
        within: true,
    };
    for k in 1..n {
        let prev = &c.gates[k - 1];
        let exit = ahead(prev.position_m, prev.yaw_rad, EXIT_BEYOND_M);
        let beyond = beyond_leg == Some(k);
        let (distance, bearing) = if beyond {
            // Beyond the assumptions in distance, or in bearing, or both.
            match rng.next_u64() % 3 {
                0 => (draw(rng, spec.beyond_distance_m), draw(rng, spec.bearing_deg)),
                1 => (draw(rng, spec.distance_m), draw(rng, spec.beyond_bearing_deg)),
                _ => (draw(rng, spec.beyond_distance_m), draw(rng, spec.beyond_bearing_deg)),
            }
        } else {
            (draw(rng, spec.distance_m), draw(rng, spec.bearing_deg))
        };
        let side = sign(rng);
        let heading = prev.yaw_rad + side * bearing.to_radians();
        let position = ahead(exit, heading, distance);
        let yaw = heading + draw(rng, spec.gate_yaw_deg).to_radians();
        c.gates.push(gate(position, yaw, tag(rng, ids[k])));
        c.starts.push(exit);
        c.hints.push(if side < 0.0 { SearchHint::Left } else { SearchHint::Right });
        c.max_bearing_deg = c.max_bearing_deg.max(bearing);
        c.max_distance_m = c.max_distance_m.max(distance);
        c.within &= !beyond;
    }
    c
}

/// Cylinders on the legs between gates.
fn obstacles(rng: &mut SplitMix64, spec: &Spec, c: &Course, layout: &Layout) -> Vec<Cylinder> {
    let mut out = Vec::new();
    for k in 1..c.gates.len() {
        let (a, g) = (c.starts[k], &c.gates[k]);
        let approach = ahead(g.position_m, g.yaw_rad, -APPROACH_M);
        // Each cylinder in a slot of its own along the leg (stratified), so that two of
        // them do not need a lucky draw to stand apart.
        let n = layout.cylinders[k - 1];
        let [lo, hi] = spec.obstacle_along;
        for j in 0..n {
            let slot = (hi - lo) / n as f64;
            let t = draw(rng, [lo + slot * j as f64, lo + slot * (j + 1) as f64]);
            let p = [a[0] + t * (approach[0] - a[0]), a[1] + t * (approach[1] - a[1])];
            let (dx, dy) = (approach[0] - a[0], approach[1] - a[1]);
            let len = (dx * dx + dy * dy).sqrt().max(1e-9);
            let off = sign(rng) * draw(rng, spec.obstacle_offset_m);
            let colour = [rng.uniform(0.15, 0.85), rng.uniform(0.15, 0.85), rng.uniform(0.15, 0.85)];
            out.push(Cylinder {
                position_m: [p[0] - dy / len * off, p[1] + dx / len * off],
                radius_m: draw(rng, spec.obstacle_radius_m),
                height_m: 2.5,
                colour,
            });
        }
    }
    out
}

/// Why a draw is not flyable, or `None` when it is.
fn unflyable(c: &Course, cylinders: &[Cylinder]) -> Option<&'static str> {
    for (k, g) in c.gates.iter().enumerate() {
        // The approach-and-pass corridor: from the search start's side to the exit.
        let from = ahead(g.position_m, g.yaw_rad, -APPROACH_M - 0.3);
        let to = ahead(g.position_m, g.yaw_rad, EXIT_BEYOND_M + 0.2);
        for o in cylinders {
            if to_segment(o.position_m, from, to) < o.radius_m + CORRIDOR_CLEAR_M {
                return Some("a cylinder in a gate's corridor");
            }
            let tag = g.tag_centre_world();
            if to_segment(o.position_m, c.starts[k], [tag.x, tag.y]) < o.radius_m + 0.02 {
                return Some("a cylinder hides a tag from where its search starts");
            }
        }
        for (j, h) in c.gates.iter().enumerate() {
            if j != k && to_segment(h.position_m, from, to) < 1.5 {
                return Some("a gate stands on another's corridor");
            }
            if j + 1 == k || j == k || j == k + 1 {
                continue;
            }
            // Off the other legs (from their search start to their gate): not the leg to
            // it, nor the one from it.
            if to_segment(g.position_m, c.starts[j], h.position_m) < 1.2 {
                return Some("a gate stands on another leg");
            }
        }
    }
    for (i, a) in cylinders.iter().enumerate() {
        for b in &cylinders[i + 1..] {
            let d = ((a.position_m[0] - b.position_m[0]).powi(2) + (a.position_m[1] - b.position_m[1]).powi(2)).sqrt();
            if d < a.radius_m + b.radius_m + GAP_M {
                return Some("two cylinders too close to fly between");
            }
        }
    }
    None
}

/// The room around everything, with room to turn.
fn room(c: &Course, cylinders: &[Cylinder]) -> Room {
    let points = c
        .gates
        .iter()
        .map(|g| g.position_m)
        .chain(c.starts.iter().copied())
        .chain(c.gates.iter().map(|g| ahead(g.position_m, g.yaw_rad, EXIT_BEYOND_M)));
    let points: Vec<[f64; 2]> = points.chain(cylinders.iter().map(|o| o.position_m)).collect();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &points {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let margin = 2.5;
    Room {
        x_m: [lo[0] - margin, hi[0] + margin],
        y_m: [lo[1] - margin, hi[1] + margin],
        height_m: 3.0,
        floor_tile_m: 0.5,
    }
}

/// The mission a person would write for the course: each gate's climb measured from its
/// tag's centre to the middle of its opening (servoing ends with the camera level with
/// the tag), so the vehicle passes through the opening's middle whatever the tag's height.
fn mission(c: &Course) -> Config {
    let mut cfg = Config::default();
    cfg.mission.gates = c
        .gates
        .iter()
        .zip(&c.hints)
        .map(|(g, hint)| GatePlan {
            climb_m: ((g.opening_bottom_m + g.opening_height_m / 2.0 - g.tag.centre_height_m) * 100.0).round() / 100.0,
            ..GatePlan::standard(g.tag.id, g.tag.size_m, *hint)
        })
        .collect();
    cfg
}

/// The estimator's errors of case `seed`, from a stream of their own, so that adding
/// them left every other draw of a case as it was.
fn estimator(seed: u64, spec: &EstimatorSpec) -> EstimatorParams {
    let mut rng = SplitMix64::new(common::rng::Stream::Estimator.seed(seed) ^ 0xA7E4);
    let sign = |rng: &mut SplitMix64| if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
    EstimatorParams {
        flow_noise_rad_s: draw(&mut rng, spec.flow_noise_rad_s),
        scale_error: draw(&mut rng, spec.scale_error),
        velocity_bias_m_s: draw(&mut rng, spec.velocity_bias_m_s),
        delay_s: draw(&mut rng, spec.delay_s),
        range_dropout_per_s: draw(&mut rng, spec.range_dropout_per_s),
        yaw_drift_rad_s: sign(&mut rng) * draw(&mut rng, spec.yaw_drift_rad_s),
        ..EstimatorParams::default()
    }
}

/// The texture family of case `seed`, from a stream of its own (a spec with one family
/// draws nothing, so that adding the families left every other draw as it was).
fn family(seed: u64, families: &[sim::arena::TextureFamily]) -> sim::arena::TextureFamily {
    match families {
        [] => sim::arena::TextureFamily::default(),
        [one] => *one,
        many => {
            let mut rng = SplitMix64::new(common::rng::Stream::Arena.seed(seed) ^ 0x7E87_u64);
            many[(rng.next_u64() % many.len() as u64) as usize]
        }
    }
}

/// The case of seed `seed`: its layout, in the first flyable placement.
pub fn generate(spec: &Spec, seed: u64) -> Result<Generated, Infeasible> {
    let mut rng = SplitMix64::new(common::rng::Stream::Arena.seed(seed));
    let layout = Layout::draw(&mut rng, spec);
    let mut why = std::collections::BTreeMap::new();
    for tried in 1..=ATTEMPTS {
        let c = course(&mut rng, spec, &layout);
        let cylinders = obstacles(&mut rng, spec, &c, &layout);
        if let Some(reason) = unflyable(&c, &cylinders) {
            *why.entry(reason).or_insert(0) += 1;
            continue;
        }
        let depth: DepthTiming = spec.depth[(rng.next_u64() as usize) % spec.depth.len()];
        let wind = draw(&mut rng, spec.wind_m_s);
        let wind_dir = rng.uniform(-PI, PI);
        let light = Light {
            direction: [rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), -1.0],
            ambient: draw(&mut rng, spec.ambient),
            brightness: draw(&mut rng, spec.brightness),
        };
        let case = Case {
            name: format!("arena-{seed}"),
            seed,
            within_assumptions: c.within,
            gates: c.gates.len(),
            obstacles: cylinders.len(),
            obstacles_per_leg: layout.cylinders.clone(),
            max_bearing_deg: c.max_bearing_deg,
            max_distance_m: c.max_distance_m,
            depth_rate_hz: depth.rate_hz,
            depth_latency_s: depth.latency_s,
            wind_m_s: [wind * wind_dir.cos(), wind * wind_dir.sin()],
            gust_sigma_m_s: draw(&mut rng, spec.gust_sigma_m_s),
            noise_sigma: draw(&mut rng, spec.noise_sigma),
            placements_tried: tried,
            texture: family(seed, &spec.families),
            mover: None,
        };
        let room = room(&c, &cylinders);
        let (movers, mover) = crate::eval::movers::draw(seed, &spec.movers, &c.gates, [0.0, 0.0], &room);
        let case = Case { mover, ..case };
        let arena = Arena {
            room,
            takeoff: Takeoff { position_m: [0.0, 0.0], yaw_rad: 0.0 },
            light,
            gates: c.gates.clone(),
            obstacles: cylinders,
            movers,
            estimator: estimator(seed, &spec.estimator),
            look: sim::arena::Look { family: case.texture },
        };
        return Ok(Generated { case, mission: mission(&c), arena, rejected: why });
    }
    Err(Infeasible { seed, layout, rejected: why })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_case() {
        let spec = Spec::default();
        assert_eq!(generate(&spec, 7), generate(&spec, 7));
    }

    #[test]
    fn generated_arenas_pass_the_arena_check() {
        let spec = Spec::default();
        for seed in 0..40 {
            let Ok(g) = generate(&spec, seed) else { continue };
            let text = toml::to_string(&g.arena).expect("toml");
            sim::arena::Arena::from_toml_str(&text, "arena.toml").expect("valid arena");
        }
    }

    #[test]
    fn generated_missions_pass_the_mission_check() {
        let spec = Spec::default();
        for seed in 0..40 {
            let Ok(g) = generate(&spec, seed) else { continue };
            Config::from_toml_str(&g.mission.to_toml(), "mission.toml").expect("valid mission");
        }
    }

    #[test]
    fn no_cylinder_hides_a_tag_from_where_its_search_starts() {
        let spec = Spec { obstacles: [1, 2], ..Spec::default() };
        for seed in 0..40 {
            let Ok(g) = generate(&spec, seed) else { continue };
            for (k, gate) in g.arena.gates.iter().enumerate().skip(1) {
                let prev = &g.arena.gates[k - 1];
                let start = ahead(prev.position_m, prev.yaw_rad, EXIT_BEYOND_M);
                let tag = gate.tag_centre_world();
                for o in &g.arena.obstacles {
                    assert!(to_segment(o.position_m, start, [tag.x, tag.y]) > o.radius_m, "seed {seed}");
                }
            }
        }
    }

    #[test]
    fn the_search_hint_points_to_the_side_of_the_next_gate() {
        let g = generate(&Spec { gates: [3, 3], ..Spec::default() }, 3).expect("flyable");
        for k in 1..3 {
            let (prev, next) = (&g.arena.gates[k - 1], &g.arena.gates[k]);
            let start = ahead(prev.position_m, prev.yaw_rad, EXIT_BEYOND_M);
            let to = (next.position_m[1] - start[1]).atan2(next.position_m[0] - start[0]);
            let right = (to - prev.yaw_rad).sin() > 0.0;
            let hint = g.mission.mission.gates[k].search;
            assert_eq!(hint, if right { SearchHint::Right } else { SearchHint::Left }, "gate {k}");
        }
    }

    /// The gate count and the cylinders per leg, as flown, have the spec's uniform
    /// proportions within sampling error (each share within 4 standard errors).
    #[test]
    fn the_flown_distribution_is_the_drawn_one() {
        let spec = Spec::default();
        let cases: Vec<Generated> = (0..300).filter_map(|s| generate(&spec, s).ok()).collect();
        // Seeds 28, 180 and 241 draw layouts with no flyable placement (named, left out).
        assert!(cases.len() >= 294, "{} of 300 seeds had a flyable placement", cases.len());
        let share_ok = |count: usize, n: usize, p: f64| {
            let se = (p * (1.0 - p) / n as f64).sqrt();
            (count as f64 / n as f64 - p).abs() <= 4.0 * se
        };
        let gates = spec.gates[0]..=spec.gates[1];
        let p = 1.0 / gates.clone().count() as f64;
        for g in gates {
            let k = cases.iter().filter(|c| c.case.gates == g as usize).count();
            assert!(
                share_ok(k, cases.len(), p),
                "{k} of {} cases with {g} gates, expected a share of {p:.2}",
                cases.len()
            );
        }
        let legs: Vec<usize> = cases.iter().flat_map(|c| c.case.obstacles_per_leg.clone()).collect();
        let counts = spec.obstacles[0]..=spec.obstacles[1];
        let p = 1.0 / counts.clone().count() as f64;
        for o in counts {
            let k = legs.iter().filter(|n| **n == o as usize).count();
            assert!(share_ok(k, legs.len(), p), "{k} of {} legs with {o} cylinders, expected {p:.2}", legs.len());
        }
    }

    #[test]
    fn a_layout_no_placement_satisfies_is_named_not_replaced() {
        // Cylinders everywhere, no room between them: nothing flies.
        let spec = Spec { gates: [3, 3], obstacles: [6, 6], obstacle_offset_m: [0.0, 0.1], ..Spec::default() };
        let e = generate(&spec, 1).expect_err("infeasible");
        assert_eq!(e.layout.cylinders, vec![6, 6]);
        let text = e.to_string();
        assert!(text.contains("no flyable placement") && text.contains("not replaced"), "{text}");
    }

    #[test]
    fn about_the_beyond_share_of_cases_leave_the_assumptions() {
        let spec = Spec::default();
        let beyond = (0..200).filter_map(|s| generate(&spec, s).ok()).filter(|g| !g.case.within_assumptions).count();
        assert!((20..=60).contains(&beyond), "{beyond} of 200 at a share of 0.2 (of arenas with 2+ gates)");
    }
}
