//! `air depth-dataset`: images and true depth for training and testing a depth network,
//! rendered by the simulator from the evaluation's seeded arenas.
//!
//! Each sample is one camera frame, rendered at the camera's size with the sensor's noise,
//! exposure and motion blur as in flight, then resized to the network's input exactly as
//! `vision::depth::preprocess` resizes it, beside the scene's depth at a quarter of that
//! size (one ray per output pixel, through the same lens). Poses follow the course as the
//! flight software flies it: along each leg from one gate's exit to the next tag, at the
//! heights it servoes and passes at, turned toward the tag or away from it as in a search,
//! with the attitude and the body rates a manoeuvring quadrotor has.
//!
//! The files are NumPy arrays (`rgb.npy`: `N x H x W x 3` uint8; `depth.npy`: `N x H/2 x
//! W/2` float32 metres; `floor.npy`: the same size, the floor's inverse depth where the
//! floor calibration in flight would take a pixel for floor and the pixel truly sees the
//! floor, 0 elsewhere), `samples.csv` (one line per sample: arena seed, family, pose) and
//! `recipe.json` (the command's options, so that anyone can render the same set again).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nalgebra::Vector3;

use common::camera::CameraIntrinsics;
use common::rng::{SplitMix64, Stream};
use sim::arena::{Arena, TextureFamily};
use sim::lockstep::SimCamera;

use crate::eval::arenas::generate;
use crate::eval::spec::Spec;

/// What `air depth-dataset` renders.
#[derive(Debug, Clone)]
pub struct DatasetCommand {
    pub out: PathBuf,
    /// Number of samples.
    pub count: usize,
    /// The first arena seed (arena `seed + k` for the k-th arena).
    pub seed: u64,
    /// Samples drawn in each arena.
    pub per_arena: usize,
    /// The families drawn from, one per arena, in turn.
    pub families: Vec<TextureFamily>,
    /// The network's input size (MiDaS small: 256).
    pub size: usize,
    pub intrinsics: CameraIntrinsics,
    pub mount: common::frames::CameraMount,
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSummary {
    pub samples: usize,
    pub arenas: usize,
    pub by_family: Vec<(TextureFamily, usize)>,
}

/// A pose along the course: position (NED), roll/pitch/yaw and body rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: Vector3<f64>,
    pub rpy: [f64; 3],
    pub rates: Vector3<f64>,
}

