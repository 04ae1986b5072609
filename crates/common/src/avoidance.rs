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

use crate::frames::BodyVelocitySetpoint;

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
}

fn default_roi_bottom() -> f64 {
    0.8
}

impl Default for MaskParams {
    fn default() -> Self {
        MaskParams { threshold: Threshold::Raw(900.0), roi_top: 0.0, roi_bottom: default_roi_bottom() }
    }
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
    let rows = roi_rows(height, p);
    let cut = raw_cut(map, width, rows, p.threshold);
    map.iter().enumerate().map(|(i, &v)| (rows.0..rows.1).contains(&(i / width)) && v > cut).collect()
}

/// Thresholds and measures the map in one pass, without building the mask.
pub fn analyze(map: &[f32], width: usize, height: usize, p: &MaskParams) -> MaskAnalysis {
    let mut out = MaskAnalysis { width, height, ..MaskAnalysis::default() };
    if width == 0 || height == 0 || map.len() < width * height {
        return out;
    }
    let rows = roi_rows(height, p);
    let cut = raw_cut(map, width, rows, p.threshold);
    let (third1, third2) = (width / 3, 2 * width / 3);
    let (mut n, mut su, mut sv) = (0u64, 0u64, 0u64);
    let mut thirds = [0u64; 3];
    for v in rows.0..rows.1 {
        let row = &map[v * width..(v + 1) * width];
        let mut row_n = [0u64; 3];
        let mut row_su = 0u64;
        for (u, &d) in row.iter().enumerate() {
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
}

/// Manoeuvre parameters (`[avoidance.manoeuvre]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ManoeuvreParams {
    /// Yaw rate of the turn away from the obstacle, rad/s (> 0).
    pub turn_rate_rad_s: f64,
    /// Duration of the turn, s.
    pub turn_s: f64,
    /// Forward speed after the turn, m/s.
    pub forward_m_s: f64,
    /// Duration of the forward leg, s.
    pub forward_s: f64,
    /// Duration of the hold for CENTER (and of a back-off), s.
    pub hold_s: f64,
    /// Sideways speed of a forward leg away from an obstacle reported beside it, m/s (0:
    /// the leg flies straight whatever it sees).
    pub sidestep_m_s: f64,
    /// A CENTER report stops a forward leg only when its mask is at least this white
    /// fraction: the obstacle is near (a far one in the centre band is what the leg flies
    /// past), [0, 1].
    pub leg_stop_white_fraction: f64,
}

impl Default for ManoeuvreParams {
    fn default() -> Self {
        ManoeuvreParams {
            turn_rate_rad_s: 0.5,
            turn_s: 1.0,
            forward_m_s: 0.4,
            forward_s: 4.0,
            hold_s: 1.5,
            sidestep_m_s: 0.2,
            leg_stop_white_fraction: 0.3,
        }
    }
}

/// The avoidance manoeuvres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Manoeuvre {
    /// Obstacle on the left: turn right, then fly forward.
    TurnRightThenForward,
    /// Obstacle on the right: turn left, then fly forward.
    TurnLeftThenForward,
    /// Obstacle ahead or too close: hold position.
    Hold,
    /// Obstacle ahead of a turn's forward leg: back along the leg (the way just flown,
    /// known to be clear) for the CENTER hold's time, at the leg's speed.
    BackOff,
}

impl Manoeuvre {
    pub fn for_side(side: ObstacleSide) -> Option<Manoeuvre> {
        match side {
            ObstacleSide::Clear => None,
            ObstacleSide::Left => Some(Manoeuvre::TurnRightThenForward),
            ObstacleSide::Right => Some(Manoeuvre::TurnLeftThenForward),
            ObstacleSide::Center => Some(Manoeuvre::Hold),
        }
    }

    pub fn duration_s(&self, p: &ManoeuvreParams) -> f64 {
        match self {
            Manoeuvre::Hold | Manoeuvre::BackOff => p.hold_s,
            _ => p.turn_s + p.forward_s,
        }
    }

