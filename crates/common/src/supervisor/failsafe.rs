//! The failsafe policy as one prioritized table, in PX4 commander's manner
//! (`src/modules/commander/failsafe/`): every watchdog and stale-data rule is a row with
//! its condition, the one setting that times it, its action and what clears it. Each cycle
//! the loop reports which conditions hold; the most severe action among them decides, a more
//! severe one always overrides a milder one already taken, and a latched action is left only
//! by an operator's command. Pure: time is passed in.
//!
//! | condition | setting | action | cleared by |
//! |---|---|---|---|
//! | setpoints stale: no new command from the control loop reached the PX4 link | `runtime.setpoint_stale_s` (0.5 s) | hold (zero velocity) | the condition (a new command) |
//! | depth late: tracking a tag with depth running and no depth result | `runtime.depth_hold_s` (1 s) | hold (zero velocity) | the condition (a depth result) |
//! | camera stalled: no new frame | `runtime.camera_stall_s` (0.5 s) | `mission.failsafe` (land, or hold) | an operator command |
//! | depth stalled: a gate being flown with depth running and no depth result | `runtime.depth_stall_s` (3 s) | `mission.failsafe` (land, or hold) | an operator command |
//! | autopilot heartbeat lost | `runtime.heartbeat_timeout_s` (3 s) | land | an operator command |
//! | a worker thread of the runtime failed | (at once) | land | an operator command |
//! | vehicle flipped: roll or pitch beyond the limit | `runtime.flip_tilt_deg` (70°) | kill (force disarm) | an operator command |
//!
//! Actions are ordered by severity, [`Action::Hold`] < [`Action::Land`] < [`Action::Kill`].
//! A hold taken for a camera stall is so overridden by a landing when the autopilot's
//! heartbeat is then lost, and a landing is never softened into a hold.

use crate::config::RuntimeSection;
use crate::mission::FailsafeAction;

pub use crate::mission::SafetyAction as Action;

impl From<FailsafeAction> for Action {
    fn from(a: FailsafeAction) -> Action {
        match a {
            FailsafeAction::Hold => Action::Hold,
            FailsafeAction::Land => Action::Land,
        }
    }
}

/// A condition the table watches. The order is the table's, which breaks ties between
/// rows of the same action (the first named gives the reason).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Condition {
    SetpointsStale,
    DepthLate,
    HeartbeatLost,
    CameraStalled,
    DepthStalled,
    WorkerFailed,
    Flipped,
}

impl Condition {
    /// Every condition, in the table's order.
    pub const ALL: [Condition; 7] = [
        Condition::SetpointsStale,
        Condition::DepthLate,
        Condition::HeartbeatLost,
        Condition::CameraStalled,
        Condition::DepthStalled,
        Condition::WorkerFailed,
        Condition::Flipped,
    ];

    fn index(self) -> usize {
        self as usize
    }
}

/// What leaves an action once taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clear {
    /// The condition clearing (stale data that fresh data replaces).
    WhenConditionClears,
    /// Only an operator's command.
    ByOperator,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub condition: Condition,
    /// The setting that times it, by its name in the mission file (`None`: at once).
    pub setting: Option<&'static str>,
    /// The setting's value, s (or degrees for the tilt).
    pub limit: f64,
    pub action: Action,
    pub clear: Clear,
}

impl Row {
    /// Whether a timed row's condition holds after `age` (s, or degrees for the tilt).
    pub fn exceeded(&self, age: f64) -> bool {
        age > self.limit
    }

    /// Why the action was taken, for the operator and the event log.
    pub fn reason(&self) -> String {
        match self.condition {
            Condition::SetpointsStale => format!("setpoints stale (no command for {:.1} s)", self.limit),
            Condition::DepthLate => "depth late: holding still while tracking".into(),
            Condition::HeartbeatLost => format!("autopilot heartbeat lost for {:.0} s", self.limit),
            Condition::CameraStalled => format!("camera stalled (no frame for {:.1} s)", self.limit),
            Condition::DepthStalled => format!("depth stalled (no result for {:.1} s)", self.limit),
            Condition::WorkerFailed => "a worker thread failed".into(),
            Condition::Flipped => format!("vehicle flipped (tilt beyond {:.0} deg)", self.limit),
        }
    }
}

/// The table: one row per condition, in [`Condition::ALL`]'s order.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    rows: Vec<Row>,
}

