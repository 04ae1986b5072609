//! Faults to inject into a simulated flight: `KIND@T[+D]`, at T seconds after takeoff, for
//! D seconds (default: to the end of the run).
//!
//! | kind | what happens |
//! |---|---|
//! | `px4-link` | no datagrams either way between companion and autopilot |
//! | `px4-heartbeat` | the autopilot's HEARTBEAT is missing; everything else flows |
//! | `camera-stall` | no camera frames reach the control loop |
//! | `frame-drop=P` | each frame is dropped with probability P in [0, 1] |
//! | `camera-black` | frames arrive, all dark (the detector sees nothing, depth sees nothing near) |
//! | `depth-stall` | no depth results reach the control loop |
//! | `pilot-takeover` | the autopilot switches to POSCTL, as a pilot's mode switch would (at T; D is ignored) |

use std::fmt;
use std::str::FromStr;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    Px4Link,
    Px4Heartbeat,
    CameraStall,
    FrameDrop { probability: f64 },
    CameraBlack,
    DepthStall,
    PilotTakeover,
}

/// One fault with its window, seconds after takeoff.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    pub at_s: f64,
    pub duration_s: Option<f64>,
}

/// A `--fault` argument that does not parse; the message says what is expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--fault `{text}`: {reason} (expected KIND@T[+D], e.g. px4-heartbeat@20+5; kinds: {KINDS})")]
pub struct FaultParseError {
    pub text: String,
    pub reason: String,
}

const KINDS: &str = "px4-link, px4-heartbeat, camera-stall, frame-drop=P, camera-black, depth-stall, pilot-takeover";

impl FromStr for Fault {
    type Err = FaultParseError;

    fn from_str(text: &str) -> Result<Fault, FaultParseError> {
        let bad = |reason: &str| FaultParseError { text: text.into(), reason: reason.into() };
        let (kind, when) = text.trim().split_once('@').ok_or_else(|| bad("no @T"))?;
        let (at, duration) = match when.split_once('+') {
            Some((a, d)) => (a, Some(d)),
            None => (when, None),
        };
        let seconds = |s: &str, what: &str| -> Result<f64, FaultParseError> {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .ok_or_else(|| bad(&format!("{what} `{s}` is not a number of seconds >= 0")))
        };
        let at_s = seconds(at, "T")?;
        let duration_s = duration.map(|d| seconds(d, "D")).transpose()?;
        let (name, value) = match kind.split_once('=') {
            Some((n, v)) => (n, Some(v)),
            None => (kind, None),
        };
        let kind = match (name.trim(), value) {
            ("px4-link", None) => FaultKind::Px4Link,
            ("px4-heartbeat", None) => FaultKind::Px4Heartbeat,
            ("camera-stall", None) => FaultKind::CameraStall,
            ("frame-drop", Some(p)) => {
                let probability = p
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|p| (0.0..=1.0).contains(p))
                    .ok_or_else(|| bad(&format!("P `{p}` is not a probability in [0, 1]")))?;
                FaultKind::FrameDrop { probability }
            }
            ("frame-drop", None) => return Err(bad("frame-drop needs =P")),
            ("camera-black", None) => FaultKind::CameraBlack,
            ("depth-stall", None) => FaultKind::DepthStall,
            ("pilot-takeover", None) => FaultKind::PilotTakeover,
            (other, Some(_)) if KINDS.contains(other) => return Err(bad(&format!("{other} takes no value"))),
            (other, _) => return Err(bad(&format!("unknown kind `{other}`"))),
        };
        Ok(Fault { kind, at_s, duration_s })
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            FaultKind::Px4Link => write!(f, "px4-link")?,
            FaultKind::Px4Heartbeat => write!(f, "px4-heartbeat")?,
            FaultKind::CameraStall => write!(f, "camera-stall")?,
            FaultKind::FrameDrop { probability } => write!(f, "frame-drop={probability}")?,
            FaultKind::CameraBlack => write!(f, "camera-black")?,
            FaultKind::DepthStall => write!(f, "depth-stall")?,
            FaultKind::PilotTakeover => write!(f, "pilot-takeover")?,
        }
        write!(f, "@{}", self.at_s)?;
        if let Some(d) = self.duration_s {
            write!(f, "+{d}")?;
        }
        Ok(())
    }
}

impl Fault {
    /// Active at `since_takeoff_s` seconds after takeoff.
    pub fn active(&self, since_takeoff_s: Option<f64>) -> bool {
        since_takeoff_s.is_some_and(|t| t >= self.at_s && self.duration_s.is_none_or(|d| t < self.at_s + d))
    }
}

/// The faults of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultPlan {
    pub faults: Vec<Fault>,
}

impl FaultPlan {
    /// The active fault of the given kind (its probability for `frame-drop`).
    pub fn active(&self, since_takeoff_s: Option<f64>, matches: impl Fn(&FaultKind) -> bool) -> Option<FaultKind> {
        self.faults.iter().find(|f| matches(&f.kind) && f.active(since_takeoff_s)).map(|f| f.kind)
    }

    /// Whether a fault of exactly `kind` is active.
    pub fn is(&self, since_takeoff_s: Option<f64>, kind: FaultKind) -> bool {
        self.active(since_takeoff_s, |k| *k == kind).is_some()
    }

    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fault_with_a_duration_parses() {
        let f: Fault = "px4-heartbeat@20+5".parse().expect("parses");
        assert_eq!(f, Fault { kind: FaultKind::Px4Heartbeat, at_s: 20.0, duration_s: Some(5.0) });
    }

    #[test]
    fn a_fault_with_a_value_parses() {
        let f: Fault = "frame-drop=0.3@10".parse().expect("parses");
        assert_eq!(f.kind, FaultKind::FrameDrop { probability: 0.3 });
    }

    #[test]
    fn display_round_trips() {
        let f: Fault = "camera-stall@12.5+1".parse().expect("parses");
        assert_eq!(f.to_string().parse::<Fault>(), Ok(f));
    }

    #[test]
    fn an_unknown_kind_lists_the_known_ones() {
        let e = "gremlins@3".parse::<Fault>().expect_err("unknown").to_string();
        assert!(e.contains("px4-heartbeat"), "{e}");
    }

    #[test]
    fn a_probability_above_one_is_refused() {
        assert!("frame-drop=1.5@3".parse::<Fault>().is_err());
    }

    #[test]
    fn a_window_is_active_from_its_start_to_its_end() {
        let f: Fault = "camera-stall@10+2".parse().expect("parses");
        let at = |t| f.active(Some(t));
        assert_eq!([at(9.9), at(10.0), at(11.9), at(12.0)], [false, true, true, false]);
    }

    #[test]
    fn nothing_is_active_before_takeoff() {
        let f: Fault = "camera-stall@0".parse().expect("parses");
        assert!(!f.active(None));
    }
}
