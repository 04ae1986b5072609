//! The line a gate pass holds once the tag has left the view: through the middle of the
//! opening, kept in the estimate's local frame.
//!
//! The climb's end, the wait and the forward leg cannot see the tag (it is below the
//! view), so they steer on the opening the depth maps show ([`crate::avoidance::opening_of`]).
//! Read in metres, that opening is only as good as the map's scale and the field of view
//! the map is read with: on `docs/eval/network-27000/`'s arenas the simulator's own
//! MiDaS-like maps showed a 1 m opening 1.4-1.65 m wide and 1.3-1.5 m away for 1.2 m, and
//! the project's network 0.66-1.5 m wide, its centre jumping by 0.4 m from one map to the
//! next; steering on each map in turn carried the vehicle 0.3 m sideways into a post (22
//! frames hit in a pass on the network, against 1 on the oracle). So:
//!
//! - the centre is read from the bearings of the posts' inner edges and the gate's known
//!   width (`GatePlan::opening_width_m`): an opening `w` wide whose edges are at tangents
//!   `l` and `r` has its centre `w (l + r) / 2 (r - l)` to the right, whatever the map's
//!   scale and whatever field of view the tangents were computed with;
//! - with one post in view (at `z* = 1.2 m` a 1 m opening fills the camera's view, so 0.1 m
//!   off the axis one post is already out of it), the other is put where the last view of
//!   both put it: `r - l` times the distance to the gate stays what it was (the distance is
//!   `z*` less the forward distance flown since the pass began, on the estimate);
//! - a view whose centre is farther than [`PRIOR_M`] from the line the pass began on (the
//!   servo ended on the tag's axis, and the estimate cannot drift that far in a pass's few
//!   seconds) is refused;
//! - a view steers only once a second view, at most [`AGREE_S`] later, puts the centre
//!   within [`AGREE_M`] of it in the local frame (so that the vehicle's own motion between
//!   them is not taken for a moving opening).
//!
//! The line is then held on the estimate through the rest of the pass, also once the posts
//! leave the view. With no agreed views the pass flies on the estimate alone, as it would
//! without depth maps.

use crate::avoidance::{LocalPose, OpeningView};

/// A view whose centre is farther than this from the line the pass began on is not of
/// the gate's opening, m.
pub const PRIOR_M: f64 = 0.35;
/// Two views agree when their centres are this close in the local frame, m...
pub const AGREE_M: f64 = 0.08;
/// ...and the second came at most this long after the first, s.
pub const AGREE_S: f64 = 1.0;

/// Nearer the gate's plane than this (on the estimate), no view is taken: the posts are
/// beside the vehicle or behind it, m.
pub const MIN_DISTANCE_M: f64 = 0.3;
/// Nearer than this, no view of one post: the other is placed with the distance, whose
/// error (the estimate's forward drift, where the servo ended) then moves it more than the
/// view corrects, m. (Flown down to 0.3 m, the pass ended 0.28 m off the axis at the 90th
/// percentile against 0.23 m with none, on search-27000's arenas.)
pub const ONE_POST_MIN_M: f64 = 0.8;

/// Why a view of the opening did not steer, or that it did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewVerdict {
    /// Agreed with the one before: the line now goes through its centre.
    Agreed,
    /// Plausible; waits for a second view to agree with it.
    Candidate,
    /// The edges are not an opening (the right one not right of the left one), one post
    /// only before any view of both or nearer than [`ONE_POST_MIN_M`], or the gate is
    /// nearer than [`MIN_DISTANCE_M`].
    NoEdges,
    /// Too far from the line the pass began on.
    OffAxis,
}

/// The pass's line: where it began and, once two views agree, where the opening's centre is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassLine {
    /// The estimated pose at the pass's start: on the tag's axis, `z*` from the gate.
    origin: LocalPose,
    /// The gate's distance at the start, m (`z*`).
    start_distance_m: f64,
    /// The gate's opening, m.
    width_m: f64,
    /// The last view of both posts: the tangents' spread times the gate's distance then
    /// (the opening's width in the map's angular units, for one-post views).
    spread_m: Option<f64>,
    /// The last plausible view: its capture time and the centre, right of the origin, m.
    candidate: Option<(f64, f64)>,
    /// The agreed centre right of the origin, m, and when it was last agreed.
    centre: Option<(f64, f64)>,
}

impl PassLine {
    pub fn new(origin: LocalPose, start_distance_m: f64, width_m: f64) -> PassLine {
        PassLine { origin, start_distance_m, width_m, spread_m: None, candidate: None, centre: None }
    }

