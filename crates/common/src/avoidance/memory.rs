//! A short memory of what the depth maps showed, kept in PX4's local frame, so that an
//! obstacle that has left the camera's view (beside the vehicle after a turn, or passed at
//! the edge) still counts when a manoeuvre or a servo moves toward it.
//!
//! Each depth map gives a [`Scan`]: per column band, how near the nearest thing above the
//! floor is (the mask's gate cut applied, so a gate's own frame is not remembered while its
//! tag is tracked). [`ObstacleMemory`] turns each band nearer than `reach_m` into a point
//! with the estimated pose at the frame's capture time, forgets the points the new map
//! looks at again, and answers one question: is something in the corridor the vehicle is
//! about to fly? The points are as good as PX4's estimate is over `keep_s` (an
//! optical-flow estimate drifts a few centimetres a second), which is why they expire.

use super::{MaskParams, Region, Threshold, cuts_toward, roi_rows};

/// Column bands of a [`Scan`].
pub const SCAN_BANDS: usize = 16;

/// Set pixels (share of a band's analysed pixels) that make a band count as occupied.
const BAND_MIN_SET: f64 = 0.03;

/// The nearest thing per column band of one depth map.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Scan {
    /// Per band, left to right: the median inverse depth of its pixels above the memory's
    /// cut, or `None` where nothing is that near.
    pub bands: [Option<f32>; SCAN_BANDS],
}

/// The scan of one map: pixels of the mask's rows above `cut` (in the map's units), raised
/// to the gate's plane while flying to the gate in `tag`, as the mask is, and none from
/// the columns of the gate's own frame when `tag` places them.
pub fn scan_toward(map: &[f32], width: usize, height: usize, p: &MaskParams, cut: f32, tag: Option<Region>) -> Scan {
    let mut scan = Scan::default();
    if width < SCAN_BANDS || height == 0 || map.len() < width * height || !cut.is_finite() {
        return scan;
    }
    let near = MaskParams { threshold: Threshold::Raw(cut), ..*p };
    let rows = roi_rows(height, &near);
    let mut cuts = cuts_toward(map, width, height, &near, tag);
    // Nothing from the tracked gate's own frame (see `Region::gate_columns`).
    if let Some((g0, g1)) = tag.and_then(|t| t.gate_columns) {
        for (u, c) in cuts.iter_mut().enumerate() {
            let f = (u as f64 + 0.5) / width as f64;
            if f >= g0 && f < g1 {
                *c = f32::INFINITY;
            }
        }
    }
    for (k, band) in scan.bands.iter_mut().enumerate() {
        let (u0, u1) = (k * width / SCAN_BANDS, (k + 1) * width / SCAN_BANDS);
        let mut set: Vec<f32> = (rows.0..rows.1)
            .flat_map(|v| (u0..u1).map(move |u| (v, u)))
            .filter_map(|(v, u)| Some(map[v * width + u]).filter(|&d| d > cuts[u]))
            .collect();
        let analysed = ((rows.1 - rows.0) * (u1 - u0)) as f64;
        if set.is_empty() || (set.len() as f64) < BAND_MIN_SET * analysed {
            continue;
        }
        let mid = set.len() / 2;
        set.select_nth_unstable_by(mid, f32::total_cmp);
        *band = Some(set[mid]);
    }
    scan
}

