//! The legs of the switching law: take off, track (with avoidance first), avoid,
//! pass a gate.

use crate::avoidance::{AvoidanceCommand, Manoeuvre};
use crate::frames::BodyVelocitySetpoint;

use super::*;

impl Mission {
    pub(super) fn climb(&self) -> BodyVelocitySetpoint {
        BodyVelocitySetpoint { down_m_s: -self.params.vertical_speed_m_s, ..BodyVelocitySetpoint::HOLD }
    }

    pub(super) fn track(
        &mut self,
        now_s: f64,
        input: &StepInput,
        gate: usize,
        last_seen_s: f64,
    ) -> BodyVelocitySetpoint {
        let servo = self
            .visible(gate, input)
            .and_then(|t| self.controllers[gate].step_filtered(now_s, &t.corners, &mut self.yaw_filter).ok());
        let Some(servo) = servo else {
            if now_s - last_seen_s > self.params.lost_target_s {
                let hint = match self.last_xg {
                    Some(x) if x < 0.0 => SearchHint::Left,
                    Some(_) => SearchHint::Right,
                    None => self.params.gates[gate].search,
                };
                self.event(now_s, format!("lost tag {}", self.params.gates[gate].tag_id));
                self.start_search_with(now_s, gate, hint);
            }
            return BodyVelocitySetpoint::HOLD;
        };
        self.last_xg = Some(servo.features.xg);
        self.note_tag_fix(gate, &servo.features);
        self.state = MissionState::Track { gate, last_seen_s: now_s };
        self.pending.ibvs = Some(servo);

        // Avoidance first: a decided obstacle preempts the servo. Near the gate only a mover
        // does (the static rule would take the gate's surroundings for obstacles).
        let far_enough = servo.features.q[2] > self.params.avoid_beyond_tag_m;
        if self.avoidance_enabled
            && let Some(report) = input.obstacle
            && let Some(manoeuvre) = if far_enough {
                self.avoidance.on_report(now_s, report)
            } else {
                self.avoidance.on_report_motion(now_s, report)
            }
        {
            let what = match manoeuvre {
                Manoeuvre::Yield => format!("a mover ({:?})", self.avoidance.motion()),
                _ => format!("obstacle {}", report.side),
            };
            self.event(now_s, format!("{what}: {manoeuvre:?}"));
            self.transition(now_s, MissionState::Avoid { gate, manoeuvre });
            return self.avoid(now_s, gate);
        }

        if self.converge.update(now_s, servo.error_norm) {
            let start_altitude_m = input.vehicle.altitude_m;
            self.converge.reset();
            self.transition(
                now_s,
                MissionState::Pass { gate, phase: PassPhase::Climb, since_s: now_s, start_altitude_m },
            );
            return self.pass(now_s, input, gate, PassPhase::Climb, now_s, start_altitude_m);
        }
        let mut sp: BodyVelocitySetpoint = servo.twist.into();
        if self.avoidance_enabled && far_enough {
            // Keep the motion where the depth network looks.
            let lateral = self.params.motion_in_view_rad.tan() * sp.forward_m_s.max(0.0);
            sp.right_m_s = sp.right_m_s.clamp(-lateral, lateral);
            self.guard_blind_sides(&mut sp);
        }
        sp
    }

    pub(super) fn avoid(&mut self, now_s: f64, gate: usize) -> BodyVelocitySetpoint {
        match self.avoidance.command(now_s) {
            AvoidanceCommand::Manoeuvre { setpoint, manoeuvre } => {
                if let MissionState::Avoid { manoeuvre: Manoeuvre::Yield, .. } = self.state
                    && manoeuvre != Manoeuvre::Yield
                {
                    // The yield is over: the manoeuvre it interrupted goes on.
                    self.event(now_s, format!("yield over: resuming {manoeuvre:?}"));
                    self.transition(now_s, MissionState::Avoid { gate, manoeuvre });
                }
                setpoint
            }
            AvoidanceCommand::Completed { manoeuvre } => {
                self.event(now_s, "avoidance UNLOCKED".into());
                // The tag is now on the side we turned away from (a back-off keeps the
                // heading of the turn whose leg it stopped).
                let turned = match manoeuvre {
                    Manoeuvre::BackOff => self.avoidance.stopped_turn().unwrap_or(Manoeuvre::Hold),
                    m => m,
                };
                let hint = match turned {
                    Manoeuvre::TurnRightThenForward => SearchHint::Left,
                    Manoeuvre::TurnLeftThenForward => SearchHint::Right,
                    Manoeuvre::Hold | Manoeuvre::BackOff | Manoeuvre::Yield => self.params.gates[gate].search,
                };
                self.start_search_with(now_s, gate, hint);
                BodyVelocitySetpoint::HOLD
            }
            AvoidanceCommand::Free => {
                self.start_search(now_s, gate);
                BodyVelocitySetpoint::HOLD
            }
        }
    }

