//! Typed mission configuration (TOML), checked on load.
//!
//! Parsing gives typed sections; [`Config::validate`] then checks every range, so the rest
//! of the stack never sees a nonsensical value. Errors are one line that names the file,
//! the field and the fix. `config/mission.example.toml` documents every field with unit and
//! range; `Config::default()` is the paper's two-gate experiment.

use crate::avoidance::{DecisionParams, ManoeuvreParams, MaskParams, MemoryParams, MotionParams, Threshold};
use crate::frames::CameraMount;
use crate::ibvs::{Gain, IbvsParams};
use crate::mission::{GatePlan, MissionParams, SearchHint};

/// A config that could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}:{line}: {message}{context}")]
    Parse { file: String, line: usize, message: String, context: String },
    #[error("{file}: `{field}` {reason}; fix: {fix}")]
    Invalid { file: String, field: String, reason: String, fix: String },
}

/// The camera section: where the intrinsics are and how the camera is mounted.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    /// Path of the intrinsics YAML (OpenCV or ROS camera_info); empty = the simulator's
    /// built-in D435i-like camera.
    pub intrinsics: String,
    /// Upward tilt of the camera from the body's forward axis, radians, [-0.8, 0.8].
    pub tilt_up_rad: f64,
}

impl Default for CameraSection {
    fn default() -> Self {
        CameraSection { intrinsics: String::new(), tilt_up_rad: 0.0 }
    }
}

impl CameraSection {
    pub fn mount(&self) -> CameraMount {
        CameraMount { tilt_up_rad: self.tilt_up_rad }
    }
}

/// The avoidance section.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AvoidanceSection {
    /// Steer around obstacles seen in the depth map.
    pub enabled: bool,
    pub mask: MaskParams,
    pub decision: DecisionParams,
    pub manoeuvre: ManoeuvreParams,
    /// Moving obstacles: yield to what crosses the line, wait for a blocked gate.
    pub motion: MotionParams,
    /// What the maps showed, kept a while: manoeuvres and servos do not move into what
    /// has left the view.
    pub memory: MemoryParams,
}

impl Default for AvoidanceSection {
    fn default() -> Self {
        AvoidanceSection {
            enabled: true,
            mask: MaskParams::default(),
            decision: DecisionParams::default(),
            manoeuvre: ManoeuvreParams::default(),
            motion: MotionParams::default(),
            memory: MemoryParams::default(),
        }
    }
}

/// Detector settings (the `[detector]` table of the runtime config).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// Tag family; only tag36h11 is supported (the arena and the paper use it).
    pub family: String,
    /// Quad decimation: detect on an image downsampled by this factor (>= 1). Corners are
    /// still refined on the full image when `refine_edges` is on.
    pub decimation: f32,
    /// Gaussian blur sigma applied before detection, pixels (0 = none).
    pub blur_sigma: f32,
    /// Worker threads of the C detector.
    pub threads: u8,
    /// Refine quad edges on the full-resolution image (recommended).
    pub refine_edges: bool,
    /// Detections with a lower decision margin are dropped.
    pub min_decision_margin: f32,
    /// Largest number of corrected bits accepted (0..=2 for tag36h11).
    pub max_hamming: u8,
    /// Smallest difference between the white and the black of a candidate quad's
    /// neighbourhood, grey levels (the C library's `qtp.min_white_black_diff`, default 5
    /// there). Regions with less contrast are not segmented at all, which removes most of
    /// the candidate quads that floor and wall texture make; a printed tag has about 200
    /// levels at nominal exposure, so 25 still finds one at an eighth of that.
    pub min_white_black_diff: u8,
    /// While a tag is tracked, look for it first in a window around where it was in the
    /// last frame, this many pixels wider on every side than its corners' bounding box, and
    /// in the whole frame only when the window misses it (0: always the whole frame). The
    /// window is a fraction of the frame, so detection costs a fraction of the time.
    pub window_margin_px: u32,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            family: "tag36h11".into(),
            decimation: 2.0,
            blur_sigma: 0.0,
            threads: 1,
            refine_edges: true,
            min_decision_margin: 20.0,
            max_hamming: 1,
            min_white_black_diff: 25,
            window_margin_px: 48,
        }
    }
}

