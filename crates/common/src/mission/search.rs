//! The search for the next tag: the hinted turn, the full turn, and the relocation leg
//! for another view (back to where the tag was last seen square on, when it was), then
//! the second full turn.

use crate::avoidance::{ObstacleReport, ObstacleSide};
use crate::frames::BodyVelocitySetpoint;
use std::f64::consts::FRAC_PI_2;

use super::legs::{vertical, yaw};
use super::*;

impl Mission {
    pub(super) fn start_search(&mut self, now_s: f64, gate: usize) {
        let hint = self.params.gates[gate].search;
        self.start_search_with(now_s, gate, hint);
    }

    pub(super) fn start_search_with(&mut self, now_s: f64, gate: usize, hint: SearchHint) {
        let phase = if hint == SearchHint::Unknown { SearchPhase::FullTurn } else { SearchPhase::Hinted(hint) };
        // The full turn goes the hinted turn's way; with no left/right hint, the plan's.
        let sideways = matches!(hint, SearchHint::Left | SearchHint::Right);
        let way = if sideways { hint } else { self.params.gates[gate].search };
        self.search_dir = if way == SearchHint::Left { -1.0 } else { 1.0 };
        self.search_heading = self.pose.map(|p| p.yaw_rad);
        self.converge.reset();
        self.transition(now_s, MissionState::Search { gate, phase, since_s: now_s, progress: 0.0 });
    }