    pub(super) fn pass(
        &mut self,
        now_s: f64,
        input: &StepInput,
        gate: usize,
        phase: PassPhase,
        since_s: f64,
        start_altitude_m: f64,
    ) -> BodyVelocitySetpoint {
        self.see_opening(now_s, input, gate, phase, since_s);
        let v = input.vehicle;
        let g = &self.params.gates[gate];
        let (climb, distance) = (g.climb_m, g.pass_distance_m);
        let p = &self.params;
        let elapsed = now_s - since_s;
        // Vertical legs end on altitude, with a time cap in case the estimate stalls.
        let vertical_cap_s = 3.0 * climb / p.vertical_speed_m_s.min(p.pass_climb_speed_m_s) + 1.0;
        let pass_altitude_m = start_altitude_m + climb;
        let next = match phase {
            PassPhase::Climb
                if climb <= 0.0
                    || v.altitude_m >= pass_altitude_m - PASS_ALTITUDE_TOLERANCE_M
                    || elapsed > vertical_cap_s =>
            {
                // With depth maps, the climb's end waits to centre on the opening (and, with
                // the moving-obstacle rule, checks it).
                let centring = self.params.pass_centre_on_opening;
                let watching = self.avoidance.motion_params().enabled;
                let wait = self.avoidance_enabled && (centring || watching);
                Some(if wait { PassPhase::Wait } else { PassPhase::Forward })
            }
            PassPhase::Wait => match self.wait_verdict(now_s, input, gate, since_s) {
                Opening::Clear if elapsed > WAIT_BEFORE_RESERVO_S => {
                    // Hovering blind on the estimate has moved the vehicle off the gate's
                    // axis: down to the tag, servo again, climb again.
                    self.event(now_s, format!("gate {}: the opening is clear; servoing to the tag again", gate + 1));
                    self.start_search_with(now_s, gate, SearchHint::Down);
                    return BodyVelocitySetpoint::HOLD;
                }
                Opening::Clear => Some(PassPhase::Forward),
                Opening::Unknown | Opening::Blocked => {
                    let wait = self.avoidance.motion_params().gate_wait_s;
                    if elapsed > wait {
                        let reason = format!("gate {} opening still blocked after {wait:.0} s", gate + 1);
                        self.event(now_s, reason.clone());
                        self.transition(now_s, MissionState::Land { outcome: Outcome::GateBlocked(reason) });
                        return BodyVelocitySetpoint::HOLD;
                    }
                    None
                }
            },
            PassPhase::Forward if elapsed >= distance / p.pass_speed_m_s => {
                self.gates_flown += 1;
                Some(PassPhase::Descend)
            }
            PassPhase::Descend if climb <= 0.0 || v.altitude_m <= start_altitude_m || elapsed > vertical_cap_s => {
                // A landing put off in the pass starts once the vehicle has come to rest
                // beyond the gate: at the forward leg's end it still coasts (PX4's velocity
                // loop lags), and PX4's land mode holds where it began, 0.3-0.5 m short of
                // where the leg would have stopped, close enough to the frame to touch it
                // on the way down.
                if let Some(outcome) = self.land_after_pass.take() {
                    self.transition(now_s, MissionState::Land { outcome });
                    return BodyVelocitySetpoint::HOLD;
                }
                if gate + 1 < self.params.gates.len() {
                    self.start_search(now_s, gate + 1);
                } else {
                    self.transition(now_s, MissionState::Land { outcome: Outcome::Completed });
                }
                return BodyVelocitySetpoint::HOLD;
            }
            _ => None,
        };
        let phase = match next {
            Some(n) => {
                self.transition(now_s, MissionState::Pass { gate, phase: n, since_s: now_s, start_altitude_m });
                n
            }
            None => phase,
        };
        let p = &self.params;
        // The climb slows as it nears the pass altitude and the forward leg holds it, both
        // on PX4's height estimate (range-aided, so it does not wander): a climb at full
        // speed to the altitude and then zero vertical velocity overshot by about 0.13 m
        // (PX4's velocity loop lags) and let the vertical velocity estimate's error carry
        // the vehicle up or down through the leg, into the opening's top bar.
        let error_m = pass_altitude_m - v.altitude_m;
        let v_max = p.vertical_speed_m_s;
        match phase {
            PassPhase::Climb if climb > 0.0 => {
                let up_max = p.pass_climb_speed_m_s;
                let mut sp = vertical(-(PASS_ALTITUDE_GAIN * error_m).clamp(PASS_MIN_CLIMB_M_S.min(up_max), up_max));
                // While the tag is still in view (it slides down the image as the vehicle
                // climbs), its centroid holds the vehicle on the gate's axis: the estimate's
                // sideways drift is seen and undone, not flown blind.
                if let Some(servo) = self
                    .visible(gate, input)
                    .and_then(|t| self.controllers[gate].step_filtered(now_s, &t.corners, &mut self.yaw_filter).ok())
                {
                    let limit = self.controllers[gate].params().saturation.lateral_m_s;
                    sp.right_m_s = (PASS_LATERAL_GAIN * servo.error[0]).clamp(-limit, limit);
                } else {
                    sp.right_m_s = self.opening_lateral(now_s);
                }
                sp
            }
            PassPhase::Climb => BodyVelocitySetpoint::HOLD,
            // Hold the pass altitude in front of the opening, and back away from what stands
            // in it when the hover has drifted nearer than the goal distance. While the gate
            // check sees something in the opening, the opening the maps show is not the
            // gate's (a person in it leaves two gaps, and centring on one of them takes the
            // vehicle behind a post): the wait holds still.
            PassPhase::Wait => {
                let near = self.opening_ahead_m.is_some_and(|d| d < self.params.gates[gate].z_star_m - WAIT_DRIFT_M);
                let blocked = self.opening_seen.is_some_and(|(t, n)| t >= since_s && n == 0);
                BodyVelocitySetpoint {
                    forward_m_s: if near { -WAIT_BACK_M_S } else { 0.0 },
                    right_m_s: if blocked { 0.0 } else { self.opening_lateral(now_s) },
                    ..vertical((-PASS_ALTITUDE_GAIN * error_m).clamp(-v_max, v_max))
                }
            }
            PassPhase::Forward => BodyVelocitySetpoint {
                forward_m_s: p.pass_speed_m_s,
                right_m_s: self.opening_lateral(now_s),
                down_m_s: if climb > 0.0 { (-PASS_ALTITUDE_GAIN * error_m).clamp(-v_max, v_max) } else { 0.0 },
                ..BodyVelocitySetpoint::HOLD
            },
            PassPhase::Descend => vertical(p.vertical_speed_m_s),
        }
    }
}

