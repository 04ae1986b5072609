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

use std::sync::Arc;

use nalgebra::{Matrix3, Rotation3, Vector3};

use common::camera::CameraIntrinsics;
use common::frames::CameraMount;

use crate::arena::{Arena, Cylinder, Gate, TextureFamily};
use vision::detect::Window;
use vision::image::{DepthImage, RgbImage};
use vision::tags::TagPattern;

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

/// A renderer for one camera and one arena. Building it precomputes every pixel's ray.
#[derive(Debug, Clone)]
pub struct Renderer {
    intrinsics: CameraIntrinsics,
    scene: Scene,
    /// Every pixel's ray and the blocks' footprints (see [`Rays`]).
    rays: Arc<Rays>,
    /// Unit-variance sensor noise samples (more than a row's worth); each row of a frame
    /// reads a stretch of it from a start its seed picks, which costs a load per pixel
    /// instead of a random draw.
    sensor_noise: Arc<Vec<f32>>,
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

impl Renderer {
    pub fn new(intrinsics: CameraIntrinsics, arena: &Arena) -> Renderer {
        let w = intrinsics.width as usize;
        Renderer {
            rays: Rays::of(&intrinsics),
            intrinsics,
            scene: Scene::new(arena),
            scratch: Scratch::default(),
            sensor_noise: {
                let mut rng = common::rng::SplitMix64::new(0x5E_4503);
                Arc::new((0..(1 << 16).max(4 * w)).map(|_| rng.approx_normal() as f32).collect())
            },
            supersample: 4,
            parallel: true,
            adaptive: true,
        }
    }

    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Shows or hides tag `id` in the frames drawn from now on (a hidden tag's panel is
    /// blank, as if something covered the print).
    pub fn show_tag(&mut self, id: u32, shown: bool) {
        self.scene.show_tag(id, shown);
    }

    /// For each shape, the rectangle (x0, x1, y0, y1) in undistorted normalized image
    /// coordinates that contains its image, or `None` when it is wholly behind the camera;
    /// and the same for the tag printed on it, if any. Exact for boxes and tags (the image
    /// of a convex polytope is the hull of its corners' images); a cylinder is bounded by
    /// the prism on a circumscribed 16-gon. Working before distortion avoids the lens
    /// model's behaviour far outside the image.
    fn normalized_bounds(&self, pose: &CameraPose, colour: bool) -> Visible {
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
                Shape::Cylinder { x, y, radius, bottom, height, .. } => {
                    let k = 16;
                    let r = radius / (std::f64::consts::PI / k as f64).cos();
                    let c = (0..k)
                        .flat_map(|i| {
                            let a = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
                            let (px, py) = (x + r * a.cos(), y + r * a.sin());
                            [Vector3::new(px, py, -bottom), Vector3::new(px, py, -height)]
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
        Visible { bounds, nearest, hulls, decals, order, colour }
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
        let mut canvas = Canvas::new(&self.intrinsics, with_luma);
        let h = canvas.depth.height;
        self.draw_rows(pose, fx, 0, h, false, &mut canvas);
        let luma = with_luma.then_some(canvas.luma);
        (canvas.rgb, canvas.depth, luma)
    }

    /// Draws rows `v0..v1` of the frame seen from `pose` into `canvas`: see
    /// [`Renderer::draw_window`], over the whole width.
    pub fn draw_rows(
        &self,
        pose: &CameraPose,
        fx: &Effects,
        v0: usize,
        v1: usize,
        all_depth: bool,
        canvas: &mut Canvas,
    ) {
        let w = self.intrinsics.width as usize;
        self.draw_window(pose, fx, Window { u0: 0, v0, u1: w, v1 }, all_depth, canvas);
    }

    /// Draws the pixels of `win` of the frame seen from `pose` into `canvas` (and the rest
    /// of the tiles of [`BAND_ROWS`] rows by [`TILE_COLS`] columns they touch), leaving the
    /// tiles already drawn as they are; with `all_depth`, the depth buffer of every band
    /// too (the sensor exposes only the pixels asked for). A pixel comes out the same, bit
    /// for bit, whatever else of the frame is drawn and in whatever order: noise is seeded
    /// per row and indexed by column, adaptive sampling works on fixed blocks, and the
    /// pixels that motion blur reads are traced with the ones it writes.
    pub fn draw_window(&self, pose: &CameraPose, fx: &Effects, win: Window, all_depth: bool, canvas: &mut Canvas) {
        let (w, h) = (self.intrinsics.width as usize, self.intrinsics.height as usize);
        let (n_bands, n_tiles) = (h.div_ceil(BAND_ROWS), w.div_ceil(TILE_COLS));
        if canvas.depth.width != w || canvas.depth.height != h || canvas.drawn.len() != n_bands * n_tiles {
            *canvas = Canvas::new(&self.intrinsics, !canvas.luma.is_empty());
        }
        let win = win.clamped(w, h);
        // Per band, the span of tiles to expose: from the first to the last one in the
        // window not drawn yet (those between are drawn again, to the same bytes).
        let want: Vec<Span> = (0..n_bands)
            .map(|k| {
                let rows = k * BAND_ROWS < win.v1 && (k + 1) * BAND_ROWS > win.v0;
                let mut fresh =
                    (win.u0 / TILE_COLS..win.u1.div_ceil(TILE_COLS)).filter(|&t| !canvas.drawn[k * n_tiles + t]);
                match (rows, fresh.next()) {
                    (true, Some(first)) => (first, fresh.next_back().unwrap_or(first) + 1),
                    _ => (0, 0),
                }
            })
            .collect();
        let depth_wanted = |k: usize| all_depth && !canvas.depth_done[k];
        if want.iter().all(|s| s.0 == s.1) && !(0..n_bands).any(depth_wanted) {
            return;
        }
        let pose = *pose;
        // A draw that exposes nothing (the depth network's frame) needs no colour.
        let vis = self.normalized_bounds(&pose, want.iter().any(|s| s.0 < s.1));
        let sensor = Sensor::new(&self.intrinsics, fx);
        // Without blur across rows, each band is exposed as soon as it is drawn (while its
        // rows are still in cache); otherwise once every band the blur reaches is.
        let fused = sensor.offsets.iter().all(|&(_, ov)| ov == 0);
        let reach = sensor.offsets.iter().map(|&(_, ov)| ov.unsigned_abs()).max().unwrap_or(0).div_ceil(BAND_ROWS);
        let reach_tiles =
            sensor.offsets.iter().map(|&(ou, _)| ou.unsigned_abs()).max().unwrap_or(0).div_ceil(TILE_COLS);
        // Per band, the span of tiles to trace: the whole band for its depth, otherwise
        // every tile that the exposure of the bands within the blur's reach reads.
        let traced: Vec<Span> = (0..n_bands)
            .map(|k| {
                if depth_wanted(k) {
                    return (0, n_tiles);
                }
                want[k.saturating_sub(reach)..(k + reach + 1).min(n_bands)]
                    .iter()
                    .filter(|s| s.0 < s.1)
                    .map(|s| (s.0.saturating_sub(reach_tiles), (s.1 + reach_tiles).min(n_tiles)))
                    .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
                    .unwrap_or((0, 0))
            })
            .collect();
        let mut coarse = Vec::new();
        if self.adaptive && [w, h].iter().all(|n| n.is_multiple_of(2 * BLOCK)) {
            // The corners of the coarse blocks of the tiles to trace, traced once (bands
            // share their edges); band k's blocks have their corners on rows k and k + 1.
            let (gw, cw) = (w / BLOCK + 1, w / (2 * BLOCK) + 1);
            coarse = vec![MISS; cw * (h / (2 * BLOCK) + 1)];
            let rows_per_band = BAND_ROWS / (2 * BLOCK);
            let span_of = |k: usize| traced.get(k).copied().unwrap_or((0, 0));
            // The corner columns of corner row j: those of the spans of the bands above and
            // below it, corner i lying at pixel column 2 * BLOCK * i.
            let columns = |j: usize| {
                let spans = [Some(span_of(j / rows_per_band)), (j > 0).then(|| span_of((j - 1) / rows_per_band))];
                spans
                    .into_iter()
                    .flatten()
                    .filter(|s| s.0 < s.1)
                    .map(|s| (s.0 * TILE_COLS / (2 * BLOCK), s.1 * TILE_COLS / (2 * BLOCK) + 1))
                    .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
            };
            let rows: Vec<(usize, (usize, usize), &mut [Hit])> =
                coarse.chunks_mut(cw).enumerate().filter_map(|(j, row)| columns(j).map(|c| (j, c, row))).collect();
            self.in_bands(rows, |_, (j, (i0, i1), row): (usize, (usize, usize), &mut [Hit])| {
                let mut cands = Vec::new();
                for (i, hit) in row.iter_mut().enumerate().take(i1.min(cw)).skip(i0) {
                    let (x, y) = self.rays.grid[2 * j * gw + 2 * i];
                    *hit = self.trace_ray(&pose, &vis, &vis.order, x, y, &mut cands);
                }
            });
        }
        // Linear colour in [0..3] and z-depth in [3], one pixel per element. Every pixel of
        // a traced span is written before it is read, so last frame's buffer serves as it is.
        let mut lin = self.scratch.take(w * h);
        let table = &self.sensor_noise[..];
        let Canvas { rgb, depth, luma, drawn, depth_done } = canvas;
        let with_luma = !luma.is_empty();
        let px = |s: Span| (s.0 * TILE_COLS, (s.1 * TILE_COLS).min(w));
        type Band<'a> = (usize, &'a mut [[f32; 4]], &'a mut [u8], &'a mut [f32], Option<&'a mut [u8]>);
        let mut luma_bands = optional_chunks(with_luma.then_some(&mut *luma), BAND_ROWS * w, n_bands).into_iter();
        let bands: Vec<Band> = lin
            .chunks_mut(BAND_ROWS * w)
            .zip(rgb.data.chunks_mut(BAND_ROWS * w * 3))
            .zip(depth.data.chunks_mut(BAND_ROWS * w))
            .enumerate()
            .map(|(k, ((l, c), d))| (k, l, c, d, luma_bands.next().flatten()))
            .filter(|(k, ..)| traced[*k].0 < traced[*k].1)
            .collect();
        self.in_bands(bands, |_, (k, lin_band, rgb_band, depth_band, mut luma_band): Band| {
            let v0 = k * BAND_ROWS;
            let (u0, u1) = px(traced[k]);
            self.render_rows(&pose, &vis, &coarse, v0, (u0, u1), lin_band);
            for (z, p) in depth_band.chunks_mut(w).zip(lin_band.chunks(w)) {
                for (z, p) in z[u0..u1].iter_mut().zip(&p[u0..u1]) {
                    *z = p[3];
                }
            }
            if fused && want[k].0 < want[k].1 {
                let mut blurred = Vec::new();
                for (dv, row) in rgb_band.chunks_exact_mut(w * 3).enumerate() {
                    let row_of = |_| &lin_band[dv * w..(dv + 1) * w];
                    let luma = band_row(&mut luma_band, dv, w);
                    sensor.expose_row(table, v0 + dv, px(want[k]), &row_of, &mut blurred, row, luma);
                }
            }
        });
        if !fused {
            let mut luma_bands = optional_chunks(with_luma.then_some(&mut *luma), BAND_ROWS * w, n_bands).into_iter();
            let bands: Vec<_> = rgb
                .data
                .chunks_mut(BAND_ROWS * w * 3)
                .enumerate()
                .map(|(k, band)| (k, band, luma_bands.next().flatten()))
                .filter(|(k, ..)| want[*k].0 < want[*k].1)
                .collect();
            self.in_bands(bands, |_, (k, band, mut luma_band): (usize, &mut [u8], Option<&mut [u8]>)| {
                let mut blurred = Vec::new();
                for (dv, row) in band.chunks_exact_mut(w * 3).enumerate() {
                    let row_of = |sv: usize| &lin[sv * w..(sv + 1) * w];
                    let v = k * BAND_ROWS + dv;
                    sensor.expose_row(
                        table,
                        v,
                        px(want[k]),
                        &row_of,
                        &mut blurred,
                        row,
                        band_row(&mut luma_band, dv, w),
                    );
                }
            });
        }
        self.scratch.put(lin);
        for (k, s) in want.iter().enumerate() {
            drawn[k * n_tiles + s.0..k * n_tiles + s.1].fill(true);
        }
        for (d, s) in depth_done.iter_mut().zip(&traced) {
            *d |= *s == (0, n_tiles);
        }
    }
}

/// A span of tiles (or pixels) `start..end` of a band.
type Span = (usize, usize);

/// A frame being drawn: its images, which tiles of [`BAND_ROWS`] rows by [`TILE_COLS`]
/// columns are drawn (exposed by the sensor: RGB and luma), and which bands have their
/// depth (the rest are blank). See [`Renderer::draw_window`].
#[derive(Debug, Clone)]
pub struct Canvas {
    pub rgb: RgbImage,
    pub depth: DepthImage,
    /// The luma of `rgb`, as [`common::camera::rgb_to_luma`] gives it (empty when not asked for).
    pub luma: Vec<u8>,
    /// Band by band, tile by tile.
    drawn: Vec<bool>,
    depth_done: Vec<bool>,
}

impl Canvas {
    /// A blank canvas for the frames of a camera, with luma or without.
    pub fn new(intrinsics: &CameraIntrinsics, with_luma: bool) -> Canvas {
        let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
        Canvas {
            rgb: RgbImage::new(w, h),
            depth: DepthImage { width: w, height: h, data: vec![0.0; w * h] },
            luma: if with_luma { vec![0; w * h] } else { Vec::new() },
            drawn: vec![false; h.div_ceil(BAND_ROWS) * w.div_ceil(TILE_COLS)],
            depth_done: vec![false; h.div_ceil(BAND_ROWS)],
        }
    }

    /// A canvas of no size, nothing drawn (a latent frame's).
    pub fn empty() -> Canvas {
        Canvas {
            rgb: RgbImage::new(0, 0),
            depth: DepthImage { width: 0, height: 0, data: Vec::new() },
            luma: Vec::new(),
            drawn: Vec::new(),
            depth_done: Vec::new(),
        }
    }

    /// Counts nothing drawn, keeping the buffers for the next frame (what is not drawn
    /// again holds this frame's pixels: read only what [`Canvas::has_window`] says is drawn).
    pub fn reset(&mut self) {
        self.drawn.fill(false);
        self.depth_done.fill(false);
    }

    /// Fills the whole canvas with one grey level and one depth, and counts it drawn (a
    /// camera that delivers black frames).
    pub fn fill(&mut self, grey: u8, depth: f32) {
        self.rgb.data.fill(grey);
        self.luma.fill(grey);
        self.depth.data.fill(depth);
        self.drawn.fill(true);
        self.depth_done.fill(true);
    }

    /// Whether every row is drawn.
    pub fn is_complete(&self) -> bool {
        self.drawn.iter().all(|d| *d)
    }

    /// Whether no row is drawn (the depth buffer may be).
    pub fn is_blank(&self) -> bool {
        !self.drawn.contains(&true)
    }

    /// Whether the whole depth buffer is drawn.
    pub fn has_depth(&self) -> bool {
        self.depth_done.iter().all(|d| *d)
    }

    /// Whether rows `v0..v1` are all drawn.
    pub fn has_rows(&self, v0: usize, v1: usize) -> bool {
        self.has_window(Window { u0: 0, v0, u1: self.depth.width, v1 })
    }

    /// Whether every pixel of `win` is drawn.
    pub fn has_window(&self, win: Window) -> bool {
        let (w, h) = (self.depth.width, self.depth.height);
        let win = win.clamped(w, h);
        let n_tiles = w.div_ceil(TILE_COLS);
        let (t0, t1) = (win.u0 / TILE_COLS, win.u1.div_ceil(TILE_COLS));
        (win.v0 / BAND_ROWS..win.v1.div_ceil(BAND_ROWS))
            .all(|k| self.drawn[k * n_tiles + t0..k * n_tiles + t1].iter().all(|d| *d))
    }
}

mod blocks;
mod movers;
mod rays;
mod scene;
mod sensor;
mod tag_face;
mod visibility;

pub use blocks::BLOCK;
use blocks::*;
use rays::*;
use scene::*;
use sensor::*;
pub use sensor::{BAND_ROWS, TILE_COLS};
use tag_face::*;
use visibility::*;

#[cfg(test)]
mod tests {
    use super::*;

    /// The luma drawn with a frame is the frame's luma, with and without motion blur
    /// across rows (the two exposure paths).
    #[test]
    fn rows_drawn_apart_are_the_whole_frames_rows() {
        let arena = Arena::paper_default();
        let r = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
        let pose = CameraPose::from_body(Vector3::new(1.8, 0.0, -1.0), 0.0, 0.0, 0.1, &CameraMount::default());
        let w = r.intrinsics().width as usize;
        // Without blur, and with blur across rows (which reads rows beyond those asked for).
        for rates in [Vector3::zeros(), Vector3::new(3.0, 1.0, 0.0)] {
            let fx = Effects {
                noise_sigma: 2.0,
                seed: 9,
                angular_velocity_cam: rates,
                exposure_time_s: 0.01,
                ..Effects::default()
            };
            let (rgb, depth, luma) = r.render_with_luma(&pose, &fx);
            let mut canvas = Canvas::new(r.intrinsics(), true);
            r.draw_rows(&pose, &fx, 200, 261, false, &mut canvas);
            assert!(canvas.has_rows(200, 261) && !canvas.has_rows(0, 200) && !canvas.is_complete());
            let rows = |img: &[u8], per: usize| img[200 * w * per..261 * w * per].to_vec();
            assert_eq!(rows(&canvas.luma, 1), rows(&luma, 1), "rates {rates:?}");
            assert_eq!(rows(&canvas.rgb.data, 3), rows(&rgb.data, 3), "rates {rates:?}");
            assert!(canvas.luma[..100 * w].iter().all(|&g| g == 0), "rows not asked for stay blank");
            // A window of a few tiles, with rows and columns that cut tiles, and one beside
            // it: the same pixels as the whole frame's, and nothing else drawn in its rows.
            let win = Window { u0: 100, v0: 290, u1: 237, v1: 333 };
            let mut part = Canvas::new(r.intrinsics(), true);
            r.draw_window(&pose, &fx, win, false, &mut part);
            r.draw_window(&pose, &fx, Window { u0: 240, v0: 300, u1: 300, v1: 320 }, false, &mut part);
            assert!(
                part.has_window(win)
                    && !part.has_rows(290, 333)
                    && !part.has_window(Window { u0: 0, v0: 290, u1: 90, v1: 333 })
            );
            for v in 290..333 {
                let (a, b) = (v * w + 96, v * w + 240);
                assert_eq!(part.luma[a..b], luma[a..b], "rates {rates:?} row {v}");
                assert_eq!(part.rgb.data[3 * a..3 * b], rgb.data[3 * a..3 * b], "rates {rates:?} row {v}");
                assert!(part.luma[v * w..v * w + 96].iter().all(|&g| g == 0), "pixels left of the window stay blank");
            }
            // The rest drawn over it: the whole frame.
            r.draw_window(&pose, &fx, Window::whole(w, 480), false, &mut part);
            assert_eq!((&part.rgb, &part.luma), (&rgb, &luma), "rates {rates:?}");
            // The depth buffer alone, then the rest of the rows: the whole frame, bit for bit.
            r.draw_rows(&pose, &fx, 0, 0, true, &mut canvas);
            assert!(canvas.has_depth() && canvas.depth == depth && !canvas.is_complete());
            r.draw_rows(&pose, &fx, 0, 480, false, &mut canvas);
            assert!(canvas.is_complete());
            assert_eq!((canvas.rgb, canvas.depth, canvas.luma), (rgb, depth, luma), "rates {rates:?}");
        }
    }

    /// Renderers of one camera share its rays; another camera gets its own.
    #[test]
    fn renderers_of_one_camera_share_their_rays() {
        let arena = Arena::paper_default();
        let k = CameraIntrinsics::d435i_640x480();
        let (a, b) = (Renderer::new(k.clone(), &arena), Renderer::new(k.clone(), &arena));
        let small = Renderer::new(k.resized(256, 256), &arena);
        assert!(Arc::ptr_eq(&a.rays, &b.rays) && !Arc::ptr_eq(&a.rays, &small.rays));
        assert_eq!(small.rays.centre.len(), 256 * 256);
    }

    /// A draw that exposes nothing computes no colour, and its depth is the whole frame's,
    /// bit for bit, from near a tag, beside a post, facing a cylinder and the floor.
    #[test]
    fn depth_without_colour_is_the_frames_depth() {
        let arena = Arena::paper_default();
        let g = &arena.gates[0];
        let mut poses = vec![
            (Vector3::new(g.position_m[0] - 0.6, g.position_m[1], -g.tag.centre_height_m), 0.0, g.yaw_rad),
            (Vector3::new(g.position_m[0] - 1.2, g.position_m[1] + 0.5, -1.0), 0.3, g.yaw_rad - 0.4),
        ];
        for c in &arena.obstacles {
            poses.push((Vector3::new(c.position_m[0] - 1.5, c.position_m[1] - 0.3, -1.2), -0.2, 0.2));
        }
        for k in [CameraIntrinsics::d435i_640x480(), CameraIntrinsics::d435i_640x480().resized(256, 256)] {
            let r = Renderer::new(k, &arena);
            for &(p, pitch, yaw) in &poses {
                let pose = CameraPose::from_body(p, 0.0, pitch, yaw, &CameraMount::default());
                let fx = Effects { noise_sigma: 2.0, seed: 3, ..Effects::default() };
                let (_, depth) = r.render(&pose, &fx);
                let mut canvas = Canvas::new(r.intrinsics(), false);
                r.draw_rows(&pose, &fx, 0, 0, true, &mut canvas);
                assert!(canvas.has_depth() && canvas.is_blank());
                let bits = |d: &DepthImage| d.data.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&canvas.depth),
                    bits(&depth),
                    "{}x{} at {p:?}",
                    r.intrinsics().width,
                    r.intrinsics().height
                );
            }
        }
    }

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

    /// A hidden tag is not drawn (its panel is blank) and comes back when shown.
    #[test]
    fn a_hidden_tag_is_not_drawn() {
        let arena = Arena::paper_default();
        let mut r = Renderer::new(CameraIntrinsics::d435i_640x480(), &arena);
        let g = &arena.gates[0];
        let pose = CameraPose::from_body(
            Vector3::new(g.position_m[0] - 1.5, g.position_m[1], -g.tag.centre_height_m),
            0.0,
            0.0,
            g.yaw_rad,
            &CameraMount::default(),
        );
        let dark = |r: &Renderer| r.render(&pose, &Effects::default()).0.to_gray().iter().filter(|&&v| v < 60).count();
        let shown = dark(&r);
        r.show_tag(g.tag.id, false);
        let hidden = dark(&r);
        r.show_tag(g.tag.id, true);
        // The tag's black cells (about 3,000 pixels from here) are gone; the frame's dark
        // posts and shadows stay.
        assert!(shown - hidden > 2000, "dark pixels: {shown} shown, {hidden} hidden");
        assert_eq!(dark(&r), shown);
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