/// Memory settings (`[avoidance.memory]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MemoryParams {
    /// Remember what the maps show (false: each decision sees only the last map).
    pub enabled: bool,
    /// Only what is nearer than this is remembered, m.
    pub reach_m: f64,
    /// A point not seen again for this long is forgotten, s.
    pub keep_s: f64,
    /// Half the width of the corridor a motion needs: the vehicle's radius (0.2 m in the
    /// simulator) and a margin for the estimate's drift, m.
    pub half_width_m: f64,
    /// Something remembered this near ahead in the corridor stops a forward leg, m.
    pub stop_m: f64,
    /// The camera's horizontal field of view, rad (places a band's bearing). Not a
    /// setting: the camera's, from its intrinsics, set when the mission is built.
    #[serde(skip)]
    pub hfov_rad: f64,
    /// Depth = this / inverse depth (the map's units, as the mask's threshold).
    pub inverse_depth_scale: f64,
    /// The near guard (PX4's collision prevention, on the memory): a remembered point
    /// nearer than this to the vehicle's centre takes from every setpoint its motion toward
    /// the point, m (0: off). See [`ObstacleMemory::guard`].
    pub guard_m: f64,
    /// How fast the guard moves the vehicle away from the nearest such point when it is
    /// at the centre (in proportion to how far inside `guard_m` it is), m/s: it brakes the
    /// drift of a blind turn or hold on the estimate, which a zero setpoint does not.
    pub guard_push_m_s: f64,
    /// Outside `guard_m`, the speed toward a point is at most its distance beyond
    /// `guard_m` over this, s (the time the vehicle takes to stop, its latency included;
    /// 0: no limit outside `guard_m`).
    pub guard_brake_s: f64,
    /// A point counts (for the corridor, the guard and the blind side) only once a second
    /// map, within [`CONFIRM_WINDOW_S`], places one within this of it, m; 0: every point
    /// counts from its first map. A network's map has near blobs of its own that move from
    /// frame to frame; an obstacle stays where it stands. A point a map looks at again and
    /// does not show stops counting, and a map within the window that shows it again
    /// restores it, so a real obstacle missed in one map is not lost for two.
    pub confirm_m: f64,
}

impl Default for MemoryParams {
    fn default() -> Self {
        MemoryParams {
            enabled: true,
            reach_m: 2.0,
            keep_s: 15.0,
            half_width_m: 0.3,
            stop_m: 0.6,
            hfov_rad: crate::camera::CameraIntrinsics::d435i_640x480().hfov_rad(),
            inverse_depth_scale: 1350.0,
            guard_m: 0.45,
            guard_push_m_s: 0.25,
            guard_brake_s: 1.0,
            confirm_m: 0.3,
        }
    }
}

impl MemoryParams {
    /// The defaults with every point counting from its first map (`confirm_m` 0): for tests
    /// of what the memory does with a point, one map each.
    #[cfg(test)]
    pub(crate) fn first_map_counts() -> MemoryParams {
        MemoryParams { confirm_m: 0.0, ..MemoryParams::default() }
    }

    /// The bearing of the image column at fraction `f` of the width from the left, rad
    /// (positive: right), for a centred pinhole camera.
    pub fn bearing_of(&self, f: f64) -> f64 {
        ((2.0 * f - 1.0) * (self.hfov_rad / 2.0).tan()).atan()
    }

    /// The scan's cut in the map's units: the inverse depth at `reach_m`.
    pub fn cut(&self) -> f32 {
        (self.inverse_depth_scale / self.reach_m) as f32
    }
}

/// The estimated pose in PX4's local frame (LOCAL_POSITION_NED and ATTITUDE's yaw).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct LocalPose {
    pub north_m: f64,
    pub east_m: f64,
    pub yaw_rad: f64,
}

impl LocalPose {
    /// A local point in the body frame: (forward, right), m.
    pub fn to_body(&self, north_m: f64, east_m: f64) -> (f64, f64) {
        let (dn, de) = (north_m - self.north_m, east_m - self.east_m);
        let (s, c) = self.yaw_rad.sin_cos();
        (c * dn + s * de, -s * dn + c * de)
    }

    /// A body point (forward, right) in the local frame: (north, east), m.
    pub fn to_local(&self, forward_m: f64, right_m: f64) -> (f64, f64) {
        let (s, c) = self.yaw_rad.sin_cos();
        (self.north_m + c * forward_m - s * right_m, self.east_m + s * forward_m + c * right_m)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    north_m: f64,
    east_m: f64,
    seen_s: f64,
    /// Seen in two maps (see [`MemoryParams::confirm_m`]); only these count.
    confirmed: bool,
}

/// How long a pose is kept to look a frame's capture time up in, s.
const POSE_HISTORY_S: f64 = 1.0;
/// Points within this of the view's edge are not forgotten by a map that does not show
/// them (the band at the edge is half out of view), rad.
const EDGE_MARGIN_RAD: f64 = 0.1;
/// How long a point seen in one map only (or looked at again and not seen) waits for a
/// map that confirms it, s: a few depth maps at 4-10 Hz.
pub const CONFIRM_WINDOW_S: f64 = 1.0;
/// The most points kept (a wall seen from everywhere would otherwise grow without end).
const MAX_POINTS: usize = 256;

/// The remembered points and the recent poses (see the module's documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleMemory {
    params: MemoryParams,
    points: Vec<Point>,
    poses: std::collections::VecDeque<(f64, LocalPose)>,
}

