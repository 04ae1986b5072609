//! Obstacle avoidance from a relative inverse-depth map (MiDaS output: larger is nearer).
//!
//! The pipeline, as in the paper: threshold the map into an obstacle mask, measure the
//! mask (white fraction, centroid, how the white pixels split over the left, centre and
//! right thirds), classify CLEAR / LEFT / RIGHT / CENTER, keep a decision only once it has
//! persisted for a few depth frames, and run the matching manoeuvre under a LOCK until it
//! has finished, ignoring every decision that arrives meanwhile.
//!
//! # Conventions
//! - Maps are row-major, `map[v * width + u]`, pixel (u, v) as in [`crate::camera`].
//! - "Obstacle on the LEFT" means the mask's mass is on the left of the image; the
//!   manoeuvre then turns right (positive yaw rate) and flies forward.
//!
//! This file holds the perception half (mask, classification, persistence); [`policy`]
//! holds the decision half (the manoeuvres and the LOCK/UNLOCK rule around them).

/// How the map is turned into a mask.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Threshold {
    /// Compare the raw network output (the paper uses tau = 900 on MiDaS small's output).
    Raw(f32),
    /// Min-max normalize the map (over the region of interest) to [0, 1], then compare.
    Normalized(f32),
}

/// Mask parameters (`[avoidance.mask]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaskParams {
    pub threshold: Threshold,
    /// First analysed row as a fraction of the height, [0, 1).
    #[serde(default)]
    pub roi_top: f64,
    /// End of the analysed rows as a fraction of the height, (roi_top, 1]. Leaving out the
    /// bottom of the image keeps the floor just ahead from counting as an obstacle.
    #[serde(default = "default_roi_bottom")]
    pub roi_bottom: f64,
    /// Mask only what is nearer than the gate being flown to: pixels whose inverse depth is
    /// not above the target tag's by this fraction are not obstacles, [0, 2]. The gate's
    /// own frame stands in the tag's plane and is what the vehicle flies to, not around;
    /// a cylinder beyond the gate is not in the way. Negative: off.
    #[serde(default = "default_gate_margin")]
    pub gate_margin: f64,
    /// Calibrate each map on the floor before the mask (see [`FloorView`]): a network's
    /// output has a scale and shift of its own in every frame; fitted on the floor, whose
    /// depth the height and attitude give, the map reads `CALIBRATED_SCALE / z`, the units
    /// of the simulator's source, so `threshold` and `gate_margin` mean what they mean
    /// there (raw 900 marks 1.5 m). A frame whose floor cannot be fitted gives no decision.
    #[serde(default)]
    pub floor_calibration: bool,
    /// With `floor_calibration`: each map is calibrated with the median-scale fit of the
    /// frames of the last this many seconds, its own included, and a frame whose floor
    /// cannot be fitted borrows them ([`FloorCalibrator`]), s. 0: each frame on its own fit.
    #[serde(default = "default_floor_fit_window_s")]
    pub floor_fit_window_s: f64,
    /// The moving-obstacle watch's own threshold, in the units of `threshold`'s raw value:
    /// lower, so farther (450: 3 m in the simulator's units, against 900 for 1.5 m), so a
    /// person walking toward the line is seen while there is room to stop (see
    /// [`MotionWatch`]).
    #[serde(default = "default_watch_threshold")]
    pub watch_threshold: f32,
}

fn default_watch_threshold() -> f32 {
    450.0
}

fn default_floor_fit_window_s() -> f64 {
    0.6
}

fn default_roi_bottom() -> f64 {
    0.8
}

fn default_gate_margin() -> f64 {
    0.15
}

impl Default for MaskParams {
    fn default() -> Self {
        MaskParams {
            threshold: Threshold::Raw(900.0),
            roi_top: 0.0,
            roi_bottom: default_roi_bottom(),
            gate_margin: default_gate_margin(),
            floor_calibration: false,
            floor_fit_window_s: default_floor_fit_window_s(),
            watch_threshold: default_watch_threshold(),
        }
    }
}