impl Mission {
    /// The wait's verdict: the moving-obstacle rule's gate check (clear when that rule is
    /// off), and clear only once centred on the opening, after `OPENING_ALIGN_MAX_S` of
    /// centring, or once no map has shown it for `OPENING_NOT_SEEN_S` (the forward leg
    /// then flies on the estimate, as before this hold).
    fn wait_verdict(&mut self, now_s: f64, input: &StepInput, gate: usize, since_s: f64) -> Opening {
        let check = if self.avoidance.motion_params().enabled {
            self.opening(now_s, input, gate, since_s)
        } else {
            Opening::Clear
        };
        if check != Opening::Clear || !self.params.pass_centre_on_opening {
            return check;
        }
        match self.opening_error(now_s).filter(|_| self.last_opening.is_some_and(|f| f.time_s >= since_s)) {
            Some(e) if e.abs() <= OPENING_CENTRED_M => Opening::Clear,
            // Not centred in time: the forward leg goes on centring while it sees the posts.
            Some(_) if now_s - since_s >= OPENING_ALIGN_MAX_S => Opening::Clear,
            Some(_) => Opening::Unknown,
            None if now_s - since_s >= OPENING_NOT_SEEN_S => Opening::Clear,
            None => Opening::Unknown,
        }
    }

    /// Takes in the opening a fresh depth map shows (in a pass), placed with the gate's
    /// known width at the distance the pass expects it: the goal distance z* at the climb
    /// (the servo stopped there), less what the forward leg has flown. A view taken nearer
    /// than `OPENING_MIN_DISTANCE_M` is not used: from there the posts are beside the
    /// view, and what a map shows between them is the room beyond the gate.
    fn see_opening(&mut self, now_s: f64, input: &StepInput, gate: usize, phase: PassPhase, since_s: f64) {
        if phase == PassPhase::Climb && self.pass_origin.is_none_or(|(t, _)| t != since_s) {
            self.pass_origin = Some((since_s, self.pose));
        }
        let Some(view) = input.obstacle.and_then(|r| r.opening.map(|o| (r.frame_time_s, o))) else {
            return;
        };
        let g = &self.params.gates[gate];
        let flown = match (self.pass_origin.and_then(|(_, o)| o), self.pose) {
            (Some(origin), Some(now)) => origin.to_body(now.north_m, now.east_m).0.max(0.0),
            _ if phase == PassPhase::Forward => self.params.pass_speed_m_s * (now_s - since_s),
            _ => 0.0,
        };
        let distance_m = g.z_star_m - flown;
        if distance_m < OPENING_MIN_DISTANCE_M {
            return;
        }
        if let Some(centre_m) = view.1.centre_m(g.opening_width_m, distance_m) {
            self.last_opening = Some(OpeningFix { time_s: view.0, centre_m, at: self.pose });
        }
    }