impl DetectorConfig {
    /// No decimation: the slowest and most precise setting (calibration, `air detect`).
    pub fn full_resolution() -> DetectorConfig {
        DetectorConfig { decimation: 1.0, window_margin_px: 0, ..DetectorConfig::default() }
    }

    /// Checks the ranges; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.family != "tag36h11" {
            return Err(format!("detector.family = `{}`: only tag36h11 is supported", self.family));
        }
        if !(self.decimation >= 1.0 && self.decimation <= 8.0) {
            return Err(format!("detector.decimation = {} must be in [1, 8]", self.decimation));
        }
        if !(0.0..=10.0).contains(&self.blur_sigma) {
            return Err(format!("detector.blur_sigma = {} must be in [0, 10] px", self.blur_sigma));
        }
        if self.threads == 0 || self.threads > 16 {
            return Err(format!("detector.threads = {} must be in 1..=16", self.threads));
        }
        if self.max_hamming > 2 {
            return Err(format!("detector.max_hamming = {} must be 0, 1 or 2 for tag36h11", self.max_hamming));
        }
        if self.min_white_black_diff > 128 {
            return Err(format!(
                "detector.min_white_black_diff = {} must be in 0..=128 grey levels (a tag with less contrast than \
                 that between its black and white is still a tag)",
                self.min_white_black_diff
            ));
        }
        if self.window_margin_px > 4096 {
            return Err(format!(
                "detector.window_margin_px = {} must be in 0..=4096 px (0 turns the window off)",
                self.window_margin_px
            ));
        }
        Ok(())
    }
}

/// The `[runtime]` section: rates and the supervisor's limits, the same for `air run`,
/// `air sim` in real time and `air sim --lockstep`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeSection {
    /// Camera frame rate asked of the source (and the simulated camera's rate), Hz, (0, 240].
    pub camera_rate_hz: f64,
    /// No new frame for this long raises the failsafe ("camera stalled"), s, (0, 10].
    pub camera_stall_s: f64,
    /// No depth result for this long while a gate is being flown raises the failsafe
    /// ("depth stalled"), s, (0, 60].
    pub depth_stall_s: f64,
    /// No depth result for this long while tracking a tag: hold still until depth returns
    /// (servoing would fly toward what the camera can no longer judge), s, (0, depth_stall_s].
    pub depth_hold_s: f64,
    /// The autopilot's HEARTBEAT missing this long raises the failsafe (land) and the PX4
    /// link's "heartbeat lost" event: the one heartbeat watchdog, s, (0, 30].
    pub heartbeat_timeout_s: f64,
    /// No new command from the control loop for this long: the PX4 link streams zero
    /// velocity instead of the last one, until a command comes, s, (0, 5].
    pub setpoint_stale_s: f64,
    /// Roll or pitch beyond this, as the autopilot reports it, while flying: the vehicle has
    /// flipped or crashed, and the failsafe kills the motors (force disarm), degrees, [30, 180].
    pub flip_tilt_deg: f64,
    /// With autostart, the mission starts this long after the runtime started (and not
    /// before the autopilot has been heard), s, [0, 600].
    pub autostart_after_s: f64,
    /// After a collision (simulation only), the run ends this long later, s, [0, 30].
    pub end_after_crash_s: f64,
    /// After the time limit, the vehicle is given this long to land before the run ends, s,
    /// [0, 300].
    pub land_grace_s: f64,
}

