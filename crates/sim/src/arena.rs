//! The arena: room, gates with their tags, cylindrical obstacles, takeoff point, light.
//!
//! # Conventions
//! - World frame NED: x north, y east, z down, origin on the floor. Horizontal positions
//!   are `[x, y]` in metres; vertical sizes are *heights above the floor* (positive up) and
//!   say so in their names, so an arena file never needs a negative z.
//! - A gate's `yaw_rad` is the heading a drone flies through it (0 = north). Its local
//!   axes: `n` along that heading, `u` to the right of a drone flying through, up.
//! - A gate's tag is on the near face of the panel below the opening, facing the
//!   approaching drone; its `size_m` is the black square's edge.
//!
//! The built-in default mirrors the paper's experiment: take off, gate 1 with tag 0 ahead
//! within 4 m, then two cylinders on the way to gate 2 with tag 1, off to the left.

use nalgebra::Vector3;

use crate::estimator::EstimatorParams;
use crate::movers::Mover;
use serde::{Deserialize, Serialize};

/// A problem in an arena file: which field, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArenaError {
    #[error("{file}:{line}: {message}")]
    Parse { file: String, line: usize, message: String },
    #[error("{file}: `{field}` {reason}")]
    Invalid { file: String, field: String, reason: String },
}

/// The room: a box with a textured floor, walls and ceiling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    /// Extent along x (north), metres: `[min, max]`.
    pub x_m: [f64; 2],
    /// Extent along y (east), metres: `[min, max]`.
    pub y_m: [f64; 2],
    /// Ceiling height, metres.
    pub height_m: f64,
    /// Edge of the floor's checker tiles, metres.
    #[serde(default = "default_tile")]
    pub floor_tile_m: f64,
}

fn default_tile() -> f64 {
    0.5
}

/// An AprilTag on a gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagSpec {
    /// tag36h11 id.
    pub id: u32,
    /// Edge of the black square, metres.
    pub size_m: f64,
    /// Height of the tag centre above the floor, metres.
    pub centre_height_m: f64,
    /// Offset of the tag centre along the gate (`u`, right of the approaching drone), metres.
    #[serde(default)]
    pub offset_m: f64,
}

/// A gate: two posts, a top bar, a bottom bar, and a panel below the opening that carries
/// the tag.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gate {
    /// Centre of the gate's base, `[x, y]` metres.
    pub position_m: [f64; 2],
    /// Heading of a drone flying through, radians (0 = north, positive toward east).
    pub yaw_rad: f64,
    /// Clear width of the opening, metres.
    pub opening_width_m: f64,
    /// Height of the opening's lower edge above the floor, metres.
    pub opening_bottom_m: f64,
    /// Clear height of the opening, metres.
    pub opening_height_m: f64,
    /// Cross-section of posts and bars, and thickness of the panel, metres.
    #[serde(default = "default_frame")]
    pub frame_thickness_m: f64,
    pub tag: TagSpec,
}

impl Gate {
    /// Unit vectors of the gate's local axes in the world: (n, u, up).
    pub fn axes(&self) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let (c, s) = (self.yaw_rad.cos(), self.yaw_rad.sin());
        (Vector3::new(c, s, 0.0), Vector3::new(-s, c, 0.0), Vector3::new(0.0, 0.0, -1.0))
    }

    /// A point given in the gate's local coordinates (n, u, height), in the world.
    pub fn local_to_world(&self, n: f64, u: f64, height: f64) -> Vector3<f64> {
        let (an, au, aup) = self.axes();
        Vector3::new(self.position_m[0], self.position_m[1], 0.0) + an * n + au * u + aup * height
    }

    /// Centre of the tag's face in the world.
    pub fn tag_centre_world(&self) -> Vector3<f64> {
        self.local_to_world(-self.frame_thickness_m / 2.0, self.tag.offset_m, self.tag.centre_height_m)
    }

    /// The five boxes of the gate, each as its centre in the world and its half extents
    /// along the gate's axes (n, u, up): the left and right posts, the top bar, the bottom
    /// bar, and the panel below the opening that carries the tag.
    pub fn frame_parts(&self) -> [(Vector3<f64>, [f64; 3]); 5] {
        let t = self.frame_thickness_m;
        let w = self.opening_width_m;
        let top = self.opening_bottom_m + self.opening_height_m;
        let post = (top + t) / 2.0;
        let panel_top = self.opening_bottom_m - t;
        let part = |u: f64, up: f64, hu: f64, hup: f64| (self.local_to_world(0.0, u, up), [t / 2.0, hu, hup]);
        [
            part(-(w + t) / 2.0, post, t / 2.0, post),
            part((w + t) / 2.0, post, t / 2.0, post),
            part(0.0, top + t / 2.0, w / 2.0, t / 2.0),
            part(0.0, self.opening_bottom_m - t / 2.0, w / 2.0, t / 2.0),
            part(0.0, panel_top / 2.0, w / 2.0, panel_top / 2.0),
        ]
    }

    /// The tag's black-square corners in the world, in the AprilTag detector's order as an
    /// approaching drone sees it: bottom-left, bottom-right, top-right, top-left.
    pub fn tag_corners_world(&self) -> [Vector3<f64>; 4] {
        let (_, u, up) = self.axes();
        let c = self.tag_centre_world();
        let h = self.tag.size_m / 2.0;
        [c - u * h - up * h, c + u * h - up * h, c + u * h + up * h, c - u * h + up * h]
    }
}

