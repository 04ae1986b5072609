//! Moving obstacles: what the paper's rule cannot see. Its LOCK/UNLOCK rule assumes that
//! what a depth map shows stays where it is while the manoeuvre is flown; a person who
//! walks across the vehicle's line breaks that, and a turn away from the side they come
//! from turns into their path.
//!
//! The rule here does what a person would: watch successive depth maps, and when the
//! obstacle drifts *toward* the line of flight faster than a standing one can (after the
//! vehicle's own turn is taken out), or its inverse depth grows faster than the vehicle's
//! own approach explains (time to contact), hold position and let it pass. The yield ends
//! when the maps have shown, for a few in a row, nothing that moves toward the line. A
//! gate's opening is checked before the pass's forward leg: something standing in it makes
//! the vehicle wait at the climb's end (a stated time), and land if it never leaves.
//!
//! # Why "toward the line" separates movers from the room
//! Flying forward, a standing obstacle's image drifts *away* from the centre (its bearing
//! grows as it comes nearer); only a turn moves it toward the centre, and the turn is
//! known. So an image centroid that moves inward, steadily, while the vehicle does not
//! turn, belongs to something that moves. The watch uses its own, farther mask
//! (`[avoidance.mask] watch_threshold`, 3 m by default against the decision's 1.5 m) so a
//! person is seen while there is still room to stop.

#[cfg(test)]
use super::Body;
use super::Watch;

/// Settings of the moving-obstacle rule (`[avoidance.motion]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionParams {
    /// The rule is on (false: the paper's static rule alone, for comparison).
    pub enabled: bool,
    /// Span of depth reports the image motion is fitted over, s.
    pub window_s: f64,
    /// Reports with an obstacle in the watch mask needed for a fit (>= 3).
    pub min_reports: u32,
    /// Inward image motion of the watch mask's centroid that means a mover, image widths
    /// per second (a standing obstacle never moves inward while the vehicle holds its
    /// heading).
    pub crossing_rate: f64,
    /// Time to contact, beyond the vehicle's own approach, under which the obstacle ahead
    /// is coming at the vehicle, s.
    pub approach_ttc_s: f64,
    /// Horizontal field of view, rad: converts the vehicle's yaw rate into image motion.
    /// Not a setting: the camera's, from its intrinsics, set when the mission is built.
    #[serde(skip)]
    pub hfov_rad: f64,
    /// Depth = `inverse_depth_scale` / inverse depth, in the units the mask uses (the
    /// simulator's source, or a floor-calibrated network: [`super::CALIBRATED_SCALE`]).
    pub inverse_depth_scale: f64,
    /// Reports in a row showing nothing moving toward the line that end a yield.
    pub clear_reports: u32,
    /// The longest a yield holds, s; then the static rule decides (what has not passed
    /// in this long is standing).
    pub max_yield_s: f64,
    /// Speed of the retreat from an obstacle coming at the vehicle, m/s.
    pub retreat_m_s: f64,
    /// The gate check: something nearer than the gate's plane plus this, straight ahead at
    /// the climb's end, stands in the opening, m.
    pub opening_margin_m: f64,
    /// The longest the vehicle waits for a gate's opening to clear before it lands, s.
    pub gate_wait_s: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        MotionParams {
            enabled: true,
            window_s: 1.0,
            min_reports: 3,
            crossing_rate: 0.12,
            approach_ttc_s: 2.0,
            hfov_rad: crate::camera::CameraIntrinsics::d435i_640x480().hfov_rad(),
            inverse_depth_scale: super::CALIBRATED_SCALE,
            clear_reports: 3,
            max_yield_s: 8.0,
            retreat_m_s: 0.3,
            opening_margin_m: 0.4,
            gate_wait_s: 20.0,
        }
    }
}

/// What the watch makes of the recent maps.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Motion {
    /// Too few maps with something in view to tell.
    Unknown,
    /// Nothing moves toward the line.
    Still,
    /// Something crosses toward the line (`rate`: inward image motion, widths/s).
    Crossing { rate: f64 },
    /// Something ahead comes at the vehicle (`ttc_s`: time to contact beyond its own approach).
    Approaching { ttc_s: f64 },
}