impl Default for RuntimeSection {
    fn default() -> Self {
        RuntimeSection {
            camera_rate_hz: 30.0,
            camera_stall_s: 0.5,
            depth_stall_s: 3.0,
            depth_hold_s: 1.0,
            heartbeat_timeout_s: 3.0,
            setpoint_stale_s: 0.5,
            flip_tilt_deg: 70.0,
            autostart_after_s: 3.0,
            end_after_crash_s: 1.0,
            land_grace_s: 30.0,
        }
    }
}

/// The `[link]` section: how the companion talks to PX4 (DESIGN.md, "PX4 offboard").
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSection {
    /// The vehicle's MAVLink system id, 1..=255.
    pub target_system: u8,
    /// Setpoint stream rate, Hz, [20, 100] (PX4 needs more than 2; 20 or more is the rule here).
    pub setpoint_rate_hz: f64,
    /// Stream this long before asking for OFFBOARD, s, (1, 10] (the companion's habit:
    /// more than 1 s).
    pub stream_before_offboard_s: f64,
    /// Retry an unacknowledged command after this long, s, (0, 10].
    pub retry_after_s: f64,
    /// Tries of a command before giving up, 1..=10.
    pub retries: u32,
}

impl Default for LinkSection {
    fn default() -> Self {
        LinkSection {
            target_system: 1,
            setpoint_rate_hz: 30.0,
            stream_before_offboard_s: 1.2,
            retry_after_s: 0.5,
            retries: 3,
        }
    }
}

/// The whole mission file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    #[serde(default)]
    pub camera: CameraSection,
    #[serde(default)]
    pub ibvs: IbvsParams,
    pub mission: MissionParams,
    #[serde(default)]
    pub avoidance: AvoidanceSection,
    #[serde(default)]
    pub detector: DetectorConfig,
    #[serde(default)]
    pub runtime: RuntimeSection,
    #[serde(default)]
    pub link: LinkSection,
}

impl Default for Config {
    /// The paper's experiment: tag 0 on gate 1, then tag 1 on gate 2 found by turning left.
    fn default() -> Self {
        let gate = |tag_id, search| GatePlan::standard(tag_id, 0.16, search);
        Config {
            camera: CameraSection::default(),
            ibvs: IbvsParams::default(),
            mission: MissionParams {
                gates: vec![gate(0, SearchHint::Unknown), gate(1, SearchHint::Left)],
                ..MissionParams::default()
            },
            avoidance: AvoidanceSection::default(),
            detector: DetectorConfig::default(),
            runtime: RuntimeSection::default(),
            link: LinkSection::default(),
        }
    }
}

/// Builds a field error.
struct Check<'a> {
    file: &'a str,
}

impl Check<'_> {
    fn that(&self, ok: bool, field: impl Into<String>, reason: &str, fix: &str) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                file: self.file.into(),
                field: field.into(),
                reason: reason.into(),
                fix: fix.into(),
            })
        }
    }

    fn range(&self, v: f64, lo: f64, hi: f64, field: impl Into<String>, unit: &str) -> Result<(), ConfigError> {
        let field = field.into();
        self.that(
            v.is_finite() && v >= lo && v <= hi,
            field,
            &format!("= {v} is out of range [{lo}, {hi}] {unit}"),
            &format!("set a value between {lo} and {hi}"),
        )
    }

    fn positive(&self, v: f64, hi: f64, field: impl Into<String>, unit: &str) -> Result<(), ConfigError> {
        let field = field.into();
        self.that(
            v.is_finite() && v > 0.0 && v <= hi,
            field,
            &format!("= {v} must be positive and at most {hi} {unit}"),
            &format!("set a value in (0, {hi}]"),
        )
    }
}

/// Turns a TOML error into one line with the file and line number.
fn parse_error(file: &str, text: &str, e: &toml::de::Error) -> ConfigError {
    let (line, context) = match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            let snippet = text.lines().nth(line - 1).unwrap_or("").trim();
            (line, if snippet.is_empty() { String::new() } else { format!(" (in `{snippet}`)") })
        }
        None => (1, String::new()),
    };
    ConfigError::Parse { file: file.into(), line, message: e.message().trim().replace('\n', " "), context }
}

