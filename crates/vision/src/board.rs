//! Calibration boards: an AprilTag grid as geometry, and a renderer of camera views of it.
//!
//! # Conventions
//! Board frame: origin at the top-left corner of the top-left tag's black square, x to the
//! right, y down, z into the board (so a camera in front of it has the board at z > 0).
//! Tag (row, col) has id `first_id + row * cols + col` and its black square's top-left
//! corner at `(col, row) * (tag_size + gap)`, with `gap = spacing * tag_size` (Kalibr's
//! `tagSpacing`). Each tag keeps its one-cell white border inside the gap.
//!
//! That is how `calib board` prints boards. Boards printed by other tools differ in two
//! ways, together a [`Layout`]: where the first id sits and which way the rows count
//! (Kalibr's aprilgrid starts at the bottom-left and counts upward), and how each tag is
//! turned relative to the AprilTag library's own images (OpenCV's aruco module draws
//! `DICT_APRILTAG_36h11` turned 180°), which turns the detector's corner order with it.

use nalgebra::{Matrix3, Vector3};

use common::camera::CameraIntrinsics;
use common::rng::SplitMix64;

use crate::image::RgbImage;
use crate::tags::TagPattern;

/// An AprilTag grid board (tag36h11).
#[derive(Debug, Clone, PartialEq)]
pub struct Board {
    pub rows: u32,
    pub cols: u32,
    /// Edge of each tag's black square, metres.
    pub tag_size_m: f64,
    /// Gap between black squares as a fraction of the tag size.
    pub spacing: f64,
    pub first_id: u32,
}

impl Board {
    pub fn pitch_m(&self) -> f64 {
        self.tag_size_m * (1.0 + self.spacing)
    }

    /// Width and height of the printed pattern, black squares plus outer white borders, m.
    pub fn extent_m(&self) -> (f64, f64) {
        let border = self.tag_size_m / 8.0;
        let w = self.cols as f64 * self.pitch_m() - self.spacing * self.tag_size_m + 2.0 * border;
        let h = self.rows as f64 * self.pitch_m() - self.spacing * self.tag_size_m + 2.0 * border;
        (w, h)
    }

    /// The ids on the board.
    pub fn ids(&self) -> std::ops::Range<u32> {
        self.first_id..self.first_id + self.rows * self.cols
    }

    /// The four corners of tag `id` in the board frame, in the detector's order
    /// (bottom-left, bottom-right, top-right, top-left); `None` if `id` is not on the board.
    pub fn tag_corners(&self, id: u32) -> Option<[Vector3<f64>; 4]> {
        self.tag_corners_in(id, Layout::OURS)
    }

    /// The corners of tag `id`, in the order the detector reports them, on a board laid
    /// out as `layout` says.
    pub fn tag_corners_in(&self, id: u32, layout: Layout) -> Option<[Vector3<f64>; 4]> {
        if !self.ids().contains(&id) {
            return None;
        }
        let k = id - self.first_id;
        let (r, c) = (k / self.cols, k % self.cols);
        let (from_bottom, from_right) = match layout.numbering {
            Numbering::TopLeft => (false, false),
            Numbering::BottomLeft => (true, false),
            Numbering::TopRight => (false, true),
            Numbering::BottomRight => (true, true),
        };
        let r = if from_bottom { self.rows - 1 - r } else { r };
        let c = if from_right { self.cols - 1 - c } else { c };
        let (x, y, s) = (c as f64 * self.pitch_m(), r as f64 * self.pitch_m(), self.tag_size_m);
        // On paper, in the detector's order for an unturned tag.
        let paper = [
            Vector3::new(x, y + s, 0.0),
            Vector3::new(x + s, y + s, 0.0),
            Vector3::new(x + s, y, 0.0),
            Vector3::new(x, y, 0.0),
        ];
        // A tag turned a quarter clockwise has its own bottom-left corner where the
        // paper's top-left is: the detector's corner k is the paper's corner k - turns.
        let shift = (4 - layout.quarter_turns_cw as usize % 4) % 4;
        Some(std::array::from_fn(|k| paper[(k + shift) % 4]))
    }

    /// Whether the board point (x, y) is black (a black cell of some tag).
    pub fn is_black(&self, patterns: &[TagPattern], x: f64, y: f64) -> bool {
        self.cell(patterns, x, y).is_some_and(|(_, black)| black)
    }