fn default_frame() -> f64 {
    0.06
}

/// A vertical cylinder standing on the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    pub position_m: [f64; 2],
    pub radius_m: f64,
    pub height_m: f64,
    /// Base colour, linear RGB in [0, 1].
    #[serde(default = "default_cylinder_colour")]
    pub colour: [f64; 3],
}

fn default_cylinder_colour() -> [f64; 3] {
    [0.75, 0.35, 0.15]
}

/// Where the vehicle starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Takeoff {
    pub position_m: [f64; 2],
    #[serde(default)]
    pub yaw_rad: f64,
}

/// A directional light plus ambient light.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Light {
    /// Direction *toward* the light, NED (normalized on load); default from above-front.
    pub direction: [f64; 3],
    /// Ambient share, [0, 1].
    pub ambient: f64,
    /// Overall brightness multiplier, (0, 3].
    pub brightness: f64,
}

impl Default for Light {
    fn default() -> Self {
        Light { direction: [-0.4, 0.3, -1.0], ambient: 0.45, brightness: 1.0 }
    }
}

/// The whole arena.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    pub room: Room,
    pub takeoff: Takeoff,
    #[serde(default)]
    pub light: Light,
    #[serde(default)]
    pub gates: Vec<Gate>,
    #[serde(default)]
    pub obstacles: Vec<Cylinder>,
    /// Moving obstacles: people and cylinders that walk a path (see [`crate::movers`]).
    #[serde(default)]
    pub movers: Vec<Mover>,
    /// What the autopilot's GPS-denied estimator gets wrong (see [`crate::estimator`]);
    /// without the table, the defaults.
    #[serde(default)]
    pub estimator: EstimatorParams,
    /// How the surfaces look (`[look]`); without the table, the lab's look.
    #[serde(default)]
    pub look: Look,
}

/// How the arena's surfaces look: one texture family for the floor, walls, gate frames and
/// cylinders, so that a depth network has to read depth from different images (and one
/// family can be kept out of its training to measure it on a look it never saw).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Look {
    #[serde(default)]
    pub family: TextureFamily,
}

/// The texture families the renderer draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TextureFamily {
    /// A checker floor, fine-grained walls and cylinders, plain frames (the look every
    /// flight had before the families).
    #[default]
    Lab,
    /// A plank floor, plaster walls with broad stains, cylinders with horizontal bands.
    Wood,
    /// A small-tile floor, brick walls, frames and cylinders with coarse grain.
    Brick,
    /// Large multi-scale blotches on every surface, low contrast (held out of the depth
    /// network's training).
    Camo,
}

impl TextureFamily {
    pub const ALL: [TextureFamily; 4] =
        [TextureFamily::Lab, TextureFamily::Wood, TextureFamily::Brick, TextureFamily::Camo];

    pub fn name(self) -> &'static str {
        match self {
            TextureFamily::Lab => "lab",
            TextureFamily::Wood => "wood",
            TextureFamily::Brick => "brick",
            TextureFamily::Camo => "camo",
        }
    }
}

