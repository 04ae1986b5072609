//! Moving obstacles in generated arenas (`[movers]` of the evaluation spec): whether an
//! arena has one, its kind and speed, and its path, drawn from a stream of their own so
//! that a spec without movers draws every other feature as before.
//!
//! Two paths, as the rooms the drone flies in have them:
//! - **crossing**: the mover walks across a leg between gates, from beside it to beyond the
//!   other side, and starts when the vehicle comes near a point on the leg placed so that
//!   the two would meet at the crossing (`timing` 1) or miss by a little (the range around
//!   it); some meet at the worst moment.
//! - **gate**: the mover stands just beyond a gate, in its opening, and walks away
//!   sideways some seconds after the vehicle comes near (or never, for a share of them).

use serde::{Deserialize, Serialize};

use common::rng::SplitMix64;
use sim::arena::{Gate, Room};
use sim::movers::{Mover, MoverKind, PathMode};

use crate::eval::spec::Range;

/// `[movers]` of the evaluation spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MoverSpec {
    /// Share of arenas with a mover, [0, 1] (0: none, and nothing is drawn).
    pub share: f64,
    /// Movers in an arena that has any, inclusive, 1..=4.
    pub count: [u32; 2],
    /// The kinds drawn from, uniformly.
    pub kinds: Vec<MoverKind>,
    /// Walking speed, m/s (a walking adult 1.0-1.4; slow ones 0.3).
    pub speed_m_s: Range,
    /// Share of movers that stop and start (walk 1.5 s, stand 2 s, over and over).
    pub stop_and_go_share: f64,
    /// Share of movers that stand in a gate's opening instead of crossing a leg.
    pub gate_share: f64,
    /// Of those, the share that never leave (the vehicle must land, not push through).
    pub gate_forever_share: f64,
    /// How long a mover in a gate stays after the vehicle comes near, s.
    pub gate_stay_s: Range,
    /// Where a crossing meets its leg, as a fraction of the way from the last gate.
    pub along: Range,
    /// How far beside the leg a crossing starts, m.
    pub start_offset_m: Range,
    /// A crossing's timing: 1 meets the vehicle at the crossing point (flying at about
    /// 0.35 m/s), less is early, more is late.
    pub timing: Range,
}

impl Default for MoverSpec {
    fn default() -> Self {
        MoverSpec {
            share: 0.0,
            count: [1, 1],
            kinds: vec![MoverKind::Person, MoverKind::Cylinder],
            speed_m_s: [0.3, 1.4],
            stop_and_go_share: 0.2,
            gate_share: 0.25,
            gate_forever_share: 0.2,
            gate_stay_s: [3.0, 12.0],
            along: [0.35, 0.8],
            start_offset_m: [1.5, 3.0],
            timing: [0.6, 1.4],
        }
    }
}

impl MoverSpec {
    /// Checks the ranges; `Err((field, reason))`.
    pub fn check(&self) -> Result<(), (String, String)> {
        let f = |n: &str| format!("movers.{n}");
        for (name, v) in [
            ("share", self.share),
            ("stop_and_go_share", self.stop_and_go_share),
            ("gate_share", self.gate_share),
            ("gate_forever_share", self.gate_forever_share),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err((f(name), format!("= {v} must be in [0, 1]")));
            }
        }
        for (name, r, lo, hi) in [
            ("speed_m_s", self.speed_m_s, 0.05, 3.0),
            ("gate_stay_s", self.gate_stay_s, 0.0, 120.0),
            ("along", self.along, 0.0, 1.0),
            ("start_offset_m", self.start_offset_m, 0.3, 10.0),
            ("timing", self.timing, 0.1, 5.0),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && lo <= r[0] && r[0] <= r[1] && r[1] <= hi) {
                return Err((f(name), format!("= {r:?} must be [min, max] within [{lo}, {hi}]")));
            }
        }
        if self.count[0] > self.count[1] || self.count[1] > 4 || self.count[1] == 0 {
            return Err((f("count"), format!("= {:?} must be [min, max] within 1..=4", self.count)));
        }
        if self.share > 0.0 && self.kinds.is_empty() {
            return Err((f("kinds"), "must name at least one kind (person, cylinder)".into()));
        }
        Ok(())
    }
}

