//! The camera renderer: ray casting of the arena through a distorted pinhole camera.
//!
//! Every pixel's ray comes from the camera model in `common` (undistortion of the pixel
//! position), so the rendered image has exactly the lens distortion of the intrinsics.
//! Pixels that see a tag are supersampled (box filter over the pixel footprint), so tag
//! edges land where the projection puts them and the detector's corners can be compared
//! with ground truth to a fraction of a pixel. Sensor noise, exposure changes and motion
//! blur are applied afterwards, all from a seed.
//!
//! # Conventions
//! - Pixel (u, v) has its centre at integer coordinates (OpenCV's convention).
//! - Rays are kept with z = 1 in the camera frame, so a hit's ray parameter `t` *is* the
//!   z-depth written to the depth buffer.

use nalgebra::{Matrix3, Rotation3, Vector3};

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;

use crate::arena::{Arena, Cylinder, Gate};
use crate::image::{DepthImage, RgbImage};
use crate::tags::TagPattern;

/// A camera pose in the world (NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    pub position: Vector3<f64>,
    pub r_world_cam: Matrix3<f64>,
}

impl CameraPose {
    /// The pose of a camera mounted on a body at `position` with attitude
    /// roll, pitch, yaw (ZYX Euler, radians).
    pub fn from_body(position: Vector3<f64>, roll: f64, pitch: f64, yaw: f64, mount: &CameraMount) -> CameraPose {
        let r_world_body = Rotation3::from_euler_angles(roll, pitch, yaw);
        CameraPose { position, r_world_cam: r_world_body.matrix() * mount.r_body_cam() }
    }

    /// World point to camera frame.
    pub fn to_camera(&self, p_world: &Vector3<f64>) -> Vector3<f64> {
        self.r_world_cam.transpose() * (p_world - self.position)
    }
}

/// Image effects, all deterministic given the seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effects {
    /// Standard deviation of the sensor noise, in 8-bit grey levels (0 = none).
    pub noise_sigma: f64,
    /// Exposure multiplier for this frame (1 = nominal).
    pub exposure: f64,
    /// Camera angular velocity in the camera frame, rad/s, for motion blur.
    pub angular_velocity_cam: Vector3<f64>,
    /// Exposure time for motion blur, seconds (0 = no blur).
    pub exposure_time_s: f64,
    /// Seed of this frame's noise.
    pub seed: u64,
}

impl Default for Effects {
    fn default() -> Self {
        Effects {
            noise_sigma: 0.0,
            exposure: 1.0,
            angular_velocity_cam: Vector3::zeros(),
            exposure_time_s: 0.0,
            seed: 0,
        }
    }
}

/// What a surface looks like.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Texture {
    Plain,
    /// Two-tone checker with the room's floor tile.
    Checker,
    /// Fine value noise at this scale (metres), for walls.
    Grain(f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Material {
    colour: [f64; 3],
    texture: Texture,
}

/// A tag printed on the `-n` face of a box.
#[derive(Debug, Clone)]
struct Decal {
    pattern: TagPattern,
    /// Centre on the face, in the box's local (u, up) coordinates, metres.
    centre_u: f64,
    centre_up: f64,
    /// Edge of the printed square (white border included), metres.
    printed_m: f64,
}

/// A box with yaw only: local axes n (heading), u (right), up.
#[derive(Debug, Clone)]
struct YawBox {
    centre: Vector3<f64>,
    cos: f64,
    sin: f64,
    /// Half extents along n, u, up.
    half: [f64; 3],
    material: Material,
    decal: Option<Decal>,
}

#[derive(Debug, Clone)]
enum Shape {
    Box(YawBox),
    Cylinder { x: f64, y: f64, radius: f64, height: f64, material: Material },
}

/// The nearest intersection along a ray.
#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    colour: [f64; 3],
    on_tag: bool,
    /// Index of the shape hit (`u32::MAX` for the room).
    shape: u32,
    /// Which surface patch was hit (shape, face, and floor tile): four block corners with
    /// one id see one convex patch, so the block between them can be interpolated.
    surface: u64,
}

/// Where a ray enters a shape: the geometry that shading the winner needs, so that the
/// nearest shape's slab test is not run twice.
#[derive(Debug, Clone, Copy)]
struct Entry {
    t: f64,
    /// A box's face: axis * 2 + whether the ray entered through the positive side.
    face: u8,
    /// Ray origin and direction in the box's frame (n, u, up).
    lo: [f64; 3],
    ld: [f64; 3],
}

/// `Hit::surface` of a miss.
const NO_SURFACE: u64 = u64::MAX;

/// What a ray that meets nothing sees.
const MISS: Hit = Hit { t: f64::INFINITY, colour: [0.0; 3], on_tag: false, shape: u32::MAX, surface: NO_SURFACE };

/// `Hit::surface` of the room: this bit, the face (axis * 2 + whether the ray runs toward
/// +axis) in the low byte, and on the floor the checker tile above it.
const ROOM_SURFACE: u64 = 1 << 62;
/// The bits of a surface id that name a room face (the tile left out).
const ROOM_FACE_BITS: u64 = (1 << 63) | ROOM_SURFACE | 0xFF;
/// The floor (z = 0, reached by rays running toward +z), any tile.
const FLOOR_SURFACE: u64 = ROOM_SURFACE | (2 * 2 + 1);

/// The arena turned into shapes, plus the room.
#[derive(Debug, Clone)]
pub struct Scene {
    room_min: Vector3<f64>,
    room_max: Vector3<f64>,
    floor_tile_m: f64,
    shapes: Vec<Shape>,
    light_dir: Vector3<f64>,
    ambient: f64,
    brightness: f64,
    noise: NoiseTable,
}

/// Value noise baked into a tileable table (64 lattice cells at 4 samples per cell),
/// sampled bilinearly: the look of [`value_noise`] at a fraction of its cost per pixel.
#[derive(Debug, Clone)]
struct NoiseTable {
    samples: Vec<f32>,
}

const NOISE_CELLS: usize = 64;
const NOISE_RES: usize = 4;
const NOISE_N: usize = NOISE_CELLS * NOISE_RES;
const _: () = assert!(NOISE_N.is_power_of_two());

/// `x.floor() as i64` without the library call that `floor` is on a baseline x86-64 target
/// (no SSE4.1), for the values a scene has (far inside the i64 range).
#[inline]
fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - i64::from(i as f64 > x)
}

impl NoiseTable {
    fn new() -> NoiseTable {
        let samples = (0..NOISE_N * NOISE_N)
            .map(|i| {
                let (x, y) = ((i % NOISE_N) as f64 / NOISE_RES as f64, (i / NOISE_N) as f64 / NOISE_RES as f64);
                value_noise_periodic(x, y, NOISE_CELLS as i64) as f32
            })
            .collect();
        NoiseTable { samples }
    }

    /// Noise in [0, 1] at lattice coordinates (x, y).
    fn at(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (x * NOISE_RES as f64, y * NOISE_RES as f64);
        let (xi, yi) = (floor_i64(fx), floor_i64(fy));
        let (ax, ay) = (fx - xi as f64, fy - yi as f64);
        // NOISE_N is a power of two: masking is the Euclidean remainder.
        const MASK: i64 = NOISE_N as i64 - 1;
        let (x0, y0) = ((xi & MASK) as usize, (yi & MASK) as usize);
        let (x1, y1) = ((x0 + 1) & MASK as usize, (y0 + 1) & MASK as usize);
        let s = |x: usize, y: usize| f64::from(self.samples[y * NOISE_N + x]);
        let top = s(x0, y0) * (1.0 - ax) + s(x1, y0) * ax;
        let bottom = s(x0, y1) * (1.0 - ax) + s(x1, y1) * ax;
        top * (1.0 - ay) + bottom * ay
    }
}

/// Lattice of the floor's value noise, metres.
const FLOOR_NOISE_M: f64 = 0.05;
const FLOOR: Material = Material { colour: [0.55, 0.52, 0.48], texture: Texture::Checker };
const WALL: Material = Material { colour: [0.70, 0.72, 0.74], texture: Texture::Grain(0.08) };
const CEILING: Material = Material { colour: [0.8, 0.8, 0.8], texture: Texture::Plain };
const FRAME: Material = Material { colour: [0.15, 0.15, 0.17], texture: Texture::Plain };
const PANEL: Material = Material { colour: [0.82, 0.82, 0.80], texture: Texture::Plain };

impl Scene {
    pub fn new(arena: &Arena) -> Scene {
        let r = &arena.room;
        let mut shapes = Vec::new();
        for g in &arena.gates {
            shapes.extend(gate_boxes(g).into_iter().map(Shape::Box));
        }
        for c in &arena.obstacles {
            let Cylinder { position_m, radius_m, height_m, colour } = c;
            shapes.push(Shape::Cylinder {
                x: position_m[0],
                y: position_m[1],
                radius: *radius_m,
                height: *height_m,
                material: Material { colour: *colour, texture: Texture::Grain(0.03) },
            });
        }
        let l = Vector3::from(arena.light.direction);
        Scene {
            room_min: Vector3::new(r.x_m[0], r.y_m[0], -r.height_m),
            room_max: Vector3::new(r.x_m[1], r.y_m[1], 0.0),
            floor_tile_m: r.floor_tile_m,
            shapes,
            light_dir: l.normalize(),
            ambient: arena.light.ambient,
            brightness: arena.light.brightness,
            noise: NoiseTable::new(),
        }
    }

    /// The size of the finest detail of the texture `hit` landed on, metres (the lattice
    /// of its value noise; infinite for a plain surface).
    fn detail_m(&self, hit: &Hit) -> f64 {
        let material = match self.shapes.get(hit.shape as usize) {
            Some(Shape::Box(b)) => &b.material,
            Some(Shape::Cylinder { material, .. }) => material,
            None if hit.surface & ROOM_FACE_BITS == FLOOR_SURFACE => &FLOOR,
            None if hit.surface & ROOM_FACE_BITS == ROOM_SURFACE | (2 * 2) => &CEILING,
            None => &WALL,
        };
        match material.texture {
            Texture::Plain => f64::INFINITY,
            Texture::Checker => FLOOR_NOISE_M,
            Texture::Grain(scale) => scale,
        }
    }