    /// The setpoint `elapsed_s` into the manoeuvre.
    pub fn setpoint(&self, elapsed_s: f64, p: &ManoeuvreParams) -> BodyVelocitySetpoint {
        let turn_sign = match self {
            Manoeuvre::TurnRightThenForward => 1.0,
            Manoeuvre::TurnLeftThenForward => -1.0,
            Manoeuvre::Hold => return BodyVelocitySetpoint::HOLD,
            Manoeuvre::BackOff => {
                return BodyVelocitySetpoint { forward_m_s: -p.forward_m_s, ..BodyVelocitySetpoint::HOLD };
            }
        };
        if elapsed_s < p.turn_s {
            BodyVelocitySetpoint { yaw_rate_rad_s: turn_sign * p.turn_rate_rad_s, ..BodyVelocitySetpoint::HOLD }
        } else {
            BodyVelocitySetpoint { forward_m_s: p.forward_m_s, ..BodyVelocitySetpoint::HOLD }
        }
    }
}

/// LOCKED while a manoeuvre runs; UNLOCKED otherwise.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum LockState {
    Unlocked,
    Locked { manoeuvre: Manoeuvre, since_s: f64 },
}

impl LockState {
    pub fn is_locked(&self) -> bool {
        matches!(self, LockState::Locked { .. })
    }
}

/// What the policy wants this control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AvoidanceCommand {
    /// No manoeuvre: the mission flies.
    Free,
    /// A manoeuvre is running: fly this.
    Manoeuvre { manoeuvre: Manoeuvre, setpoint: BodyVelocitySetpoint },
    /// The manoeuvre ended this step: UNLOCKED, the mission resumes.
    Completed { manoeuvre: Manoeuvre },
}

/// The LOCK/UNLOCK rule: a filtered decision starts a manoeuvre, and no decision is taken
/// until it has run to completion. One guard rides on the lock: a turn's forward leg flies
/// where the camera looks, so an obstacle reported in the CENTER there (as many times in a
/// row as a decision needs, with at least `leg_stop_white_fraction` of the mask) is
/// straight ahead of it and near; the leg then stops and the
/// vehicle backs off along it (the way it came) before the mission decides afresh: a hold
/// where it stopped would leave it beside an obstacle the next turn takes out of view.
/// A side report in the leg decides nothing either: the leg only drifts sideways away from
/// it (`sidestep_m_s`) until a report shows that side clear.
#[derive(Debug, Clone, PartialEq)]
pub struct AvoidancePolicy {
    decision: DecisionParams,
    manoeuvre: ManoeuvreParams,
    filter: PersistenceFilter,
    lock: LockState,
    /// Reports that arrived while locked (and were ignored).
    pub ignored_while_locked: u64,
    /// Reports dropped because they were too old.
    pub stale_reports: u64,
    /// CENTER reports in a row during the current forward leg.
    ahead_in_leg: u32,
    /// Forward legs stopped by an obstacle ahead.
    pub legs_stopped: u64,
    /// The turn whose forward leg the current back-off stopped.
    stopped_turn: Option<Manoeuvre>,
    /// The side of the obstacle the current forward leg last saw beside it.
    leg_side: Option<ObstacleSide>,
    /// CENTER holds since the last turn or CLEAR view: a second CENTER in a row turns
    /// away instead of holding again (an obstacle between the vehicle and the tag stays
    /// there however long the vehicle holds).
    centre_holds: u32,
    /// CENTER decisions turned into an escape turn.
    pub centre_escapes: u64,
}

impl AvoidancePolicy {
    pub fn new(decision: DecisionParams, manoeuvre: ManoeuvreParams) -> AvoidancePolicy {
        AvoidancePolicy {
            filter: PersistenceFilter::new(decision.persistence),
            decision,
            manoeuvre,
            lock: LockState::Unlocked,
            ignored_while_locked: 0,
            stale_reports: 0,
            ahead_in_leg: 0,
            legs_stopped: 0,
            stopped_turn: None,
            leg_side: None,
            centre_holds: 0,
            centre_escapes: 0,
        }
    }

    pub fn lock_state(&self) -> LockState {
        self.lock
    }

    /// The turn whose forward leg the last back-off stopped (the way the vehicle faces
    /// after it, with the tag on the other side).
    pub fn stopped_turn(&self) -> Option<Manoeuvre> {
        self.stopped_turn
    }

