//! The scene: the room, the gate boxes with their tag decals and the cylinders, as shapes
//! to intersect and materials to shade.

use nalgebra::Vector3;

use super::*;

/// What a surface looks like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Texture {
    Plain,
    /// Two-tone checker with the room's floor tile.
    Checker,
    /// Fine value noise at this scale (metres), for walls.
    Grain(f64),
    /// Boards this wide (metres) along x on a floor, or along the height elsewhere, each a
    /// little lighter or darker, with grain along the board.
    Planks(f64),
    /// Bricks (or tiles on a floor) of this width (metres; half as high) with dark mortar,
    /// each row shifted by half a brick.
    Bricks(f64),
    /// Horizontal bands this tall (metres), alternating light and dark, with grain.
    Bands(f64),
    /// Large multi-scale blotches at this scale (metres).
    Blotch(f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Material {
    pub(crate) colour: [f64; 3],
    pub(crate) texture: Texture,
}

/// A tag printed on the `-n` face of a box.
#[derive(Debug, Clone)]
pub(crate) struct Decal {
    /// The tag's id (tag36h11).
    pub(crate) id: u32,
    pub(crate) pattern: TagPattern,
    /// Centre on the face, in the box's local (u, up) coordinates, metres.
    pub(crate) centre_u: f64,
    pub(crate) centre_up: f64,
    /// Edge of the printed square (white border included), metres.
    pub(crate) printed_m: f64,
}

/// A box with yaw only: local axes n (heading), u (right), up.
#[derive(Debug, Clone)]
pub(crate) struct YawBox {
    pub(crate) centre: Vector3<f64>,
    pub(crate) cos: f64,
    pub(crate) sin: f64,
    /// Half extents along n, u, up.
    pub(crate) half: [f64; 3],
    pub(crate) material: Material,
    pub(crate) decal: Option<Decal>,
}

#[derive(Debug, Clone)]
pub(crate) enum Shape {
    Box(YawBox),
    /// An upright cylinder from `bottom` to `height` above the floor; `capped` closes its
    /// ends (a mover's parts, seen from above or below); the arena's cylinders stand on the
    /// floor and reach above the flight, and have no caps.
    Cylinder {
        x: f64,
        y: f64,
        radius: f64,
        bottom: f64,
        height: f64,
        capped: bool,
        material: Material,
    },
}

/// The nearest intersection along a ray.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hit {
    pub(crate) t: f64,
    pub(crate) colour: [f64; 3],
    pub(crate) on_tag: bool,
    /// Index of the shape hit (`u32::MAX` for the room).
    pub(crate) shape: u32,
    /// Which surface patch was hit (shape, face, and floor tile): four block corners with
    /// one id see one convex patch, so the block between them can be interpolated.
    pub(crate) surface: u64,
}

/// Where a ray enters a shape: the geometry that shading the winner needs, so that the
/// nearest shape's slab test is not run twice.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Entry {
    pub(crate) t: f64,
    /// A box's face: axis * 2 + whether the ray entered through the positive side.
    pub(crate) face: u8,
    /// Ray origin and direction in the box's frame (n, u, up).
    pub(crate) lo: [f64; 3],
    pub(crate) ld: [f64; 3],
}

/// `Hit::surface` of a miss.
pub(crate) const NO_SURFACE: u64 = u64::MAX;

/// What a ray that meets nothing sees.
pub(crate) const MISS: Hit =
    Hit { t: f64::INFINITY, colour: [0.0; 3], on_tag: false, shape: u32::MAX, surface: NO_SURFACE };

/// `Hit::surface` of the room: this bit, the face (axis * 2 + whether the ray runs toward
/// +axis) in the low byte, and on the floor the checker tile above it.
pub(crate) const ROOM_SURFACE: u64 = 1 << 62;
/// The bits of a surface id that name a room face (the tile left out).
pub(crate) const ROOM_FACE_BITS: u64 = (1 << 63) | ROOM_SURFACE | 0xFF;
/// The floor (z = 0, reached by rays running toward +z), any tile.
pub(crate) const FLOOR_SURFACE: u64 = ROOM_SURFACE | (2 * 2 + 1);