/// Settings that moved, with where they went: a mission file written for an older version
/// gets the fix, not only "unknown field".
const MOVED: [(&str, &str, &str); 4] = [
    (
        "link",
        "heartbeat_timeout_s",
        "set runtime.heartbeat_timeout_s instead (the one heartbeat watchdog; a failsafe row)",
    ),
    ("link", "stale_after_s", "set runtime.setpoint_stale_s instead (a failsafe row)"),
    ("avoidance.motion", "hfov_rad", FOV_FROM_INTRINSICS),
    ("avoidance.memory", "hfov_rad", FOV_FROM_INTRINSICS),
];

/// The field of view is the camera's: a second copy of it could (and did) disagree.
const FOV_FROM_INTRINSICS: &str =
    "delete the line: the field of view now comes from the camera's intrinsics (2 atan(width / 2 fx))";

fn moved_settings(file: &str, text: &str) -> Result<(), ConfigError> {
    let Ok(table) = text.parse::<toml::Table>() else { return Ok(()) };
    for (section, key, fix) in MOVED {
        let mut at = Some(&table);
        for part in section.split('.') {
            at = at.and_then(|t| t.get(part)).and_then(|v| v.as_table());
        }
        if at.and_then(|s| s.get(key)).is_some() {
            return Err(ConfigError::Invalid {
                file: file.into(),
                field: format!("{section}.{key}"),
                reason: "is no longer a setting".into(),
                fix: fix.into(),
            });
        }
    }
    Ok(())
}