impl Motion {
    pub fn is_mover(&self) -> bool {
        matches!(self, Motion::Crossing { .. } | Motion::Approaching { .. })
    }
}

/// One body followed from map to map: its centre, inverse depth and the vehicle's own
/// forward speed at each sighting.
#[derive(Debug, Clone, PartialEq)]
struct Track {
    points: Vec<(f64, f64, f64, f64)>,
}

impl Track {
    fn last(&self) -> (f64, f64, f64, f64) {
        self.points[self.points.len() - 1]
    }
}

/// The image motion of the bodies in view, from successive depth reports.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionWatch {
    params: MotionParams,
    tracks: Vec<Track>,
    last: Motion,
}

/// Above this yaw rate the image motion is the vehicle's own: the watch starts afresh,
/// rad/s.
const TURNING_RAD_S: f64 = 0.15;
/// A straight-line fit of a body's centre whose residual is larger than this (widths) is
/// a body changing shape or two bodies confused, not one moving.
const MAX_RESIDUAL: f64 = 0.03;
/// A body in the next map is the same body when its centre is this close, widths.
const SAME_BODY: f64 = 0.1;
/// A track not seen for this long is dropped, s (more than a map period at the paper's
/// 4 Hz, so that one missed sighting does not end it).
const TRACK_GAP_S: f64 = 0.6;
/// The most a steady approach's log inverse depth strays from a straight line.
const MAX_LOG_RESIDUAL: f64 = 0.05;
/// Half the central band where any lateral motion is toward the line, image widths.
const CENTRE_HALF_BAND: f64 = 0.08;

impl MotionWatch {
    pub fn new(params: MotionParams) -> MotionWatch {
        MotionWatch { params, tracks: Vec::new(), last: Motion::Unknown }
    }

    pub fn params(&self) -> &MotionParams {
        &self.params
    }

    /// The verdict of the last report.
    pub fn last(&self) -> Motion {
        self.last
    }

    pub fn reset(&mut self) {
        self.tracks.clear();
        self.last = Motion::Unknown;
    }

    /// Feeds one report's watch, with the vehicle's own forward speed and yaw rate; returns
    /// the verdict over the window.
    pub fn update(&mut self, frame_time_s: f64, watch: &Watch, forward_m_s: f64, yaw_rate_rad_s: f64) -> Motion {
        if !self.params.enabled {
            return Motion::Unknown;
        }
        if yaw_rate_rad_s.abs() > TURNING_RAD_S {
            self.reset();
            return self.last;
        }
        let newest = self.tracks.iter().map(|t| t.last().0).fold(f64::NEG_INFINITY, f64::max);
        if frame_time_s <= newest {
            return self.last;
        }
        let window = self.params.window_s;
        for b in watch.bodies.iter().flatten() {
            let point = (frame_time_s, b.u, b.inverse_depth, forward_m_s);
            let near = self
                .tracks
                .iter_mut()
                .filter(|t| frame_time_s - t.last().0 <= TRACK_GAP_S && t.last().0 < frame_time_s)
                .min_by(|a, b2| (a.last().1 - b.u).abs().total_cmp(&(b2.last().1 - b.u).abs()))
                .filter(|t| (t.last().1 - b.u).abs() <= SAME_BODY);
            match near {
                Some(t) => t.points.push(point),
                None => self.tracks.push(Track { points: vec![point] }),
            }
        }
        self.tracks.retain_mut(|t| {
            t.points.retain(|p| frame_time_s - p.0 <= window + 1e-9);
            !t.points.is_empty() && frame_time_s - t.last().0 <= TRACK_GAP_S
        });
        self.last = self.verdict(yaw_rate_rad_s);
        self.last
    }