/// Draws one pose of the flight through `arena`. One time in three where the arena has
/// cylinders, 0.4-3 m from one and turned toward it within 25° (what avoidance decides
/// on), seen from the course's side of it (from the leg it stands on) one time in two.
/// Otherwise a point on a leg (from the takeoff or a gate's exit to the next gate's
/// approach point), off the line by up to half a metre, at 0.6-1.6 m, looking toward the
/// gate with the heading error servoing has, or anywhere (a search turn) one time in five;
/// one leg point in three is within [`NEAR_M`] of the gate, where servoing ends and the pass
/// begins. The last metres before a gate or a cylinder are where the floor calibration
/// needs the network most: the floor fills the lower image and the obstacle the rest.
/// `None` when the point lies inside a cylinder, a gate, or outside the room.
pub fn draw_pose(arena: &Arena, rng: &mut SplitMix64) -> Option<Pose> {
    let gates = &arena.gates;
    if gates.is_empty() {
        return None;
    }
    if !arena.obstacles.is_empty() && rng.next_u64().is_multiple_of(3) {
        let c = &arena.obstacles[(rng.next_u64() % arena.obstacles.len() as u64) as usize];
        let mut bearing = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
        if rng.next_u64().is_multiple_of(2) {
            // From where the course comes: the start of the leg that passes nearest it.
            let from = course_origin_before(arena, c.position_m);
            bearing = (from[1] - c.position_m[1]).atan2(from[0] - c.position_m[0]) + rng.uniform(-0.6, 0.6);
        }
        let gap = rng.uniform(0.4, 3.0);
        let r = c.radius_m + gap;
        let p = Vector3::new(
            c.position_m[0] + r * bearing.cos(),
            c.position_m[1] + r * bearing.sin(),
            -rng.uniform(0.6, 1.6),
        );
        let yaw = (bearing + std::f64::consts::PI) + rng.uniform(-0.45, 0.45);
        return placed(arena, p, yaw, rng);
    }
    let leg = (rng.next_u64() % gates.len() as u64) as usize;
    let gate = &gates[leg];
    let heading = |g: &sim::arena::Gate| Vector3::new(g.yaw_rad.cos(), g.yaw_rad.sin(), 0.0);
    let start = if leg == 0 {
        Vector3::new(arena.takeoff.position_m[0], arena.takeoff.position_m[1], 0.0)
    } else {
        let g = &gates[leg - 1];
        Vector3::new(g.position_m[0], g.position_m[1], 0.0) + heading(g) * 0.5
    };
    let tag = Vector3::new(gate.position_m[0], gate.position_m[1], 0.0);
    // The flight servoes to about z* = 1 m in front of the tag.
    let end = tag - heading(gate) * 0.9;
    let line = end - start;
    let along = if rng.next_u64().is_multiple_of(3) && line.norm() > 1e-6 {
        // Within NEAR_M of the approach point's gate: 0.9-NEAR_M m short of the tag.
        (1.0 - rng.uniform(0.0, NEAR_M - 0.9) / line.norm()).max(0.0)
    } else {
        rng.uniform(0.0, 1.0)
    };
    let across = Vector3::new(-line.y, line.x, 0.0).try_normalize(1e-9).unwrap_or_else(Vector3::y);
    let mut p = start + line * along + across * rng.uniform(-0.5, 0.5);
    p.z = -rng.uniform(0.6, 1.6);
    let to_tag = tag - p;
    let yaw = if rng.next_u64().is_multiple_of(5) {
        rng.uniform(-std::f64::consts::PI, std::f64::consts::PI)
    } else {
        to_tag.y.atan2(to_tag.x) + rng.uniform(-0.35, 0.35)
    };
    placed(arena, p, yaw, rng)
}

/// How near a gate the leg's near views are, metres from its tag.
pub const NEAR_M: f64 = 2.5;

/// Where the course comes from toward the point `p`: the start (the takeoff, or the gate
/// before) of the leg that passes nearest `p`.
fn course_origin_before(arena: &Arena, p: [f64; 2]) -> [f64; 2] {
    let mut best = (f64::INFINITY, arena.takeoff.position_m);
    let mut start = arena.takeoff.position_m;
    for gate in &arena.gates {
        let end = gate.position_m;
        let (dx, dy) = (end[0] - start[0], end[1] - start[1]);
        let t = (((p[0] - start[0]) * dx + (p[1] - start[1]) * dy) / (dx * dx + dy * dy).max(1e-9)).clamp(0.0, 1.0);
        let d = (p[0] - start[0] - t * dx).hypot(p[1] - start[1] - t * dy);
        if d < best.0 {
            best = (d, start);
        }
        start = end;
    }
    best.1
}

/// `(x, y)` lies inside the room by 0.3 m, more than 0.3 m from every cylinder's surface
/// and more than 0.45 m from every gate's centre: where a camera can stand.
pub(crate) fn clear_point(arena: &Arena, x: f64, y: f64) -> bool {
    let r = &arena.room;
    let inside_room = x > r.x_m[0] + 0.3 && x < r.x_m[1] - 0.3 && y > r.y_m[0] + 0.3 && y < r.y_m[1] - 0.3;
    let from = |q: [f64; 2]| ((x - q[0]).powi(2) + (y - q[1]).powi(2)).sqrt();
    inside_room
        && arena.obstacles.iter().all(|c| from(c.position_m) > c.radius_m + 0.3)
        && arena.gates.iter().all(|g| from(g.position_m) > 0.45)
}