/// Part of an image, as fractions of its width and height, `[u0, u1) x [v0, v1)`: where
/// the tracked tag is, for the gate's plane in the depth map.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Region {
    pub u0: f64,
    pub v0: f64,
    pub u1: f64,
    pub v1: f64,
    /// How the gate plane's inverse depth changes across the image, relative to its value
    /// at the region's middle, per unit of `u` (the image's width): a gate seen obliquely
    /// is nearer on one side. The tag's vertical edges give it (their lengths are
    /// proportional to their inverse depths, and a plane's inverse depth is affine in the
    /// image); 0 for a gate seen square on.
    #[serde(default)]
    pub inverse_depth_slope: f64,
    /// The columns the gate's own frame fills (its posts and what is between them),
    /// fractions of the width, `[u0, u1)`, placed from the tag's width in the image and the
    /// gate's known opening ([`Region::with_gate`]); `None`: not known. The obstacle
    /// memory takes nothing from them while the tag is tracked ([`scan_toward`]): a
    /// network reads a gate's thin dark posts nearer than the panel the tag is on, by far
    /// more than the gate plane's margin, and the remembered posts then held the servo back
    /// from the gate it flies to.
    #[serde(default)]
    pub gate_columns: Option<(f64, f64)>,
}

impl Region {
    /// The region of the tag whose corners are `corners` (pixels, in order around the
    /// quad) in a `width` x `height` image, with the slope of its plane's inverse depth
    /// from its two most vertical edges (0 when it has not two).
    pub fn of_tag(corners: &[[f64; 2]; 4], width: usize, height: usize) -> Region {
        let (w, h) = (width.max(1) as f64, height.max(1) as f64);
        let us = corners.map(|c| c[0] / w);
        let vs = corners.map(|c| c[1] / h);
        let min = |a: [f64; 4]| a.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |a: [f64; 4]| a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        // The edges more vertical than horizontal in the image: (mean u, length in px).
        let verticals: Vec<(f64, f64)> = (0..4)
            .filter_map(|k| {
                let (a, b) = (corners[k], corners[(k + 1) % 4]);
                let (du, dv) = (b[0] - a[0], b[1] - a[1]);
                (dv.abs() > du.abs()).then(|| ((a[0] + b[0]) / (2.0 * w), du.hypot(dv)))
            })
            .collect();
        let slope = match verticals[..] {
            [(ua, la), (ub, lb)] if (ub - ua).abs() > 1e-9 && la + lb > 0.0 => {
                let s = (lb - la) / ((la + lb) / 2.0 * (ub - ua));
                if s.is_finite() { s } else { 0.0 }
            }
            _ => 0.0,
        };
        Region { u0: min(us), v0: min(vs), u1: max(us), v1: max(vs), inverse_depth_slope: slope, gate_columns: None }
    }

    /// The region with the columns of its gate's frame: the tag is `tag_size_m` wide and
    /// centred below an opening `opening_width_m` wide between the posts' inner edges. The
    /// tag's width in the image gives the scale at the gate's plane, foreshortening
    /// included; the posts' own width and the perspective of an oblique gate are covered
    /// by [`GATE_COLUMNS_MARGIN_M`] on each side.
    pub fn with_gate(self, tag_size_m: f64, opening_width_m: f64) -> Region {
        let per_m = (self.u1 - self.u0) / tag_size_m;
        let half = per_m * (opening_width_m / 2.0 + GATE_COLUMNS_MARGIN_M);
        let centre = (self.u0 + self.u1) / 2.0;
        let gate_columns = (per_m.is_finite() && half > 0.0).then_some((centre - half, centre + half));
        Region { gate_columns, ..self }
    }