    /// Feeds one depth result. Returns the manoeuvre it locked, if any (a back-off when
    /// it stopped a forward leg).
    pub fn on_report(&mut self, now_s: f64, report: &ObstacleReport) -> Option<Manoeuvre> {
        let fresh = now_s - report.frame_time_s <= self.decision.max_age_s;
        if let LockState::Locked { manoeuvre, since_s } = self.lock {
            let turning = matches!(manoeuvre, Manoeuvre::TurnLeftThenForward | Manoeuvre::TurnRightThenForward);
            let in_leg = turning && now_s - since_s >= self.manoeuvre.turn_s;
            // Only frames taken in the leg show what is ahead of it.
            let of_leg = report.frame_time_s >= since_s + self.manoeuvre.turn_s;
            if in_leg && of_leg && fresh {
                self.leg_side = matches!(report.side, ObstacleSide::Left | ObstacleSide::Right).then_some(report.side);
            }
            let near = report.analysis.white_fraction >= self.manoeuvre.leg_stop_white_fraction;
            if in_leg && of_leg && fresh && report.side == ObstacleSide::Center && near {
                self.ahead_in_leg += 1;
                if self.ahead_in_leg >= self.decision.persistence.max(1) {
                    self.legs_stopped += 1;
                    self.ahead_in_leg = 0;
                    self.lock = LockState::Locked { manoeuvre: Manoeuvre::BackOff, since_s: now_s };
                    self.stopped_turn = Some(manoeuvre);
                    return Some(Manoeuvre::BackOff);
                }
            } else {
                self.ahead_in_leg = 0;
            }
            self.ignored_while_locked += 1;
            return None;
        }
        if !fresh {
            self.stale_reports += 1;
            return None;
        }
        // A view seen CLEAR ends the run of CENTER holds (the filter's own CLEAR only means
        // it has not decided yet).
        if report.side == ObstacleSide::Clear {
            self.centre_holds = 0;
        }
        let decided = self.filter.update(report.side);
        let mut manoeuvre = Manoeuvre::for_side(decided)?;
        match manoeuvre {
            Manoeuvre::Hold if self.centre_holds >= 1 => {
                // The escape from CENTER: turn away from the side that holds more of the
                // obstacle (the mask's left and right thirds).
                let [left, _, right] = report.analysis.thirds;
                manoeuvre = if left > right { Manoeuvre::TurnRightThenForward } else { Manoeuvre::TurnLeftThenForward };
                self.centre_escapes += 1;
                self.centre_holds = 0;
            }
            Manoeuvre::Hold => self.centre_holds += 1,
            _ => self.centre_holds = 0,
        }
        self.lock = LockState::Locked { manoeuvre, since_s: now_s };
        self.ahead_in_leg = 0;
        self.leg_side = None;
        Some(manoeuvre)
    }

    /// The command for this control step; unlocks when the manoeuvre has finished.
    pub fn command(&mut self, now_s: f64) -> AvoidanceCommand {
        let LockState::Locked { manoeuvre, since_s } = self.lock else {
            return AvoidanceCommand::Free;
        };
        let elapsed = now_s - since_s;
        if elapsed >= manoeuvre.duration_s(&self.manoeuvre) {
            self.lock = LockState::Unlocked;
            // Decisions seen before and during the manoeuvre describe a view that is gone.
            self.filter.reset();
            AvoidanceCommand::Completed { manoeuvre }
        } else {
            let mut setpoint = manoeuvre.setpoint(elapsed, &self.manoeuvre);
            let in_leg = setpoint.forward_m_s > 0.0;
            match self.leg_side {
                Some(ObstacleSide::Left) if in_leg => setpoint.right_m_s = self.manoeuvre.sidestep_m_s,
                Some(ObstacleSide::Right) if in_leg => setpoint.right_m_s = -self.manoeuvre.sidestep_m_s,
                _ => {}
            }
            AvoidanceCommand::Manoeuvre { manoeuvre, setpoint }
        }
    }