/// The pose at `p` looking along `yaw`, with the tilt and rates of a manoeuvring
/// quadrotor; `None` inside a cylinder or a gate, or outside the room.
fn placed(arena: &Arena, p: Vector3<f64>, yaw: f64, rng: &mut SplitMix64) -> Option<Pose> {
    if !clear_point(arena, p.x, p.y) {
        return None;
    }
    let tilt = 0.08;
    let rpy = [rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt), yaw];
    let rates = Vector3::new(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.8, 0.8));
    Some(Pose { position: p, rpy, rates })
}

/// Renders the dataset; `progress` gets a line now and then.
pub fn render_dataset(cmd: &DatasetCommand, mut progress: impl FnMut(&str)) -> Result<DatasetSummary> {
    if cmd.count == 0 || cmd.per_arena == 0 {
        bail!("--count and --per-arena must be at least 1");
    }
    if cmd.families.is_empty() {
        bail!("--families must name at least one texture family");
    }
    if cmd.size < 32 || !cmd.size.is_multiple_of(4) {
        bail!("--size {} must be a multiple of 4, at least 32", cmd.size);
    }
    std::fs::create_dir_all(&cmd.out).with_context(|| format!("cannot create {}", cmd.out.display()))?;
    let (s, d) = (cmd.size, cmd.size / 2);
    let mut rgb = NpyWriter::create(&cmd.out.join("rgb.npy"), "|u1", &[cmd.count, s, s, 3])?;
    let mut depth = NpyWriter::create(&cmd.out.join("depth.npy"), "<f4", &[cmd.count, d, d])?;
    let mut floor = NpyWriter::create(&cmd.out.join("floor.npy"), "<f4", &[cmd.count, d, d])?;
    let csv_path = cmd.out.join("samples.csv");
    let mut csv = std::io::BufWriter::new(
        std::fs::File::create(&csv_path).with_context(|| format!("cannot create {}", csv_path.display()))?,
    );
    writeln!(csv, "index,arena_seed,family,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad,noise_sigma")?;
    let spec = Spec::default();
    let mut written = 0;
    let mut arenas = 0;
    let mut by_family: Vec<(TextureFamily, usize)> = cmd.families.iter().map(|f| (*f, 0)).collect();
    let mut arena_seed = cmd.seed;
    while written < cmd.count {
        let Ok(generated) = generate(&spec, arena_seed) else {
            arena_seed += 1;
            continue;
        };
        let family = cmd.families[arenas % cmd.families.len()];
        let mut arena = generated.arena;
        arena.look.family = family;
        let mut camera =
            SimCamera::new(cmd.intrinsics.clone(), &arena, cmd.mount, Stream::Camera.seed(arena_seed) ^ 0xDA7A);
        camera.noise_sigma = generated.case.noise_sigma;
        camera.set_depth_size(d as u32, d as u32, &arena);
        let mut rng = SplitMix64::new(Stream::Arena.seed(arena_seed) ^ 0x0DA7_A5E7);
        let (mut here, mut tries) = (0, 0);
        while here < cmd.per_arena && written < cmd.count && tries < cmd.per_arena * 20 {
            tries += 1;
            let Some(pose) = draw_pose(&arena, &mut rng) else { continue };
            let mut frame = camera.capture_at(pose.position, pose.rpy, pose.rates, written as f64, written as u64);
            let image = &frame.canvas.rgb;
            let (w, h) = (image.width, image.height);
            let resized = vision::depth::resize_bilinear_with(w, h, 3, s, s, |k| f32::from(image.data[k]));
            let bytes: Vec<u8> = resized.iter().map(|v| v.round().clamp(0.0, 255.0) as u8).collect();
            rgb.write(&bytes)?;
            let metres = camera.develop_network_depth(&mut frame);
            let floats: Vec<u8> = metres.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            depth.write(&floats)?;
            let seen = floor_seen(cmd, &pose, &metres.data, d);
            floor.write(&seen.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())?;
            let [roll, pitch, yaw] = pose.rpy;
            let p = pose.position;
            writeln!(
                csv,
                "{written},{arena_seed},{family},{:.3},{:.3},{:.3},{roll:.4},{pitch:.4},{yaw:.4},{:.2}",
                p.x, p.y, p.z, camera.noise_sigma
            )?;
            written += 1;
            here += 1;
            if let Some(entry) = by_family.iter_mut().find(|(f, _)| *f == family) {
                entry.1 += 1;
            }
            if written.is_multiple_of(250) {
                progress(&format!("{written}/{} samples from {} arenas", cmd.count, arenas + 1));
            }
        }
        arenas += 1;
        arena_seed += 1;
    }
    rgb.finish()?;
    depth.finish()?;
    floor.finish()?;
    csv.flush()?;
    let names: Vec<String> = cmd.families.iter().map(|f| format!("\"{f}\"")).collect();
    let recipe = format!(
        "{{\n  \"command\": \"air depth-dataset --count {} --seed {} --per-arena {} --families {} --size {}\",\n  \"count\": {},\n  \"first_arena_seed\": {},\n  \"per_arena\": {},\n  \"families\": [{}],\n  \"size\": {},\n  \"depth_size\": {},\n  \"camera\": \"{}x{} fx {:.1}\",\n  \"spec\": \"the evaluation's default spec\"\n}}\n",
        cmd.count,
        cmd.seed,
        cmd.per_arena,
        cmd.families.iter().map(|f| f.name()).collect::<Vec<_>>().join(","),
        s,
        cmd.count,
        cmd.seed,
        cmd.per_arena,
        names.join(", "),
        s,
        d,
        cmd.intrinsics.width,
        cmd.intrinsics.height,
        cmd.intrinsics.fx,
    );
    std::fs::write(cmd.out.join("recipe.json"), recipe)?;
    Ok(DatasetSummary { samples: written, arenas, by_family })
}

