//! Moving obstacles: people and cylinders that walk a path through the arena.
//!
//! A mover walks from `from_m` to `to_m` at `speed_m_s`, either once (a crossing: it stops
//! at the end and stays) or back and forth for ever. It starts at the beginning of the
//! flight, or when the vehicle first comes within `trigger_distance_m` of the path's start
//! (a crossing timed to meet the vehicle). It may stop and start: `walk_s` walking, then
//! `pause_s` standing, over and over. Its position is a pure function of the time since it
//! started, so the renderer, the collision check and a recording all see one mover.
//!
//! # Conventions
//! World NED as in [`crate::arena`]; horizontal positions `[x, y]` in metres; a mover's
//! `heading` is the direction it walks (0 = north), and a person's legs swing along it.

use serde::{Deserialize, Serialize};

/// What moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MoverKind {
    /// An adult: two legs that swing as it walks, a torso and a head.
    #[default]
    Person,
    /// A vertical cylinder on wheels (a trolley, a bin being pushed).
    Cylinder,
}

impl MoverKind {
    pub fn name(self) -> &'static str {
        match self {
            MoverKind::Person => "person",
            MoverKind::Cylinder => "cylinder",
        }
    }
}

/// How the path is walked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PathMode {
    /// From `from_m` to `to_m`, then stand there.
    #[default]
    Once,
    /// From `from_m` to `to_m` and back, for ever.
    BackAndForth,
}

/// One moving obstacle in the arena file (`[[movers]]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mover {
    #[serde(default)]
    pub kind: MoverKind,
    /// Start of the path, `[x, y]` m.
    pub from_m: [f64; 2],
    /// End of the path, `[x, y]` m.
    pub to_m: [f64; 2],
    /// Walking speed, m/s (a walking adult 1.0-1.4; a slow one 0.3).
    pub speed_m_s: f64,
    #[serde(default)]
    pub mode: PathMode,
    /// Start walking when the vehicle first comes within this horizontal distance of
    /// `trigger_point_m`, m; 0: walk from the start of the flight.
    #[serde(default)]
    pub trigger_distance_m: f64,
    /// The point the trigger distance is measured from, `[x, y]` m (default: `from_m`): a
    /// point on the vehicle's line makes a crossing that meets it.
    #[serde(default)]
    pub trigger_point_m: Option<[f64; 2]>,
    /// Stand this long after the trigger before walking, s (someone who stops in a gate's
    /// opening and leaves after a while).
    #[serde(default)]
    pub delay_s: f64,
    /// Stop and start: walk this long, then stand for `pause_s`, over and over, s (0: never
    /// stops).
    #[serde(default)]
    pub walk_s: f64,
    #[serde(default)]
    pub pause_s: f64,
    /// Radius of the body (a person's shoulders, or the cylinder), m.
    #[serde(default = "default_radius")]
    pub radius_m: f64,
    /// Height, m.
    #[serde(default = "default_height")]
    pub height_m: f64,
}

fn default_radius() -> f64 {
    0.25
}

fn default_height() -> f64 {
    1.75
}

/// Where a mover is at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MoverPose {
    pub kind: MoverKind,
    /// Centre of its footprint, `[x, y]` m.
    pub position_m: [f64; 2],
    /// The direction it walks (or last walked), rad.
    pub heading_rad: f64,
    /// Its velocity, `[x, y]` m/s (zero while it stands).
    pub velocity_m_s: [f64; 2],
    /// Distance walked so far, m (a person's legs swing with it).
    pub walked_m: f64,
    pub radius_m: f64,
    pub height_m: f64,
}

/// A person's stride (one leg's swing forward and back), m.
pub const STRIDE_M: f64 = 1.4;

impl MoverPose {
    /// The two legs' centres (`[x, y]`) of a person: side by side across the heading,
    /// swinging in antiphase along it.
    pub fn legs(&self) -> [[f64; 2]; 2] {
        let (c, s) = (self.heading_rad.cos(), self.heading_rad.sin());
        let swing = 0.18 * (std::f64::consts::TAU * self.walked_m / STRIDE_M).sin();
        let hip = 0.1;
        let at = |along: f64, across: f64| {
            [self.position_m[0] + along * c - across * s, self.position_m[1] + along * s + across * c]
        };
        [at(swing, -hip), at(-swing, hip)]
    }
}

impl Mover {
    /// A mover walking from `from_m` to `to_m` at `speed_m_s` once, from the start of the
    /// flight, without stopping, with an adult's size.
    pub fn walking(kind: MoverKind, from_m: [f64; 2], to_m: [f64; 2], speed_m_s: f64) -> Mover {
        Mover {
            kind,
            from_m,
            to_m,
            speed_m_s,
            mode: PathMode::Once,
            trigger_distance_m: 0.0,
            trigger_point_m: None,
            delay_s: 0.0,
            walk_s: 0.0,
            pause_s: 0.0,
            radius_m: default_radius(),
            height_m: default_height(),
        }
    }