    /// The floor's checker at (x, y): 1 on even tiles, 0.62 on odd ones.
    fn checker(&self, x: f64, y: f64) -> f64 {
        let (cx, cy) = (floor_i64(x / self.floor_tile_m), floor_i64(y / self.floor_tile_m));
        if (cx + cy) & 1 == 0 { 1.0 } else { 0.62 }
    }

    fn shade(&self, m: &Material, p: &Vector3<f64>, normal: &Vector3<f64>) -> [f64; 3] {
        let tex = match m.texture {
            Texture::Plain => 1.0,
            Texture::Checker => {
                self.checker(p.x, p.y) * (0.92 + 0.08 * self.noise.at(p.x / FLOOR_NOISE_M, p.y / FLOOR_NOISE_M))
            }
            Texture::Grain(scale) => {
                // Choose the two coordinates that vary on this surface.
                let (a, b) = if normal.x.abs() > 0.5 {
                    (p.y, p.z)
                } else if normal.y.abs() > 0.5 {
                    (p.x, p.z)
                } else {
                    (p.x, p.y)
                };
                0.8 + 0.2 * self.noise.at(a / scale, b / scale)
                    + 0.08 * self.noise.at(a / (scale * 7.0), b / (scale * 7.0))
            }
        };
        let diffuse = normal.dot(&self.light_dir).max(0.0);
        let k = tex * (self.ambient + (1.0 - self.ambient) * diffuse) * self.brightness;
        [m.colour[0] * k, m.colour[1] * k, m.colour[2] * k]
    }

    /// Where a ray from inside the room leaves it: (t, axis, sign of the ray along it).
    fn room_exit(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, usize, f64)> {
        let mut best: Option<(f64, usize, f64)> = None;
        for axis in 0..3 {
            if d[axis].abs() < 1e-12 {
                continue;
            }
            let bound = if d[axis] > 0.0 { self.room_max[axis] } else { self.room_min[axis] };
            let t = (bound - o[axis]) / d[axis];
            if t > 0.0 && best.is_none_or(|(bt, _, _)| t < bt) {
                best = Some((t, axis, d[axis].signum()));
            }
        }
        best
    }

    /// The shaded room hit (floor, ceiling or a wall) of [`Scene::room_exit`]'s answer.
    fn room_hit(&self, o: &Vector3<f64>, d: &Vector3<f64>, (t, axis, sign): (f64, usize, f64)) -> Hit {
        let p = o + d * t;
        let mut normal = Vector3::zeros();
        normal[axis] = -sign;
        let material = match (axis, sign > 0.0) {
            (2, true) => &FLOOR,
            (2, false) => &CEILING,
            _ => &WALL,
        };
        let mut surface = ROOM_SURFACE | (axis as u64 * 2 + u64::from(sign > 0.0));
        if material.texture == Texture::Checker {
            let cx = floor_i64(p.x / self.floor_tile_m) as u64 & 0xFFFF;
            let cy = floor_i64(p.y / self.floor_tile_m) as u64 & 0xFFFF;
            surface |= (cx << 8) | (cy << 24);
        }
        Hit { t, colour: self.shade(material, &p, &normal), on_tag: false, shape: u32::MAX, surface }
    }