/// The arena turned into shapes, plus the room.
#[derive(Debug, Clone)]
pub struct Scene {
    pub(crate) room_min: Vector3<f64>,
    pub(crate) room_max: Vector3<f64>,
    pub(crate) floor_tile_m: f64,
    pub(crate) shapes: Vec<Shape>,
    pub(crate) light_dir: Vector3<f64>,
    pub(crate) ambient: f64,
    pub(crate) brightness: f64,
    pub(crate) noise: NoiseTable,
    /// Decals taken off their panels (an occluded tag), with the shape they belong to.
    pub(crate) hidden: Vec<(usize, Decal)>,
    /// The room's and the gate frames' materials (the arena's texture family).
    pub(crate) materials: Materials,
    /// The shapes from this index on are the movers' parts, placed for each frame (see
    /// [`Scene::place_movers`]).
    pub(crate) movers_from: usize,
}

/// Value noise baked into a tileable table (64 lattice cells at 4 samples per cell),
/// sampled bilinearly: the look of [`value_noise`] at a fraction of its cost per pixel.
#[derive(Debug, Clone)]
pub(crate) struct NoiseTable {
    pub(crate) samples: std::sync::Arc<Vec<f32>>,
}

pub(crate) const NOISE_CELLS: usize = 64;
pub(crate) const NOISE_RES: usize = 4;
pub(crate) const NOISE_N: usize = NOISE_CELLS * NOISE_RES;
const _: () = assert!(NOISE_N.is_power_of_two());

/// `x.floor() as i64` without the library call that `floor` is on a baseline x86-64 target
/// (no SSE4.1), for the values a scene has (far inside the i64 range).
#[inline]
pub(crate) fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - i64::from(i as f64 > x)
}

impl NoiseTable {
    pub(crate) fn new() -> NoiseTable {
        let samples = (0..NOISE_N * NOISE_N)
            .map(|i| {
                let (x, y) = ((i % NOISE_N) as f64 / NOISE_RES as f64, (i / NOISE_N) as f64 / NOISE_RES as f64);
                value_noise_periodic(x, y, NOISE_CELLS as i64) as f32
            })
            .collect();
        NoiseTable { samples: std::sync::Arc::new(samples) }
    }

    /// Noise in [0, 1] at lattice coordinates (x, y).
    pub(crate) fn at(&self, x: f64, y: f64) -> f64 {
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
pub(crate) const FLOOR_NOISE_M: f64 = 0.05;
pub(crate) const FLOOR: Material = Material { colour: [0.55, 0.52, 0.48], texture: Texture::Checker };
pub(crate) const WALL: Material = Material { colour: [0.70, 0.72, 0.74], texture: Texture::Grain(0.08) };
pub(crate) const CEILING: Material = Material { colour: [0.8, 0.8, 0.8], texture: Texture::Plain };
pub(crate) const FRAME: Material = Material { colour: [0.15, 0.15, 0.17], texture: Texture::Plain };
pub(crate) const PANEL: Material = Material { colour: [0.82, 0.82, 0.80], texture: Texture::Plain };

/// The materials of one texture family (the tag's panel stays plain in every family: the
/// tag's white border is printed on it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Materials {
    pub(crate) floor: Material,
    pub(crate) wall: Material,
    pub(crate) ceiling: Material,
    pub(crate) frame: Material,
    /// A cylinder's texture (its colour is the arena's).
    pub(crate) cylinder: Texture,
}

impl Materials {
    pub(crate) fn of(family: TextureFamily) -> Materials {
        let m = |colour, texture| Material { colour, texture };
        match family {
            TextureFamily::Lab => {
                Materials { floor: FLOOR, wall: WALL, ceiling: CEILING, frame: FRAME, cylinder: Texture::Grain(0.03) }
            }
            TextureFamily::Wood => Materials {
                floor: m([0.52, 0.36, 0.22], Texture::Planks(0.18)),
                wall: m([0.78, 0.74, 0.66], Texture::Blotch(0.6)),
                ceiling: CEILING,
                frame: m([0.35, 0.22, 0.12], Texture::Planks(0.05)),
                cylinder: Texture::Bands(0.12),
            },
            TextureFamily::Brick => Materials {
                floor: m([0.45, 0.47, 0.50], Texture::Bricks(0.2)),
                wall: m([0.62, 0.30, 0.22], Texture::Bricks(0.25)),
                ceiling: m([0.7, 0.7, 0.68], Texture::Grain(0.2)),
                frame: m([0.25, 0.27, 0.30], Texture::Grain(0.02)),
                cylinder: Texture::Grain(0.01),
            },
            TextureFamily::Camo => Materials {
                floor: m([0.42, 0.45, 0.36], Texture::Blotch(0.35)),
                wall: m([0.55, 0.58, 0.48], Texture::Blotch(0.5)),
                ceiling: m([0.6, 0.62, 0.55], Texture::Blotch(0.8)),
                frame: m([0.3, 0.33, 0.26], Texture::Blotch(0.1)),
                cylinder: Texture::Blotch(0.15),
            },
        }
    }
}

impl Scene {
    /// Shows or hides the tag `id` (its panel stays, blank); an unknown id changes nothing.
    pub(crate) fn show_tag(&mut self, id: u32, shown: bool) {
        if shown {
            while let Some(k) = self.hidden.iter().position(|(_, d)| d.id == id) {
                let (shape, decal) = self.hidden.swap_remove(k);
                if let Some(Shape::Box(b)) = self.shapes.get_mut(shape) {
                    b.decal = Some(decal);
                }
            }
            return;
        }
        for (k, shape) in self.shapes.iter_mut().enumerate() {
            if let Shape::Box(b) = shape
                && b.decal.as_ref().is_some_and(|d| d.id == id)
                && let Some(decal) = b.decal.take()
            {
                self.hidden.push((k, decal));
            }
        }
    }