/// What a case's mover is, for the report: kind, speed and path (`None`: no mover).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MoverCase {
    pub kind: String,
    pub speed_m_s: f64,
    /// `crossing`, `gate` or `gate-forever`.
    pub path: String,
    /// Movers in the arena (the kind, speed and path are the first's).
    #[serde(default = "one_mover")]
    pub count: usize,
}

fn one_mover() -> usize {
    1
}

/// The vehicle's speed a crossing is timed against, m/s (the servo's and the avoidance
/// legs' typical speed).
const VEHICLE_M_S: f64 = 0.35;

/// The movers of case `seed` in a course with these gates (in flying order, the first leg
/// from `takeoff`), inside `room`.
pub fn draw(
    seed: u64,
    spec: &MoverSpec,
    gates: &[Gate],
    takeoff: [f64; 2],
    room: &Room,
) -> (Vec<Mover>, Option<MoverCase>) {
    if spec.share <= 0.0 || gates.is_empty() || spec.kinds.is_empty() {
        return (Vec::new(), None);
    }
    let mut rng = SplitMix64::new(common::rng::Stream::Arena.seed(seed) ^ 0x30_7E_u64);
    if rng.next_f64() >= spec.share {
        return (Vec::new(), None);
    }
    // A fixed count draws nothing, so that adding it left every other draw as it was.
    let count = match spec.count {
        [a, b] if a >= b => a.max(1) as usize,
        [a, b] => (u64::from(a.max(1)) + rng.next_u64() % u64::from(b - a.max(1) + 1)) as usize,
    };
    let drawn: Vec<(Mover, MoverCase)> = (0..count).map(|_| one(&mut rng, spec, gates, takeoff, room)).collect();
    let first = drawn.first().map(|(_, c)| MoverCase { count, ..c.clone() });
    (drawn.into_iter().map(|(m, _)| m).collect(), first)
}