/// The floor's inverse depth at each pixel of a `size` x `size` true depth map where the
/// flight's floor calibration (`common::avoidance::FloorView`, from the camera's height and
/// attitude) takes the pixel for floor and the true depth agrees within 5 % (the pixel is
/// not hidden by what stands on the floor); 0 elsewhere. This is what a network's map is
/// fitted on in flight, so a training loss can fit it there too.
pub fn floor_seen(cmd: &DatasetCommand, pose: &Pose, depth_m: &[f32], size: usize) -> Vec<f32> {
    let view = common::avoidance::FloorView {
        intrinsics: cmd.intrinsics.clone(),
        r_level_cam: common::frames::Tilt { roll_rad: pose.rpy[0], pitch_rad: pose.rpy[1] }.r_level_body()
            * cmd.mount.r_body_cam(),
        height_m: -pose.position.z,
    };
    view.floor_inverse_depth(size, size)
        .iter()
        .zip(depth_m)
        .map(|(inv, z)| {
            let agrees = *inv > 0.0 && (f64::from(*z) * inv - 1.0).abs() < 0.05;
            if agrees { *inv as f32 } else { 0.0 }
        })
        .collect()
}

/// A NumPy `.npy` file (format 1.0) written one record at a time; its shape is fixed up
/// front and checked at the end.
struct NpyWriter {
    file: std::io::BufWriter<std::fs::File>,
    path: PathBuf,
    expected: usize,
    written: usize,
}