    /// How far right of the vehicle the opening last seen is now, m, if seen within
    /// `OPENING_FRESH_S`: placed in the local frame at the estimated pose of the step its
    /// map arrived in, so that the motion since that step (the maps come 0.1-0.3 s apart)
    /// is taken out. The motion during the map's own latency, from its capture to that
    /// step, is not: the mission keeps no pose history.
    fn opening_error(&self, now_s: f64) -> Option<f64> {
        let fix = self.last_opening.filter(|f| now_s - f.time_s <= OPENING_FRESH_S)?;
        Some(match (fix.at, self.pose) {
            (Some(at), Some(now)) => {
                let (s, c) = at.yaw_rad.sin_cos();
                now.to_body(at.north_m - s * fix.centre_m, at.east_m + c * fix.centre_m).1
            }
            _ => fix.centre_m,
        })
    }

    /// The lateral command of a pass once the tag is below the view: toward the centre of
    /// the opening the depth maps show ([`crate::avoidance::opening_of`]), nothing when
    /// they show none.
    fn opening_lateral(&self, now_s: f64) -> f64 {
        let e = self.opening_error(now_s).filter(|_| self.params.pass_centre_on_opening);
        e.map_or(0.0, |e| (OPENING_GAIN * e).clamp(-OPENING_LIMIT_M_S, OPENING_LIMIT_M_S))
    }
}

/// A gate's opening seen in a pass: its centre right of the camera when seen, m, and the
/// estimated pose it was seen from, when the link gives one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct OpeningFix {
    pub time_s: f64,
    pub centre_m: f64,
    pub at: Option<crate::avoidance::LocalPose>,
}

/// What the depth maps show of a gate's opening at the climb's end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Opening {
    /// No fresh map yet, or the last ones disagree.
    Unknown,
    Clear,
    Blocked,
}