    /// The gate plane's inverse depth at column `u` (fraction of the width) relative to
    /// its value at the region's middle, kept within [0, `MAX_PLANE_RATIO`] (the plane is
    /// extrapolated to the gate's posts, a few tag widths away).
    fn plane_ratio(&self, u: f64) -> f64 {
        (1.0 + self.inverse_depth_slope * (u - (self.u0 + self.u1) / 2.0)).clamp(0.0, MAX_PLANE_RATIO)
    }
}

/// Beyond the opening's half width, on each side, the columns of [`Region::with_gate`]
/// take this much more, m: a post (0.06 m in the simulator) and a margin for the far
/// post's perspective and the tag's corner noise.
pub const GATE_COLUMNS_MARGIN_M: f64 = 0.15;

/// The most the gate plane's inverse depth is taken to exceed the tag's: a gate seen at
/// 60° from 1.6 m has its near post about 1.4 times nearer.
const MAX_PLANE_RATIO: f64 = 2.0;

/// The inverse depth of the target gate's plane: the median of the map over the middle of
/// `tag` (the tag's box shrunk by a quarter on each side, so its edges' background stays
/// out); `None` when the box holds no map pixel or a value is not a number.
pub fn gate_inverse_depth(map: &[f32], width: usize, height: usize, tag: Region) -> Option<f32> {
    let (du, dv) = ((tag.u1 - tag.u0) / 4.0, (tag.v1 - tag.v0) / 4.0);
    let px = |f: f64, n: usize| ((f * n as f64).floor().max(0.0) as usize).min(n);
    let (u0, u1) = (px(tag.u0 + du, width), px(tag.u1 - du, width).max(px(tag.u0 + du, width) + 1).min(width));
    let (v0, v1) = (px(tag.v0 + dv, height), px(tag.v1 - dv, height).max(px(tag.v0 + dv, height) + 1).min(height));
    if u0 >= u1 || v0 >= v1 || map.len() < width * height {
        return None;
    }
    let mut values: Vec<f32> = (v0..v1).flat_map(|v| map[v * width + u0..v * width + u1].iter().copied()).collect();
    if values.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mid = values.len() / 2;
    let (_, median, _) = values.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*median)
}

/// What the mask looks like.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct MaskAnalysis {
    /// Set pixels over analysed pixels, [0, 1].
    pub white_fraction: f64,
    /// Centroid of the set pixels in pixels of the map; `None` when nothing is set.
    pub centroid_px: Option<(f64, f64)>,
    /// Share of the set pixels in the left, centre and right thirds (sums to 1 or is 0).
    pub thirds: [f64; 3],
    pub width: usize,
    pub height: usize,
}

fn roi_rows(height: usize, p: &MaskParams) -> (usize, usize) {
    let top = ((p.roi_top * height as f64).floor() as usize).min(height);
    let bottom = ((p.roi_bottom * height as f64).ceil() as usize).clamp(top, height);
    (top, bottom)
}

/// The comparison value for the threshold: raw, or mapped back from the normalized level.
fn raw_cut(map: &[f32], width: usize, rows: (usize, usize), t: Threshold) -> f32 {
    match t {
        Threshold::Raw(tau) => tau,
        Threshold::Normalized(level) => {
            let roi = &map[rows.0 * width..rows.1 * width];
            let (lo, hi) = roi.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
                // A flat map has no near region.
                return f32::INFINITY;
            }
            lo + level * (hi - lo)
        }
    }
}

/// The obstacle mask over the whole map (rows outside the region of interest are unset).
pub fn obstacle_mask(map: &[f32], width: usize, height: usize, p: &MaskParams) -> Vec<bool> {
    mask_toward(map, width, height, p, None)
}