    pub fn new(arena: &Arena) -> Scene {
        let r = &arena.room;
        let materials = Materials::of(arena.look.family);
        let mut shapes = Vec::new();
        for g in &arena.gates {
            shapes.extend(gate_boxes(g, materials.frame).into_iter().map(Shape::Box));
        }
        for c in &arena.obstacles {
            let Cylinder { position_m, radius_m, height_m, colour } = c;
            shapes.push(Shape::Cylinder {
                x: position_m[0],
                y: position_m[1],
                radius: *radius_m,
                bottom: 0.0,
                height: *height_m,
                capped: false,
                material: Material { colour: *colour, texture: materials.cylinder },
            });
        }
        let movers_from = shapes.len();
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
            hidden: Vec::new(),
            materials,
            movers_from,
        }
    }

    /// The size of the finest detail of the texture `hit` landed on, metres (the lattice
    /// of its value noise; infinite for a plain surface).
    pub(crate) fn detail_m(&self, hit: &Hit) -> f64 {
        let material = match self.shapes.get(hit.shape as usize) {
            Some(Shape::Box(b)) => &b.material,
            Some(Shape::Cylinder { material, .. }) => material,
            None if hit.surface & ROOM_FACE_BITS == FLOOR_SURFACE => &self.materials.floor,
            None if hit.surface & ROOM_FACE_BITS == ROOM_SURFACE | (2 * 2) => &self.materials.ceiling,
            None => &self.materials.wall,
        };
        match material.texture {
            Texture::Plain => f64::INFINITY,
            Texture::Checker => FLOOR_NOISE_M,
            Texture::Grain(scale) | Texture::Blotch(scale) => scale,
            // The mortar's and the seams' width.
            Texture::Planks(w) | Texture::Bricks(w) | Texture::Bands(w) => w * 0.08,
        }
    }

    /// The floor's checker at (x, y): 1 on even tiles, 0.62 on odd ones.
    pub(crate) fn checker(&self, x: f64, y: f64) -> f64 {
        let (cx, cy) = (floor_i64(x / self.floor_tile_m), floor_i64(y / self.floor_tile_m));
        if (cx + cy) & 1 == 0 { 1.0 } else { 0.62 }
    }