impl Table {
    /// The rows for a mission: `[runtime]`'s settings, and `mission.failsafe` for the two
    /// stalls whose landing the operator may prefer as a hover.
    pub fn new(r: &RuntimeSection, stall_action: FailsafeAction) -> Table {
        let stall = Action::from(stall_action);
        let row = |condition, setting, limit, action, clear| Row { condition, setting, limit, action, clear };
        use Clear::{ByOperator, WhenConditionClears};
        Table {
            rows: vec![
                row(
                    Condition::SetpointsStale,
                    Some("runtime.setpoint_stale_s"),
                    r.setpoint_stale_s,
                    Action::Hold,
                    WhenConditionClears,
                ),
                row(
                    Condition::DepthLate,
                    Some("runtime.depth_hold_s"),
                    r.depth_hold_s,
                    Action::Hold,
                    WhenConditionClears,
                ),
                row(
                    Condition::HeartbeatLost,
                    Some("runtime.heartbeat_timeout_s"),
                    r.heartbeat_timeout_s,
                    Action::Land,
                    ByOperator,
                ),
                row(Condition::CameraStalled, Some("runtime.camera_stall_s"), r.camera_stall_s, stall, ByOperator),
                row(Condition::DepthStalled, Some("runtime.depth_stall_s"), r.depth_stall_s, stall, ByOperator),
                row(Condition::WorkerFailed, None, 0.0, Action::Land, ByOperator),
                row(Condition::Flipped, Some("runtime.flip_tilt_deg"), r.flip_tilt_deg, Action::Kill, ByOperator),
            ],
        }
    }

    pub fn rows(&self) -> &[Row] {
        &self.rows
    }

    pub fn row(&self, c: Condition) -> &Row {
        &self.rows[c.index()]
    }

    /// The limit of a timed row: the condition holds once `age_s` exceeds it.
    pub fn exceeded(&self, c: Condition, age_s: f64) -> bool {
        self.row(c).exceeded(age_s)
    }
}

/// A set of conditions (which hold now).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Active(u16);

impl Active {
    pub fn with(mut self, c: Condition, holds: bool) -> Active {
        if holds {
            self.0 |= 1 << c.index();
        }
        self
    }

    pub fn contains(self, c: Condition) -> bool {
        self.0 & (1 << c.index()) != 0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// What the table decides in one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The action in force: the latched one, or a milder self-clearing one above none.
    pub action: Option<Action>,
    /// A latching action to take now (more severe than the one latched before), with the
    /// row that asks for it.
    pub escalate: Option<(Action, Condition)>,
}

/// The table's state: the latched action and the row that latched it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Failsafes {
    latched: Option<(Action, Condition)>,
}

impl Failsafes {
    /// The action latched so far (left only by [`Failsafes::operator_command`]).
    pub fn latched(&self) -> Option<(Action, Condition)> {
        self.latched
    }

    /// One cycle: the most severe active row decides. A latching row more severe than the
    /// latched action is returned in `escalate`; the caller applies it and, if the mission
    /// took it, confirms with [`Failsafes::latch`] (a mission on the ground takes none, and
    /// the row asks again next cycle).
    pub fn decide(&self, table: &Table, active: Active) -> Decision {
        let latched = self.latched.map(|(a, _)| a);
        let mut worst: Option<&Row> = None;
        let mut worst_latching: Option<&Row> = None;
        for row in table.rows().iter().filter(|r| active.contains(r.condition)) {
            if worst.is_none_or(|w| row.action > w.action) {
                worst = Some(row);
            }
            if row.clear == Clear::ByOperator && worst_latching.is_none_or(|w| row.action > w.action) {
                worst_latching = Some(row);
            }
        }
        let escalate = worst_latching.filter(|r| latched.is_none_or(|l| r.action > l)).map(|r| (r.action, r.condition));
        let action = match (latched, worst.map(|r| r.action)) {
            (Some(l), Some(w)) => Some(l.max(w)),
            (l, w) => l.or(w),
        };
        Decision { action, escalate }
    }

    /// The mission took `action` for `condition`.
    pub fn latch(&mut self, action: Action, condition: Condition) {
        if self.latched.is_none_or(|(l, _)| action > l) {
            self.latched = Some((action, condition));
        }
    }