impl Mission {
    /// The gate check at the climb's end: something nearer than the gate's plane plus
    /// `opening_margin_m`, straight ahead ([`crate::avoidance::AHEAD_WINDOW`]), stands in
    /// the opening, or the watch sees something walk toward the line. Clear takes `clear_reports` maps in a row taken since the wait began
    /// (the climb's maps looked at the panel); one blocked map starts the count again.
    fn opening(&mut self, now_s: f64, input: &StepInput, gate: usize, since_s: f64) -> Opening {
        let p = *self.avoidance.motion_params();
        let Some(report) = input.obstacle.filter(|r| r.frame_time_s >= since_s) else {
            return Opening::Unknown;
        };
        if self.opening_seen.is_some_and(|(t, _)| t >= report.frame_time_s) {
            return Opening::Unknown;
        }
        let gate_m = self.params.gates[gate].z_star_m + p.opening_margin_m;
        // Something in the opening, or something walking toward it.
        let moving = self.avoidance.observe(now_s, report).is_mover();
        self.opening_ahead_m = report.watch.ahead_inverse_depth.map(|a| p.inverse_depth_scale / a.max(1e-9));
        let near = moving || report.watch.ahead_inverse_depth.is_some_and(|a| a > p.inverse_depth_scale / gate_m);
        let clear_run = match self.opening_seen {
            Some((t, n)) if t >= since_s && !near => n + 1,
            _ if near => 0,
            _ => 1,
        };
        if near && self.opening_seen.is_none_or(|(t, n)| t < since_s || n > 0) {
            self.event(now_s, format!("gate {}: something stands in the opening; waiting", gate + 1));
        }
        self.opening_seen = Some((report.frame_time_s, clear_run));
        if near {
            Opening::Blocked
        } else if clear_run >= p.clear_reports.max(p.min_reports).max(1) {
            // As many clear maps as the watch needs to tell something walking in.
            Opening::Clear
        } else {
            Opening::Unknown
        }
    }
}

/// A waiting vehicle nearer than the goal distance less this to what is ahead backs away
/// from it at `WAIT_BACK_M_S`, m.
const WAIT_DRIFT_M: f64 = 0.15;
const WAIT_BACK_M_S: f64 = 0.15;

/// A wait at a gate longer than this ends with a new servo to the tag before the pass
/// (the hover drifts on the estimate), s.
const WAIT_BEFORE_RESERVO_S: f64 = 2.0;

/// Gain of the gate pass's altitude law on the height estimate, 1/s.
const PASS_ALTITUDE_GAIN: f64 = 1.5;
/// Gain of the climb's lateral hold on the tag's centroid (`e_xn`, m), 1/s: faster than
/// the servo's λ, since the tag is in view for only part of the climb.
const PASS_LATERAL_GAIN: f64 = 1.5;
/// Gain of the pass's lateral hold on the opening's centre in the depth map, 1/s (the maps
/// come at 4-10 Hz, 0.1-0.3 s late: more would overshoot).
const OPENING_GAIN: f64 = 1.2;
/// The most sideways speed that hold asks for, m/s.
const OPENING_LIMIT_M_S: f64 = 0.25;
/// An opening seen longer ago than this steers nothing, s.
const OPENING_FRESH_S: f64 = 0.6;
/// Openings are read from at least this far from the gate's plane, m: nearer, a 1 m
/// opening is wider than the camera's 0.96 rad view.
const OPENING_MIN_DISTANCE_M: f64 = 1.0;
/// The wait at the climb's end goes on until the opening's centre is this near the
/// camera's axis, m...
const OPENING_CENTRED_M: f64 = 0.06;
/// ...or no map has shown the opening for this long since the wait began, s...
const OPENING_NOT_SEEN_S: f64 = 0.6;
/// ...or it has centred this long, s.
const OPENING_ALIGN_MAX_S: f64 = 1.5;
/// The climb ends this close to the pass altitude, m.
const PASS_ALTITUDE_TOLERANCE_M: f64 = 0.03;
/// The slowest the climb gets near its end, m/s (so that it ends).
const PASS_MIN_CLIMB_M_S: f64 = 0.1;

pub(super) fn yaw(rate: f64) -> BodyVelocitySetpoint {
    BodyVelocitySetpoint { yaw_rate_rad_s: rate, ..BodyVelocitySetpoint::HOLD }
}

pub(super) fn vertical(down_m_s: f64) -> BodyVelocitySetpoint {
    BodyVelocitySetpoint { down_m_s, ..BodyVelocitySetpoint::HOLD }
}