    pub(super) fn visible<'a>(&self, gate: usize, input: &StepInput<'a>) -> Option<&'a TagObservation> {
        let id = self.params.gates[gate].tag_id;
        input.tags.iter().find(|t| t.id == id)
    }

    /// How far right of its goal position the tag's centroid is, normalized units.
    fn off_centre(&self, gate: usize, tag: &TagObservation) -> Option<f64> {
        let desired = self.params.gates[gate].desired();
        crate::ibvs::features(&tag.corners, &desired).ok().map(|f| f.xg - desired.xg_star)
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn search(
        &mut self,
        now_s: f64,
        dt: f64,
        input: &StepInput,
        gate: usize,
        phase: SearchPhase,
        since_s: f64,
        progress: f64,
    ) -> BodyVelocitySetpoint {
        if let Some(tag) = self.visible(gate, input) {
            return self.search_found(now_s, dt, input, gate, tag, (phase, since_s, progress));
        }
        if now_s - since_s > self.params.search_timeout_s {
            let reason = format!(
                "tag {} not found within {:.0} s",
                self.params.gates[gate].tag_id, self.params.search_timeout_s
            );
            self.lost_tag(now_s, &reason);
            return BodyVelocitySetpoint::HOLD;
        }
        let (sp, step, limit) = match phase {
            SearchPhase::Relocate { sidesteps } => {
                return self.relocate(now_s, dt, input, gate, since_s, progress, sidesteps);
            }
            SearchPhase::Sidestep { away, sidesteps } => {
                let angle = self.sidestep_rad;
                return self.turn_then_relocate(now_s, dt, (gate, since_s, progress), phase, (away, angle, sidesteps));
            }
            SearchPhase::TurnToFix => {
                let (away, angle) = self.turn_to_fix;
                return self.turn_then_relocate(now_s, dt, (gate, since_s, progress), phase, (away, angle, 0));
            }
            SearchPhase::Hinted(hint) => self.hinted_turn(hint, dt),
            SearchPhase::FullTurn | SearchPhase::SecondTurn => self.hinted_turn(SearchHint::Unknown, dt),
        };
        let progress = progress + step;
        if progress < limit {
            self.state = MissionState::Search { gate, phase, since_s, progress };
            return sp;
        }
        match self.next_search_phase(now_s, gate, phase, since_s) {
            Some(next) => {
                self.transition(now_s, MissionState::Search { gate, phase: next, since_s, progress: 0.0 });
                sp
            }
            None => BodyVelocitySetpoint::HOLD,
        }
    }

    /// The searched-for tag is in view. Off-centre: keep turning toward it (the turn still
    /// counts toward the search); centred, or past the search's time limit: track it.
    fn search_found(
        &mut self,
        now_s: f64,
        dt: f64,
        input: &StepInput,
        gate: usize,
        tag: &TagObservation,
        (phase, since_s, progress): (SearchPhase, f64, f64),
    ) -> BodyVelocitySetpoint {
        let centring = self.params.search_centre_xg > 0.0 && now_s - since_s <= self.params.search_timeout_s;
        match self.off_centre(gate, tag) {
            Some(dx) if centring && dx.abs() > self.params.search_centre_xg => {
                let rate = self.params.search_yaw_rate_rad_s;
                let sp = yaw((CENTRE_GAIN_RAD_S * dx).clamp(-rate, rate));
                self.last_xg = Some(dx);
                let progress = progress + sp.yaw_rate_rad_s.abs() * dt;
                self.state = MissionState::Search { gate, phase, since_s, progress };
                sp
            }
            _ => {
                self.transition(now_s, MissionState::Track { gate, last_seen_s: now_s });
                self.track(now_s, input, gate, now_s)
            }
        }
    }

    /// A turning (or climbing) phase of the search: its setpoint, how far it gets in `dt`,
    /// and how far the phase goes. `Unknown` is the full turn, the way the hint pointed.
    fn hinted_turn(&self, hint: SearchHint, dt: f64) -> (BodyVelocitySetpoint, f64, f64) {
        let p = &self.params;
        match hint {
            SearchHint::Left => (yaw(-p.search_yaw_rate_rad_s), p.search_yaw_rate_rad_s * dt, p.hint_turn_rad),
            SearchHint::Right => (yaw(p.search_yaw_rate_rad_s), p.search_yaw_rate_rad_s * dt, p.hint_turn_rad),
            SearchHint::Up => (vertical(-p.vertical_speed_m_s), p.vertical_speed_m_s * dt, p.hint_vertical_m),
            SearchHint::Down => (vertical(p.vertical_speed_m_s), p.vertical_speed_m_s * dt, p.hint_vertical_m),
            SearchHint::Unknown => {
                // Keep turning the way the hint pointed, so the full turn continues it.
                let dir = self.search_dir;
                (yaw(dir * p.search_yaw_rate_rad_s), p.search_yaw_rate_rad_s * dt, std::f64::consts::TAU)
            }
        }
    }

    /// What follows a turning phase that ended without the tag: the full turn, a relocation
    /// for another view, or the lost-tag failsafe (`None`: the mission left the search).
    fn next_search_phase(&mut self, now_s: f64, gate: usize, phase: SearchPhase, since_s: f64) -> Option<SearchPhase> {
        let tag = self.params.gates[gate].tag_id;
        match phase {
            SearchPhase::Hinted(_) => Some(SearchPhase::FullTurn),
            SearchPhase::FullTurn if self.params.search_relocate_m > 0.0 => {
                let m = self.params.search_relocate_m;
                self.relocate_m = m;
                if let Some((bearing, distance)) = self.fix_from_here(gate) {
                    let side = if bearing < 0.0 { SearchHint::Left } else { SearchHint::Right };
                    self.turn_to_fix = (side, bearing.abs());
                    self.relocate_m = distance.min(FIX_MAX_LEG_M);
                    let (deg, d) = (bearing.to_degrees(), self.relocate_m);
                    let what = format!("flying {d:.1} m at {deg:.0}° back to where it was seen square on");
                    self.event(now_s, format!("tag {tag} not found after a full turn: {what}"));
                    return Some(SearchPhase::TurnToFix);
                }
                if let Some(look) = self.look_around(gate) {
                    let side = if look.heading_rad < 0.0 { SearchHint::Left } else { SearchHint::Right };
                    self.turn_to_fix = (side, look.heading_rad.abs());
                    self.relocate_m = self.params.search_look_around_m;
                    self.search_dir = look.turn_back;
                    let (deg, d) = (look.occluder_bearing_rad.to_degrees(), look.occluder_m);
                    let (to, m) = (look.heading_rad.to_degrees(), self.relocate_m);
                    let what = format!("something {d:.1} m away at {deg:.0}° may hide it: flying {m:.1} m at {to:.0}°");
                    self.event(now_s, format!("tag {tag} not found after a full turn: {what}"));
                    return Some(SearchPhase::TurnToFix);
                }
                self.event(now_s, format!("tag {tag} not found after a full turn: moving {m:.1} m for another view"));
                self.start_relocation(now_s, gate, since_s, 0);
                None
            }
            // (The relocation's own phases return before this.)
            SearchPhase::FullTurn
            | SearchPhase::SecondTurn
            | SearchPhase::Relocate { .. }
            | SearchPhase::TurnToFix
            | SearchPhase::Sidestep { .. } => {
                let turns = if phase == SearchPhase::SecondTurn { "two full turns" } else { "a full turn" };
                self.lost_tag(now_s, &format!("tag {tag} not found after {turns}"));
                None
            }
        }
    }

    /// A turn in place of `angle` toward `away` (`Left` or `Right`), then the relocation leg
    /// (again) from there: turning away from an obstacle the leg met (`Sidestep`), or
    /// toward where the tag was seen square on (`TurnToFix`).
    fn turn_then_relocate(
        &mut self,
        now_s: f64,
        dt: f64,
        (gate, since_s, progress): (usize, f64, f64),
        phase: SearchPhase,
        (away, angle, sidesteps): (SearchHint, f64, u8),
    ) -> BodyVelocitySetpoint {
        let rate = self.params.search_yaw_rate_rad_s;
        let progress = progress + rate * dt;
        if progress >= angle {
            self.start_relocation(now_s, gate, since_s, sidesteps);
        } else {
            self.state = MissionState::Search { gate, phase, since_s, progress };
        }
        yaw(if away == SearchHint::Left { -rate } else { rate })
    }

    /// Takes in a view of the tracked tag: taken nearly square on and near enough (where the
    /// features read its place well), it gives the point `z*` out on the tag's axis. The
    /// tag stands `an` ahead and `xg · an` right; its axis is turned from the camera's by
    /// minus the yaw feature.
    pub(super) fn note_tag_fix(&mut self, gate: usize, features: &crate::ibvs::FeatureState) {
        let (Some(pose), depth, turned) = (self.pose, features.q[2], features.q[3]) else { return };
        if turned.abs() > FIX_MAX_YAW_RAD || !(depth > 0.0 && depth < FIX_MAX_DEPTH_M) {
            return;
        }
        let (z, axis) = (self.params.gates[gate].z_star_m, -turned);
        let (north_m, east_m) = pose.to_local(depth - z * axis.cos(), features.xg * depth - z * axis.sin());
        self.tag_fix = Some(TagFix { gate, north_m, east_m });
    }

    /// Where the last fix of `gate`'s tag is from here: (bearing, rad, positive right;
    /// distance, m), unless there is none or the vehicle is already there.
    fn fix_from_here(&self, gate: usize) -> Option<(f64, f64)> {
        let fix = self.tag_fix.filter(|f| f.gate == gate)?;
        let (x, y) = self.pose?.to_body(fix.north_m, fix.east_m);
        let d = x.hypot(y);
        (d > FIX_MIN_M).then(|| (y.atan2(x), d))
    }

    /// The leg that looks past the nearest thing the memory holds ahead of where the search
    /// for `gate` began, on its hint's side (see `MissionParams::search_look_around_m`),
    /// unless it is off, there is no such thing, or no pose.
    fn look_around(&self, gate: usize) -> Option<LookAround> {
        let (pose, start) = (self.pose?, self.search_heading?);
        if self.params.search_look_around_m <= 0.0 || !self.avoidance_enabled {
            return None;
        }
        let memory = self.avoidance.memory();
        let ahead = |bearing: f64| wrap_pi(bearing + pose.yaw_rad - start);
        // Ahead of where the search began, on the hinted side (or either, without one).
        let (lo, hi) = match self.params.gates[gate].search {
            SearchHint::Left => (-LOOK_AROUND_SECTOR_RAD, LOOK_AROUND_OFF_HINT_RAD),
            SearchHint::Right => (-LOOK_AROUND_OFF_HINT_RAD, LOOK_AROUND_SECTOR_RAD),
            _ => (-LOOK_AROUND_SECTOR_RAD, LOOK_AROUND_SECTOR_RAD),
        };
        let (occluder_m, occluder_bearing_rad) = memory
            .body_points()
            .into_iter()
            .map(|(x, y)| (x.hypot(y), y.atan2(x)))
            .filter(|&(d, b)| d > 0.0 && (lo..=hi).contains(&ahead(b)))
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        // Square across the line to it, either way: the clear side first, then the one
        // nearer the search's first heading.
        let leg = self.params.search_look_around_m + memory.params().half_width_m;
        let rank = |h: f64| (memory.blocked_within(h, leg).is_some(), ahead(h).abs());
        let (right, left) = (wrap_pi(occluder_bearing_rad + FRAC_PI_2), wrap_pi(occluder_bearing_rad - FRAC_PI_2));
        let heading_rad = if rank(right) <= rank(left) { right } else { left };
        // Flown to its right, the thing is then on the left: the second turn goes left.
        let turn_back = if heading_rad == right { -1.0 } else { 1.0 };
        Some(LookAround { occluder_m, occluder_bearing_rad, heading_rad, turn_back })
    }

    /// A sidestep of the relocation leg: a turn in place of `search_sidestep_rad` toward
    /// `away`, or of the narrowest wider turn (in steps of half of it, to 90°) whose leg the
    /// memory shows clear, first toward `away` and then the other way; where none is, the
    /// plain turn toward `away`. After a full turn the memory holds what stands all round
    /// within its reach, so a second blocked leg is rarer than a second look would make it.
    fn sidestep(
        &mut self,
        now_s: f64,
        gate: usize,
        since_s: f64,
        away: SearchHint,
        sidesteps: u8,
    ) -> BodyVelocitySetpoint {
        let base = self.params.search_sidestep_rad;
        let memory = self.avoidance.memory();
        let length = self.relocate_m + memory.params().half_width_m;
        let other = if away == SearchHint::Left { SearchHint::Right } else { SearchHint::Left };
        let steps = ((std::f64::consts::FRAC_PI_2 - base) / (base / 2.0)).floor().max(0.0) as usize;
        let clear = |side: SearchHint, angle: f64| {
            let heading = if side == SearchHint::Left { -angle } else { angle };
            memory.params().enabled && memory.pose().is_some() && memory.blocking(heading, length).is_none()
        };
        let (side, angle) = [away, other]
            .into_iter()
            .flat_map(|side| (0..=steps).map(move |k| (side, base * (1.0 + 0.5 * k as f64))))
            .find(|&(side, angle)| clear(side, angle))
            .unwrap_or((away, base));
        self.sidestep_rad = angle;
        self.event(now_s, format!("relocation leg: turning {:.0}° {side:?}", angle.to_degrees()));
        let phase = SearchPhase::Sidestep { away: side, sidesteps };
        self.transition(now_s, MissionState::Search { gate, phase, since_s, progress: 0.0 });
        BodyVelocitySetpoint::HOLD
    }

    fn start_relocation(&mut self, now_s: f64, gate: usize, since_s: f64, sidesteps: u8) {
        self.relocation = RelocationLeg { since_s: now_s, clear_ahead: false, length_m: self.relocate_m };
        let phase = SearchPhase::Relocate { sidesteps };
        self.transition(now_s, MissionState::Search { gate, phase, since_s, progress: 0.0 });
    }

    /// The relocation leg: `search_relocate_m` forward, then the second full turn. With
    /// avoidance on, it flies only on a depth map captured since the leg began that decided
    /// nothing ahead, or only something left or right that the memory does not hold on the
    /// leg (it waits `RELOCATION_DEPTH_WAIT_S` for one, then turns where it stands); an
    /// obstacle ahead turns it aside ([`Mission::sidestep`]), at most
    /// `MAX_SIDESTEPS` times, and the leg starts again from there. Without avoidance it
    /// flies blind, as the rest of that variant does.
    #[allow(clippy::too_many_arguments)]
    fn relocate(
        &mut self,
        now_s: f64,
        dt: f64,
        input: &StepInput,
        gate: usize,
        since_s: f64,
        progress: f64,
        sidesteps: u8,
    ) -> BodyVelocitySetpoint {
        let leg = self.relocation;
        let fresh = input.obstacle.filter(|r| self.avoidance_enabled && r.frame_time_s >= leg.since_s);
        let mut end = None;
        // What the memory holds on the leg counts as an obstacle ahead (a post beside the
        // vehicle that the turn brought in front of it, too near for the map to show).
        let remaining = (leg.length_m - progress).max(0.0);
        let memory = self.avoidance.memory();
        let on_leg = memory.blocking(0.0, remaining + memory.params().half_width_m);
        // What the map shows left or right, when the memory (fed by the same map) holds
        // nothing on the leg, stands beside it: the leg passes it.
        let passes_beside = memory.params().enabled && on_leg.is_none();
        if self.avoidance_enabled
            && leg.clear_ahead
            && let Some((d, across)) = on_leg
        {
            self.event(now_s, format!("memory: something {d:.1} m ahead on the relocation leg"));
            self.relocation.clear_ahead = false;
            if sidesteps < MAX_SIDESTEPS {
                let away = if across > 0.0 { SearchHint::Left } else { SearchHint::Right };
                return self.sidestep(now_s, gate, since_s, away, sidesteps + 1);
            }
            end = Some("something remembered on the relocation leg again: turning here".to_string());
        }
        if let Some(report) = fresh.filter(|_| end.is_none()) {
            let beside = matches!(report.side, ObstacleSide::Left | ObstacleSide::Right) && passes_beside;
            if report.side == ObstacleSide::Clear || beside {
                self.relocation.clear_ahead = true;
            } else if sidesteps < MAX_SIDESTEPS {
                let away = away_from(report, self.params.gates[gate].search);
                self.event(now_s, format!("obstacle {} on the relocation leg", report.side));
                return self.sidestep(now_s, gate, since_s, away, sidesteps + 1);
            } else {
                end = Some(format!("obstacle {} on the relocation leg again: turning here", report.side));
            }
        }
        let waiting = self.avoidance_enabled && !self.relocation.clear_ahead;
        if waiting && now_s - leg.since_s > RELOCATION_DEPTH_WAIT_S {
            end = Some("no depth map for the relocation leg: turning here".into());
        }
        let progress = if waiting { progress } else { progress + self.params.relocate_speed_m_s * dt };
        if end.is_some() || progress >= leg.length_m {
            if let Some(why) = end {
                self.event(now_s, why);
            }
            self.transition(
                now_s,
                MissionState::Search { gate, phase: SearchPhase::SecondTurn, since_s, progress: 0.0 },
            );
            return BodyVelocitySetpoint::HOLD;
        }
        self.state = MissionState::Search { gate, phase: SearchPhase::Relocate { sidesteps }, since_s, progress };
        if waiting {
            BodyVelocitySetpoint::HOLD
        } else {
            BodyVelocitySetpoint { forward_m_s: self.params.relocate_speed_m_s, ..BodyVelocitySetpoint::HOLD }
        }
    }
}