impl ObstacleMemory {
    pub fn new(params: MemoryParams) -> ObstacleMemory {
        ObstacleMemory { params, points: Vec::new(), poses: std::collections::VecDeque::new() }
    }

    pub fn params(&self) -> &MemoryParams {
        &self.params
    }

    /// The pose now (each control step); forgets the points kept too long.
    pub fn track_pose(&mut self, now_s: f64, pose: LocalPose) {
        self.poses.push_back((now_s, pose));
        while self.poses.front().is_some_and(|(t, _)| now_s - t > POSE_HISTORY_S) {
            self.poses.pop_front();
        }
        let keep = self.params.keep_s;
        self.points.retain(|p| now_s - p.seen_s <= if p.confirmed { keep } else { CONFIRM_WINDOW_S });
    }

    /// The newest pose, if any.
    pub fn pose(&self) -> Option<LocalPose> {
        self.poses.back().map(|(_, p)| *p)
    }

    /// The pose at `t_s` (the one nearest in time).
    fn pose_at(&self, t_s: f64) -> Option<LocalPose> {
        self.poses.iter().min_by(|a, b| (a.0 - t_s).abs().total_cmp(&(b.0 - t_s).abs())).map(|(_, p)| *p)
    }

    /// The bearing of band `k`'s centre, rad (positive: right).
    fn band_bearing(&self, k: usize) -> f64 {
        self.params.bearing_of((k as f64 + 0.5) / SCAN_BANDS as f64)
    }

    /// Takes in the scan of a frame captured at `frame_time_s`: what the frame looks at is
    /// replaced by what it shows.
    pub fn remember(&mut self, frame_time_s: f64, scan: &Scan) {
        if !self.params.enabled {
            return;
        }
        let Some(pose) = self.pose_at(frame_time_s) else { return };
        let (half, reach) = (self.params.hfov_rad / 2.0 - EDGE_MARGIN_RAD, self.params.reach_m);
        let seen: Vec<(f64, f64)> = scan
            .bands
            .iter()
            .enumerate()
            .filter_map(|(k, band)| {
                let inverse_depth = band.filter(|d| *d > 0.0)?;
                let depth = self.params.inverse_depth_scale / f64::from(inverse_depth);
                (depth < reach).then(|| pose.to_local(depth, depth * self.band_bearing(k).tan()))
            })
            .collect();
        // Confirmed by an earlier map's point near it (before this map's view is cleared).
        let confirm = self.params.confirm_m;
        let confirmed: Vec<bool> = seen
            .iter()
            .map(|&(n, e)| {
                confirm <= 0.0
                    || self
                        .points
                        .iter()
                        .any(|p| p.seen_s < frame_time_s && (p.north_m - n).hypot(p.east_m - e) < confirm)
            })
            .collect();
        // What this map looks at and does not show stops counting; within the window a
        // later map can still confirm it again.
        for p in &mut self.points {
            let (x, y) = pose.to_body(p.north_m, p.east_m);
            if x > 0.0 && x < reach && y.atan2(x).abs() < half {
                p.confirmed = false;
            }
        }
        self.points.retain(|p| p.confirmed || frame_time_s - p.seen_s <= CONFIRM_WINDOW_S);
        for (&(north_m, east_m), confirmed) in seen.iter().zip(confirmed) {
            self.points.push(Point { north_m, east_m, seen_s: frame_time_s, confirmed });
        }
        if self.points.len() > MAX_POINTS {
            let excess = self.points.len() - MAX_POINTS;
            self.points.drain(..excess);
        }
    }