    /// Where the trigger distance is measured from.
    pub fn trigger_from(&self) -> [f64; 2] {
        self.trigger_point_m.unwrap_or(self.from_m)
    }

    /// The path's length, m.
    pub fn length_m(&self) -> f64 {
        (self.to_m[0] - self.from_m[0]).hypot(self.to_m[1] - self.from_m[1])
    }

    /// Distance walked `elapsed_s` after it started (pauses taken out), m, unbounded.
    fn walked_after(&self, elapsed_s: f64) -> f64 {
        let t = elapsed_s.max(0.0);
        let walking = if self.walk_s > 0.0 && self.pause_s > 0.0 {
            let cycle = self.walk_s + self.pause_s;
            let whole = (t / cycle).floor();
            whole * self.walk_s + (t - whole * cycle).min(self.walk_s)
        } else {
            t
        };
        walking * self.speed_m_s
    }

    /// Whether it is walking `elapsed_s` after it started (not in a pause).
    fn walking_at(&self, elapsed_s: f64) -> bool {
        if self.walk_s > 0.0 && self.pause_s > 0.0 {
            elapsed_s.max(0.0) % (self.walk_s + self.pause_s) < self.walk_s
        } else {
            true
        }
    }

    /// Its pose `elapsed_s` after it started (`None`: not started, it stands at the start).
    pub fn pose_after(&self, elapsed_s: Option<f64>) -> MoverPose {
        let len = self.length_m();
        let dir = if len > 1e-9 {
            [(self.to_m[0] - self.from_m[0]) / len, (self.to_m[1] - self.from_m[1]) / len]
        } else {
            [1.0, 0.0]
        };
        let walked = elapsed_s.map_or(0.0, |t| self.walked_after(t));
        // Position along the path and which way it is going.
        let (along, forward, done) = match self.mode {
            _ if len <= 1e-9 => (0.0, true, true),
            PathMode::Once => (walked.min(len), true, walked >= len),
            PathMode::BackAndForth => {
                let k = walked.rem_euclid(2.0 * len);
                if k <= len { (k, true, false) } else { (2.0 * len - k, false, false) }
            }
        };
        let sign = if forward { 1.0 } else { -1.0 };
        let moving = elapsed_s.is_some_and(|t| self.walking_at(t)) && !done;
        let speed = if moving { self.speed_m_s } else { 0.0 };
        MoverPose {
            kind: self.kind,
            position_m: [self.from_m[0] + dir[0] * along, self.from_m[1] + dir[1] * along],
            heading_rad: (sign * dir[1]).atan2(sign * dir[0]),
            velocity_m_s: [sign * dir[0] * speed, sign * dir[1] * speed],
            walked_m: walked.min(if self.mode == PathMode::Once { len } else { f64::INFINITY }),
            radius_m: self.radius_m,
            height_m: self.height_m,
        }
    }

    /// Checks one mover of an arena file; `Err((field, reason))` names what is wrong.
    pub fn check(
        &self,
        i: usize,
        inside: impl Fn([f64; 2]) -> bool,
        room_height_m: f64,
    ) -> Result<(), (String, String)> {
        let f = |name: &str| format!("movers[{i}].{name}");
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (name, p) in [("from_m", self.from_m), ("to_m", self.to_m), ("trigger_point_m", self.trigger_from())] {
            if !finite(&p) || !inside(p) {
                return Err((f(name), "must lie inside the room".into()));
            }
        }
        for (name, v, lo, hi) in [
            ("speed_m_s", self.speed_m_s, 0.0, 5.0),
            ("trigger_distance_m", self.trigger_distance_m, 0.0, 100.0),
            ("walk_s", self.walk_s, 0.0, 600.0),
            ("pause_s", self.pause_s, 0.0, 600.0),
            ("delay_s", self.delay_s, 0.0, 600.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err((f(name), format!("= {v} must be in [{lo}, {hi}]")));
            }
        }
        if !(self.radius_m > 0.05 && self.radius_m < 2.0) {
            return Err((f("radius_m"), format!("= {} must be in (0.05, 2) m", self.radius_m)));
        }
        if !(self.height_m > 0.2 && self.height_m <= room_height_m) {
            return Err((f("height_m"), format!("= {} must be in (0.2, room height] m", self.height_m)));
        }
        Ok(())
    }
}

/// The arena's movers as the flight goes on: when each started.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MoverSet {
    movers: Vec<Mover>,
    started_s: Vec<Option<f64>>,
}

impl MoverSet {
    pub fn new(movers: &[Mover]) -> MoverSet {
        MoverSet { movers: movers.to_vec(), started_s: movers.iter().map(|_| None).collect() }
    }

    pub fn is_empty(&self) -> bool {
        self.movers.is_empty()
    }