/// Yaw rate per normalized unit of centroid offset while a search centres a found tag,
/// rad/s (an offset of 0.5, near the image edge, turns at the search rate or more).
const CENTRE_GAIN_RAD_S: f64 = 1.5;

/// Turns the relocation leg makes away from obstacles before it gives up on going further.
const MAX_SIDESTEPS: u8 = 2;
/// How long the relocation leg waits for a depth map captured since it began, s (the
/// paper's MiDaS delivers one in about 0.5 s at 4 Hz with 0.25 s latency).
const RELOCATION_DEPTH_WAIT_S: f64 = 1.0;

/// Which way to turn from an obstacle the depth network decided on: away from its side;
/// for one ahead, away from its mask's centroid (or against the plan's hint without one).
fn away_from(report: &ObstacleReport, hint: SearchHint) -> SearchHint {
    match report.side {
        ObstacleSide::Left => SearchHint::Right,
        ObstacleSide::Right => SearchHint::Left,
        ObstacleSide::Center | ObstacleSide::Clear => {
            let a = &report.analysis;
            match a.centroid_px {
                Some((x, _)) if x < a.width as f64 / 2.0 => SearchHint::Right,
                Some(_) => SearchHint::Left,
                None if hint == SearchHint::Left => SearchHint::Right,
                None => SearchHint::Left,
            }
        }
    }
}