    /// Takes in a view of the opening captured at `time_s` from `pose`.
    pub fn see(&mut self, time_s: f64, view: &OpeningView, pose: &LocalPose) -> ViewVerdict {
        let (ahead_m, _) = self.origin.to_body(pose.north_m, pose.east_m);
        let distance_m = self.start_distance_m - ahead_m;
        if distance_m < MIN_DISTANCE_M {
            return ViewVerdict::NoEdges;
        }
        let w = self.width_m;
        // The spread both posts would have from here, in the tangents' units (one-post
        // views only from far enough).
        let spread_here = self.spread_m.filter(|_| distance_m >= ONE_POST_MIN_M).map(|s| s / distance_m);
        // Where the centre is from the vehicle, right of it, m.
        let right_m = match (view.left_tan, view.right_tan, spread_here) {
            (Some(l), Some(r), _) if r - l > 1e-6 => {
                self.spread_m = Some((r - l) * distance_m);
                w * (l + r) / (2.0 * (r - l))
            }
            (Some(l), None, Some(spread)) => w * (l / spread + 0.5),
            (None, Some(r), Some(spread)) => w * (r / spread - 0.5),
            _ => return ViewVerdict::NoEdges,
        };
        let (north, east) = pose.to_local(distance_m, right_m);
        let (_, centre_m) = self.origin.to_body(north, east);
        if centre_m.abs() > PRIOR_M {
            return ViewVerdict::OffAxis;
        }
        let agreed = self
            .candidate
            .filter(|&(t, c)| time_s - t <= AGREE_S && (c - centre_m).abs() <= AGREE_M)
            .map(|(_, c)| (c + centre_m) / 2.0);
        self.candidate = Some((time_s, centre_m));
        match agreed {
            Some(c) => {
                self.centre = Some((time_s, c));
                ViewVerdict::Agreed
            }
            None => ViewVerdict::Candidate,
        }
    }

    /// The opening's centre right of the vehicle at `pose`, m, once two views agreed.
    pub fn centre_from(&self, pose: &LocalPose) -> Option<f64> {
        let (_, c) = self.centre?;
        // A point on the line, 1 m beyond the vehicle along the origin's axis.
        let (ahead_m, _) = self.origin.to_body(pose.north_m, pose.east_m);
        let (north, east) = self.origin.to_local(ahead_m + 1.0, c);
        Some(pose.to_body(north, east).1)
    }

    /// When two views last agreed (capture time), if they have.
    pub fn agreed_at(&self) -> Option<f64> {
        self.centre.map(|(t, _)| t)
    }
}