    /// Where the ray `o + t d` enters shape `s` before `t_max`, if it does.
    fn shape_entry(&self, s: &Shape, o: &Vector3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Entry> {
        match s {
            Shape::Box(b) => box_entry(b, o, d, t_max),
            Shape::Cylinder { x, y, radius, height, .. } => {
                let (ox, oy) = (o.x - x, o.y - y);
                let a = d.x * d.x + d.y * d.y;
                if a < 1e-14 {
                    return None;
                }
                let bq = ox * d.x + oy * d.y;
                let c = ox * ox + oy * oy - radius * radius;
                let disc = bq * bq - a * c;
                if disc < 0.0 {
                    return None;
                }
                let t = (-bq - disc.sqrt()) / a;
                if t <= 1e-9 || t >= t_max {
                    return None;
                }
                let z = o.z + d.z * t;
                (z <= 0.0 && z >= -height).then_some(Entry { t, face: 0, lo: [0.0; 3], ld: [0.0; 3] })
            }
        }
    }

    /// The shaded hit of shape `i` at its entry `e` (from [`Scene::shape_entry`]).
    fn shade_entry(&self, i: u32, e: &Entry, o: &Vector3<f64>, d: &Vector3<f64>) -> Hit {
        let h = match &self.shapes[i as usize] {
            Shape::Box(b) => box_shade(self, b, e, o, d),
            Shape::Cylinder { x, y, radius, material, .. } => {
                let p = o + d * e.t;
                let normal = Vector3::new(p.x - x, p.y - y, 0.0) / *radius;
                Hit { t: e.t, colour: self.shade(material, &p, &normal), on_tag: false, shape: 0, surface: 0 }
            }
        };
        Hit { shape: i, surface: (u64::from(i) << 8) | h.surface, ..h }
    }

    /// Nearest hit among the room and the listed shapes.
    /// Geometry first, then shading of the winner only.
    fn trace(&self, o: &Vector3<f64>, d: &Vector3<f64>, candidates: &[u32]) -> Hit {
        let room = self.room_exit(o, d);
        let mut best_t = room.map_or(f64::INFINITY, |r| r.0);
        let mut best = None;
        for &i in candidates {
            if let Some(e) = self.shape_entry(&self.shapes[i as usize], o, d, best_t) {
                best_t = e.t;
                best = Some((i, e));
            }
        }
        match best {
            None => room.map_or(MISS, |r| self.room_hit(o, d, r)),
            Some((i, e)) => self.shade_entry(i, &e, o, d),
        }
    }

    /// The colour where ray `o + t d` meets the tag printed on box `shape`, if it meets the
    /// printed square in front of the camera. Only for rays nothing else can block (the
    /// caller checks that no other shape reaches the pixel, or that all are behind it):
    /// then the tag's face plane is what the ray sees, and this is `trace` without the slab
    /// tests.
    #[cfg(test)]
    fn decal_colour(&self, shape: u32, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<[f64; 3]> {
        let face = TagFace::new(self, shape, o)?;
        face.cell(d).map(|cell| face.colour(self, cell))
    }
}

/// The tag printed on one box as seen from one camera position: which cell a ray meets.
struct TagFace<'a> {
    b: &'a YawBox,
    decal: &'a Decal,
    /// The camera position in the box's frame (n, u, up).
    lo: [f64; 3],
}

impl<'a> TagFace<'a> {
    /// The tag on shape `shape` seen from `o`, if that shape is a box with a tag.
    fn new(scene: &'a Scene, shape: u32, o: &Vector3<f64>) -> Option<TagFace<'a>> {
        let Some(Shape::Box(b)) = scene.shapes.get(shape as usize) else { return None };
        let decal = b.decal.as_ref()?;
        let rel = o - b.centre;
        Some(TagFace { b, decal, lo: [b.cos * rel.x + b.sin * rel.y, -b.sin * rel.x + b.cos * rel.y, -rel.z] })
    }

    /// The cell (column from the left, row from the top, as the drone sees it) where the
    /// ray from the camera along `d` meets the printed square, if it meets it in front.
    /// Cells are convex, so rays at a footprint's four corners in one cell put the whole
    /// footprint in it.
    fn cell(&self, d: &Vector3<f64>) -> Option<(i64, i64)> {
        self.plane(d).and_then(|p| self.cell_at(p))
    }

    /// Where the ray from the camera along `d` meets the face's plane, in the printed
    /// square's frame: (u, up) from its centre, metres; `None` unless in front.
    fn plane(&self, d: &Vector3<f64>) -> Option<(f64, f64)> {
        let (b, decal, lo) = (self.b, self.decal, &self.lo);
        let ld = [b.cos * d.x + b.sin * d.y, -b.sin * d.x + b.cos * d.y, -d.z];
        if ld[0] <= 1e-12 {
            return None;
        }
        let t = (-b.half[0] - lo[0]) / ld[0];
        if t <= 1e-9 {
            return None;
        }
        Some((lo[1] + ld[1] * t - decal.centre_u, lo[2] + ld[2] * t - decal.centre_up))
    }

    /// The cell at point (u, up) of the face's plane (see [`TagFace::plane`]), if the
    /// point is on the printed square.
    fn cell_at(&self, (u, up): (f64, f64)) -> Option<(i64, i64)> {
        let decal = self.decal;
        let half = decal.printed_m / 2.0;
        if u.abs() > half || up.abs() > half {
            return None;
        }
        let n = decal.pattern.cells as f64;
        Some((floor_i64(((u + half) / decal.printed_m) * n), floor_i64(((half - up) / decal.printed_m) * n)))
    }

    /// The shaded colour of a cell.
    fn colour(&self, scene: &Scene, (col, row): (i64, i64)) -> [f64; 3] {
        tag_cell_colour(scene, self.b, self.decal, col, row)
    }
}

/// The shaded colour of cell (col, row) of the tag on box `b` (clamped into the tag): the
/// face is flat and evenly lit, so each cell has one colour.
fn tag_cell_colour(scene: &Scene, b: &YawBox, decal: &Decal, col: i64, row: i64) -> [f64; 3] {
    let cells = decal.pattern.cells as i64;
    let (col, row) = (col.clamp(0, cells - 1) as usize, row.clamp(0, cells - 1) as usize);
    let v = if decal.pattern.is_white(row, col) { 0.95 } else { 0.04 };
    // The face's outward normal is -n.
    let normal = Vector3::new(-b.cos, -b.sin, 0.0);
    let lit = scene.ambient + (1.0 - scene.ambient) * normal.dot(&scene.light_dir).max(0.0);
    let k = v * lit.max(0.6) * scene.brightness;
    [k, k, k]
}

fn gate_boxes(g: &Gate) -> Vec<YawBox> {
    let (cos, sin) = (g.yaw_rad.cos(), g.yaw_rad.sin());
    let t = g.frame_thickness_m;
    let w = g.opening_width_m;
    let top = g.opening_bottom_m + g.opening_height_m;
    // Local (u, up) centre and half extents (u, up) -> world box.
    let mk = |u: f64, up: f64, hu: f64, hup: f64, material: Material, decal: Option<Decal>| YawBox {
        centre: Vector3::new(g.position_m[0] - sin * u, g.position_m[1] + cos * u, -up),
        cos,
        sin,
        half: [t / 2.0, hu, hup],
        material,
        decal,
    };
    let post_half_up = (top + t) / 2.0;
    let panel_top = g.opening_bottom_m - t;
    let decal = TagPattern::tag36h11(g.tag.id).map(|pattern| Decal {
        printed_m: g.tag.size_m * pattern.cells as f64 / pattern.black_cells as f64,
        pattern,
        centre_u: g.tag.offset_m,
        centre_up: g.tag.centre_height_m - panel_top / 2.0,
    });
    vec![
        mk(-(w + t) / 2.0, post_half_up, t / 2.0, post_half_up, FRAME, None),
        mk((w + t) / 2.0, post_half_up, t / 2.0, post_half_up, FRAME, None),
        mk(0.0, top + t / 2.0, w / 2.0, t / 2.0, FRAME, None),
        mk(0.0, g.opening_bottom_m - t / 2.0, w / 2.0, t / 2.0, FRAME, None),
        mk(0.0, panel_top / 2.0, w / 2.0, panel_top / 2.0, PANEL, decal),
    ]
}

/// Where the ray `o + t d` enters box `b` before `t_max` (slab test in the box's frame).
fn box_entry(b: &YawBox, o: &Vector3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Entry> {
    // World -> local (n, u, up): n = (cos, sin, 0), u = (-sin, cos, 0), up = -z.
    let rel = o - b.centre;
    let lo = [b.cos * rel.x + b.sin * rel.y, -b.sin * rel.x + b.cos * rel.y, -rel.z];
    let ld = [b.cos * d.x + b.sin * d.y, -b.sin * d.x + b.cos * d.y, -d.z];
    let (mut t_near, mut t_far) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut axis_near = 0;
    let mut sign_near = 0.0;
    for k in 0..3 {
        if ld[k].abs() < 1e-14 {
            if lo[k].abs() > b.half[k] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / ld[k];
        let (mut t0, mut t1) = ((-b.half[k] - lo[k]) * inv, (b.half[k] - lo[k]) * inv);
        let mut s = -1.0; // entering through the negative face
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
            s = 1.0;
        }
        if t0 > t_near {
            t_near = t0;
            axis_near = k;
            sign_near = s;
        }
        t_far = t_far.min(t1);
        if t_near > t_far || t_near >= t_max {
            return None;
        }
    }
    if t_near <= 1e-9 || t_near >= t_max {
        return None;
    }
    // Face id: the axis and side it was entered through.
    Some(Entry { t: t_near, face: axis_near as u8 * 2 + u8::from(sign_near > 0.0), lo, ld })
}

/// The shaded hit of box `b` at its entry `e`.
fn box_shade(scene: &Scene, b: &YawBox, e: &Entry, o: &Vector3<f64>, d: &Vector3<f64>) -> Hit {
    let (t_near, lo, ld) = (e.t, e.lo, e.ld);
    let (axis_near, sign_near) = (usize::from(e.face / 2), if e.face % 2 == 1 { 1.0 } else { -1.0 });
    let face = u64::from(e.face);
    let local_normal = {
        let mut n = [0.0; 3];
        n[axis_near] = sign_near;
        n
    };
    // Back to world: n -> (cos, sin, 0), u -> (-sin, cos, 0), up -> (0, 0, -1).
    let normal = Vector3::new(
        local_normal[0] * b.cos - local_normal[1] * b.sin,
        local_normal[0] * b.sin + local_normal[1] * b.cos,
        -local_normal[2],
    );
    let p = o + d * t_near;
    if let Some(decal) = &b.decal
        && axis_near == 0
        && sign_near < 0.0
    {
        let u = lo[1] + ld[1] * t_near - decal.centre_u;
        let up = lo[2] + ld[2] * t_near - decal.centre_up;
        let half = decal.printed_m / 2.0;
        if u.abs() <= half && up.abs() <= half {
            // Cell (column from the left, row from the top, as the drone sees it).
            let n = decal.pattern.cells as f64;
            let col = floor_i64(((u + half) / decal.printed_m) * n);
            let row = floor_i64(((half - up) / decal.printed_m) * n);
            let colour = tag_cell_colour(scene, b, decal, col, row);
            return Hit { t: t_near, colour, on_tag: true, shape: 0, surface: face };
        }
    }
    Hit { t: t_near, colour: scene.shade(&b.material, &p, &normal), on_tag: false, shape: 0, surface: face }
}

/// Smooth value noise in [0, 1] on a unit lattice that repeats every `period` cells.
fn value_noise_periodic(x: f64, y: f64, period: i64) -> f64 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let h = |i: f64, j: f64| {
        let (i, j) = ((i as i64).rem_euclid(period) as f64, (j as i64).rem_euclid(period) as f64);
        let mut z = (i as i64 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (j as i64 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        z = (z ^ (z >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z ^= z >> 32;
        (z & 0xFFFF) as f64 / 65535.0
    };
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let top = h(xi, yi) * (1.0 - sx) + h(xi + 1.0, yi) * sx;
    let bottom = h(xi, yi + 1.0) * (1.0 - sx) + h(xi + 1.0, yi + 1.0) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// A renderer for one camera and one arena. Building it precomputes every pixel's ray.
#[derive(Debug, Clone)]
pub struct Renderer {
    intrinsics: CameraIntrinsics,
    scene: Scene,
    /// Undistorted normalized ray (x, y) at every pixel centre.
    centre_rays: Vec<(f64, f64)>,
    /// Rays at pixel corners: (width + 1) x (height + 1), corner (i, j) at (i - 0.5, j - 0.5).
    corner_rays: Vec<(f64, f64)>,
    /// Rays at every `BLOCK`-th pixel centre, (width / BLOCK + 1) x (height / BLOCK + 1).
    grid_rays: Vec<(f64, f64)>,
    /// The normalized rectangle each block covers, row by row of blocks.
    block_footprints: Vec<Rect>,
    /// The same for the coarse blocks (`2 * BLOCK` square).
    coarse_footprints: Vec<Rect>,
    /// For each row of coarse blocks, the rectangle its pixels and its grid points cover:
    /// the shapes that reach it are the only candidates of its blocks.
    coarse_row_rects: Vec<Rect>,
    /// Unit-variance sensor noise samples (more than a row's worth); each row of a frame
    /// reads a stretch of it from a start its seed picks, which costs a load per pixel
    /// instead of a random draw.
    sensor_noise: Vec<f32>,
    /// The linear frame buffer, kept between frames.
    scratch: Scratch,
    /// Samples per axis over a pixel that sees a tag.
    pub supersample: usize,
    /// Split a frame into bands for the threads of the current rayon pool (the global one
    /// unless the caller installed its own); off draws it on the calling thread alone.
    pub parallel: bool,
    /// Interpolate `BLOCK` x `BLOCK` blocks whose corners see one convex surface patch with
    /// nothing else in front and no tag (adaptive sampling); off traces every pixel.
    pub adaptive: bool,
}

/// A buffer a renderer reuses from frame to frame (a clone starts without one).
#[derive(Debug, Default)]
struct Scratch(std::sync::Mutex<Vec<[f32; 4]>>);

impl Clone for Scratch {
    fn clone(&self) -> Self {
        Scratch::default()
    }
}

impl Scratch {
    /// The buffer, `n` long (last frame's contents, zero beyond them); a renderer used
    /// from two threads at once gives the second a new one.
    fn take(&self, n: usize) -> Vec<[f32; 4]> {
        let mut v = self.0.try_lock().map(|mut g| std::mem::take(&mut *g)).unwrap_or_default();
        v.resize(n, [0.0; 4]);
        v
    }

    fn put(&self, v: Vec<[f32; 4]>) {
        if let Ok(mut g) = self.0.try_lock() {
            *g = v;
        }
    }
}

/// Edge of the blocks of adaptive sampling, pixels.
pub const BLOCK: usize = 4;

/// A shape counts as behind a block's surface patch when its nearest point is farther
/// than this times the patch's farthest corner. The margin covers what the corners miss:
/// the lens bends a block's edges a little, and a cylinder's side bulges toward the camera
/// (which only brings the patch nearer).
const BEHIND_MARGIN: f64 = 1.05;

/// A coarse block is filled from its corners only where its diagonal on the surface is at
/// most this fraction of the texture's finest detail.
const COARSE_DETAIL: f64 = 0.5;

/// How far (linear colour, where 1/255 is a grey level at nominal exposure) a coarse
/// block's centre may be from what interpolating its corners predicts for it to be
/// filled anyway.
const CENTRE_TOLERANCE: f64 = 1.0 / 255.0;

impl Renderer {
    pub fn new(intrinsics: CameraIntrinsics, arena: &Arena) -> Renderer {
        let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
        let centre_rays = (0..h)
            .flat_map(|v| (0..w).map(move |u| (u, v)))
            .map(|(u, v)| intrinsics.pixel_to_normalized(u as f64, v as f64))
            .collect();
        let corner_rays = (0..=h)
            .flat_map(|j| (0..=w).map(move |i| (i, j)))
            .map(|(i, j)| intrinsics.pixel_to_normalized(i as f64 - 0.5, j as f64 - 0.5))
            .collect();
        let grid_rays = (0..=h / BLOCK)
            .flat_map(|j| (0..=w / BLOCK).map(move |i| (i * BLOCK, j * BLOCK)))
            .map(|(u, v)| intrinsics.pixel_to_normalized(u as f64, v as f64))
            .collect();
        let mut r = Renderer {
            intrinsics,
            scene: Scene::new(arena),
            centre_rays,
            corner_rays,
            grid_rays,
            block_footprints: Vec::new(),
            coarse_footprints: Vec::new(),
            coarse_row_rects: Vec::new(),
            scratch: Scratch::default(),
            sensor_noise: {
                let mut rng = common::rng::SplitMix64::new(0x5E_4503);
                (0..(1 << 16).max(4 * w)).map(|_| rng.approx_normal() as f32).collect()
            },
            supersample: 4,
            parallel: true,
            adaptive: true,
        };
        r.block_footprints = (0..h / BLOCK)
            .flat_map(|j| (0..w / BLOCK).map(move |i| (i, j)))
            .map(|(i, j)| r.footprint(i * BLOCK, j * BLOCK, BLOCK, BLOCK))
            .collect();
        let c = 2 * BLOCK;
        r.coarse_footprints = (0..h / c)
            .flat_map(|j| (0..w / c).map(move |i| (i, j)))
            .map(|(i, j)| r.footprint(i * c, j * c, c, c))
            .collect();
        let gw = w / BLOCK + 1;
        r.coarse_row_rects = (0..h / c)
            .map(|jc| {
                let (x0, x1, y0, y1) = r.footprint(0, jc * c, w, c);
                // The grid points of the row's blocks: its top, middle and bottom grid rows.
                let grid = &r.grid_rays[2 * jc * gw..(2 * jc + 3) * gw];
                grid.iter().fold((x0, x1, y0, y1), |b, &(x, y)| (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y)))
            })
            .collect();
        r
    }

    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// For each shape, the rectangle (x0, x1, y0, y1) in undistorted normalized image
    /// coordinates that contains its image, or `None` when it is wholly behind the camera;
    /// and the same for the tag printed on it, if any. Exact for boxes and tags (the image
    /// of a convex polytope is the hull of its corners' images); a cylinder is bounded by
    /// the prism on a circumscribed 16-gon. Working before distortion avoids the lens
    /// model's behaviour far outside the image.
    fn normalized_bounds(&self, pose: &CameraPose) -> Visible {
        let n = self.scene.shapes.len();
        let (mut bounds, mut nearest, mut decals) =
            (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        let mut hulls = Vec::with_capacity(n);
        for s in &self.scene.shapes {
            let (corners, decal): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = match s {
                Shape::Box(b) => {
                    let local = |n: f64, u: f64, up: f64| {
                        b.centre + Vector3::new(n * b.cos - u * b.sin, n * b.sin + u * b.cos, -up)
                    };
                    let mut c = Vec::with_capacity(8);
                    for sn in [-1.0, 1.0] {
                        for su in [-1.0, 1.0] {
                            for sup in [-1.0, 1.0] {
                                c.push(local(sn * b.half[0], su * b.half[1], sup * b.half[2]));
                            }
                        }
                    }
                    let d = b.decal.as_ref().map_or(Vec::new(), |d| {
                        let h = d.printed_m / 2.0;
                        [(-h, -h), (-h, h), (h, -h), (h, h)]
                            .iter()
                            .map(|(du, dup)| local(-b.half[0], d.centre_u + du, d.centre_up + dup))
                            .collect()
                    });
                    (c, d)
                }
                Shape::Cylinder { x, y, radius, height, .. } => {
                    let k = 16;
                    let r = radius / (std::f64::consts::PI / k as f64).cos();
                    let c = (0..k)
                        .flat_map(|i| {
                            let a = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
                            let (px, py) = (x + r * a.cos(), y + r * a.sin());
                            [Vector3::new(px, py, 0.0), Vector3::new(px, py, -height)]
                        })
                        .collect();
                    (c, Vec::new())
                }
            };
            let p = project_bounds(pose, &corners);
            bounds.push(p.as_ref().map(|p| p.rect));
            nearest.push(p.as_ref().map_or(f64::INFINITY, |p| p.z_min));
            hulls.push(p.map_or(Vec::new(), |p| edge_lines(&p.hull)));
            decals.push(if decal.is_empty() { None } else { project_bounds(pose, &decal).map(|p| p.rect) });
        }
        // Front to back, so that the nearest hit is found early and farther shapes exit
        // their slab test at once.
        let mut order: Vec<u32> = (0..n as u32).filter(|&i| bounds[i as usize].is_some()).collect();
        order.sort_by(|a, b| nearest[*a as usize].total_cmp(&nearest[*b as usize]));
        Visible { bounds, nearest, hulls, decals, order }
    }

    /// Renders the RGB frame and the depth buffer seen from `pose`.
    pub fn render(&self, pose: &CameraPose, fx: &Effects) -> (RgbImage, DepthImage) {
        let (rgb, depth, _) = self.draw(pose, fx, false);
        (rgb, depth)
    }

    /// [`Renderer::render`] and the frame's luma, as [`common::camera::rgb_to_luma`] gives
    /// it, computed while each row is exposed (cheaper than a pass over the RGB frame).
    pub fn render_with_luma(&self, pose: &CameraPose, fx: &Effects) -> (RgbImage, DepthImage, Vec<u8>) {
        let (rgb, depth, luma) = self.draw(pose, fx, true);
        (rgb, depth, luma.unwrap_or_default())
    }

    fn draw(&self, pose: &CameraPose, fx: &Effects, with_luma: bool) -> (RgbImage, DepthImage, Option<Vec<u8>>) {
        let (w, h) = (self.intrinsics.width as usize, self.intrinsics.height as usize);
        let pose = *pose;
        let vis = self.normalized_bounds(&pose);
        let mut coarse = Vec::new();
        if self.adaptive && [w, h].iter().all(|n| n.is_multiple_of(2 * BLOCK)) {
            // The corners of the coarse blocks, traced once (bands share their edges).
            let (gw, cw) = (w / BLOCK + 1, w / (2 * BLOCK) + 1);
            coarse = vec![MISS; cw * (h / (2 * BLOCK) + 1)];
            self.in_bands(coarse.chunks_mut(BAND_ROWS * cw).collect(), |k, rows: &mut [Hit]| {
                let (j0, mut cands) = (k * BAND_ROWS, Vec::new());
                for (dj, row) in rows.chunks_mut(cw).enumerate() {
                    for (i, hit) in row.iter_mut().enumerate() {
                        let (x, y) = self.grid_rays[2 * (j0 + dj) * gw + 2 * i];
                        *hit = self.trace_ray(&pose, &vis, &vis.order, x, y, &mut cands);
                    }
                }
            });
        }
        // Linear colour in [0..3] and z-depth in [3], one pixel per element. Every pixel is
        // written, so last frame's buffer serves as it is.
        let mut lin = self.scratch.take(w * h);
        let sensor = Sensor::new(&self.intrinsics, fx);
        let mut image = RgbImage::new(w, h);
        let table = &self.sensor_noise[..];
        // Without blur across rows, each band is exposed as soon as it is drawn (while its
        // rows are still in cache); otherwise once the whole frame is.
        let fused = sensor.offsets.iter().all(|&(_, ov)| ov == 0);
        let mut depth = DepthImage { width: w, height: h, data: vec![0.0; w * h] };
        let mut luma = with_luma.then(|| vec![0u8; w * h]);
        let n_bands = h.div_ceil(BAND_ROWS);
        let bands: Vec<_> = lin
            .chunks_mut(BAND_ROWS * w)
            .zip(image.data.chunks_mut(BAND_ROWS * w * 3))
            .zip(depth.data.chunks_mut(BAND_ROWS * w))
            .zip(optional_chunks(luma.as_mut().filter(|_| fused), BAND_ROWS * w, n_bands))
            .collect();
        type Band<'a> = (((&'a mut [[f32; 4]], &'a mut [u8]), &'a mut [f32]), Option<&'a mut [u8]>);
        self.in_bands(bands, |k, (((lin_band, rgb_band), depth_band), mut luma_band): Band| {
            let v0 = k * BAND_ROWS;
            self.render_rows(&pose, &vis, &coarse, v0, lin_band);
            for (z, p) in depth_band.iter_mut().zip(lin_band.iter()) {
                *z = p[3];
            }
            if fused {
                let mut blurred = Vec::new();
                for (dv, row) in rgb_band.chunks_exact_mut(w * 3).enumerate() {
                    let row_of = |_| &lin_band[dv * w..(dv + 1) * w];
                    sensor.expose_row(table, v0 + dv, &row_of, &mut blurred, row, band_row(&mut luma_band, dv, w));
                }
            }
        });
        if !fused {
            let bands: Vec<_> = image
                .data
                .chunks_mut(BAND_ROWS * w * 3)
                .zip(optional_chunks(luma.as_mut(), BAND_ROWS * w, n_bands))
                .collect();
            self.in_bands(bands, |k, (band, mut luma_band): (&mut [u8], Option<&mut [u8]>)| {
                let mut blurred = Vec::new();
                for (dv, row) in band.chunks_exact_mut(w * 3).enumerate() {
                    let row_of = |sv: usize| &lin[sv * w..(sv + 1) * w];
                    let v = k * BAND_ROWS + dv;
                    sensor.expose_row(table, v, &row_of, &mut blurred, row, band_row(&mut luma_band, dv, w));
                }
            });
        }
        self.scratch.put(lin);
        (image, depth, luma)
    }

    /// The hit of the ray through undistorted normalized point (x, y) (`cands` is scratch).
    /// `order` lists the shapes to consider, front to back (`vis.order` or a part of it).
    fn trace_ray(&self, pose: &CameraPose, vis: &Visible, order: &[u32], x: f64, y: f64, cands: &mut Vec<u32>) -> Hit {
        cands.clear();
        cands.extend(order.iter().copied().filter(|&k| overlaps(vis.bounds[k as usize], (x, x, y, y))));
        self.scene.trace(&pose.position, &(pose.r_world_cam * Vector3::new(x, y, 1.0)), cands)
    }

    /// Rows `v0..` of the linear frame; `coarse` holds the hits at the corners of the coarse
    /// blocks (`2 * BLOCK` square), row by row, when sampling is adaptive.
    fn render_rows(&self, pose: &CameraPose, vis: &Visible, coarse: &[Hit], v0: usize, out: &mut [[f32; 4]]) {
        let (bounds, order) = (&vis.bounds[..], &vis.order[..]);
        let (w, h) = (self.intrinsics.width as usize, self.intrinsics.height as usize);
        let rows = out.len() / w.max(1);
        let aligned = [w, h, v0, rows].iter().all(|n| n.is_multiple_of(2 * BLOCK));
        if self.adaptive && aligned && !coarse.is_empty() {
            return self.render_blocks(pose, vis, coarse, v0, out);
        }
        let mut row_shapes: Vec<u32> = Vec::new();
        for (dv, row) in out.chunks_mut(w).enumerate() {
            let v = v0 + dv;
            let (fx0, fx1, fy0, fy1) = self.footprint(0, v, w, 1);
            row_shapes.clear();
            row_shapes.extend(order.iter().copied().filter(|&i| overlaps(bounds[i as usize], (fx0, fx1, fy0, fy1))));
            for (u, px) in row.iter_mut().enumerate() {
                *px = self.pixel(pose, u, v, vis, &row_shapes);
            }
        }
    }

    /// Adaptive sampling, coarse to fine: trace the corners of `2 * BLOCK` square blocks;
    /// a block that [`Renderer::fill_block`] can fill from its corners is done; any other is
    /// split into four `BLOCK` blocks (five more traces, shared with the neighbours), which
    /// are filled the same way or, failing that, traced pixel by pixel. Blocks sit at fixed
    /// image positions, so the result does not depend on the thread count.
    fn render_blocks(&self, pose: &CameraPose, vis: &Visible, coarse_hits: &[Hit], v0: usize, out: &mut [[f32; 4]]) {
        let w = self.intrinsics.width as usize;
        let gw = w / BLOCK + 1;
        let (mut cands, mut row_order, mut block_order): (Vec<u32>, Vec<u32>, Vec<u32>) = Default::default();
        let cw = w / (2 * BLOCK) + 1;
        let rows = out.len() / w;
        let coarse = 2 * BLOCK;
        // Fine grid rows at the top, middle and bottom of the current row of coarse blocks.
        let mut grid: [Vec<Option<Hit>>; 3] = std::array::from_fn(|_| vec![None; gw]);
        for jc in 0..rows / coarse {
            let vc = v0 + jc * coarse;
            let j0 = vc / BLOCK;
            if jc == 0 {
                for i in (0..gw).step_by(2) {
                    grid[0][i] = coarse_hits.get((j0 / 2) * cw + i / 2).copied();
                }
            } else {
                // The bottom row of the blocks above is this row's top.
                grid.swap(0, 2);
            }
            grid[1].fill(None);
            grid[2].fill(None);
            for i in (0..gw).step_by(2) {
                grid[2][i] = coarse_hits.get((j0 / 2 + 1) * cw + i / 2).copied();
            }
            // The shapes that reach this row of blocks, front to back.
            let row_rect = self.coarse_row_rects[vc / coarse];
            row_order.clear();
            row_order.extend(vis.order.iter().copied().filter(|&k| overlaps(vis.bounds[k as usize], row_rect)));
            let order = &row_order[..];
            // The fine grid point (i, j) (every BLOCK pixels), traced once.
            let get = |row: &mut Vec<Option<Hit>>, i: usize, j: usize, cands: &mut Vec<u32>| -> Hit {
                *row[i].get_or_insert_with(|| {
                    let (x, y) = self.grid_rays[j * gw + i];
                    self.trace_ray(pose, vis, order, x, y, cands)
                })
            };
            for ic in 0..w / coarse {
                let (uc, i0) = (ic * coarse, 2 * ic);
                let corners = [i0, i0 + 2].map(|i| grid[0][i].unwrap_or(MISS));
                let corners = [corners[0], corners[1], grid[2][i0].unwrap_or(MISS), grid[2][i0 + 2].unwrap_or(MISS)];
                let fp = self.coarse_footprints[(vc / coarse) * (w / coarse) + ic];
                let g = [(i0, j0), (i0 + 2, j0), (i0, j0 + 2), (i0 + 2, j0 + 2)];
                let mut scratch = Vec::new();
                let [_, middle, _] = &mut grid;
                let mut centre = || get(middle, i0 + 1, j0 + 1, &mut scratch);
                let (at, local) = ((uc, vc), (uc, jc * coarse));
                let block = Block { c: corners, grid: g, fp, at, local, n: coarse };
                if self.fill_block(pose, vis, order, &block, w, out, &mut cands, &mut centre) {
                    continue;
                }
                // The shapes that reach this block are the only ones that can reach its
                // quarters.
                block_order.clone_from(&cands);
                for (dj, di) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let (i, ub, vb) = (i0 + di, uc + di * BLOCK, vc + dj * BLOCK);
                    let [g0, g1, g2] = &mut grid;
                    let (upper, lower) = if dj == 0 { (g0, g1) } else { (g1, g2) };
                    let (jt, jb) = (j0 + dj, j0 + dj + 1);
                    let c = [
                        get(upper, i, jt, &mut cands),
                        get(upper, i + 1, jt, &mut cands),
                        get(lower, i, jb, &mut cands),
                        get(lower, i + 1, jb, &mut cands),
                    ];
                    let fp = self.block_footprints[(vb / BLOCK) * (w / BLOCK) + i];
                    let local = (ub, jc * coarse + dj * BLOCK);
                    let g = [(i, jt), (i + 1, jt), (i, jb), (i + 1, jb)];
                    let mut unused = || MISS;
                    let block = Block { c, grid: g, fp, at: (ub, vb), local, n: BLOCK };
                    if !self.fill_block(pose, vis, &block_order, &block, w, out, &mut cands, &mut unused) {
                        for dv in 0..BLOCK {
                            for du in 0..BLOCK {
                                out[(local.1 + dv) * w + ub + du] = self.pixel(pose, ub + du, vb + dv, vis, &cands);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Fills `block` (see [`Block`]; `out` has rows of `w` pixels) from its corner hits,
    /// when that is exact enough:
    /// - the corners hit one convex surface patch (one box face, the cylinder side, one room
    ///   face and floor tile) and no tag: colour is interpolated bilinearly and depth as
    ///   1/z (linear across a plane). Where a shape that could be in front of the patch
    ///   reaches the block (only in `BLOCK` blocks), a pixel whose ray enters that shape
    ///   before the patch's far end is traced instead;
    /// - the corners are on one tag with nothing in front: a pixel whose footprint lies in
    ///   one cell takes the cell's colour, any other is supersampled; depth as above;
    /// - the corners are on the floor, on different tiles, with nothing in front: the
    ///   checker and the depth are exact at every pixel, the rest of the shading is
    ///   interpolated.
    ///
    /// A block larger than `BLOCK` is filled only with nothing that could be in front, all
    /// in one tag cell if on a tag, and where it spans under `COARSE_DETAIL` of the
    /// texture's finest detail or where `centre` (its centre's hit, traced on demand) is
    /// what interpolation predicts within `CENTRE_TOLERANCE`.
    ///
    /// `order` holds the shapes that can reach the block, front to back. Otherwise it
    /// returns false and leaves `cands` holding the shapes that reach the block.
    #[allow(clippy::too_many_arguments)]
    fn fill_block(
        &self,
        pose: &CameraPose,
        vis: &Visible,
        order: &[u32],
        block: &Block,
        w: usize,
        out: &mut [[f32; 4]],
        cands: &mut Vec<u32>,
        centre: &mut dyn FnMut() -> Hit,
    ) -> bool {
        let &Block { ref c, grid, fp, at, local, n } = block;
        cands.clear();
        cands.extend(
            order
                .iter()
                .copied()
                .filter(|&k| overlaps(vis.bounds[k as usize], fp) && hull_overlaps(&vis.hulls[k as usize], fp)),
        );
        // A shape whose nearest point is beyond the patch cannot hide any of it; the others
        // might.
        let far = c.iter().map(|h| h.t).fold(0.0, f64::max) * BEHIND_MARGIN;
        let mut near = [0u32; 8];
        let mut n_near = 0;
        for &k in cands.iter() {
            if k != c[0].shape && vis.nearest[k as usize] <= far {
                if n_near == near.len() {
                    return false;
                }
                near[n_near] = k;
                n_near += 1;
            }
        }
        let near = &near[..n_near];
        let (o, r) = (pose.position, &pose.r_world_cam);
        let gw = w / BLOCK + 1;
        // The corners' hit points, wanted only for coarse blocks and the floor.
        let points = || -> [Vector3<f64>; 4] {
            std::array::from_fn(|k| {
                let (x, y) = self.grid_rays[grid[k].1 * gw + grid[k].0];
                o + r * Vector3::new(x, y, 1.0) * c[k].t
            })
        };
        let uniform = c[0].surface != NO_SURFACE
            && c.iter().all(|h| h.surface == c[0].surface && !h.on_tag)
            && vis.decals.get(c[0].shape as usize).is_none_or(|d| !overlaps(*d, fp));
        // Shapes that might be in front are sorted out pixel by pixel, on one surface only.
        let per_pixel = uniform && n == BLOCK;
        if !near.is_empty() && !per_pixel {
            return false;
        }
        // Interpolated shading keeps texture detail where the block spans a fraction of
        // it, or where the block's centre shows that it does; finer blocks (`BLOCK`) are
        // left to the tests' tolerance.
        let coarse_ok = |centre: &mut dyn FnMut() -> Hit| {
            let p = points();
            let span = (p[0] - p[3]).norm().max((p[1] - p[2]).norm());
            if span <= COARSE_DETAIL * self.scene.detail_m(&c[0]) {
                return true;
            }
            let m = centre();
            uniform
                && m.surface == c[0].surface
                && !m.on_tag
                && (0..3).all(|ch| {
                    let predicted = c.iter().map(|h| h.colour[ch]).sum::<f64>() / 4.0;
                    (m.colour[ch] - predicted).abs() <= CENTRE_TOLERANCE
                })
        };
        if n > BLOCK && c[0].surface != NO_SURFACE && !coarse_ok(centre) {
            return false;
        }
        // The ray through the centre of pixel (u, v).
        let ray = |u: usize, v: usize| {
            let (x, y) = self.centre_rays[v * w + u];
            r * Vector3::new(x, y, 1.0)
        };
        if uniform {
            interpolate(&c.map(|h| with_inverse_depth(h.colour, h.t)), local, n, w, out);
            let pixels = if near.is_empty() { 0 } else { n };
            for (dv, du) in (0..pixels).flat_map(|dv| (0..pixels).map(move |du| (dv, du))) {
                let (u, v) = (at.0 + du, at.1 + dv);
                let d = ray(u, v);
                // The nearest of the shapes that might be in front, where this ray enters it.
                let mut nearest: Option<(u32, Entry)> = None;
                for &k in near {
                    let t_max = nearest.map_or(far, |(_, e)| e.t);
                    if let Some(e) = self.scene.shape_entry(&self.scene.shapes[k as usize], &o, &d, t_max) {
                        nearest = Some((k, e));
                    }
                }
                let px = &mut out[(local.1 + dv) * w + local.0 + du];
                // In front of the patch (whose depth here is interpolated: exact on a plane,
                // within a hair on the cylinder's side) it is what the pixel sees; a tag
                // there wants the full treatment.
                if let Some((k, e)) = nearest.filter(|(_, e)| e.t < f64::from(px[3])) {
                    let hit = self.scene.shade_entry(k, &e, &o, &d);
                    *px = if hit.on_tag {
                        self.pixel(pose, u, v, vis, cands)
                    } else {
                        [hit.colour[0] as f32, hit.colour[1] as f32, hit.colour[2] as f32, hit.t as f32]
                    };
                }
            }
            return true;
        }
        if c.iter().all(|h| h.on_tag && h.surface == c[0].surface)
            && let Some(face) = TagFace::new(&self.scene, c[0].shape, &o)
        {
            // The block's outer corners (pixel corners) in one cell put all of it there;
            // the right and bottom hits may be in the next cell: the colour is the
            // top-left one's.
            let outer = |i: usize, j: usize| {
                let (x, y) = self.corner_rays[(at.1 + j) * (w + 1) + at.0 + i];
                face.cell(&(r * Vector3::new(x, y, 1.0)))
            };
            let k = [outer(0, 0), outer(n, 0), outer(0, n), outer(n, n)];
            if k[0].is_some() && k.iter().all(|x| *x == k[0]) {
                interpolate(&c.map(|h| with_inverse_depth(c[0].colour, h.t)), local, n, w, out);
                return true;
            }
            if n > BLOCK {
                return false;
            }
            // Cells at every pixel corner of the block, then pixel by pixel.
            let mut cells = [[None; BLOCK + 1]; BLOCK + 1];
            for (j, row) in cells.iter_mut().enumerate() {
                for (i, cell) in row.iter_mut().enumerate() {
                    *cell = outer(i, j);
                }
            }
            let inv_z = c.map(|h| with_inverse_depth([0.0; 3], h.t));
            for dv in 0..BLOCK {
                for du in 0..BLOCK {
                    let k = [cells[dv][du], cells[dv][du + 1], cells[dv + 1][du], cells[dv + 1][du + 1]];
                    let colour = match k[0] {
                        Some(cell) if k[1..].iter().all(|x| *x == k[0]) => face.colour(&self.scene, cell),
                        _ => self.supersample(pose, at.0 + du, at.1 + dv, Some(&face), cands),
                    };
                    let z = 1.0 / bilinear(&inv_z, du, dv, BLOCK)[3];
                    out[(local.1 + dv) * w + local.0 + du] = [colour[0] as f32, colour[1] as f32, colour[2] as f32, z];
                }
            }
            return true;
        }
        if !c.iter().all(|h| h.surface & ROOM_FACE_BITS == FLOOR_SURFACE) {
            return false;
        }
        let floor_z = self.scene.room_max.z;
        // The shading apart from the checker, at the corners.
        let points = points();
        let v: [[f32; 4]; 4] = std::array::from_fn(|k| {
            let base = self.scene.checker(points[k].x, points[k].y);
            [c[k].colour[0] / base, c[k].colour[1] / base, c[k].colour[2] / base, 0.0].map(|x| x as f32)
        });
        for dv in 0..n {
            for du in 0..n {
                let (u, vp) = (at.0 + du, at.1 + dv);
                let d = ray(u, vp);
                let px = &mut out[(local.1 + dv) * w + local.0 + du];
                if d.z <= 1e-9 {
                    *px = self.pixel(pose, u, vp, vis, cands);
                    continue;
                }
                let t = (floor_z - o.z) / d.z;
                let base = self.scene.checker(o.x + d.x * t, o.y + d.y * t) as f32;
                let q = bilinear(&v, du, dv, n);
                *px = [q[0] * base, q[1] * base, q[2] * base, t as f32];
            }
        }
        true
    }

    /// The rectangle in normalized coordinates that pixels `u0..u0+nu` x `v0..v0+nv` cover
    /// (from the corner rays along its border).
    fn footprint(&self, u0: usize, v0: usize, nu: usize, nv: usize) -> Rect {
        let w = self.intrinsics.width as usize;
        let mut b = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let mut take = |i: usize, j: usize| {
            let (x, y) = self.corner_rays[j * (w + 1) + i];
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        };
        for i in u0..=u0 + nu {
            take(i, v0);
            take(i, v0 + nv);
        }
        for j in v0..=v0 + nv {
            take(u0, j);
            take(u0 + nu, j);
        }
        b
    }

    /// One pixel traced at its centre (supersampled where it straddles a tag cell edge):
    /// linear colour and z-depth. `shapes` must include every shape that reaches it.
    fn pixel(&self, pose: &CameraPose, u: usize, v: usize, vis: &Visible, shapes: &[u32]) -> [f32; 4] {
        let w = self.intrinsics.width as usize;
        let r = &pose.r_world_cam;
        let o = pose.position;
        // Extra candidates cannot change the nearest hit, so the centre is traced against
        // all of `shapes`; the pixel's own corners are only needed on a tag.
        let (x, y) = self.centre_rays[v * w + u];
        let hit = self.scene.trace(&o, &(r * Vector3::new(x, y, 1.0)), shapes);
        // Most pixels are not on a tag: look the tag up only for those that are.
        let face = (hit.on_tag && self.supersample > 1).then(|| TagFace::new(&self.scene, hit.shape, &o)).flatten();
        let Some(face) = face else {
            return [hit.colour[0] as f32, hit.colour[1] as f32, hit.colour[2] as f32, hit.t as f32];
        };
        let corner = |i: usize, j: usize| self.corner_rays[j * (w + 1) + i];
        let (c00, c10, c01, c11) = (corner(u, v), corner(u + 1, v), corner(u, v + 1), corner(u + 1, v + 1));
        let cells = [c00, c10, c01, c11].map(|(x, y)| face.cell(&(r * Vector3::new(x, y, 1.0))));
        if cells[0].is_some() && cells.iter().all(|k| *k == cells[0]) {
            return [hit.colour[0] as f32, hit.colour[1] as f32, hit.colour[2] as f32, hit.t as f32];
        }
        let (px0, px1) = (c00.0.min(c01.0), c10.0.max(c11.0));
        let (py0, py1) = (c00.1.min(c10.1), c01.1.max(c11.1));
        let rect = (px0, px1, py0, py1);
        // At most a handful of shapes reach one pixel: keep them on the stack.
        let mut mine = [0u32; 16];
        let mut m = 0;
        for &i in shapes {
            if overlaps(vis.bounds[i as usize], rect) && hull_overlaps(&vis.hulls[i as usize], rect) {
                if m == mine.len() {
                    m = usize::MAX;
                    break;
                }
                mine[m] = i;
                m += 1;
            }
        }
        let pixel_shapes: &[u32] = if m == usize::MAX { shapes } else { &mine[..m] };
        // With nothing but the tag's own box reaching the pixel, or nothing else that could
        // be in front of the tag there, its face is what every sample on the printed
        // square sees.
        let far = hit.t * BEHIND_MARGIN;
        let alone = pixel_shapes.iter().all(|&k| k == hit.shape || vis.nearest[k as usize] > far).then_some(&face);
        let colour = self.supersample(pose, u, v, alone, pixel_shapes);
        [colour[0] as f32, colour[1] as f32, colour[2] as f32, hit.t as f32]
    }

    /// The colour of pixel (u, v) box-filtered over its footprint: `supersample` squared
    /// samples, their rays interpolated from the pixel's corners. With `alone` (a tag
    /// nothing can hide there), a sample that lands on the printed square is read off the
    /// tag directly; any other is traced against `shapes`.
    fn supersample(&self, pose: &CameraPose, u: usize, v: usize, alone: Option<&TagFace>, shapes: &[u32]) -> [f64; 3] {
        let w = self.intrinsics.width as usize;
        let (o, r) = (pose.position, &pose.r_world_cam);
        let corner = |i: usize, j: usize| self.corner_rays[j * (w + 1) + i];
        let (c00, c10, c01, c11) = (corner(u, v), corner(u + 1, v), corner(u, v + 1), corner(u + 1, v + 1));
        let n = self.supersample.max(1);
        // With the tag alone, where the pixel's corners meet the tag's plane: a sample's
        // point there is interpolated between them (across one pixel the perspective is
        // affine to well under a thousandth of a pixel), not intersected ray by ray.
        let dir = |(x, y): (f64, f64)| r * Vector3::new(x, y, 1.0);
        let on_plane = alone.map(|f| [c00, c10, c01, c11].map(|c| f.plane(&dir(c))));
        let mut acc = [0.0; 3];
        for j in 0..n {
            let b = (j as f64 + 0.5) / n as f64;
            for i in 0..n {
                let a = (i as f64 + 0.5) / n as f64;
                let lerp = |p: [f64; 4]| (1.0 - b) * ((1.0 - a) * p[0] + a * p[1]) + b * ((1.0 - a) * p[2] + a * p[3]);
                let sample = || (lerp([c00.0, c10.0, c01.0, c11.0]), lerp([c00.1, c10.1, c01.1, c11.1]));
                let read = match (alone, on_plane) {
                    (Some(f), Some([Some(p00), Some(p10), Some(p01), Some(p11)])) => {
                        let p = (lerp([p00.0, p10.0, p01.0, p11.0]), lerp([p00.1, p10.1, p01.1, p11.1]));
                        f.cell_at(p).map(|cell| f.colour(&self.scene, cell))
                    }
                    (Some(f), _) => f.cell(&dir(sample())).map(|cell| f.colour(&self.scene, cell)),
                    (None, _) => None,
                };
                let colour = match read {
                    Some(c) => c,
                    None => self.scene.trace(&o, &dir(sample()), shapes).colour,
                };
                for c in 0..3 {
                    acc[c] += colour[c];
                }
            }
        }
        acc.map(|c| c / (n * n) as f64)
    }
}

/// A square block of the image, as [`Renderer::fill_block`] sees it.
struct Block {
    /// The hits at its corners: top-left, top-right, bottom-left, bottom-right (the right
    /// and bottom ones are the first pixels of the next blocks).
    c: [Hit; 4],
    /// The fine grid points (every `BLOCK` pixels) of those corners.
    grid: [(usize, usize); 4],
    /// The normalized rectangle its pixels cover.
    fp: Rect,
    /// Its top-left pixel in the image, and in the rows being drawn.
    at: (usize, usize),
    local: (usize, usize),
    /// Its edge, pixels.
    n: usize,
}

/// `n` chunks of `len` of `v`, or `n` times `None` without it.
fn optional_chunks(v: Option<&mut Vec<u8>>, len: usize, n: usize) -> Vec<Option<&mut [u8]>> {
    match v {
        Some(v) => v.chunks_mut(len).map(Some).collect(),
        None => (0..n).map(|_| None).collect(),
    }
}

/// Row `dv` (of `w` values) of a band, if there is one.
fn band_row<'a>(band: &'a mut Option<&mut [u8]>, dv: usize, w: usize) -> Option<&'a mut [u8]> {
    band.as_deref_mut().map(|b| &mut b[dv * w..(dv + 1) * w])
}

/// A corner value for [`interpolate`]: linear colour and inverse depth.
fn with_inverse_depth(colour: [f64; 3], t: f64) -> [f32; 4] {
    [colour[0] as f32, colour[1] as f32, colour[2] as f32, (1.0 / t) as f32]
}

/// Fills the `n` x `n` block at `local` in `out` (rows of `w`) bilinearly from its corner
/// values `v` (colour and 1/z, top-left, top-right, bottom-left, bottom-right; the right
/// and bottom ones are the first pixels of the next blocks); depth is the inverse of the
/// interpolated 1/z, which is exact across a plane.
fn interpolate(v: &[[f32; 4]; 4], local: (usize, usize), n: usize, w: usize, out: &mut [[f32; 4]]) {
    let step = 1.0 / n as f32;
    for dv in 0..n {
        let b = dv as f32 * step;
        let left: [f32; 4] = std::array::from_fn(|ch| v[0][ch] + b * (v[2][ch] - v[0][ch]));
        let right: [f32; 4] = std::array::from_fn(|ch| v[1][ch] + b * (v[3][ch] - v[1][ch]));
        let delta: [f32; 4] = std::array::from_fn(|ch| (right[ch] - left[ch]) * step);
        // The row's divisions side by side (they vectorize); lanes past `n` go unused.
        let inv: [f32; 2 * BLOCK] = std::array::from_fn(|du| left[3] + du as f32 * delta[3]);
        let z = inv.map(|x| 1.0 / x);
        let row = (local.1 + dv) * w + local.0;
        for (du, px) in out[row..row + n].iter_mut().enumerate() {
            let a = du as f32;
            *px = [left[0] + a * delta[0], left[1] + a * delta[1], left[2] + a * delta[2], z[du]];
        }
    }
}

/// A grey level rounded to the nearest 8-bit value (saturating). Adding 2^23 leaves the
/// rounded integer in the low mantissa bits, which is much cheaper than a float-to-int
/// conversion with Rust's saturation checks in the post-processing loop.
#[inline]
fn quantize(g: f32) -> u8 {
    ((g.clamp(0.0, 255.0) + 8_388_608.0).to_bits() & 0xFF) as u8
}

/// Bilinear interpolation at pixel (du, dv) of a block between its corner values
/// (top-left, top-right, bottom-left, bottom-right).
#[inline]
fn bilinear(v: &[[f32; 4]; 4], du: usize, dv: usize, n: usize) -> [f32; 4] {
    let (a, b) = (du as f32 / n as f32, dv as f32 / n as f32);
    std::array::from_fn(|ch| {
        let left = v[0][ch] + b * (v[2][ch] - v[0][ch]);
        let right = v[1][ch] + b * (v[3][ch] - v[1][ch]);
        left + a * (right - left)
    })
}

/// Whether a shape's bounds reach the rectangle (x0, x1, y0, y1).
fn overlaps(bounds: Option<Rect>, r: Rect) -> bool {
    bounds.is_some_and(|b| r.1 >= b.0 && r.0 <= b.1 && r.3 >= b.2 && r.2 <= b.3)
}

/// What one frame can see: each shape's and each tag's bounds, and the shapes in view
/// from near to far.
struct Visible {
    bounds: Vec<Option<Rect>>,
    /// The smallest camera z of each shape (its nearest point's depth; infinite when out
    /// of view).
    nearest: Vec<f64>,
    /// Each shape's image: the convex hull of its projected corners, as edge lines.
    hulls: Vec<Vec<EdgeLine>>,
    decals: Vec<Option<Rect>>,
    order: Vec<u32>,
}

/// A rectangle (x0, x1, y0, y1) in undistorted normalized image coordinates.
type Rect = (f64, f64, f64, f64);

/// The rectangle that holds the image of the convex hull of `corners`, and the hull's
/// smallest camera z (`None`: wholly behind the camera). The part behind the near plane
/// z = 5 cm is clipped off: the hull of the corners in front and of every corner-to-corner
/// segment's crossing of the plane is the clipped solid's hull, so the bound stays exact
/// for a box near or beside the camera.
fn project_bounds(pose: &CameraPose, corners: &[Vector3<f64>]) -> Option<Projected> {
    const NEAR: f64 = 0.05;
    let cam: Vec<Vector3<f64>> = corners.iter().map(|c| pose.to_camera(c)).collect();
    let mut points = Vec::with_capacity(2 * cam.len());
    let mut z_min = f64::INFINITY;
    let mut take = |x: f64, y: f64, z: f64| {
        points.push((x / z, y / z));
        z_min = z_min.min(z);
    };
    for (i, p) in cam.iter().enumerate() {
        if p.z >= NEAR {
            take(p.x, p.y, p.z);
        }
        for q in &cam[i + 1..] {
            if (p.z - NEAR) * (q.z - NEAR) < 0.0 {
                let s = (NEAR - p.z) / (q.z - p.z);
                take(p.x + s * (q.x - p.x), p.y + s * (q.y - p.y), NEAR);
            }
        }
    }
    if points.is_empty() {
        return None;
    }
    let rect =
        points.iter().fold((f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY), |b, &(x, y)| {
            (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y))
        });
    Some(Projected { rect, z_min, hull: convex_hull(points) })
}

/// The image of a convex solid: its bounding rectangle, its convex hull (counter-clockwise
/// in x right, y down... any consistent orientation; see [`hull_overlaps`]) and the depth
/// of its nearest point.
struct Projected {
    rect: Rect,
    z_min: f64,
    hull: Vec<(f64, f64)>,
}

/// The convex hull of `points` (Andrew's monotone chain), with cross((b - a), (p - a)) >= 0
/// for every edge a -> b and every point p inside.
fn convex_hull(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(points.len() + 1);
    for pass in [&points[..], &points.iter().rev().copied().collect::<Vec<_>>()[..]] {
        let start = hull.len();
        for &p in pass {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// One edge of a convex hull as a line: (nx, ny, k) with nx x + ny y >= k on the inside.
type EdgeLine = (f64, f64, f64);

/// The edges of a hull from [`convex_hull`]; none for fewer than three points (a hull
/// without edges reaches everything).
fn edge_lines(hull: &[(f64, f64)]) -> Vec<EdgeLine> {
    if hull.len() < 3 {
        return Vec::new();
    }
    (0..hull.len())
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
            // cross(b - a, p - a) >= 0 inside.
            let (nx, ny) = (a.1 - b.1, b.0 - a.0);
            (nx, ny, nx * a.0 + ny * a.1)
        })
        .collect()
}

/// Whether the convex hull with edges `edges` (from [`edge_lines`]) reaches the rectangle
/// `r`: the separating-axis test with the hull's edges (the rectangle's own axes are the
/// bounding rectangle test, done by the caller). An edge separates the two when even the
/// rectangle's corner farthest inside it is outside.
fn hull_overlaps(edges: &[EdgeLine], r: Rect) -> bool {
    edges.iter().all(|&(nx, ny, k)| {
        let x = if nx >= 0.0 { r.1 } else { r.0 };
        let y = if ny >= 0.0 { r.3 } else { r.2 };
        nx * x + ny * y - k >= -1e-12
    })
}

impl Renderer {
    /// Runs `job(k, band)` for every band `k` of `bands`: on this thread alone unless
    /// `parallel`, otherwise as separate tasks of the rayon pool this is called from
    /// (the global one, a thread per core, unless the caller installed its own). Idle
    /// threads take the next band not yet taken, so a thread busy with other work of the
    /// pool (the control loop, in lockstep) does less of the frame instead of holding the
    /// others up. Deterministic: a band's result depends on its rows only, never on which
    /// thread ran it. A panic in a band is passed on to the caller.
    fn in_bands<B: Send>(&self, bands: Vec<B>, job: impl Fn(usize, B) + Sync) {
        if !self.parallel || bands.len() <= 1 {
            for (k, band) in bands.into_iter().enumerate() {
                job(k, band);
            }
            return;
        }
        use rayon::prelude::*;
        bands.into_par_iter().enumerate().with_max_len(1).for_each(|(k, band)| job(k, band));
    }
}

/// Rows per band of [`Renderer::in_bands`]; a multiple of [`BLOCK`].
const BAND_ROWS: usize = 2 * BLOCK;

/// Motion blur, exposure and noise, then quantization to 8 bits, row by row. The response
/// is linear (as machine-vision cameras are), so a half-covered pixel is half-way grey and
/// edges are where the geometry puts them. Noise is seeded per row, so any thread count
/// gives the same image.
struct Sensor {
    w: usize,
    h: usize,
    /// Where each blur tap samples, relative to the pixel (nearest pixel along the blur).
    offsets: Vec<(isize, isize)>,
    sigma: f32,
    gain: f32,
    /// Linear values above this saturate.
    white: f32,
    seed: u64,
}

impl Sensor {
    fn new(k: &CameraIntrinsics, fx: &Effects) -> Sensor {
        // Image motion during the exposure from the camera's rotation (small-angle):
        // rotation about camera y moves the image along u, about x along v.
        let du = -k.fx * fx.angular_velocity_cam.y * fx.exposure_time_s;
        let dv = k.fy * fx.angular_velocity_cam.x * fx.exposure_time_s;
        let blur_len = du.hypot(dv);
        let taps = if blur_len > 0.5 { (blur_len.ceil() as usize + 1).min(32) } else { 1 };
        let offsets = (0..taps)
            .map(|t| {
                let s = if taps == 1 { 0.0 } else { t as f64 / (taps - 1) as f64 - 0.5 };
                ((s * du + 0.5).floor() as isize, (s * dv + 0.5).floor() as isize)
            })
            .collect();
        Sensor {
            w: k.width as usize,
            h: k.height as usize,
            offsets,
            sigma: fx.noise_sigma as f32,
            gain: fx.exposure as f32 * 255.0,
            white: 1.0 / fx.exposure.max(1e-6) as f32,
            seed: fx.seed,
        }
    }

    /// Row `v` of the 8-bit image into `out` (RGB) and, if given, its luma into `luma`,
    /// from the linear rows `row_of(sv)` (asked only for the rows the blur reaches) and the
    /// noise `table`.
    fn expose_row<'a>(
        &self,
        table: &[f32],
        v: usize,
        row_of: &dyn Fn(usize) -> &'a [[f32; 4]],
        blurred: &mut Vec<[f32; 4]>,
        out: &mut [u8],
        luma: Option<&mut [u8]>,
    ) {
        let (w, h) = (self.w, self.h);
        // The row's noise: a stretch of the table from a seeded start.
        let mut rng = common::rng::SplitMix64::new(self.seed ^ (v as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let start = (rng.next_u64() % (table.len() - w + 1) as u64) as usize;
        let noise = &table[start..start + w];
        let (sigma, gain, white) = (self.sigma, self.gain, self.white);
        // Four lanes at once (the fourth, depth, is computed and dropped): one vector
        // operation each instead of three scalar ones.
        let expose = |px: &mut [u8], q: &[f32; 4], n: f32| {
            let n = n * sigma;
            // A comparison rather than `f32::min`, whose NaN rule costs instructions.
            let g: [u8; 4] = std::array::from_fn(|ch| quantize(if q[ch] < white { q[ch] } else { white } * gain + n));
            px.copy_from_slice(&g[..3]);
            g
        };
        // The row's pixels from their linear values.
        let write = |src: &[[f32; 4]], out: &mut [u8], luma: Option<&mut [u8]>| {
            let pixels = out.chunks_exact_mut(3).zip(noise).zip(src);
            match luma {
                Some(luma) => {
                    for (((px, n), q), y) in pixels.zip(luma.iter_mut()) {
                        let g = expose(px, q, *n);
                        *y = common::camera::luma(g[0], g[1], g[2]);
                    }
                }
                None => {
                    for ((px, n), q) in pixels {
                        expose(px, q, *n);
                    }
                }
            }
        };
        if let [(0, 0)] = self.offsets[..] {
            write(row_of(v), out, luma);
            return;
        }
        let inv_taps = 1.0 / self.offsets.len() as f32;
        blurred.clear();
        blurred.resize(w, [0.0; 4]);
        let add = |acc: &mut [f32; 4], q: &[f32; 4]| {
            for ch in 0..4 {
                acc[ch] += q[ch] * inv_taps;
            }
        };
        for &(ou, ov) in &self.offsets {
            let src = row_of((v as isize + ov).clamp(0, h as isize - 1) as usize);
            // Pixel u reads u + ou, clamped into the row: the pixels in `lo..hi` need no
            // clamping (and their loop vectorizes).
            let lo = (-ou).clamp(0, w as isize) as usize;
            let hi = (w as isize - ou).clamp(lo as isize, w as isize) as usize;
            for acc in &mut blurred[..lo] {
                add(acc, &src[0]);
            }
            let from = (lo as isize + ou).max(0) as usize;
            for (acc, q) in blurred[lo..hi].iter_mut().zip(&src[from..]) {
                add(acc, q);
            }
            for acc in &mut blurred[hi..] {
                add(acc, &src[w - 1]);
            }
        }
        write(blurred, out, luma);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The luma drawn with a frame is the frame's luma, with and without motion blur
    /// across rows (the two exposure paths).
    #[test]
    fn luma_drawn_with_the_frame_is_its_luma() {
        let arena = Arena::paper_default();
        let r = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
        let pose = CameraPose::from_body(Vector3::new(1.8, 0.0, -1.0), 0.0, 0.0, 0.0, &CameraMount::default());
        for w in [Vector3::zeros(), Vector3::new(0.0, 2.0, 0.0), Vector3::new(2.0, 1.0, 0.0)] {
            let fx = Effects {
                noise_sigma: 2.0,
                seed: 5,
                angular_velocity_cam: w,
                exposure_time_s: 0.01,
                ..Effects::default()
            };
            let rows_blurred = Sensor::new(r.intrinsics(), &fx).offsets.iter().any(|&(_, ov)| ov != 0);
            assert_eq!(rows_blurred, w.x != 0.0, "rates {w:?}");
            let (rgb, depth, luma) = r.render_with_luma(&pose, &fx);
            assert_eq!(luma, common::camera::rgb_to_luma(&rgb.data), "rates {w:?}");
            assert_eq!((rgb, depth), r.render(&pose, &fx), "rates {w:?}");
        }
    }

    /// The one-corner test of `hull_overlaps` decides as testing all four corners of the
    /// rectangle against every edge does.
    #[test]
    fn hull_test_matches_the_four_corner_test() {
        let mut rng = common::rng::SplitMix64::new(3);
        let mut r = || rng.next_f64() * 2.0 - 1.0;
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..2000 {
            let hull = convex_hull((0..6).map(|_| (r(), r())).collect());
            let (x, y, hw, hh) = (2.0 * r(), 2.0 * r(), 0.3 * r().abs(), 0.3 * r().abs());
            let rect = (x - hw, x + hw, y - hh, y + hh);
            let corners = [(rect.0, rect.2), (rect.1, rect.2), (rect.0, rect.3), (rect.1, rect.3)];
            let four = (0..hull.len()).all(|i| {
                let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
                !corners.iter().all(|c| (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0) < -1e-12)
            });
            assert_eq!(hull_overlaps(&edge_lines(&hull), rect), four, "{hull:?} {rect:?}");
            if four { hits += 1 } else { misses += 1 }
        }
        assert!(hits > 200 && misses > 200, "{hits} {misses}");
    }

    /// The shortcut that reads supersamples off the tag gives what a full trace gives.
    #[test]
    fn decal_shortcut_matches_the_trace() {
        let arena = Arena::paper_default();
        let scene = Scene::new(&arena);
        let (shape, b) = scene
            .shapes
            .iter()
            .enumerate()
            .find_map(|(i, s)| match s {
                Shape::Box(b) if b.decal.is_some() => Some((i as u32, b.clone())),
                _ => None,
            })
            .expect("a tagged panel");
        let decal = b.decal.as_ref().expect("decal");
        let mut rng = common::rng::SplitMix64::new(7);
        let mut checked = 0;
        for _ in 0..2000 {
            // From 1-3 m in front of the face, toward a random point of the printed square
            // (and a little beyond it).
            let n = Vector3::new(b.cos, b.sin, 0.0);
            let u = Vector3::new(-b.sin, b.cos, 0.0);
            let face = b.centre - n * b.half[0];
            let h = decal.printed_m * 0.6;
            let target = face + u * (decal.centre_u + (rng.next_f64() * 2.0 - 1.0) * h)
                - Vector3::z() * (decal.centre_up + (rng.next_f64() * 2.0 - 1.0) * h);
            let o = face - n * (1.0 + 2.0 * rng.next_f64()) + u * (rng.next_f64() - 0.5)
                - Vector3::z() * (rng.next_f64() - 0.5);
            let d = target - o;
            let traced = scene.trace(&o, &d, &[shape]);
            match scene.decal_colour(shape, &o, &d) {
                Some(c) => {
                    assert!(traced.on_tag, "the shortcut saw the tag where the trace did not");
                    assert_eq!(c, traced.colour);
                    checked += 1;
                }
                None => assert!(!traced.on_tag, "the trace saw the tag where the shortcut did not"),
            }
        }
        assert!(checked > 1000, "{checked}");
    }
}