    /// An operator's command (start, abort, land, kill): the only way back from a latched
    /// failsafe. Conditions that still hold raise it again on the next cycle.
    pub fn operator_command(&mut self) {
        self.latched = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Table {
        Table::new(&RuntimeSection::default(), FailsafeAction::Hold)
    }

    /// Runs `first` then both `first` and `second`, latching what escalates: the action in
    /// force and the latched one must then be the more severe of the two rows', whichever
    /// came first; a self-clearing row never latches.
    #[test]
    fn every_pair_in_both_orders_ends_at_the_more_severe_action() {
        let t = table();
        for a in Condition::ALL {
            for b in Condition::ALL {
                let mut f = Failsafes::default();
                for active in [Active::default().with(a, true), Active::default().with(a, true).with(b, true)] {
                    let d = f.decide(&t, active);
                    if let Some((action, c)) = d.escalate {
                        f.latch(action, c);
                    }
                }
                let (ra, rb) = (t.row(a), t.row(b));
                let want = ra.action.max(rb.action);
                let d = f.decide(&t, Active::default().with(a, true).with(b, true));
                assert_eq!(d.action, Some(want), "{a:?} then {b:?}");
                assert_eq!(d.escalate, None, "{a:?} then {b:?}: nothing left to escalate");
                let latching = [ra, rb].into_iter().filter(|r| r.clear == Clear::ByOperator).map(|r| r.action).max();
                assert_eq!(f.latched().map(|(l, _)| l), latching, "{a:?} then {b:?}: latched");
                // Both conditions clear: a latched action stays, a self-clearing one goes.
                assert_eq!(f.decide(&t, Active::default()).action, latching, "{a:?} then {b:?}: after clearing");
            }
        }
    }

    #[test]
    fn a_hold_is_overridden_by_a_landing_and_a_landing_never_softened() {
        let t = table();
        let mut f = Failsafes::default();
        let stall = Active::default().with(Condition::CameraStalled, true);
        let d = f.decide(&t, stall);
        assert_eq!(d.escalate, Some((Action::Hold, Condition::CameraStalled)));
        f.latch(Action::Hold, Condition::CameraStalled);
        let lost = stall.with(Condition::HeartbeatLost, true);
        assert_eq!(f.decide(&t, lost).escalate, Some((Action::Land, Condition::HeartbeatLost)));
        f.latch(Action::Land, Condition::HeartbeatLost);
        f.latch(Action::Hold, Condition::CameraStalled);
        assert_eq!(f.latched(), Some((Action::Land, Condition::HeartbeatLost)), "never softened");
        assert_eq!(f.decide(&t, stall).escalate, None);
    }

    #[test]
    fn only_an_operator_command_leaves_a_latched_action() {
        let t = table();
        let mut f = Failsafes::default();
        f.latch(Action::Land, Condition::HeartbeatLost);
        assert_eq!(f.decide(&t, Active::default()).action, Some(Action::Land), "the heartbeat came back");
        f.operator_command();
        assert_eq!(f.decide(&t, Active::default()).action, None);
        let again = Active::default().with(Condition::HeartbeatLost, true);
        assert_eq!(f.decide(&t, again).escalate, Some((Action::Land, Condition::HeartbeatLost)), "raised again");
    }

    #[test]
    fn self_clearing_rows_hold_only_while_they_hold() {
        let t = table();
        let f = Failsafes::default();
        let late = Active::default().with(Condition::DepthLate, true);
        let d = f.decide(&t, late);
        assert_eq!((d.action, d.escalate), (Some(Action::Hold), None));
        assert_eq!(f.decide(&t, Active::default()).action, None);
    }

    #[test]
    fn ties_go_to_the_first_row_and_the_stall_action_is_the_missions() {
        let t = Table::new(&RuntimeSection::default(), FailsafeAction::Land);
        let both = Active::default().with(Condition::DepthStalled, true).with(Condition::HeartbeatLost, true);
        assert_eq!(Failsafes::default().decide(&t, both).escalate, Some((Action::Land, Condition::HeartbeatLost)));
        assert_eq!(t.row(Condition::CameraStalled).action, Action::Land);
        assert_eq!(table().row(Condition::CameraStalled).action, Action::Hold);
        for (k, c) in Condition::ALL.into_iter().enumerate() {
            assert_eq!(t.rows()[k].condition, c, "rows in the table's order");
        }
    }
}
