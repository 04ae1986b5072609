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
//! | `depth-garbage` | depth maps arrive with NaN and infinite values in them |
//! | `tag-occlusion=ID` | tag ID is not rendered (its panel shows blank) |
//! | `pilot-takeover` | the autopilot switches to POSCTL, as a pilot's mode switch would (at T; D is ignored) |
//! | `gust=N` | a wind gust of N m/s (0..=5), across the vehicle's heading at its onset, from its left |
//! | `battery-low` | the autopilot's battery drops to its critical level and PX4's failsafe lands (at T) |
//! | `ground-link` | the ground station goes silent (nothing from it reaches `air`) |
//!
//! A batch takes its faults from a TOML list (see [`FaultPlan::from_toml_str`]):
//! `faults = ["px4-heartbeat@20+5", "gust=1.5@12+3"]`.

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
    DepthGarbage,
    TagOcclusion { id: u32 },
    PilotTakeover,
    Gust { speed_m_s: f64 },
    BatteryLow,
    GroundLink,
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

const KINDS: &str = "px4-link, px4-heartbeat, camera-stall, frame-drop=P, camera-black, depth-stall, \
     depth-garbage, tag-occlusion=ID, pilot-takeover, gust=N, battery-low, ground-link";

impl FromStr for Fault {
    type Err = FaultParseError;

    fn from_str(text: &str) -> Result<Fault, FaultParseError> {
        let bad = |reason: &str| FaultParseError { text: text.into(), reason: reason.into() };
        let (kind, when) = text.trim().split_once('@').ok_or_else(|| bad("no @T"))?;
        let (at, duration) = match when.split_once('+') {
            Some((a, d)) => (a, Some(d)),
            None => (when, None),
        };
        // A number in [lo, hi] (`what` names it in the error, `is` says what it must be).
        let number = |s: &str, what: &str, lo: f64, hi: f64, is: &str| -> Result<f64, FaultParseError> {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && (lo..=hi).contains(v))
                .ok_or_else(|| bad(&format!("{what} `{s}` is not {is}")))
        };
        let seconds = |s: &str, what: &str| number(s, what, 0.0, f64::MAX, "a number of seconds >= 0");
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
                FaultKind::FrameDrop { probability: number(p, "P", 0.0, 1.0, "a probability in [0, 1]")? }
            }
            ("frame-drop", None) => return Err(bad("frame-drop needs =P")),
            ("camera-black", None) => FaultKind::CameraBlack,
            ("depth-stall", None) => FaultKind::DepthStall,
            ("depth-garbage", None) => FaultKind::DepthGarbage,
            ("tag-occlusion", Some(id)) => {
                let n = number(id, "ID", 0.0, 586.0, "a tag36h11 id (0..=586)")?;
                if n.fract() != 0.0 {
                    return Err(bad(&format!("ID `{id}` is not a tag36h11 id (0..=586)")));
                }
                FaultKind::TagOcclusion { id: n as u32 }
            }
            ("tag-occlusion", None) => return Err(bad("tag-occlusion needs =ID, the tag's id")),
            ("pilot-takeover", None) => FaultKind::PilotTakeover,
            ("gust", Some(n)) => FaultKind::Gust { speed_m_s: number(n, "N", 0.0, 5.0, "a wind speed in [0, 5] m/s")? },
            ("gust", None) => return Err(bad("gust needs =N, its speed in m/s")),
            ("battery-low", None) => FaultKind::BatteryLow,
            ("ground-link", None) => FaultKind::GroundLink,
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
            FaultKind::DepthGarbage => write!(f, "depth-garbage")?,
            FaultKind::TagOcclusion { id } => write!(f, "tag-occlusion={id}")?,
            FaultKind::PilotTakeover => write!(f, "pilot-takeover")?,
            FaultKind::Gust { speed_m_s } => write!(f, "gust={speed_m_s}")?,
            FaultKind::BatteryLow => write!(f, "battery-low")?,
            FaultKind::GroundLink => write!(f, "ground-link")?,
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

    /// A list of faults from TOML, `faults = ["KIND@T[+D]", ...]`; `origin` names the file
    /// in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<FaultPlan, FaultListError> {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct List {
            faults: Vec<String>,
        }
        let list: List = toml::from_str(text)
            .map_err(|e| FaultListError { origin: origin.into(), reason: e.message().to_string() })?;
        let faults = list
            .faults
            .iter()
            .enumerate()
            .map(|(i, f)| {
                f.parse::<Fault>()
                    .map_err(|e| FaultListError { origin: origin.into(), reason: format!("faults[{i}]: {e}") })
            })
            .collect::<Result<_, _>>()?;
        Ok(FaultPlan { faults })
    }
}

/// A fault list that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{origin}: {reason}")]
pub struct FaultListError {
    pub origin: String,
    pub reason: String,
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
    fn every_kind_round_trips_through_its_text() {
        for text in [
            "px4-link@1+2",
            "px4-heartbeat@1",
            "camera-stall@1+0.5",
            "frame-drop=0.25@1",
            "camera-black@1+1",
            "depth-stall@1",
            "depth-garbage@2+3",
            "tag-occlusion=17@2+3",
            "pilot-takeover@5",
            "gust=1.5@4+2",
            "battery-low@6",
            "ground-link@3+10",
        ] {
            let f: Fault = text.parse().unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(f.to_string(), text);
        }
    }

    #[test]
    fn values_out_of_range_are_refused_with_the_range() {
        for (text, says) in [("tag-occlusion=600@1", "0..=586"), ("gust=9@1", "[0, 5]"), ("gust@1", "needs =N")] {
            let e = text.parse::<Fault>().expect_err(text).to_string();
            assert!(e.contains(says), "{text}: {e}");
        }
    }

    #[test]
    fn a_toml_list_parses_and_a_bad_entry_is_named() {
        let plan = FaultPlan::from_toml_str("faults = [\"gust=1@3+2\", \"battery-low@9\"]", "f.toml").expect("list");
        assert_eq!(plan.faults.len(), 2);
        let e = FaultPlan::from_toml_str("faults = [\"gust=1@3\", \"nope@1\"]", "f.toml").expect_err("bad");
        assert!(e.to_string().starts_with("f.toml: faults[1]: --fault `nope@1`"), "{e}");
        let e = FaultPlan::from_toml_str("fault = []", "f.toml").expect_err("unknown field");
        assert!(e.to_string().contains("f.toml"), "{e}");
    }

    #[test]
    fn nothing_is_active_before_takeoff() {
        let f: Fault = "camera-stall@0".parse().expect("parses");
        assert!(!f.active(None));
    }
}