    pub(crate) fn shade(&self, m: &Material, p: &Vector3<f64>, normal: &Vector3<f64>) -> [f64; 3] {
        let tex = match m.texture {
            Texture::Plain => 1.0,
            Texture::Checker => {
                self.checker(p.x, p.y) * (0.92 + 0.08 * self.noise.at(p.x / FLOOR_NOISE_M, p.y / FLOOR_NOISE_M))
            }
            Texture::Grain(scale) => {
                let (a, b) = surface_coordinates(p, normal);
                0.8 + 0.2 * self.noise.at(a / scale, b / scale)
                    + 0.08 * self.noise.at(a / (scale * 7.0), b / (scale * 7.0))
            }
            Texture::Planks(w) => {
                // Across the boards: y on the floor, the height elsewhere.
                let (a, b) = surface_coordinates(p, normal);
                let (along, across) = if normal.z.abs() > 0.5 { (a, b) } else { (a, p.z) };
                let board = floor_i64(across / w);
                let seam = (across / w - board as f64) < 0.06;
                let tone = 0.78 + 0.3 * hash01(board as u64, 17);
                let grain = 0.9 + 0.1 * self.noise.at(along / (w * 2.0), across / (w * 0.15));
                if seam { 0.45 } else { tone * grain }
            }
            Texture::Bricks(w) => {
                let (a, b) = surface_coordinates(p, normal);
                let b = if normal.z.abs() > 0.5 { b } else { p.z };
                let h = w / 2.0;
                let row = floor_i64(b / h);
                let shifted = a / w + if row & 1 == 1 { 0.5 } else { 0.0 };
                let col = floor_i64(shifted);
                let (fu, fv) = (shifted - col as f64, b / h - row as f64);
                let mortar = fu < 0.05 || fv < 0.1;
                let tone = 0.8 + 0.3 * hash01(col as u64, row as u64);
                if mortar { 1.35 } else { tone * (0.92 + 0.08 * self.noise.at(a / 0.02, b / 0.02)) }
            }
            Texture::Bands(h) => {
                let (a, b) = surface_coordinates(p, normal);
                let band = floor_i64(p.z / h);
                let tone = if band & 1 == 0 { 1.1 } else { 0.6 };
                tone * (0.9 + 0.1 * self.noise.at(a / 0.03, b / 0.03))
            }
            Texture::Blotch(scale) => {
                let (a, b) = surface_coordinates(p, normal);
                let n = 0.6 * self.noise.at(a / scale, b / scale)
                    + 0.3 * self.noise.at(a / (scale * 0.3) + 11.0, b / (scale * 0.3) + 5.0)
                    + 0.1 * self.noise.at(a / (scale * 0.07), b / (scale * 0.07));
                // Three tones, softly stepped.
                0.55 + 0.6 * smoothstep(0.35, 0.65, n)
            }
        };
        let diffuse = normal.dot(&self.light_dir).max(0.0);
        let k = tex * (self.ambient + (1.0 - self.ambient) * diffuse) * self.brightness;
        [m.colour[0] * k, m.colour[1] * k, m.colour[2] * k]
    }