    /// The worst of the tracks: one coming at the vehicle, else the fastest crossing.
    fn verdict(&self, yaw_rate_rad_s: f64) -> Motion {
        let need = self.params.min_reports.max(3) as usize;
        let mut out = Motion::Unknown;
        for t in self.tracks.iter().filter(|t| t.points.len() >= need) {
            if let Some(ttc_s) = self.approach(t).filter(|&s| s < self.params.approach_ttc_s) {
                return Motion::Approaching { ttc_s };
            }
            let centres: Vec<(f64, f64)> = t.points.iter().map(|p| (p.0, p.1)).collect();
            let Some((slope, residual)) = line_fit(&centres) else { continue };
            if residual > MAX_RESIDUAL {
                out = match out {
                    Motion::Unknown => Motion::Still,
                    o => o,
                };
                continue;
            }
            // The vehicle's own yaw moves everything the other way (right turn: image left).
            let rate = slope + yaw_rate_rad_s / self.params.hfov_rad;
            let x = t.last().1 - 0.5;
            let inward = if x.abs() < CENTRE_HALF_BAND { rate.abs() } else { -x.signum() * rate };
            if inward > self.params.crossing_rate {
                if !matches!(out, Motion::Crossing { rate } if rate >= inward) {
                    out = Motion::Crossing { rate: inward };
                }
            } else if out == Motion::Unknown {
                out = Motion::Still;
            }
        }
        out
    }

    /// Time to contact of a body beyond the vehicle's own approach, s (`None`: nothing
    /// coming nearer faster than flying explains).
    fn approach(&self, t: &Track) -> Option<f64> {
        let pts: Vec<(f64, f64)> = t.points.iter().filter(|p| p.2 > 0.0).map(|p| (p.0, p.2.ln())).collect();
        if pts.len() < self.params.min_reports.max(3) as usize {
            return None;
        }
        let (growth, residual) = line_fit(&pts)?;
        if residual > MAX_LOG_RESIDUAL {
            return None;
        }
        let (_, u, inverse_depth, forward) = t.last();
        let depth_m = self.params.inverse_depth_scale / inverse_depth.max(1e-9);
        // Flying forward at v toward a standing thing at depth z, bearing b, grows ln(1/z)
        // at about v cos(b) / z; only what lies near the line can come at the vehicle.
        if (u - 0.5).abs() > 0.35 {
            return None;
        }
        let own = forward.max(0.0) / depth_m.max(0.1);
        let excess = growth - own;
        (excess > 1e-6).then(|| 1.0 / excess)
    }
}