/// One mover of a case, from the case's mover stream.
fn one(rng: &mut SplitMix64, spec: &MoverSpec, gates: &[Gate], takeoff: [f64; 2], room: &Room) -> (Mover, MoverCase) {
    let r = |rng: &mut SplitMix64, range: Range| rng.uniform(range[0], range[1].max(range[0] + 1e-12));
    let kind = spec.kinds[(rng.next_u64() % spec.kinds.len() as u64) as usize];
    let speed = r(rng, spec.speed_m_s);
    let (radius, height) = match kind {
        MoverKind::Person => (0.25, 1.75),
        MoverKind::Cylinder => (0.25, 1.2),
    };
    let inside = |p: [f64; 2]| {
        let m = radius + 0.05;
        [p[0].clamp(room.x_m[0] + m, room.x_m[1] - m), p[1].clamp(room.y_m[0] + m, room.y_m[1] - m)]
    };
    let leg = (rng.next_u64() % gates.len() as u64) as usize;
    let g = &gates[leg];
    let mut mover = Mover { radius_m: radius, height_m: height, ..Mover::walking(kind, [0.0; 2], [0.0; 2], speed) };
    let path;
    if rng.next_f64() < spec.gate_share {
        // Just beyond the gate, in its opening; away sideways after a while (or never).
        let (_, u, _) = g.axes();
        let side = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
        let at = g.local_to_world(0.3, 0.0, 0.0);
        let away = at + u * (side * 3.0);
        mover.from_m = inside([at.x, at.y]);
        mover.to_m = inside([away.x, away.y]);
        let before = g.local_to_world(-1.5, 0.0, 0.0);
        mover.trigger_point_m = Some([before.x, before.y]);
        mover.trigger_distance_m = 1.0;
        let forever = rng.next_f64() < spec.gate_forever_share;
        mover.delay_s = if forever { 600.0 } else { r(rng, spec.gate_stay_s) };
        path = if forever { "gate-forever" } else { "gate" };
    } else {
        // Across the leg from the last gate (or the takeoff) to this one.
        let a = match leg {
            0 => takeoff,
            k => gates[k - 1].position_m,
        };
        let b = g.position_m;
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy).max(1e-6);
        let (d, nrm) = ([dx / len, dy / len], [-dy / len, dx / len]);
        let f = r(rng, spec.along);
        let p = [a[0] + dx * f, a[1] + dy * f];
        let side = if rng.next_u64() & 1 == 0 { 1.0 } else { -1.0 };
        let offset = r(rng, spec.start_offset_m);
        mover.from_m = inside([p[0] + side * nrm[0] * offset, p[1] + side * nrm[1] * offset]);
        mover.to_m = inside([p[0] - side * nrm[0] * 2.0, p[1] - side * nrm[1] * 2.0]);
        // The vehicle is `lead` before the crossing when the mover starts: they meet at
        // timing 1.
        let lead = (VEHICLE_M_S * offset / speed * r(rng, spec.timing)).min(f * len);
        mover.trigger_point_m = Some([p[0] - d[0] * lead, p[1] - d[1] * lead]);
        mover.trigger_distance_m = 0.6;
        path = "crossing";
    }
    mover.mode = PathMode::Once;
    if rng.next_f64() < spec.stop_and_go_share {
        (mover.walk_s, mover.pause_s) = (1.5, 2.0);
    }
    let case = MoverCase { kind: kind.name().into(), speed_m_s: speed, path: path.into(), count: 1 };
    (mover, case)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn course() -> (Vec<Gate>, Room) {
        let arena = sim::arena::Arena::paper_default();
        (arena.gates, arena.room)
    }

    #[test]
    fn no_share_draws_nothing() {
        let (gates, room) = course();
        assert_eq!(draw(1, &MoverSpec::default(), &gates, [0.0, 0.0], &room), (Vec::new(), None));
    }

    #[test]
    fn the_share_is_kept_and_every_mover_is_a_valid_arena_mover() {
        let (gates, room) = course();
        let spec = MoverSpec { share: 0.5, ..MoverSpec::default() };
        let inside = |p: [f64; 2]| p[0] > room.x_m[0] && p[0] < room.x_m[1] && p[1] > room.y_m[0] && p[1] < room.y_m[1];
        let mut with = 0;
        let mut paths = std::collections::BTreeSet::new();
        for seed in 0..400 {
            let (movers, case) = draw(seed, &spec, &gates, [0.0, 0.0], &room);
            assert_eq!(movers.len(), usize::from(case.is_some()));
            for (i, m) in movers.iter().enumerate() {
                m.check(i, inside, room.height_m).unwrap_or_else(|e| panic!("seed {seed}: {e:?}"));
            }
            if let Some(c) = case {
                with += 1;
                paths.insert(c.path);
            }
        }
        assert!((160..=240).contains(&with), "about half the arenas: {with} of 400");
        assert_eq!(paths.len(), 3, "crossings, gates and gates never left: {paths:?}");
    }

    #[test]
    fn a_count_range_draws_that_many() {
        let (gates, room) = course();
        let spec = MoverSpec { share: 1.0, count: [2, 3], ..MoverSpec::default() };
        for seed in 0..20 {
            let (movers, case) = draw(seed, &spec, &gates, [0.0, 0.0], &room);
            assert!((2..=3).contains(&movers.len()), "{}", movers.len());
            assert_eq!(case.map(|c| c.count), Some(movers.len()));
        }
    }

    #[test]
    fn a_bad_range_names_the_field() {
        let spec = MoverSpec { share: 1.5, ..MoverSpec::default() };
        assert_eq!(spec.check().unwrap_err().0, "movers.share");
        let spec = MoverSpec { speed_m_s: [1.0, 0.5], ..MoverSpec::default() };
        assert_eq!(spec.check().unwrap_err().0, "movers.speed_m_s");
    }
}