    /// Where a ray from inside the room leaves it: (t, axis, sign of the ray along it).
    pub(crate) fn room_exit(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, usize, f64)> {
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
    pub(crate) fn room_hit(&self, o: &Vector3<f64>, d: &Vector3<f64>, (t, axis, sign): (f64, usize, f64)) -> Hit {
        let p = o + d * t;
        let mut normal = Vector3::zeros();
        normal[axis] = -sign;
        let material = match (axis, sign > 0.0) {
            (2, true) => &self.materials.floor,
            (2, false) => &self.materials.ceiling,
            _ => &self.materials.wall,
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
    pub(crate) fn shape_entry(&self, s: &Shape, o: &Vector3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Entry> {
        match s {
            Shape::Box(b) => box_entry(b, o, d, t_max),
            Shape::Cylinder { x, y, radius, bottom, height, capped, .. } => {
                let (ox, oy) = (o.x - x, o.y - y);
                let side = || {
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
                    (z <= -bottom && z >= -height).then_some(Entry { t, face: 0, lo: [0.0; 3], ld: [0.0; 3] })
                };
                if !capped {
                    return side();
                }
                // The end the ray meets first from outside: the top from above, the bottom
                // from below.
                let cap = if o.z < -height && d.z > 1e-12 {
                    Some(((-height - o.z) / d.z, 1))
                } else if o.z > -bottom && d.z < -1e-12 {
                    Some(((-bottom - o.z) / d.z, 2))
                } else {
                    None
                };
                let on_cap = cap.filter(|&(t, _)| {
                    let (px, py) = (ox + d.x * t, oy + d.y * t);
                    t > 1e-9 && t < t_max && px * px + py * py <= radius * radius
                });
                match on_cap {
                    Some((t, face)) => Some(Entry { t, face, lo: [0.0; 3], ld: [0.0; 3] }),
                    None => side(),
                }
            }
        }
    }

    /// The shaded hit of shape `i` at its entry `e` (from [`Scene::shape_entry`]).
    pub(crate) fn shade_entry(&self, i: u32, e: &Entry, o: &Vector3<f64>, d: &Vector3<f64>) -> Hit {
        let h = match &self.shapes[i as usize] {
            Shape::Box(b) => box_shade(self, b, e, o, d),
            Shape::Cylinder { x, y, radius, material, .. } => {
                let p = o + d * e.t;
                let normal = match e.face {
                    1 => Vector3::new(0.0, 0.0, -1.0),
                    2 => Vector3::new(0.0, 0.0, 1.0),
                    _ => Vector3::new(p.x - x, p.y - y, 0.0) / *radius,
                };
                let surface = u64::from(e.face);
                Hit { t: e.t, colour: self.shade(material, &p, &normal), on_tag: false, shape: 0, surface }
            }
        };
        Hit { shape: i, surface: (u64::from(i) << 8) | h.surface, ..h }
    }

    /// Nearest hit among the room and the listed shapes.
    /// Geometry first, then shading of the winner only.
    pub(crate) fn trace(&self, o: &Vector3<f64>, d: &Vector3<f64>, candidates: &[u32]) -> Hit {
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

    /// The ray parameter of [`Scene::trace`]'s hit (the z-depth, for a ray with z = 1 in the
    /// camera frame), without shading it.
    pub(crate) fn depth(&self, o: &Vector3<f64>, d: &Vector3<f64>, candidates: &[u32]) -> f64 {
        let mut best_t = self.room_exit(o, d).map_or(f64::INFINITY, |r| r.0);
        for &i in candidates {
            if let Some(e) = self.shape_entry(&self.shapes[i as usize], o, d, best_t) {
                best_t = e.t;
            }
        }
        best_t
    }

    /// The colour where ray `o + t d` meets the tag printed on box `shape`, if it meets the
    /// printed square in front of the camera. Only for rays nothing else can block (the
    /// caller checks that no other shape reaches the pixel, or that all are behind it):
    /// then the tag's face plane is what the ray sees, and this is `trace` without the slab
    /// tests.
    #[cfg(test)]
    pub(crate) fn decal_colour(&self, shape: u32, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<[f64; 3]> {
        let face = TagFace::new(self, shape, o)?;
        face.cell(d).map(|cell| face.colour(cell))
    }
}

/// The two coordinates that vary along a surface with this normal (the box faces, the
/// room and the cylinders' sides, which are near enough to one of the axes for a texture).
fn surface_coordinates(p: &Vector3<f64>, normal: &Vector3<f64>) -> (f64, f64) {
    if normal.x.abs() > 0.5 {
        (p.y, p.z)
    } else if normal.y.abs() > 0.5 {
        (p.x, p.z)
    } else if normal.z.abs() > 0.5 {
        (p.x, p.y)
    } else {
        // A cylinder's side between the axes: around it, and up.
        (p.x + p.y, p.z)
    }
}

/// A value in [0, 1] from two integers (a tile's or a board's own tone).
fn hash01(a: u64, b: u64) -> f64 {
    let mut z = a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z ^= z >> 32;
    (z & 0xFFFF) as f64 / 65535.0
}

fn smoothstep(lo: f64, hi: f64, x: f64) -> f64 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

pub(crate) fn gate_boxes(g: &Gate, frame: Material) -> Vec<YawBox> {
    let (cos, sin) = (g.yaw_rad.cos(), g.yaw_rad.sin());
    let panel_top = g.opening_bottom_m - g.frame_thickness_m;
    let decal = TagPattern::tag36h11(g.tag.id).map(|pattern| Decal {
        id: g.tag.id,
        printed_m: g.tag.size_m * pattern.cells as f64 / pattern.black_cells as f64,
        pattern,
        centre_u: g.tag.offset_m,
        centre_up: g.tag.centre_height_m - panel_top / 2.0,
    });
    let mut decal = Some(decal);
    g.frame_parts()
        .into_iter()
        .enumerate()
        .map(|(k, (centre, half))| {
            // The last part is the panel, which carries the tag.
            let (material, decal) = if k == 4 { (PANEL, decal.take().flatten()) } else { (frame, None) };
            YawBox { centre, cos, sin, half, material, decal }
        })
        .collect()
}

/// Where the ray `o + t d` enters box `b` before `t_max` (slab test in the box's frame).
pub(crate) fn box_entry(b: &YawBox, o: &Vector3<f64>, d: &Vector3<f64>, t_max: f64) -> Option<Entry> {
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
pub(crate) fn box_shade(scene: &Scene, b: &YawBox, e: &Entry, o: &Vector3<f64>, d: &Vector3<f64>) -> Hit {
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
pub(crate) fn value_noise_periodic(x: f64, y: f64, period: i64) -> f64 {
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