    /// (cell key, black) at (x, y): the key identifies the tag cell, for edge detection.
    fn cell(&self, patterns: &[TagPattern], x: f64, y: f64) -> Option<(i64, bool)> {
        let p = self.pitch_m();
        let cell_m = self.tag_size_m / 8.0;
        // The printed tag (10 cells) starts one cell before the black square.
        let (cx, cy) = ((x + cell_m) / p, (y + cell_m) / p);
        let (col, row) = (cx.floor(), cy.floor());
        if col < 0.0 || row < 0.0 || col >= self.cols as f64 || row >= self.rows as f64 {
            return None;
        }
        let (lx, ly) = (x + cell_m - col * p, y + cell_m - row * p);
        let (i, j) = ((lx / cell_m).floor(), (ly / cell_m).floor());
        let t = &patterns[(row as u32 * self.cols + col as u32) as usize];
        if i < 0.0 || j < 0.0 || i >= t.cells as f64 || j >= t.cells as f64 {
            return Some((-1, false));
        }
        let key = ((row as i64 * self.cols as i64 + col as i64) * 100) + j as i64 * 10 + i as i64;
        Some((key, !t.is_white(j as usize, i as usize)))
    }

    /// The tag patterns of the board, in id order.
    pub fn patterns(&self) -> Option<Vec<TagPattern>> {
        self.ids().map(TagPattern::tag36h11).collect()
    }
}

/// Where a board's first id sits; ids count along its row away from that corner, then row
/// by row away from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Numbering {
    /// `calib board`'s, and OpenCV's `GridBoard`.
    TopLeft,
    /// Kalibr's aprilgrid: the first id bottom-left, rows counting upward.
    BottomLeft,
    TopRight,
    BottomRight,
}

impl Numbering {
    pub const ALL: [Numbering; 4] =
        [Numbering::TopLeft, Numbering::BottomLeft, Numbering::TopRight, Numbering::BottomRight];

    /// The board file's word for it.
    pub fn name(self) -> &'static str {
        match self {
            Numbering::TopLeft => "top-left",
            Numbering::BottomLeft => "bottom-left",
            Numbering::TopRight => "top-right",
            Numbering::BottomRight => "bottom-right",
        }
    }

    pub fn parse(text: &str) -> Option<Numbering> {
        Numbering::ALL.into_iter().find(|n| n.name() == text)
    }
}

/// How a printed board is laid out: its numbering and how its tags are turned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub numbering: Numbering,
    /// Quarter turns clockwise of each printed tag against the AprilTag library's own
    /// image of it (0: as `calib board` and the AprilTag library print; 2: OpenCV's aruco).
    pub quarter_turns_cw: u8,
}

impl Layout {
    /// `calib board`'s boards.
    pub const OURS: Layout = Layout { numbering: Numbering::TopLeft, quarter_turns_cw: 0 };

    /// Every layout, ours first, then the other tools' (OpenCV's aruco, Kalibr's grid
    /// drawn by it), then the rest.
    pub fn all() -> Vec<Layout> {
        let mut out = vec![
            Layout::OURS,
            Layout { numbering: Numbering::TopLeft, quarter_turns_cw: 2 },
            Layout { numbering: Numbering::BottomLeft, quarter_turns_cw: 2 },
            Layout { numbering: Numbering::BottomLeft, quarter_turns_cw: 0 },
        ];
        for numbering in Numbering::ALL {
            for quarter_turns_cw in 0..4 {
                let l = Layout { numbering, quarter_turns_cw };
                if !out.contains(&l) {
                    out.push(l);
                }
            }
        }
        out
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "numbering from the {}, tags turned {}°",
            self.numbering.name(),
            90 * u32::from(self.quarter_turns_cw)
        )
    }
}

/// Renders the board seen by a camera whose pose is `R_cam_board`, `t_cam_board` (board
/// points to the camera frame). Edge pixels are supersampled 4x4, noise is seeded.
pub fn render_view(
    board: &Board,
    patterns: &[TagPattern],
    cam: &CameraIntrinsics,
    r_cam_board: &Matrix3<f64>,
    t_cam_board: &Vector3<f64>,
    noise_sigma: f64,
    seed: u64,
) -> RgbImage {
    let (bw, bh) = board.extent_m();
    let border = board.tag_size_m / 8.0;
    let print = |x: f64, y: f64| -> Option<(i64, f64)> {
        let on_board = x >= -border && y >= -border && x <= bw - border && y <= bh - border;
        if !on_board {
            return None;
        }
        Some(match board.cell(patterns, x, y) {
            Some((key, black)) => (key, if black { 0.05 } else { 0.92 }),
            None => (-2, 0.92),
        })
    };
    render_plane(cam, r_cam_board, t_cam_board, noise_sigma, seed, &print)
}