impl std::fmt::Display for TextureFamily {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TextureFamily {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        TextureFamily::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| {
            let names: Vec<&str> = TextureFamily::ALL.iter().map(|f| f.name()).collect();
            format!("unknown texture family `{s}`: one of {}", names.join(", "))
        })
    }
}

/// The default arena as TOML (also shipped as `config/arena.default.toml`).
pub const DEFAULT_ARENA_TOML: &str = include_str!("../../../config/arena.default.toml");

impl Arena {
    /// The built-in arena of the paper's experiment.
    pub fn paper_default() -> Arena {
        // The file is part of the source tree and checked by a test; fall back to an empty
        // room only if someone breaks it, so that the caller still gets a usable arena.
        Arena::from_toml_str(DEFAULT_ARENA_TOML, "arena.default.toml").unwrap_or_else(|_| Arena {
            room: Room { x_m: [-1.0, 11.0], y_m: [-4.0, 4.0], height_m: 3.0, floor_tile_m: 0.5 },
            takeoff: Takeoff { position_m: [0.0, 0.0], yaw_rad: 0.0 },
            light: Light::default(),
            gates: vec![],
            obstacles: vec![],
            movers: vec![],
            estimator: EstimatorParams::default(),
            look: Look::default(),
        })
    }

    /// Parses and checks an arena file; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Arena, ArenaError> {
        let arena: Arena = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(1, |s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            ArenaError::Parse { file: file.into(), line, message: e.message().trim().replace('\n', " ") }
        })?;
        arena.validate(file)?;
        Ok(arena)
    }

    fn validate(&self, file: &str) -> Result<(), ArenaError> {
        let bad = |field: String, reason: String| Err(ArenaError::Invalid { file: file.into(), field, reason });
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let r = &self.room;
        if !finite(&[r.x_m[0], r.x_m[1], r.y_m[0], r.y_m[1], r.height_m, r.floor_tile_m]) {
            return bad("room".into(), "has a value that is not a finite number".into());
        }
        if r.x_m[1] - r.x_m[0] < 1.0 || r.y_m[1] - r.y_m[0] < 1.0 {
            return bad("room.x_m".into(), "must be [min, max] with max at least 1 m above min (same for y_m)".into());
        }
        if !(1.0..=50.0).contains(&r.height_m) {
            return bad("room.height_m".into(), format!("= {} must be in [1, 50] m", r.height_m));
        }
        if r.floor_tile_m <= 0.01 {
            return bad("room.floor_tile_m".into(), "must be more than 0.01 m".into());
        }
        let inside = |p: [f64; 2]| p[0] > r.x_m[0] && p[0] < r.x_m[1] && p[1] > r.y_m[0] && p[1] < r.y_m[1];
        if !finite(&self.takeoff.position_m) || !inside(self.takeoff.position_m) || !self.takeoff.yaw_rad.is_finite() {
            return bad("takeoff.position_m".into(), "must lie inside the room".into());
        }
        if let Err((field, reason)) = self.estimator.check() {
            return bad(field, reason);
        }
        let l = &self.light;
        let norm = (l.direction[0].powi(2) + l.direction[1].powi(2) + l.direction[2].powi(2)).sqrt();
        if !finite(&l.direction) || norm < 1e-6 {
            return bad("light.direction".into(), "must be a non-zero vector".into());
        }
        if !(0.0..=1.0).contains(&l.ambient) {
            return bad("light.ambient".into(), format!("= {} must be in [0, 1]", l.ambient));
        }
        if !(l.brightness > 0.0 && l.brightness <= 3.0) {
            return bad("light.brightness".into(), format!("= {} must be in (0, 3]", l.brightness));
        }
        let mut ids = std::collections::BTreeSet::new();
        for (i, g) in self.gates.iter().enumerate() {
            let f = |name: &str| format!("gates[{i}].{name}");
            if !finite(&[g.position_m[0], g.position_m[1], g.yaw_rad]) || !inside(g.position_m) {
                return bad(f("position_m"), "must lie inside the room".into());
            }
            for (name, v, lo, hi) in [
                ("opening_width_m", g.opening_width_m, 0.2, 10.0),
                ("opening_height_m", g.opening_height_m, 0.2, 10.0),
                ("opening_bottom_m", g.opening_bottom_m, 0.0, 10.0),
                ("frame_thickness_m", g.frame_thickness_m, 0.005, 1.0),
                ("tag.size_m", g.tag.size_m, 0.02, 2.0),
            ] {
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return bad(f(name), format!("= {v} must be in [{lo}, {hi}] m"));
                }
            }
            if g.opening_bottom_m + g.opening_height_m + g.frame_thickness_m > r.height_m {
                return bad(f("opening_height_m"), "puts the top bar above the ceiling".into());
            }
            if g.tag.id > 586 {
                return bad(f("tag.id"), format!("= {} is not a tag36h11 id (0..=586)", g.tag.id));
            }
            if !ids.insert(g.tag.id) {
                return bad(f("tag.id"), format!("= {} is used by an earlier gate", g.tag.id));
            }
            let printed = g.tag.size_m * 10.0 / 8.0;
            let panel_top = g.opening_bottom_m - g.frame_thickness_m;
            if g.tag.centre_height_m - printed / 2.0 < 0.0 || g.tag.centre_height_m + printed / 2.0 > panel_top {
                return bad(
                    f("tag.centre_height_m"),
                    format!(
                        "= {}: the printed tag ({printed:.3} m with its white border) must fit on the panel below the opening (floor to {panel_top:.3} m)",
                        g.tag.centre_height_m
                    ),
                );
            }
            if g.tag.offset_m.abs() + printed / 2.0 > g.opening_width_m / 2.0 {
                return bad(f("tag.offset_m"), "puts the tag off the panel".into());
            }
        }
        for (i, c) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{i}].{name}");
            if !finite(&c.position_m) || !inside(c.position_m) {
                return bad(f("position_m"), "must lie inside the room".into());
            }
            if !(c.radius_m > 0.01 && c.radius_m < 5.0) {
                return bad(f("radius_m"), format!("= {} must be in (0.01, 5) m", c.radius_m));
            }
            if !(c.height_m > 0.05 && c.height_m <= r.height_m) {
                return bad(f("height_m"), format!("= {} must be in (0.05, room height] m", c.height_m));
            }
            if !c.colour.iter().all(|v| (0.0..=1.0).contains(v)) {
                return bad(f("colour"), "channels must be in [0, 1]".into());
            }
        }
        for (i, m) in self.movers.iter().enumerate() {
            if let Err((field, reason)) = m.check(i, inside, r.height_m) {
                return bad(field, reason);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_arena_is_the_papers() {
        let a = Arena::from_toml_str(DEFAULT_ARENA_TOML, "arena.default.toml").expect("default parses");
        assert_eq!(a.gates.len(), 2);
        assert_eq!((a.gates[0].tag.id, a.gates[1].tag.id), (0, 1));
        assert_eq!(a.obstacles.len(), 2);
        let d = ((a.gates[0].position_m[0] - a.takeoff.position_m[0]).powi(2)
            + (a.gates[0].position_m[1] - a.takeoff.position_m[1]).powi(2))
        .sqrt();
        assert!(d < 4.0, "gate 1 within 4 m of takeoff: {d}");
        assert_eq!(Arena::paper_default(), a);
    }

    #[test]
    fn bad_files_name_the_field() {
        let base = DEFAULT_ARENA_TOML;
        let cases = [
            (base.replace("id = 1\n", "id = 0\n"), "`gates[1].tag.id` = 0 is used by an earlier gate"),
            (base.replace("radius_m = 0.15", "radius_m = -1.0"), "`obstacles[0].radius_m` = -1"),
            (base.replace("height_m = 3.0", "height_m = 0.2"), "`room.height_m` = 0.2"),
            (base.replace("centre_height_m = 1.0", "centre_height_m = 1.3"), "`gates[0].tag.centre_height_m` = 1.3"),
            (base.replace("[room]", "[room]\ncolour = 3"), "arena.toml:"),
            (base.replace("opening_width_m = 1.0", "opening_width_m = \"wide\""), "invalid type"),
        ];
        for (text, want) in cases {
            let err = Arena::from_toml_str(&text, "arena.toml").expect_err(want).to_string();
            assert!(err.contains(want), "got: {err}\nwant: {want}");
        }
    }
}