impl Config {
    /// Parses and validates a mission file. `file` is the name used in error messages.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Config, ConfigError> {
        moved_settings(file, text)?;
        let cfg: Config = toml::from_str(text).map_err(|e| parse_error(file, text, &e))?;
        cfg.validate(file)?;
        Ok(cfg)
    }

    /// The config as TOML (what a run folder records).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# could not serialize the config: {e}\n"))
    }

    /// Checks every range; the first problem found is reported.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Check { file };
        c.range(self.camera.tilt_up_rad, -0.8, 0.8, "camera.tilt_up_rad", "rad")?;

        match self.ibvs.gain {
            Gain::Constant { lambda } => c.positive(lambda, 10.0, "ibvs.gain.constant.lambda", "1/s")?,
            Gain::Adaptive { at_zero, at_infinity, slope_at_zero } => {
                c.positive(at_zero, 10.0, "ibvs.gain.adaptive.at_zero", "1/s")?;
                c.positive(at_infinity, 10.0, "ibvs.gain.adaptive.at_infinity", "1/s")?;
                c.range(slope_at_zero, 0.0, 1000.0, "ibvs.gain.adaptive.slope_at_zero", "1/s")?;
            }
        }
        let s = &self.ibvs.saturation;
        c.positive(s.lateral_m_s, 5.0, "ibvs.saturation.lateral_m_s", "m/s")?;
        c.positive(s.vertical_m_s, 3.0, "ibvs.saturation.vertical_m_s", "m/s")?;
        c.positive(s.forward_m_s, 5.0, "ibvs.saturation.forward_m_s", "m/s")?;
        c.positive(s.yaw_rate_rad_s, 3.0, "ibvs.saturation.yaw_rate_rad_s", "rad/s")?;
        c.range(self.ibvs.yaw_filter_s, 0.0, 2.0, "ibvs.yaw_filter_s", "s")?;

        self.validate_mission(&c)?;
        self.validate_avoidance(&c)?;
        self.validate_runtime(&c)
    }

    fn validate_mission(&self, c: &Check) -> Result<(), ConfigError> {
        let m = &self.mission;
        c.range(m.takeoff_altitude_m, 0.3, 20.0, "mission.takeoff_altitude_m", "m")?;
        c.positive(m.vertical_speed_m_s, 3.0, "mission.vertical_speed_m_s", "m/s")?;
        c.positive(m.pass_speed_m_s, 5.0, "mission.pass_speed_m_s", "m/s")?;
        c.positive(m.relocate_speed_m_s, 5.0, "mission.relocate_speed_m_s", "m/s")?;
        c.positive(m.pass_climb_speed_m_s, 3.0, "mission.pass_climb_speed_m_s", "m/s")?;
        c.positive(m.search_yaw_rate_rad_s, 3.0, "mission.search_yaw_rate_rad_s", "rad/s")?;
        c.range(m.hint_turn_rad, 0.0, std::f64::consts::TAU, "mission.hint_turn_rad", "rad")?;
        c.range(m.hint_vertical_m, 0.0, 10.0, "mission.hint_vertical_m", "m")?;
        c.positive(m.search_timeout_s, 600.0, "mission.search_timeout_s", "s")?;
        c.positive(m.lost_target_s, 30.0, "mission.lost_target_s", "s")?;
        c.positive(m.converge_threshold, 10.0, "mission.converge_threshold", "(feature units)")?;
        c.range(m.converge_hold_s, 0.0, 60.0, "mission.converge_hold_s", "s")?;
        c.positive(m.arming_timeout_s, 120.0, "mission.arming_timeout_s", "s")?;
        c.range(m.avoid_beyond_tag_m, 0.0, 50.0, "mission.avoid_beyond_tag_m", "m")?;
        c.range(m.search_centre_xg, 0.0, 2.0, "mission.search_centre_xg", "(normalized)")?;
        c.range(m.motion_in_view_rad, 0.0, std::f64::consts::FRAC_PI_2, "mission.motion_in_view_rad", "rad")?;
        c.range(m.blind_side_band, 0.0, 0.5, "mission.blind_side_band", "of the width")?;
        c.range(m.blind_side_m, 0.0, 20.0, "mission.blind_side_m", "m")?;
        c.range(m.search_relocate_m, 0.0, 5.0, "mission.search_relocate_m", "m")?;
        c.range(m.search_sidestep_rad, 0.0, std::f64::consts::PI, "mission.search_sidestep_rad", "rad")?;
        c.range(m.search_look_around_m, 0.0, 3.0, "mission.search_look_around_m", "m")?;
        c.that(!m.gates.is_empty(), "mission.gates", "is empty", "add at least one [[mission.gates]] table")?;
        let mut seen = std::collections::BTreeSet::new();
        for (i, g) in m.gates.iter().enumerate() {
            let f = |name: &str| format!("mission.gates[{i}].{name}");
            c.that(
                g.tag_id < 587,
                f("tag_id"),
                &format!("= {} is not a tag36h11 id", g.tag_id),
                "use an id in 0..=586",
            )?;
            c.that(
                seen.insert(g.tag_id),
                f("tag_id"),
                &format!("= {} repeats an earlier gate's tag", g.tag_id),
                "give each gate its own tag",
            )?;
            c.positive(g.tag_size_m, 5.0, f("tag_size_m"), "m (the black square's edge)")?;
            c.range(g.z_star_m, 0.2, 20.0, f("z_star_m"), "m")?;
            if let Some(a) = g.a_star {
                c.positive(a, 4.0, f("a_star"), "(normalized area)")?;
            }
            c.range(g.xg_star, -1.0, 1.0, f("xg_star"), "(normalized)")?;
            c.range(g.yg_star, -1.0, 1.0, f("yg_star"), "(normalized)")?;
            c.range(g.climb_m, 0.0, 10.0, f("climb_m"), "m")?;
            c.positive(g.pass_distance_m, 50.0, f("pass_distance_m"), "m")?;
            c.positive(g.opening_width_m, 10.0, f("opening_width_m"), "m (between the posts' inner edges)")?;
        }
        Ok(())
    }

    fn validate_avoidance(&self, c: &Check) -> Result<(), ConfigError> {
        let a = &self.avoidance;
        match a.mask.threshold {
            Threshold::Raw(t) => {
                c.that(t.is_finite(), "avoidance.mask.threshold.raw", "must be a finite number", "use e.g. 900")?
            }
            Threshold::Normalized(t) => {
                c.range(f64::from(t), 0.0, 1.0, "avoidance.mask.threshold.normalized", "(fraction of the map's range)")?
            }
        }
        c.range(a.mask.roi_top, 0.0, 0.99, "avoidance.mask.roi_top", "(fraction of the height)")?;
        if a.mask.gate_margin.is_nan() || a.mask.gate_margin >= 0.0 {
            c.range(a.mask.gate_margin, 0.0, 2.0, "avoidance.mask.gate_margin", "(fraction; negative turns it off)")?;
        }
        c.range(a.mask.floor_fit_window_s, 0.0, 3.0, "avoidance.mask.floor_fit_window_s", "s")?;
        c.that(
            a.mask.roi_bottom > a.mask.roi_top && a.mask.roi_bottom <= 1.0,
            "avoidance.mask.roi_bottom",
            &format!("= {} must lie in (roi_top, 1]", a.mask.roi_bottom),
            "set roi_bottom above roi_top, e.g. 0.8",
        )?;
        let d = &a.decision;
        c.range(d.min_white_fraction, 0.0, 1.0, "avoidance.decision.min_white_fraction", "")?;
        c.that(
            d.too_close_fraction > d.min_white_fraction && d.too_close_fraction <= 1.0,
            "avoidance.decision.too_close_fraction",
            &format!("= {} must lie in (min_white_fraction, 1]", d.too_close_fraction),
            "set it above min_white_fraction, e.g. 0.5",
        )?;
        c.range(d.centre_band, 0.0, 1.0, "avoidance.decision.centre_band", "(fraction of the width)")?;
        c.that(
            d.persistence >= 1 && d.persistence <= 100,
            "avoidance.decision.persistence",
            &format!("= {} must be 1..=100 frames", d.persistence),
            "use e.g. 2",
        )?;
        c.positive(d.max_age_s, 10.0, "avoidance.decision.max_age_s", "s")?;
        let mv = &a.manoeuvre;
        c.positive(mv.turn_rate_rad_s, 3.0, "avoidance.manoeuvre.turn_rate_rad_s", "rad/s")?;
        c.range(mv.turn_s, 0.0, 30.0, "avoidance.manoeuvre.turn_s", "s")?;
        c.range(mv.forward_m_s, 0.0, 5.0, "avoidance.manoeuvre.forward_m_s", "m/s")?;
        c.range(mv.forward_s, 0.0, 30.0, "avoidance.manoeuvre.forward_s", "s")?;
        c.range(mv.hold_s, 0.0, 30.0, "avoidance.manoeuvre.hold_s", "s")?;
        c.range(mv.sidestep_m_s, 0.0, 2.0, "avoidance.manoeuvre.sidestep_m_s", "m/s")?;
        c.range(mv.leg_stop_white_fraction, 0.0, 1.0, "avoidance.manoeuvre.leg_stop_white_fraction", "")?;
        c.range(mv.leg_past_m, 0.0, 5.0, "avoidance.manoeuvre.leg_past_m", "m")?;
        let mo = &a.motion;
        let name = |f: &str| format!("avoidance.motion.{f}");
        c.positive(mo.window_s, 5.0, name("window_s"), "s")?;
        c.range(f64::from(mo.min_reports), 3.0, 50.0, name("min_reports"), "")?;
        c.positive(mo.crossing_rate, 5.0, name("crossing_rate"), "widths/s")?;
        c.range(mo.approach_ttc_s, 0.0, 30.0, name("approach_ttc_s"), "s")?;
        c.positive(mo.inverse_depth_scale, 1e9, name("inverse_depth_scale"), "")?;
        c.range(f64::from(mo.clear_reports), 1.0, 50.0, name("clear_reports"), "")?;
        c.range(mo.max_yield_s, 0.0, 120.0, name("max_yield_s"), "s")?;
        c.range(mo.retreat_m_s, 0.0, 2.0, name("retreat_m_s"), "m/s")?;
        c.range(mo.opening_margin_m, 0.0, 5.0, name("opening_margin_m"), "m")?;
        c.range(mo.gate_wait_s, 0.0, 600.0, name("gate_wait_s"), "s")?;
        let me = &a.memory;
        let name = |f: &str| format!("avoidance.memory.{f}");
        c.positive(me.reach_m, 10.0, name("reach_m"), "m")?;
        c.range(me.keep_s, 0.0, 120.0, name("keep_s"), "s")?;
        c.range(me.half_width_m, 0.0, 2.0, name("half_width_m"), "m")?;
        c.range(me.stop_m, 0.0, 5.0, name("stop_m"), "m")?;
        c.positive(me.inverse_depth_scale, 1e9, name("inverse_depth_scale"), "")?;
        c.range(me.guard_m, 0.0, 2.0, name("guard_m"), "m")?;
        c.range(me.guard_push_m_s, 0.0, 1.0, name("guard_push_m_s"), "m/s")?;
        c.range(me.guard_brake_s, 0.0, 10.0, name("guard_brake_s"), "s")?;
        c.range(me.confirm_m, 0.0, 2.0, name("confirm_m"), "m")?;
        let w = a.mask.watch_threshold;
        c.that(
            w.is_finite() && w > 0.0,
            "avoidance.mask.watch_threshold",
            "must be a positive number",
            "set it below the raw threshold, e.g. 450",
        )?;
        Ok(())
    }

    fn validate_runtime(&self, c: &Check) -> Result<(), ConfigError> {
        if let Err(reason) = self.detector.validate() {
            let field = reason.split_whitespace().next().unwrap_or("detector").to_string();
            return c.that(false, field, &reason, "see config/mission.example.toml, [detector]");
        }
        let r = &self.runtime;
        c.positive(r.camera_rate_hz, 240.0, "runtime.camera_rate_hz", "Hz")?;
        c.positive(r.camera_stall_s, 10.0, "runtime.camera_stall_s", "s")?;
        c.positive(r.depth_stall_s, 60.0, "runtime.depth_stall_s", "s")?;
        c.positive(r.depth_hold_s, r.depth_stall_s, "runtime.depth_hold_s", "s (at most depth_stall_s)")?;
        c.positive(r.heartbeat_timeout_s, 30.0, "runtime.heartbeat_timeout_s", "s")?;
        c.positive(r.setpoint_stale_s, 5.0, "runtime.setpoint_stale_s", "s")?;
        c.range(r.flip_tilt_deg, 30.0, 180.0, "runtime.flip_tilt_deg", "degrees")?;
        c.range(r.autostart_after_s, 0.0, 600.0, "runtime.autostart_after_s", "s")?;
        c.range(r.end_after_crash_s, 0.0, 30.0, "runtime.end_after_crash_s", "s")?;
        c.range(r.land_grace_s, 0.0, 300.0, "runtime.land_grace_s", "s")?;
        let l = &self.link;
        c.that(l.target_system >= 1, "link.target_system", "= 0 is not a vehicle", "use PX4's MAV_SYS_ID, usually 1")?;
        c.range(l.setpoint_rate_hz, 20.0, 100.0, "link.setpoint_rate_hz", "Hz")?;
        c.that(
            l.stream_before_offboard_s > 1.0 && l.stream_before_offboard_s <= 10.0,
            "link.stream_before_offboard_s",
            &format!("= {} must lie in (1, 10] s", l.stream_before_offboard_s),
            "stream more than 1 s before asking for OFFBOARD, e.g. 1.2",
        )?;
        c.positive(l.retry_after_s, 10.0, "link.retry_after_s", "s")?;
        c.that(
            (1..=10).contains(&l.retries),
            "link.retries",
            &format!("= {} must be 1..=10", l.retries),
            "use e.g. 3",
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = include_str!("../../../config/mission.example.toml");

    #[test]
    fn the_example_file_is_the_default() {
        let cfg = Config::from_toml_str(EXAMPLE, "mission.example.toml").expect("example parses");
        assert_eq!(cfg, Config::default());
    }

    #[test]
    fn default_round_trips_through_toml() {
        let cfg = Config::default();
        let back = Config::from_toml_str(&cfg.to_toml(), "resolved.toml").expect("round trip");
        assert_eq!(cfg, back);
    }

    #[test]
    fn minimal_file_takes_defaults() {
        let text =
            "[[mission.gates]]\ntag_id = 3\ntag_size_m = 0.2\nz_star_m = 1.5\nclimb_m = 0.0\npass_distance_m = 2.0\n";
        let cfg = Config::from_toml_str(text, "m.toml").expect("minimal");
        assert_eq!(cfg.mission.gates[0].search, SearchHint::Unknown);
        assert_eq!(cfg.mission.gates[0].opening_width_m, 1.0);
        assert_eq!(cfg.ibvs, IbvsParams::default());
        assert!(cfg.avoidance.enabled);
    }

    #[test]
    fn errors_are_one_line_naming_file_field_and_fix() {
        let gates =
            "[[mission.gates]]\ntag_id = 3\ntag_size_m = 0.2\nz_star_m = 1.5\nclimb_m = 0.0\npass_distance_m = 2.0\n";
        let cases = [
            (
                format!("[ibvs.gain.constant]\nlambda = -1.0\n{gates}"),
                "m.toml: `ibvs.gain.constant.lambda` = -1 must be positive",
            ),
            (
                format!("[mission]\ntakeoff_altitude_m = 100.0\n{gates}"),
                "`mission.takeoff_altitude_m` = 100 is out of range",
            ),
            (gates.replace("tag_id = 3", "tag_id = 900"), "`mission.gates[0].tag_id` = 900 is not a tag36h11 id"),
            (format!("{gates}{}", gates), "`mission.gates[1].tag_id` = 3 repeats"),
            ("[mission]\ngates = []\n".to_string(), "`mission.gates` is empty; fix: add at least one"),
            (
                format!("[avoidance.mask]\nthreshold = {{ normalized = 1.5 }}\n{gates}"),
                "`avoidance.mask.threshold.normalized` = 1.5",
            ),
            (format!("[avoidance.decision]\npersistence = 0\n{gates}"), "`avoidance.decision.persistence` = 0"),
            (format!("[avoidance.memory]\nreach_m = 0.0\n{gates}"), "`avoidance.memory.reach_m` = 0 must be positive"),
            (format!("[ibvs]\nlamda = 1.0\n{gates}"), "m.toml:2: unknown field `lamda`"),
            (
                format!("[avoidance.memory]\nhfov_rad = 1.2\n{gates}"),
                "`avoidance.memory.hfov_rad` is no longer a setting; fix: delete the line: the field of view now comes from the camera's intrinsics",
            ),
            (
                gates.replace("z_star_m = 1.5", "z_star_m = \"far\""),
                "m.toml:4: invalid type: string \"far\", expected f64 (in `z_star_m = \"far\"`)",
            ),
            ("[mission\n".to_string(), "m.toml:1:"),
            ("[camera]\nintrinsics = \"c.yaml\"\n".to_string(), "missing field `mission`"),
        ];
        for (text, want) in cases {
            let err = Config::from_toml_str(&text, "m.toml").expect_err(want).to_string();
            assert!(err.contains(want), "got: {err}\nwant: {want}");
            assert!(!err.contains('\n'), "one line: {err}");
        }
    }
}