/// A print on paper: a grey image `pixels_per_m` to the metre whose pixel
/// (`origin_px`) is the board frame's origin, for rendering boards other tools drew.
pub struct Print<'a> {
    pub gray: &'a [u8],
    pub width: usize,
    pub height: usize,
    pub pixels_per_m: f64,
    pub origin_px: (f64, f64),
}

impl Print<'_> {
    /// The print's (texel key, grey level 0..1) at board point (x, y); `None` off the paper.
    pub fn shade(&self, x: f64, y: f64) -> Option<(i64, f64)> {
        let u = (self.origin_px.0 + x * self.pixels_per_m).floor();
        let v = (self.origin_px.1 + y * self.pixels_per_m).floor();
        if u < 0.0 || v < 0.0 || u >= self.width as f64 || v >= self.height as f64 {
            return None;
        }
        let k = v as usize * self.width + u as usize;
        // The same inks as `render_view`'s: black 0.05, white 0.92.
        Some((k as i64, 0.05 + 0.87 * f64::from(self.gray[k]) / 255.0))
    }
}

/// Renders a plane (the board frame's z = 0) seen by a camera whose pose is
/// `R_cam_board`, `t_cam_board`; `print(x, y)` is what is printed at board point (x, y):
/// a key that changes across every edge and a grey level in 0..1, `None` off the print
/// (a grey background). Pixels whose corners see different keys are supersampled 4x4,
/// then noise (seeded) is added.
pub fn render_plane(
    cam: &CameraIntrinsics,
    r_cam_board: &Matrix3<f64>,
    t_cam_board: &Vector3<f64>,
    noise_sigma: f64,
    seed: u64,
    print: &dyn Fn(f64, f64) -> Option<(i64, f64)>,
) -> RgbImage {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let r_board_cam = r_cam_board.transpose();
    let origin = -(r_board_cam * t_cam_board);
    // Board-frame point hit by the ray through undistorted normalized (x, y).
    let hit = |x: f64, y: f64| -> Option<(f64, f64)> {
        let d = r_board_cam * Vector3::new(x, y, 1.0);
        if d.z.abs() < 1e-12 {
            return None;
        }
        let t = -origin.z / d.z;
        (t > 0.0).then(|| (origin.x + t * d.x, origin.y + t * d.y))
    };
    let shade = |p: Option<(f64, f64)>| -> (Option<i64>, f64) {
        match p.and_then(|(x, y)| print(x, y)) {
            None => (None, 0.35),
            Some((key, value)) => (Some(key), value),
        }
    };
    let mut rng = SplitMix64::new(seed);
    let mut img = RgbImage::new(w, h);
    let n = 4;
    for v in 0..h {
        for u in 0..w {
            let corner = |du: f64, dv: f64| cam.pixel_to_normalized(u as f64 + du, v as f64 + dv);
            let cs = [corner(-0.5, -0.5), corner(0.5, -0.5), corner(-0.5, 0.5), corner(0.5, 0.5)];
            let keys: Vec<(Option<i64>, f64)> = cs.iter().map(|c| shade(hit(c.0, c.1))).collect();
            let uniform = keys.iter().all(|k| k.0 == keys[0].0 && k.1 == keys[0].1);
            let value = if uniform {
                keys[0].1
            } else {
                let mut acc = 0.0;
                for j in 0..n {
                    let b = (j as f64 + 0.5) / n as f64;
                    for i in 0..n {
                        let a = (i as f64 + 0.5) / n as f64;
                        let x =
                            (1.0 - b) * ((1.0 - a) * cs[0].0 + a * cs[1].0) + b * ((1.0 - a) * cs[2].0 + a * cs[3].0);
                        let y =
                            (1.0 - b) * ((1.0 - a) * cs[0].1 + a * cs[1].1) + b * ((1.0 - a) * cs[2].1 + a * cs[3].1);
                        acc += shade(hit(x, y)).1;
                    }
                }
                acc / (n * n) as f64
            };
            let noise = if noise_sigma > 0.0 { noise_sigma * rng.normal() } else { 0.0 };
            let g = (value * 255.0 + noise + 0.5).clamp(0.0, 255.0) as u8;
            let i = (v * w + u) * 3;
            img.data[i..i + 3].copy_from_slice(&[g, g, g]);
        }
    }
    img
}