/// The value a pixel of the region of interest must exceed to be masked, per column: the
/// threshold, raised to the gate's plane (by `p.gate_margin`) while flying to the gate in
/// `tag`. The plane is tilted as the tag is, so a gate seen obliquely is not an obstacle
/// on its near side.
fn cuts_toward(map: &[f32], width: usize, height: usize, p: &MaskParams, tag: Option<Region>) -> Vec<f32> {
    let cut = raw_cut(map, width, roi_rows(height, p), p.threshold);
    match tag.filter(|_| p.gate_margin >= 0.0).and_then(|t| gate_inverse_depth(map, width, height, t).map(|g| (t, g))) {
        Some((t, gate)) => (0..width)
            .map(|u| {
                let plane = gate * t.plane_ratio((u as f64 + 0.5) / width as f64) as f32;
                cut.max(plane + p.gate_margin as f32 * plane.abs())
            })
            .collect(),
        None => vec![cut; width],
    }
}

/// The mask [`analyze_toward`] measures (rows outside the region of interest unset), for
/// pictures of it: the recording, `air depth --mask-out`.
pub fn mask_toward(map: &[f32], width: usize, height: usize, p: &MaskParams, tag: Option<Region>) -> Vec<bool> {
    if width == 0 || height == 0 || map.len() < width * height {
        return vec![false; map.len()];
    }
    let rows = roi_rows(height, p);
    let cuts = cuts_toward(map, width, height, p, tag);
    map.iter().enumerate().map(|(i, &v)| (rows.0..rows.1).contains(&(i / width)) && v > cuts[i % width]).collect()
}

/// Thresholds and measures the map in one pass, without building the mask.
pub fn analyze(map: &[f32], width: usize, height: usize, p: &MaskParams) -> MaskAnalysis {
    analyze_toward(map, width, height, p, None)
}

/// [`analyze`] while flying to the gate whose tag fills `tag` in the image: only what is
/// nearer than the gate's plane, by `p.gate_margin`, is masked.
pub fn analyze_toward(map: &[f32], width: usize, height: usize, p: &MaskParams, tag: Option<Region>) -> MaskAnalysis {
    let mut out = MaskAnalysis { width, height, ..MaskAnalysis::default() };
    if width == 0 || height == 0 || map.len() < width * height {
        return out;
    }
    let rows = roi_rows(height, p);
    let cuts = cuts_toward(map, width, height, p, tag);
    let (third1, third2) = (width / 3, 2 * width / 3);
    let (mut n, mut su, mut sv) = (0u64, 0u64, 0u64);
    let mut thirds = [0u64; 3];
    for v in rows.0..rows.1 {
        let row = &map[v * width..(v + 1) * width];
        let mut row_n = [0u64; 3];
        let mut row_su = 0u64;
        for (u, (&d, &cut)) in row.iter().zip(&cuts).enumerate() {
            if d > cut {
                row_su += u as u64;
                row_n[usize::from(u >= third1) + usize::from(u >= third2)] += 1;
            }
        }
        let rn = row_n[0] + row_n[1] + row_n[2];
        n += rn;
        su += row_su;
        sv += rn * v as u64;
        for k in 0..3 {
            thirds[k] += row_n[k];
        }
    }
    let analysed = ((rows.1 - rows.0) * width) as f64;
    if n > 0 {
        let nf = n as f64;
        out.white_fraction = nf / analysed;
        out.centroid_px = Some((su as f64 / nf, sv as f64 / nf));
        out.thirds = thirds.map(|t| t as f64 / nf);
    }
    out
}

/// What the moving-obstacle watch reads from one map (see [`MotionWatch`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Watch {
    /// The bodies wholly in view in the watch mask (threshold `watch_threshold`, no gate
    /// cut: a gate's frame stands still and the watch only acts on what moves), widest
    /// first, at most [`WATCH_BODIES`].
    pub bodies: [Option<Body>; WATCH_BODIES],
    /// The inverse depth straight ahead: the 95th percentile over the central window
    /// ([`AHEAD_WINDOW`]), so a body filling a twentieth of it counts (at the 85th, a
    /// person in a gate's opening flickered in and out of it).
    pub ahead_inverse_depth: Option<f64>,
}

/// One body of the watch mask: a run of image columns with something near in them.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Body {
    /// Centre and width of the run, fractions of the image width.
    pub u: f64,
    pub width: f64,
    /// Mean inverse depth of its set pixels.
    pub inverse_depth: f64,
}