/// A relocation leg that looks past something near (`Mission::look_around`): the thing
/// (distance, m; bearing, rad, positive right) and the leg's heading, all from the nose at
/// the full turn's end, and which way the second turn goes (-1 left, +1 right).
struct LookAround {
    occluder_m: f64,
    occluder_bearing_rad: f64,
    heading_rad: f64,
    turn_back: f64,
}

/// How far either side of the search's first heading something near counts as what may
/// hide the tag, rad (100°: the next gate is ahead or beside, not behind).
const LOOK_AROUND_SECTOR_RAD: f64 = 1.745;
/// With a left or right hint, how far to the other side, rad (15°).
const LOOK_AROUND_OFF_HINT_RAD: f64 = 0.26;

/// An angle in (-π, π].
fn wrap_pi(a: f64) -> f64 {
    let a = a.rem_euclid(std::f64::consts::TAU);
    if a > std::f64::consts::PI { a - std::f64::consts::TAU } else { a }
}

/// Where the vehicle would stand square in front of a gate's tag (see `note_tag_fix`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct TagFix {
    gate: usize,
    north_m: f64,
    east_m: f64,
}

/// A view of the tag turned more than this from square on gives no fix, rad (the area
/// shrinks and the depth read from it grows: 30 % long at 37°).
const FIX_MAX_YAW_RAD: f64 = 0.35;
/// Nor does one from farther than this, m.
const FIX_MAX_DEPTH_M: f64 = 4.0;
/// Nearer the fix than this, the relocation leg flies as without one, m.
const FIX_MIN_M: f64 = 0.4;
/// The longest relocation leg toward a fix, m.
const FIX_MAX_LEG_M: f64 = 3.0;