/// The view of a `width_m` opening whose centre is `centre_m` right of the camera, `depth_m`
/// ahead, as [`crate::avoidance::opening_of`] would give it from an exact metric map.
#[cfg(test)]
pub(crate) fn view_of(centre_m: f64, width_m: f64, depth_m: f64) -> OpeningView {
    let (left_tan, right_tan) = ((centre_m - width_m / 2.0) / depth_m, (centre_m + width_m / 2.0) / depth_m);
    OpeningView { left_tan: Some(left_tan), right_tan: Some(right_tan), depth_m }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORIGIN: LocalPose = LocalPose { north_m: 2.0, east_m: -1.0, yaw_rad: 0.5 };

    /// A view of a 1 m opening whose centre is `centre_m` right of the origin's axis, seen
    /// from `ahead_m` along the axis and `right_m` beside it, facing as the origin does.
    fn view_from(ahead_m: f64, right_m: f64, centre_m: f64) -> (OpeningView, LocalPose) {
        let (north_m, east_m) = ORIGIN.to_local(ahead_m, right_m);
        let pose = LocalPose { north_m, east_m, yaw_rad: ORIGIN.yaw_rad };
        (view_of(centre_m - right_m, 1.0, 1.2 - ahead_m), pose)
    }

    #[test]
    fn two_views_that_agree_set_the_line_and_one_does_not() {
        let mut line = PassLine::new(ORIGIN, 1.2, 1.0);
        let (v, p) = view_from(0.0, 0.0, 0.1);
        assert_eq!(line.see(1.0, &v, &p), ViewVerdict::Candidate);
        assert_eq!(line.centre_from(&p), None, "one view steers nothing");
        // The vehicle has moved 0.05 m right and 0.3 m on: the same opening, seen from there.
        let (v, p) = view_from(0.3, 0.05, 0.12);
        assert_eq!(line.see(1.2, &v, &p), ViewVerdict::Agreed);
        let c = line.centre_from(&p).expect("agreed");
        assert!((c - (0.11 - 0.05)).abs() < 1e-9, "{c}");
        assert_eq!(line.agreed_at(), Some(1.2));
    }

    #[test]
    fn the_centre_does_not_depend_on_the_maps_scale_or_field_of_view() {
        // A map read 1.3 times too far and with a field of view 1.25 times too wide: the
        // metres are wrong, the centre is not.
        let exact = view_of(0.15, 1.0, 1.2);
        let k = 1.25;
        let wrong = OpeningView {
            left_tan: exact.left_tan.map(|t| t * k),
            right_tan: exact.right_tan.map(|t| t * k),
            depth_m: exact.depth_m * 1.3,
        };
        for v in [exact, wrong] {
            let mut line = PassLine::new(ORIGIN, 1.2, 1.0);
            line.see(1.0, &v, &ORIGIN);
            assert_eq!(line.see(1.1, &v, &ORIGIN), ViewVerdict::Agreed);
            let c = line.centre_from(&ORIGIN).expect("agreed");
            assert!((c - 0.15).abs() < 1e-9, "{v:?}: {c}");
        }
    }

    #[test]
    fn the_line_is_held_in_the_local_frame_as_the_vehicle_drifts_and_turns() {
        let mut line = PassLine::new(ORIGIN, 1.2, 1.0);
        for t in [1.0, 1.1] {
            let (v, p) = view_from(0.0, 0.0, -0.2);
            line.see(t, &v, &p);
        }
        // Later, 0.1 m left of the axis and turned 0.1 rad right: the centre is 0.1 m left.
        let (north_m, east_m) = ORIGIN.to_local(1.0, -0.1);
        let pose = LocalPose { north_m, east_m, yaw_rad: ORIGIN.yaw_rad + 0.1 };
        let c = line.centre_from(&pose).expect("agreed");
        // 0.1 m left at 1 m ahead along the axis, seen from a body turned 0.1 rad right.
        let expected = -0.1 * 0.1f64.cos() - 1.0 * 0.1f64.sin();
        assert!((c - expected).abs() < 1e-9, "{c} against {expected}");
    }

    #[test]
    fn views_that_are_not_the_gates_opening_are_refused() {
        let mut line = PassLine::new(ORIGIN, 1.2, 1.0);
        let (_, p) = view_from(0.0, 0.0, 0.0);
        // Recorded before the edges were kept, and one post before any view of both.
        let old = OpeningView { left_tan: None, right_tan: None, depth_m: 1.2 };
        assert_eq!(line.see(1.0, &old, &p), ViewVerdict::NoEdges);
        let one = OpeningView { left_tan: None, ..view_of(0.0, 1.0, 1.2) };
        assert_eq!(line.see(1.0, &one, &p), ViewVerdict::NoEdges);
        let (off, p) = view_from(0.0, 0.0, 0.4);
        assert_eq!(line.see(1.0, &off, &p), ViewVerdict::OffAxis);
        assert_eq!(line.candidate, None, "nothing refused waits to be agreed with");
    }

    #[test]
    fn one_post_puts_the_other_where_the_last_view_of_both_did() {
        // The field of view is 1.25 times too wide, as the memory's is.
        let k = 1.25;
        let seen = |centre_m: f64, depth_m: f64, left: bool, right: bool| {
            let v = view_of(centre_m, 1.0, depth_m);
            OpeningView {
                left_tan: v.left_tan.filter(|_| left).map(|t| t * k),
                right_tan: v.right_tan.filter(|_| right).map(|t| t * k),
                ..v
            }
        };
        let mut line = PassLine::new(ORIGIN, 1.2, 1.0);
        let (_, start) = view_from(0.0, 0.0, 0.0);
        line.see(1.0, &seen(0.0, 1.2, true, true), &start);
        // 0.15 m right and 0.3 m on, the left post is out of view: the opening's centre,
        // 0.15 m left of the vehicle, from the right post alone.
        let (_, p) = view_from(0.3, 0.15, 0.0);
        assert_eq!(line.see(1.1, &seen(-0.15, 0.9, false, true), &p), ViewVerdict::Agreed, "with the view of both");
        let c = line.centre_from(&p).expect("agreed");
        assert!((c + 0.15).abs() < 1e-9, "{c}");
    }

    #[test]
    fn near_the_gate_one_post_gives_no_view_and_beside_it_nothing_does() {
        let mut line = PassLine::new(ORIGIN, 1.2, 1.0);
        let (_, start) = view_from(0.0, 0.0, 0.0);
        line.see(1.0, &view_of(0.0, 1.0, 1.2), &start);
        let (both, p) = view_from(0.6, 0.0, 0.0);
        assert_eq!(line.see(1.1, &OpeningView { left_tan: None, ..both }, &p), ViewVerdict::NoEdges);
        assert_eq!(line.see(1.2, &both, &p), ViewVerdict::Agreed, "both posts: still a view");
        let (both, p) = view_from(1.0, 0.0, 0.0);
        assert_eq!(line.see(1.3, &both, &p), ViewVerdict::NoEdges);
    }

    #[test]
    fn views_that_disagree_or_come_too_far_apart_set_no_line() {
        let mut line = PassLine::new(ORIGIN, 1.2, 1.0);
        let (a, p) = view_from(0.0, 0.0, 0.2);
        let (b, _) = view_from(0.0, 0.0, 0.05);
        assert_eq!(line.see(1.0, &a, &p), ViewVerdict::Candidate);
        assert_eq!(line.see(1.1, &b, &p), ViewVerdict::Candidate, "0.15 m apart");
        assert_eq!(line.see(2.2, &b, &p), ViewVerdict::Candidate, "1.1 s apart");
        assert_eq!(line.centre_from(&p), None);
    }
}