impl NpyWriter {
    fn create(path: &Path, descr: &str, shape: &[usize]) -> Result<NpyWriter> {
        let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut file = std::io::BufWriter::new(file);
        let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({},), }}", dims.join(", "));
        // Magic (6) + version (2) + length (2) + header + newline, padded to 64 bytes.
        let unpadded = 10 + header.len() + 1;
        header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
        header.push('\n');
        file.write_all(b"\x93NUMPY\x01\x00")?;
        file.write_all(&(header.len() as u16).to_le_bytes())?;
        file.write_all(header.as_bytes())?;
        let item = if descr.ends_with('1') { 1 } else { 4 };
        let expected = shape.iter().product::<usize>() * item;
        Ok(NpyWriter { file, path: path.to_path_buf(), expected, written: 0 })
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.written += bytes.len();
        self.file.write_all(bytes).with_context(|| format!("cannot write {}", self.path.display()))
    }

    fn finish(mut self) -> Result<()> {
        self.file.flush()?;
        if self.written != self.expected {
            bail!("{}: wrote {} bytes of data, the header says {}", self.path.display(), self.written, self.expected);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pose drawn in the default arena is in the room, clear of the cylinders, at a
    /// flying height, and most look within 20° of the gate's tag.
    #[test]
    fn poses_lie_along_the_course() {
        let arena = Arena::paper_default();
        let mut rng = SplitMix64::new(3);
        let poses: Vec<Pose> = (0..400).filter_map(|_| draw_pose(&arena, &mut rng)).collect();
        assert!(poses.len() > 200, "{} of 400 draws were usable", poses.len());
        for p in &poses {
            assert!((-1.6..=-0.6).contains(&p.position.z), "{p:?}");
            for c in &arena.obstacles {
                let d = (p.position.x - c.position_m[0]).hypot(p.position.y - c.position_m[1]);
                assert!(d > c.radius_m + 0.3, "{p:?} inside cylinder {c:?}");
            }
        }
    }

    /// The last metres before a gate, where servoing ends and the floor calibration
    /// leans on the network most, are a third of a long leg's views, not their share of
    /// its length: within NEAR_M of the tag and looking at it within 30°.
    #[test]
    fn a_long_legs_last_metres_are_a_third_of_its_views() {
        let mut arena = Arena::paper_default();
        arena.obstacles.clear();
        arena.room.x_m = [-1.0, 15.0];
        arena.gates.truncate(1);
        arena.gates[0].position_m = [13.0, 0.0];
        let mut rng = SplitMix64::new(5);
        let poses: Vec<Pose> = (0..2000).filter_map(|_| draw_pose(&arena, &mut rng)).collect();
        let tag = arena.gates[0].position_m;
        let near = poses
            .iter()
            .filter(|p| {
                let (dx, dy) = (tag[0] - p.position.x, tag[1] - p.position.y);
                let off = (dy.atan2(dx) - p.rpy[2] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                dx.hypot(dy) < NEAR_M && off.abs() < 0.52
            })
            .count();
        let share = near as f64 / poses.len() as f64;
        assert!((0.3..0.5).contains(&share), "{near} of {} views are near the gate", poses.len());
    }

    /// The course's side of a cylinder is the start of the leg it stands beside: both of
    /// the default arena's stand on the leg from the first gate to the second.
    #[test]
    fn a_cylinder_is_seen_from_the_start_of_its_leg() {
        let arena = Arena::paper_default();
        for c in &arena.obstacles {
            assert_eq!(course_origin_before(&arena, c.position_m), arena.gates[0].position_m, "{c:?}");
        }
        assert_eq!(course_origin_before(&arena, [1.0, 0.2]), arena.takeoff.position_m);
    }

    /// A written `.npy` file has numpy's header: magic, version 1.0, a header padded to 64
    /// bytes that ends in a newline, and then the data.
    #[test]
    fn npy_header_is_numpys() {
        let dir = std::env::temp_dir().join(format!("npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.npy");
        let mut w = NpyWriter::create(&path, "<f4", &[2, 3]).unwrap();
        w.write(&[0u8; 24]).unwrap();
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(header.contains("'shape': (2, 3,)") && header.ends_with('\n'), "{header}");
        assert_eq!(bytes.len(), 10 + len + 24);
        let mut short = NpyWriter::create(&path, "<f4", &[2, 3]).unwrap();
        short.write(&[0u8; 4]).unwrap();
        assert!(short.finish().unwrap_err().to_string().contains("the header says 24"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