/// Least-squares slope of `y` over `t` and the fit's RMS residual; `None` for a degenerate
/// span of times.
fn line_fit(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    let (mt, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let stt: f64 = points.iter().map(|p| (p.0 - mt).powi(2)).sum();
    if stt < 1e-9 {
        return None;
    }
    let sty: f64 = points.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let slope = sty / stt;
    let rss: f64 = points.iter().map(|p| (p.1 - my - slope * (p.0 - mt)).powi(2)).sum();
    Some((slope, (rss / n).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map with one body centred at `u` (with inverse depth `inv`, or 500), if any.
    fn watch(u: Option<f64>, inv: Option<f64>) -> Watch {
        let body = u.map(|u| Body { u, width: 0.1, inverse_depth: inv.unwrap_or(500.0) });
        Watch { bodies: [body, None, None, None], ahead_inverse_depth: inv }
    }

    fn fly(w: &mut MotionWatch, frames: &[(Option<f64>, Option<f64>)], forward: f64, yaw: f64) -> Motion {
        let mut m = Motion::Unknown;
        for (k, &(u, a)) in frames.iter().enumerate() {
            m = w.update(k as f64 * 0.1, &watch(u, a), forward, yaw);
        }
        m
    }

    #[test]
    fn a_person_walking_toward_the_line_is_a_mover() {
        let mut w = MotionWatch::new(MotionParams::default());
        // From the left edge toward the centre at 0.3 widths/s.
        let frames: Vec<_> = (0..6).map(|k| (Some(0.1 + 0.03 * k as f64), None)).collect();
        let m = fly(&mut w, &frames, 0.3, 0.0);
        assert!(matches!(m, Motion::Crossing { rate } if (rate - 0.3).abs() < 1e-6), "{m:?}");
    }

    #[test]
    fn a_standing_obstacle_drifting_outward_is_still() {
        let mut w = MotionWatch::new(MotionParams::default());
        // Flying forward: a cylinder on the left drifts further left.
        let frames: Vec<_> = (0..6).map(|k| (Some(0.3 - 0.02 * k as f64), None)).collect();
        assert_eq!(fly(&mut w, &frames, 0.4, 0.0), Motion::Still);
    }

    #[test]
    fn the_vehicles_own_turn_is_not_motion() {
        let p = MotionParams::default();
        let mut w = MotionWatch::new(p);
        // Yawing right at 0.1 rad/s moves a standing thing left at 0.1 / hfov widths/s: on
        // the right half that is inward, and it is all the vehicle's own.
        let drift = 0.1 / p.hfov_rad;
        let frames: Vec<_> = (0..6).map(|k| (Some(0.8 - drift * 0.1 * k as f64), None)).collect();
        assert_eq!(fly(&mut w, &frames, 0.0, 0.1), Motion::Still);
        // A faster turn drops the history instead.
        assert_eq!(fly(&mut w, &frames, 0.0, 0.5), Motion::Unknown);
    }

    #[test]
    fn two_bodies_are_followed_apart() {
        let mut w = MotionWatch::new(MotionParams::default());
        // A post drifting outward on the right and a person walking in from the left.
        let mut m = Motion::Unknown;
        for k in 0..6 {
            let t = k as f64 * 0.1;
            let post = Body { u: 0.8 + 0.01 * k as f64, width: 0.05, inverse_depth: 600.0 };
            let person = Body { u: 0.15 + 0.03 * k as f64, width: 0.08, inverse_depth: 700.0 };
            m = w.update(
                t,
                &Watch { bodies: [Some(post), Some(person), None, None], ahead_inverse_depth: None },
                0.3,
                0.0,
            );
        }
        assert!(matches!(m, Motion::Crossing { rate } if (rate - 0.3).abs() < 1e-6), "{m:?}");
    }

    #[test]
    fn a_mask_that_jumps_is_not_a_mover() {
        let mut w = MotionWatch::new(MotionParams::default());
        // One cylinder leaves the view: the centroid jumps to the other, inward.
        let frames = [0.15, 0.15, 0.15, 0.4, 0.4, 0.4].map(|u| (Some(u), None));
        assert!(!fly(&mut w, &frames, 0.4, 0.0).is_mover());
    }

    #[test]
    fn something_coming_at_the_vehicle_has_a_short_time_to_contact() {
        let p = MotionParams::default();
        let mut w = MotionWatch::new(p);
        // Hovering, the inverse depth ahead grows 40 % a second: a time to contact of 2.5 s
        // is not yet short; 80 % a second is.
        let grow = |rate: f64| {
            (0..6).map(move |k| (Some(0.5), Some(600.0 * (rate * 0.1 * k as f64).exp()))).collect::<Vec<_>>()
        };
        assert!(!fly(&mut w, &grow(0.4), 0.0, 0.0).is_mover());
        w.reset();
        assert!(
            matches!(fly(&mut w, &grow(0.8), 0.0, 0.0), Motion::Approaching { ttc_s } if (ttc_s - 1.25).abs() < 0.01)
        );
        // Flying at 0.8 m/s toward a standing thing last seen at 1350 / 895 = 1.5 m explains
        // 0.53 of that growth: the rest makes 3.7 s, not short.
        w.reset();
        assert!(!fly(&mut w, &grow(0.8), 0.8, 0.0).is_mover());
    }

    #[test]
    fn off_means_no_verdict() {
        let mut w = MotionWatch::new(MotionParams { enabled: false, ..MotionParams::default() });
        let frames: Vec<_> = (0..6).map(|k| (Some(0.1 + 0.05 * k as f64), None)).collect();
        assert_eq!(fly(&mut w, &frames, 0.0, 0.0), Motion::Unknown);
    }
}