    /// The remembered points that count (confirmed), in the body frame now: (forward,
    /// right), m.
    pub fn body_points(&self) -> Vec<(f64, f64)> {
        let Some(pose) = self.pose() else { return Vec::new() };
        self.points.iter().filter(|p| p.confirmed).map(|p| pose.to_body(p.north_m, p.east_m)).collect()
    }

    /// The distance along a straight motion `heading_rad` off the nose (positive: right) to
    /// the first remembered point within the corridor's half width, within `length_m`.
    pub fn blocked_within(&self, heading_rad: f64, length_m: f64) -> Option<f64> {
        self.blocking(heading_rad, length_m).map(|(along, _)| along)
    }

    /// [`ObstacleMemory::blocked_within`], with how far the point is across the corridor
    /// (positive: right of the motion), m.
    pub fn blocking(&self, heading_rad: f64, length_m: f64) -> Option<(f64, f64)> {
        let (s, c) = heading_rad.sin_cos();
        let w = self.params.half_width_m;
        self.body_points()
            .into_iter()
            .filter_map(|(x, y)| {
                let (along, across) = (c * x + s * y, -s * x + c * y);
                // Beside or behind the start is not in the way: the motion leaves it.
                (across.abs() < w && along > 0.0 && along < length_m).then_some((along, across))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// Whether something remembered stands beside the vehicle on the right (`right`) or the
    /// left, within `clearance_m` of its side and no farther fore or aft than the corridor's
    /// half width.
    pub fn beside(&self, right: bool, clearance_m: f64) -> bool {
        let w = self.params.half_width_m;
        self.body_points()
            .into_iter()
            .any(|(x, y)| x.abs() < w && (if right { y } else { -y }) > 0.0 && y.abs() < clearance_m)
    }

    /// The near guard: the horizontal setpoint (forward, right), m/s, with its speed toward
    /// each remembered point cut to what stops short of `guard_m` from it in
    /// `guard_brake_s` (none inside `guard_m`), and a push away from the nearest point
    /// inside `guard_m` in proportion to how far inside it is; and, when it changed the
    /// setpoint, the nearest point (distance, bearing: positive right). PX4's collision
    /// prevention (CP_DIST) does this with a distance sensor: a setpoint may slide along an
    /// obstacle, and close on it only as fast as it can still stop.
    pub fn guard(&self, forward_m_s: f64, right_m_s: f64) -> (f64, f64, Option<(f64, f64)>) {
        let (g, brake) = (self.params.guard_m, self.params.guard_brake_s);
        if !self.params.enabled || g <= 0.0 {
            return (forward_m_s, right_m_s, None);
        }
        // Unit vectors toward the points, their distances, and the speed allowed toward each.
        let points: Vec<(f64, f64, f64, f64)> = self
            .body_points()
            .into_iter()
            .filter_map(|(x, y)| {
                let d = x.hypot(y);
                let allowed = if d <= g {
                    0.0
                } else if brake > 0.0 {
                    (d - g) / brake
                } else {
                    f64::INFINITY
                };
                (d > 1e-6 && allowed.is_finite()).then_some((x / d, y / d, d, allowed))
            })
            .collect();
        let Some(&(ux, uy, d, _)) = points.iter().min_by(|a, b| a.2.total_cmp(&b.2)) else {
            return (forward_m_s, right_m_s, None);
        };
        let limit = |f: &mut f64, r: &mut f64| {
            for &(ux, uy, _, allowed) in &points {
                let excess = *f * ux + *r * uy - allowed;
                if excess > 0.0 {
                    *f -= excess * ux;
                    *r -= excess * uy;
                }
            }
        };
        // Twice: taking out the motion toward one point may add motion toward another.
        let (mut f, mut r) = (forward_m_s, right_m_s);
        limit(&mut f, &mut r);
        limit(&mut f, &mut r);
        // Then the push, away from the nearest (and not toward another inside the guard).
        let push = self.params.guard_push_m_s * (1.0 - d / g).max(0.0);
        (f, r) = (f - push * ux, r - push * uy);
        limit(&mut f, &mut r);
        let changed = (f - forward_m_s).hypot(r - right_m_s) > 1e-3;
        (f, r, changed.then_some((d, uy.atan2(ux))))
    }

    /// The points that count (confirmed).
    pub fn len(&self) -> usize {
        self.points.iter().filter(|p| p.confirmed).count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Forgets everything (a new flight).
    pub fn clear(&mut self) {
        self.points.clear();
        self.poses.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 64;
    const H: usize = 48;

    /// A map of the floor far away with a column band `u0..u1` at `depth_m`.
    fn map_with(u0: usize, u1: usize, depth_m: f32) -> Vec<f32> {
        let mut m = vec![100.0f32; W * H];
        for v in 0..H {
            for u in u0..u1 {
                m[v * W + u] = 1350.0 / depth_m;
            }
        }
        m
    }

    fn memory() -> ObstacleMemory {
        ObstacleMemory::new(MemoryParams::first_map_counts())
    }

    #[test]
    fn a_scan_finds_the_band_and_its_depth() {
        let p = MaskParams::default();
        let cut = MemoryParams::default().cut();
        let scan = scan_toward(&map_with(28, 36, 1.0), W, H, &p, cut, None);
        let set: Vec<usize> = (0..SCAN_BANDS).filter(|&k| scan.bands[k].is_some()).collect();
        assert_eq!(set, vec![7, 8], "{scan:?}");
        assert!((scan.bands[7].unwrap() - 1350.0).abs() < 1.0);
        // Farther than the reach: nothing.
        let far = scan_toward(&map_with(28, 36, 2.5), W, H, &p, cut, None);
        assert!(far.bands.iter().all(Option::is_none));
    }

    #[test]
    fn the_tracked_gates_own_frame_is_not_remembered() {
        // A 0.16 m tag 4 columns wide in the middle of a 64-column map: the gate's 1 m
        // opening and the margins beyond its posts span columns 16-48. Its
        // posts, read nearer than the panel (as a network reads them), at columns 17-19
        // and 45-47; a cylinder at columns 4-8.
        let mut map = map_with(17, 19, 0.6);
        for v in 0..H {
            for u in (45..47).chain(4..8) {
                map[v * W + u] = 1350.0 / 0.6;
            }
        }
        let tag = Region::of_tag(&[[30.0, 20.0], [34.0, 20.0], [34.0, 24.0], [30.0, 24.0]], W, H);
        let p = MaskParams::default();
        let cut = MemoryParams::default().cut();
        let bands = |t: Option<Region>| -> Vec<usize> {
            let scan = scan_toward(&map, W, H, &p, cut, t);
            (0..SCAN_BANDS).filter(|&k| scan.bands[k].is_some()).collect()
        };
        assert_eq!(bands(Some(tag)), vec![1, 4, 11], "without the gate's columns: the posts too");
        let gate = tag.with_gate(0.16, 1.0);
        let (g0, g1) = gate.gate_columns.expect("placed");
        assert!((g0 - 0.5 + 0.65 * 0.0625 / 0.16).abs() < 1e-9 && (g1 - 0.5 - 0.65 * 0.0625 / 0.16).abs() < 1e-9);
        assert_eq!(bands(Some(gate)), vec![1], "the cylinder only");
    }

    #[test]
    fn poses_convert_both_ways() {
        let pose = LocalPose { north_m: 1.0, east_m: -2.0, yaw_rad: 0.7 };
        let (n, e) = pose.to_local(1.5, -0.4);
        let (x, y) = pose.to_body(n, e);
        assert!((x - 1.5).abs() < 1e-9 && (y + 0.4).abs() < 1e-9);
        // Facing east, a point ahead is east of the vehicle.
        let east = LocalPose { yaw_rad: std::f64::consts::FRAC_PI_2, ..LocalPose::default() };
        let (n, e) = east.to_local(1.0, 0.0);
        assert!(n.abs() < 1e-9 && (e - 1.0).abs() < 1e-9);
    }

    #[test]
    fn an_obstacle_seen_ahead_is_remembered_beside_after_a_turn() {
        let mut m = memory();
        let p = MaskParams::default();
        let ahead = scan_toward(&map_with(28, 36, 1.0), W, H, &p, m.params().cut(), None);
        m.track_pose(0.0, LocalPose::default());
        m.remember(0.0, &ahead);
        assert_eq!(m.blocked_within(0.0, 2.0).map(|d| (d * 10.0).round()), Some(10.0));
        // Turned 90° left: the obstacle is now on the right, out of view, and an empty map
        // of the new view does not erase it.
        let left = LocalPose { yaw_rad: -std::f64::consts::FRAC_PI_2, ..LocalPose::default() };
        m.track_pose(0.5, left);
        m.remember(0.5, &Scan::default());
        assert!(m.blocked_within(0.0, 2.0).is_none());
        assert!(m.blocked_within(std::f64::consts::FRAC_PI_2, 2.0).is_some(), "{:?}", m.body_points());
        assert!(m.beside(true, 1.2) && !m.beside(false, 1.2));
        // Looking at it again and seeing nothing forgets it; so does time.
        m.track_pose(1.0, LocalPose::default());
        m.remember(1.0, &Scan::default());
        assert!(m.is_empty());
        m.remember(1.0, &ahead);
        m.track_pose(1.0 + MemoryParams::default().keep_s + 0.1, LocalPose::default());
        assert!(m.is_empty());
    }

    #[test]
    fn the_frame_is_placed_with_the_pose_of_its_capture_time() {
        let mut m = memory();
        let ahead = scan_toward(&map_with(28, 36, 1.0), W, H, &MaskParams::default(), m.params().cut(), None);
        m.track_pose(0.0, LocalPose::default());
        m.track_pose(0.2, LocalPose { north_m: 0.5, ..LocalPose::default() });
        m.remember(0.0, &ahead);
        // Seen 1 m ahead of where the vehicle was: 0.5 m ahead of where it is.
        let d = m.blocked_within(0.0, 2.0).expect("remembered");
        assert!((d - 0.5).abs() < 0.05, "{d}");
    }

    #[test]
    fn a_point_counts_once_a_second_map_confirms_it_and_a_blob_that_moves_never_does() {
        let p = MaskParams::default();
        let mut m = ObstacleMemory::new(MemoryParams::default());
        let cut = MemoryParams::default().cut();
        let scan = |u0, u1, d| scan_toward(&map_with(u0, u1, d), W, H, &p, cut, None);
        let (ahead, ahead_near, left) = (scan(28, 36, 1.0), scan(28, 36, 0.9), scan(4, 10, 1.2));
        let origin = LocalPose::default();
        m.track_pose(0.0, origin);
        m.remember(0.0, &ahead);
        assert!(m.is_empty() && m.blocked_within(0.0, 2.0).is_none(), "one map: not yet");
        // The next map shows it again, 0.1 m nearer as the vehicle flew on: it counts.
        m.track_pose(0.25, origin);
        m.remember(0.25, &ahead_near);
        assert_eq!(m.blocked_within(0.0, 2.0).map(|d| (d * 10.0).round()), Some(9.0));
        // A map that looks at it and misses it: it stops counting, and the next map that
        // shows it within the window brings it back at once.
        m.track_pose(0.5, origin);
        m.remember(0.5, &Scan::default());
        assert!(m.blocked_within(0.0, 2.0).is_none());
        m.track_pose(0.75, origin);
        m.remember(0.75, &ahead_near);
        assert!(m.blocked_within(0.0, 2.0).is_some());
        // A blob that is somewhere else in every map is never confirmed.
        let mut n = ObstacleMemory::new(MemoryParams::default());
        let wandering = [ahead, left, scan(50, 58, 1.4), scan(12, 20, 0.6), scan(40, 46, 1.7)];
        for (k, s) in wandering.iter().enumerate() {
            n.track_pose(0.25 * k as f64, origin);
            n.remember(0.25 * k as f64, s);
            assert!(n.is_empty(), "map {k}: {:?}", n.body_points());
        }
        // Unconfirmed points wait a second, no more.
        let mut o = ObstacleMemory::new(MemoryParams::default());
        o.track_pose(0.0, origin);
        o.remember(0.0, &left);
        o.track_pose(CONFIRM_WINDOW_S + 0.1, origin);
        o.remember(CONFIRM_WINDOW_S + 0.1, &left);
        assert!(o.is_empty(), "the first sighting had expired");
    }

    /// A memory holding one point at body (x, y), m.
    fn memory_with_point(x: f64, y: f64) -> ObstacleMemory {
        let mut m = memory();
        m.track_pose(0.0, LocalPose::default());
        m.points.push(Point { north_m: x, east_m: y, seen_s: 0.0, confirmed: true });
        m
    }

    #[test]
    fn the_guard_slides_along_a_near_point_and_pushes_away_from_it() {
        // 0.3 m to the right: a servo's forward motion is kept, its slide right is not, and
        // the vehicle is pushed left.
        let m = memory_with_point(0.0, 0.3);
        let (f, r, near) = m.guard(0.5, 0.2);
        assert!((f - 0.5).abs() < 1e-9, "{f}");
        assert!(r < 0.0, "pushed left: {r}");
        let (d, bearing) = near.expect("inside the guard");
        assert!((d - 0.3).abs() < 1e-9 && (bearing - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // A hold beside it drifts away from it, slowly.
        let (f, r, _) = m.guard(0.0, 0.0);
        assert!(f.abs() < 1e-9 && r < 0.0 && r > -0.25, "{f} {r}");
        // Ahead and to the right at 45°: a forward setpoint keeps only its motion along it.
        let m = memory_with_point(0.25, 0.25);
        let (f, r, _) = m.guard(0.4, 0.0);
        let (ux, uy) = (0.5f64.sqrt(), 0.5f64.sqrt());
        assert!(f * ux + r * uy <= 1e-9, "no motion toward it: {f} {r}");
        assert!(f > 0.0 && r < 0.0, "slides forward-left past it: {f} {r}");
    }

    #[test]
    fn the_guard_slows_an_approach_to_what_can_stop_in_time() {
        // 1.0 m ahead: 0.55 m beyond the guard, so at most 0.55 m/s toward it with 1 s to stop.
        let m = memory_with_point(1.0, 0.0);
        let (f, r, near) = m.guard(0.8, 0.0);
        assert!((f - 0.55).abs() < 1e-9 && r.abs() < 1e-9, "{f} {r}");
        assert!(near.is_some());
        let (f, _, near) = m.guard(0.4, 0.0);
        assert!((f - 0.4).abs() < 1e-9 && near.is_none(), "slow enough: left alone");
    }

    #[test]
    fn the_guard_leaves_a_setpoint_alone_beyond_its_reach_or_when_off() {
        let m = memory_with_point(0.0, 0.6);
        assert_eq!(m.guard(0.5, 0.1), (0.5, 0.1, None));
        let mut off = ObstacleMemory::new(MemoryParams { guard_m: 0.0, ..MemoryParams::default() });
        off.track_pose(0.0, LocalPose::default());
        off.points.push(Point { north_m: 0.0, east_m: 0.2, seen_s: 0.0, confirmed: true });
        assert_eq!(off.guard(0.5, 0.2), (0.5, 0.2, None));
        // Moving away from a near point is not changed but for the push.
        let m = memory_with_point(0.0, 0.3);
        let (f, r, _) = m.guard(0.5, -0.2);
        assert!((f - 0.5).abs() < 1e-9 && r < -0.2, "{f} {r}");
    }

    #[test]
    fn the_guard_between_two_points_does_not_close_on_either() {
        let mut m = memory_with_point(0.0, 0.3);
        m.points.push(Point { north_m: 0.0, east_m: -0.35, seen_s: 0.0, confirmed: true });
        for (f0, r0) in [(0.0, 0.3), (0.0, -0.3), (0.4, 0.0), (0.0, 0.0)] {
            let (f, r, _) = m.guard(f0, r0);
            assert!(r.abs() < 1e-9, "{f0} {r0} -> {f} {r}");
        }
    }

    #[test]
    fn off_remembers_nothing_and_no_pose_places_nothing() {
        let ahead = scan_toward(&map_with(28, 36, 1.0), W, H, &MaskParams::default(), 675.0, None);
        let mut off = ObstacleMemory::new(MemoryParams { enabled: false, ..MemoryParams::default() });
        off.track_pose(0.0, LocalPose::default());
        off.remember(0.0, &ahead);
        assert!(off.is_empty());
        let mut blind = memory();
        blind.remember(0.0, &ahead);
        assert!(blind.is_empty());
    }
}