    /// Drops any manoeuvre and history (used when the mission leaves a state that avoids).
    pub fn reset(&mut self) {
        self.lock = LockState::Unlocked;
        self.filter.reset();
        self.ahead_in_leg = 0;
        self.leg_side = None;
        self.centre_holds = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 64;
    const H: usize = 48;

    /// A synthetic inverse-depth map: background 1.0, a near blob of 5.0 over columns
    /// `cols` and rows `rows`.
    fn blob(cols: std::ops::Range<usize>, rows: std::ops::Range<usize>) -> Vec<f32> {
        let mut m = vec![1.0f32; W * H];
        for v in rows {
            for u in cols.clone() {
                m[v * W + u] = 5.0;
            }
        }
        m
    }

    fn normalized() -> MaskParams {
        MaskParams { threshold: Threshold::Normalized(0.7), ..MaskParams::default() }
    }

    fn side_of(map: &[f32]) -> ObstacleSide {
        classify(&analyze(map, W, H, &normalized()), &DecisionParams::default())
    }

    #[test]
    fn classification_table() {
        let cases: &[(&str, Vec<f32>, ObstacleSide)] = &[
            ("empty", vec![1.0; W * H], ObstacleSide::Clear),
            ("tiny speck", blob(30..32, 10..12), ObstacleSide::Clear),
            ("left post", blob(4..16, 0..38), ObstacleSide::Left),
            ("right post", blob(48..60, 0..38), ObstacleSide::Right),
            ("centre post", blob(26..38, 0..38), ObstacleSide::Center),
            ("wall filling the view", blob(0..60, 0..38), ObstacleSide::Center),
            ("only in the ignored floor band", blob(0..64, 40..48), ObstacleSide::Clear),
        ];
        for (name, map, want) in cases {
            assert_eq!(side_of(map), *want, "{name}");
        }
    }

    #[test]
    fn analysis_measures_fraction_centroid_and_thirds() {
        let map = blob(4..16, 0..38);
        let a = analyze(&map, W, H, &normalized());
        let analysed = (W * 39) as f64; // rows 0..ceil(0.8 * 48) = 39
        assert!((a.white_fraction - (12.0 * 38.0) / analysed).abs() < 1e-12);
        let (cu, cv) = a.centroid_px.expect("set");
        assert!((cu - 9.5).abs() < 1e-12 && (cv - 18.5).abs() < 1e-12);
        assert_eq!(a.thirds, [1.0, 0.0, 0.0]);
        // The one-pass analysis agrees with the explicit mask.
        let mask = obstacle_mask(&map, W, H, &normalized());
        assert_eq!(mask.iter().filter(|m| **m).count(), 12 * 38);
    }

    #[test]
    fn raw_threshold_is_the_papers_tau() {
        let mut map = vec![500.0f32; W * H];
        for v in 0..30 {
            for u in 0..10 {
                map[v * W + u] = 950.0;
            }
        }
        let p = MaskParams::default();
        assert_eq!(p.threshold, Threshold::Raw(900.0), "the paper's tau is the default");
        let a = analyze(&map, W, H, &p);
        assert_eq!(classify(&a, &DecisionParams::default()), ObstacleSide::Left);
        map.iter_mut().for_each(|v| *v = v.min(899.0));
        assert_eq!(analyze(&map, W, H, &p).centroid_px, None);
    }

    #[test]
    fn persistence_needs_consecutive_agreement() {
        let mut f = PersistenceFilter::new(3);
        let seq = [
            (ObstacleSide::Left, ObstacleSide::Clear),
            (ObstacleSide::Left, ObstacleSide::Clear),
            (ObstacleSide::Right, ObstacleSide::Clear),
            (ObstacleSide::Left, ObstacleSide::Clear),
            (ObstacleSide::Left, ObstacleSide::Clear),
            (ObstacleSide::Left, ObstacleSide::Left),
            (ObstacleSide::Clear, ObstacleSide::Left),
        ];
        for (i, (input, want)) in seq.iter().enumerate() {
            assert_eq!(f.update(*input), *want, "frame {i}");
        }
    }

    fn report(t: f64, side: ObstacleSide) -> ObstacleReport {
        ObstacleReport { frame_time_s: t, side, analysis: MaskAnalysis::default() }
    }

    #[test]
    fn lock_holds_off_new_decisions_until_the_manoeuvre_ends() {
        let mp = ManoeuvreParams::default();
        let mut p = AvoidancePolicy::new(DecisionParams { persistence: 2, ..DecisionParams::default() }, mp);
        assert_eq!(p.on_report(0.0, &report(0.0, ObstacleSide::Left)), None, "one frame is not enough");
        assert_eq!(p.on_report(0.1, &report(0.1, ObstacleSide::Left)), Some(Manoeuvre::TurnRightThenForward));
        assert!(p.lock_state().is_locked());
        // Turning right first.
        match p.command(0.2) {
            AvoidanceCommand::Manoeuvre { setpoint, .. } => {
                assert!(setpoint.yaw_rate_rad_s > 0.0 && setpoint.forward_m_s == 0.0)
            }
            other => panic!("expected a manoeuvre, got {other:?}"),
        }
        // A RIGHT obstacle while locked is ignored, however persistent.
        for k in 0..10 {
            let t = 0.3 + 0.1 * k as f64;
            assert_eq!(p.on_report(t, &report(t, ObstacleSide::Right)), None);
        }
        assert_eq!(p.ignored_while_locked, 10);
        // Then forward.
        match p.command(0.1 + mp.turn_s + 0.5) {
            AvoidanceCommand::Manoeuvre { setpoint, .. } => {
                assert!(setpoint.forward_m_s > 0.0 && setpoint.yaw_rate_rad_s == 0.0)
            }
            other => panic!("expected a manoeuvre, got {other:?}"),
        }
        let end = 0.1 + mp.turn_s + mp.forward_s;
        assert_eq!(p.command(end), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::TurnRightThenForward });
        assert_eq!(p.lock_state(), LockState::Unlocked);
        assert_eq!(p.command(end + 0.1), AvoidanceCommand::Free);
        // After UNLOCK a new decision needs its own persistence again.
        assert_eq!(p.on_report(end + 0.1, &report(end + 0.1, ObstacleSide::Right)), None);
        assert_eq!(
            p.on_report(end + 0.2, &report(end + 0.2, ObstacleSide::Right)),
            Some(Manoeuvre::TurnLeftThenForward)
        );
    }