/// The watch mask's rows end here (fraction of the height), above the floor within 3 m.
pub const WATCH_ROI_BOTTOM: f64 = 0.6;

/// The most bodies a watch keeps.
pub const WATCH_BODIES: usize = 4;

/// The window straight ahead, fractions of the width and height, `[u0, u1, v0, v1]`: the
/// middle of a gate's opening seen from the climb's end at the goal distance (the posts
/// and bars fall outside it), and where a body coming at the vehicle is.
pub const AHEAD_WINDOW: [f64; 4] = [0.25, 0.75, 0.25, 0.85];

/// The watch of one map: the bodies of its farther mask and the inverse depth ahead.
pub fn watch_of(map: &[f32], width: usize, height: usize, p: &MaskParams) -> Watch {
    if width == 0 || height == 0 || map.len() < width * height {
        return Watch::default();
    }
    // Above the floor: at 3 m the floor just ahead would fill the lower rows from edge to
    // edge (the vehicle lower, or pitched forward), and hide every body in one run.
    let far = MaskParams {
        threshold: Threshold::Raw(p.watch_threshold),
        gate_margin: -1.0,
        roi_bottom: p.roi_bottom.min(WATCH_ROI_BOTTOM).max(p.roi_top + 0.01),
        ..*p
    };
    let mask = mask_toward(map, width, height, &far, None);
    let bodies = bodies_in_view(map, &mask, width, height, &far);
    let px = |f: f64, n: usize| ((f * n as f64).round() as usize).min(n);
    let [u0, u1, v0, v1] = AHEAD_WINDOW;
    let (u0, u1, v0, v1) = (px(u0, width), px(u1, width), px(v0, height), px(v1, height));
    let mut ahead: Vec<f32> = (v0..v1).flat_map(|v| map[v * width + u0..v * width + u1].iter().copied()).collect();
    let ahead_inverse_depth = if ahead.is_empty() || ahead.iter().any(|v| !v.is_finite()) {
        None
    } else {
        let k = ((ahead.len() as f64 * 0.95) as usize).min(ahead.len() - 1);
        let (_, v, _) = ahead.select_nth_unstable_by(k, f32::total_cmp);
        Some(f64::from(*v))
    };
    Watch { bodies, ahead_inverse_depth }
}

/// The mask's bodies wholly in view: runs of columns with at least two set pixels, less
/// those that touch the image's left or right edge (a wall seen obliquely, which grows
/// inward as the vehicle flies on, or a body half out of view, whose centre slides as it
/// comes in); the widest [`WATCH_BODIES`].
fn bodies_in_view(
    map: &[f32],
    mask: &[bool],
    width: usize,
    height: usize,
    p: &MaskParams,
) -> [Option<Body>; WATCH_BODIES] {
    let (top, bottom) = roi_rows(height, p);
    let column = |u: usize| -> (u32, f64) {
        (top..bottom)
            .filter(|&v| mask[v * width + u])
            .fold((0, 0.0), |(n, s), v| (n + 1, s + f64::from(map[v * width + u])))
    };
    let columns: Vec<(u32, f64)> = (0..width).map(column).collect();
    let mut found: Vec<Body> = Vec::new();
    let mut u = 0;
    while u < width {
        if columns[u].0 < 2 {
            u += 1;
            continue;
        }
        let start = u;
        while u < width && columns[u].0 >= 2 {
            u += 1;
        }
        if start > 0 && u < width {
            let (n, sum) = columns[start..u].iter().fold((0u32, 0.0), |(n, s), c| (n + c.0, s + c.1));
            let w = width as f64;
            found.push(Body {
                u: (start + u) as f64 / (2.0 * w),
                width: (u - start) as f64 / w,
                inverse_depth: sum / f64::from(n.max(1)),
            });
        }
    }
    found.sort_by(|a, b| b.width.total_cmp(&a.width));
    let mut out = [None; WATCH_BODIES];
    for (slot, b) in out.iter_mut().zip(found) {
        *slot = Some(b);
    }
    out
}