    /// Starts the movers whose trigger the vehicle (true horizontal position) has reached.
    pub fn update(&mut self, now_s: f64, vehicle_xy: [f64; 2]) {
        for (m, started) in self.movers.iter().zip(&mut self.started_s) {
            if started.is_none() {
                let at = m.trigger_from();
                let d = (vehicle_xy[0] - at[0]).hypot(vehicle_xy[1] - at[1]);
                if m.trigger_distance_m <= 0.0 || d <= m.trigger_distance_m {
                    *started = Some(now_s);
                }
            }
        }
    }

    /// Every mover's pose at `now_s`.
    pub fn poses(&self, now_s: f64) -> Vec<MoverPose> {
        self.movers
            .iter()
            .zip(&self.started_s)
            .map(|(m, s)| m.pose_after(s.map(|s| now_s - s - m.delay_s).filter(|t| *t >= 0.0)))
            .collect()
    }
}

/// Horizontal and vertical clearance from a sphere of radius `r` at `p` (NED) to a mover's
/// body (an upright cylinder), m; negative when they touch.
pub fn clearance(pose: &MoverPose, p: [f64; 3], r: f64) -> f64 {
    let d = (p[0] - pose.position_m[0]).hypot(p[1] - pose.position_m[1]) - pose.radius_m;
    let h = -p[2];
    let c = if h > pose.height_m { (d.max(0.0).powi(2) + (h - pose.height_m).powi(2)).sqrt() } else { d };
    c - r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walker(mode: PathMode) -> Mover {
        Mover { mode, ..Mover::walking(MoverKind::Person, [0.0, -2.0], [0.0, 2.0], 1.0) }
    }

    #[test]
    fn a_crossing_walks_once_and_stays() {
        let m = walker(PathMode::Once);
        assert_eq!(m.pose_after(None).position_m, [0.0, -2.0]);
        let p = m.pose_after(Some(1.5));
        assert!((p.position_m[1] + 0.5).abs() < 1e-12 && (p.velocity_m_s[1] - 1.0).abs() < 1e-12);
        assert!((p.heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "walks east");
        let end = m.pose_after(Some(10.0));
        assert_eq!(end.position_m, [0.0, 2.0]);
        assert_eq!(end.velocity_m_s, [0.0, 0.0], "stands at the end");
    }

    #[test]
    fn back_and_forth_turns_at_the_ends() {
        let m = walker(PathMode::BackAndForth);
        let p = m.pose_after(Some(5.0));
        assert!((p.position_m[1] - 1.0).abs() < 1e-12, "4 m out, 1 m back: {p:?}");
        assert!(p.velocity_m_s[1] < 0.0);
        assert!((m.pose_after(Some(8.0)).position_m[1] + 2.0).abs() < 1e-12);
    }

    #[test]
    fn stop_and_go_stands_in_its_pauses() {
        let m = Mover { walk_s: 1.0, pause_s: 2.0, ..walker(PathMode::Once) };
        let a = m.pose_after(Some(1.5));
        let b = m.pose_after(Some(2.5));
        assert_eq!(a.position_m, b.position_m, "paused from 1 s to 3 s");
        assert_eq!(a.velocity_m_s, [0.0, 0.0]);
        assert!((m.pose_after(Some(3.5)).position_m[1] + 0.5).abs() < 1e-12, "1.5 m walked by 3.5 s");
    }

    #[test]
    fn a_trigger_starts_it_when_the_vehicle_comes_near() {
        let mut set = MoverSet::new(&[Mover { trigger_distance_m: 3.0, ..walker(PathMode::Once) }]);
        set.update(0.0, [-5.0, 0.0]);
        assert_eq!(set.poses(4.0)[0].position_m, [0.0, -2.0], "not triggered");
        set.update(4.0, [-1.0, -0.5]);
        let p = set.poses(5.0)[0];
        assert!((p.position_m[1] + 1.0).abs() < 1e-12, "walked 1 s since the trigger: {p:?}");
        let mut late = MoverSet::new(&[Mover { trigger_distance_m: 3.0, delay_s: 2.0, ..walker(PathMode::Once) }]);
        late.update(4.0, [-1.0, -0.5]);
        assert_eq!(late.poses(5.5)[0].position_m, [0.0, -2.0], "stands for its delay");
        assert!((late.poses(7.0)[0].position_m[1] + 1.0).abs() < 1e-12);
    }

    #[test]
    fn legs_swing_in_antiphase_along_the_heading() {
        let m = walker(PathMode::BackAndForth);
        let p = m.pose_after(Some(STRIDE_M / 4.0));
        let [l, r] = p.legs();
        // Walking east: the legs are apart across it (north-south) and along it (east).
        assert!((l[0] - r[0]).abs() > 0.15 && (l[1] - r[1]).abs() > 0.3, "{l:?} {r:?}");
        assert!(clearance(&p, [0.0, p.position_m[1] + 0.6, -1.0], 0.2) > 0.1);
        assert!(clearance(&p, [0.0, p.position_m[1] + 0.3, -1.0], 0.2) < 0.0);
        assert!(clearance(&p, [0.0, p.position_m[1], -2.3], 0.2) > 0.3, "flies over");
    }
}