    #[test]
    fn an_obstacle_ahead_of_the_forward_leg_stops_it() {
        let mp = ManoeuvreParams::default();
        let mut p = AvoidancePolicy::new(DecisionParams { persistence: 2, ..DecisionParams::default() }, mp);
        // A near obstacle fills much of the mask; a far one in the centre band does not stop the leg.
        let report = |t: f64, side: ObstacleSide| ObstacleReport {
            frame_time_s: t,
            side,
            analysis: MaskAnalysis { white_fraction: 0.4, ..MaskAnalysis::default() },
        };
        let far = ObstacleReport {
            analysis: MaskAnalysis { white_fraction: 0.1, ..MaskAnalysis::default() },
            ..report(0.0, ObstacleSide::Center)
        };
        p.on_report(0.0, &report(0.0, ObstacleSide::Left));
        assert_eq!(p.on_report(0.1, &report(0.1, ObstacleSide::Left)), Some(Manoeuvre::TurnRightThenForward));
        // CENTER during the turn (the view sweeps) is ignored, as is a frame of the turn
        // reported in the leg and a single CENTER in the leg.
        assert_eq!(p.on_report(0.5, &report(0.5, ObstacleSide::Center)), None);
        assert_eq!(p.on_report(0.6, &report(0.6, ObstacleSide::Center)), None);
        let leg = 0.1 + mp.turn_s;
        assert_eq!(p.on_report(leg + 0.1, &report(leg - 0.1, ObstacleSide::Center)), None, "a frame of the turn");
        let far_in_leg = |t: f64| ObstacleReport { frame_time_s: t, ..far };
        assert_eq!(p.on_report(leg + 0.15, &far_in_leg(leg + 0.1)), None, "far");
        assert_eq!(p.on_report(leg + 0.2, &far_in_leg(leg + 0.15)), None, "far, twice");
        assert_eq!(p.on_report(leg + 0.3, &report(leg + 0.2, ObstacleSide::Center)), None, "one is not enough");
        assert_eq!(p.on_report(leg + 0.5, &report(leg + 0.4, ObstacleSide::Right)), None, "a side resets the count");
        // An obstacle on the right of the leg: the leg drifts left, until the right is clear.
        let drift = |p: &mut AvoidancePolicy, t: f64| match p.command(t) {
            AvoidanceCommand::Manoeuvre { setpoint, .. } => setpoint.right_m_s,
            other => panic!("{other:?}"),
        };
        assert_eq!(drift(&mut p, leg + 0.55), -mp.sidestep_m_s);
        assert_eq!(p.on_report(leg + 0.6, &report(leg + 0.55, ObstacleSide::Clear)), None);
        assert_eq!(drift(&mut p, leg + 0.62), 0.0);
        assert_eq!(p.on_report(leg + 0.7, &report(leg + 0.6, ObstacleSide::Center)), None);
        assert_eq!(p.legs_stopped, 0);
        // Twice in a row: the leg stops and the vehicle backs off along it, still LOCKED.
        let t = leg + 0.9;
        assert_eq!(p.on_report(t, &report(leg + 0.8, ObstacleSide::Center)), Some(Manoeuvre::BackOff));
        assert_eq!(p.legs_stopped, 1);
        assert_eq!(p.lock_state(), LockState::Locked { manoeuvre: Manoeuvre::BackOff, since_s: t });
        let back = BodyVelocitySetpoint { forward_m_s: -mp.forward_m_s, ..BodyVelocitySetpoint::HOLD };
        assert_eq!(p.command(t + 0.1), AvoidanceCommand::Manoeuvre { manoeuvre: Manoeuvre::BackOff, setpoint: back });
        // The back-off is not stopped again, and it runs to its end.
        assert_eq!(p.on_report(t + 0.3, &report(t + 0.2, ObstacleSide::Center)), None);
        assert_eq!(p.on_report(t + 0.5, &report(t + 0.4, ObstacleSide::Center)), None);
        assert_eq!(p.command(t + mp.hold_s), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::BackOff });
    }

    #[test]
    fn a_second_centre_in_a_row_turns_away_from_the_heavier_side() {
        let mp = ManoeuvreParams::default();
        let mut p = AvoidancePolicy::new(DecisionParams { persistence: 1, ..DecisionParams::default() }, mp);
        let centre = |t: f64, thirds: [f64; 3]| ObstacleReport {
            frame_time_s: t,
            side: ObstacleSide::Center,
            analysis: MaskAnalysis { thirds, ..MaskAnalysis::default() },
        };
        assert_eq!(p.on_report(0.0, &centre(0.0, [0.3, 0.5, 0.2])), Some(Manoeuvre::Hold));
        assert_eq!(p.command(mp.hold_s), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::Hold });
        // Still CENTER, more of it on the left: turn right.
        let t = mp.hold_s + 0.1;
        assert_eq!(p.on_report(t, &centre(t, [0.3, 0.5, 0.2])), Some(Manoeuvre::TurnRightThenForward));
        assert_eq!(p.centre_escapes, 1);
        let end = t + mp.turn_s + mp.forward_s;
        assert!(matches!(p.command(end), AvoidanceCommand::Completed { .. }));
        // After the turn a CENTER holds first again; a CLEAR between resets the count too.
        assert_eq!(p.on_report(end + 0.1, &centre(end + 0.1, [0.1, 0.5, 0.4])), Some(Manoeuvre::Hold));
        let t2 = end + 0.1 + mp.hold_s;
        assert!(matches!(p.command(t2), AvoidanceCommand::Completed { .. }));
        assert_eq!(p.on_report(t2 + 0.1, &report(t2 + 0.1, ObstacleSide::Clear)), None);
        assert_eq!(p.on_report(t2 + 0.2, &centre(t2 + 0.2, [0.1, 0.5, 0.4])), Some(Manoeuvre::Hold));
        let t3 = t2 + 0.2 + mp.hold_s;
        assert!(matches!(p.command(t3), AvoidanceCommand::Completed { .. }));
        // More on the right: turn left.
        assert_eq!(p.on_report(t3 + 0.1, &centre(t3 + 0.1, [0.1, 0.5, 0.4])), Some(Manoeuvre::TurnLeftThenForward));
    }

    #[test]
    fn centre_holds_and_stale_reports_are_dropped() {
        let mp = ManoeuvreParams::default();
        let mut p = AvoidancePolicy::new(DecisionParams { persistence: 1, ..DecisionParams::default() }, mp);
        assert_eq!(p.on_report(5.0, &report(1.0, ObstacleSide::Center)), None, "4 s old");
        assert_eq!(p.stale_reports, 1);
        assert_eq!(p.on_report(5.0, &report(4.9, ObstacleSide::Center)), Some(Manoeuvre::Hold));
        assert_eq!(
            p.command(5.5),
            AvoidanceCommand::Manoeuvre { manoeuvre: Manoeuvre::Hold, setpoint: BodyVelocitySetpoint::HOLD }
        );
        assert_eq!(p.command(5.0 + mp.hold_s), AvoidanceCommand::Completed { manoeuvre: Manoeuvre::Hold });
    }
}