/// Where the obstacle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ObstacleSide {
    Clear,
    Left,
    Right,
    Center,
}

impl std::fmt::Display for ObstacleSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ObstacleSide::Clear => "CLEAR",
            ObstacleSide::Left => "LEFT",
            ObstacleSide::Right => "RIGHT",
            ObstacleSide::Center => "CENTER",
        })
    }
}

/// Classification parameters (`[avoidance.decision]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionParams {
    /// Below this white fraction the view is CLEAR, [0, 1].
    pub min_white_fraction: f64,
    /// Above this white fraction the obstacle is too close: CENTER whatever its side.
    pub too_close_fraction: f64,
    /// Width of the central band, as a fraction of the image width, where a centroid
    /// means CENTER.
    pub centre_band: f64,
    /// Consecutive depth frames with the same class before it becomes the decision (>= 1).
    pub persistence: u32,
    /// Depth results older than this (frame time to now) are ignored, seconds.
    pub max_age_s: f64,
}

impl Default for DecisionParams {
    fn default() -> Self {
        DecisionParams {
            min_white_fraction: 0.04,
            too_close_fraction: 0.5,
            centre_band: 0.2,
            persistence: 2,
            max_age_s: 0.5,
        }
    }
}

/// One frame's classification.
pub fn classify(a: &MaskAnalysis, p: &DecisionParams) -> ObstacleSide {
    let Some((cu, _)) = a.centroid_px else {
        return ObstacleSide::Clear;
    };
    if a.white_fraction < p.min_white_fraction {
        return ObstacleSide::Clear;
    }
    if a.white_fraction > p.too_close_fraction {
        return ObstacleSide::Center;
    }
    let x = cu / a.width.max(1) as f64 - 0.5;
    if x < -p.centre_band / 2.0 {
        ObstacleSide::Left
    } else if x > p.centre_band / 2.0 {
        ObstacleSide::Right
    } else {
        ObstacleSide::Center
    }
}

/// A class becomes the decision only after `required` consecutive frames agree.
#[derive(Debug, Clone, PartialEq)]
pub struct PersistenceFilter {
    required: u32,
    candidate: ObstacleSide,
    count: u32,
    stable: ObstacleSide,
}

impl PersistenceFilter {
    pub fn new(required: u32) -> PersistenceFilter {
        PersistenceFilter {
            required: required.max(1),
            candidate: ObstacleSide::Clear,
            count: 0,
            stable: ObstacleSide::Clear,
        }
    }

    /// Feeds one frame's class; returns the filtered decision.
    pub fn update(&mut self, side: ObstacleSide) -> ObstacleSide {
        if side == self.candidate {
            self.count = self.count.saturating_add(1);
        } else {
            self.candidate = side;
            self.count = 1;
        }
        if self.count >= self.required {
            self.stable = side;
        }
        self.stable
    }

    pub fn reset(&mut self) {
        *self = PersistenceFilter::new(self.required);
    }
}

/// The result of the depth worker for one frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObstacleReport {
    /// Capture time of the frame the map came from, seconds.
    pub frame_time_s: f64,
    pub side: ObstacleSide,
    pub analysis: MaskAnalysis,
    /// What the moving-obstacle watch reads from the same map.
    #[serde(default)]
    pub watch: Watch,
    /// The nearest thing per column band, for the obstacle memory ([`ObstacleMemory`]).
    #[serde(default)]
    pub scan: Scan,
    /// A gate's opening, if the map shows one straight ahead ([`opening_of`]).
    #[serde(default)]
    pub opening: Option<OpeningView>,
}

mod floor;
pub use floor::*;
mod memory;
pub use memory::*;
mod opening;
pub use opening::*;
mod motion;
pub use motion::*;
mod policy;
pub use policy::*;

#[cfg(test)]
mod tests;
