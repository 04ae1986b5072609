//! The distribution arenas are drawn from (`air eval gen --spec spec.toml`). Every field
//! has a default; `docs/eval/spec.toml` is the documented default file. Ranges are
//! `[min, max]`, drawn uniformly.

use serde::{Deserialize, Serialize};

/// A `[min, max]` range, drawn uniformly.
pub type Range = [f64; 2];

/// What arenas look like.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Spec {
    /// Number of gates, inclusive, 1..=8.
    pub gates: [u32; 2],
    /// First gate: distance ahead of the takeoff point, m.
    pub first_distance_m: Range,
    /// First gate: lateral offset from the takeoff heading, m.
    pub first_offset_m: Range,
    /// Within the paper's assumptions: distance from one gate's exit to the next tag, m.
    pub distance_m: Range,
    /// Within the paper's assumptions: bearing of the next tag from the exit heading,
    /// degrees, by magnitude (its side is drawn at random).
    pub bearing_deg: Range,
    /// Share of arenas drawn beyond the assumptions (a next tag farther than
    /// `distance_m`, or at a larger bearing than `bearing_deg`), [0, 1].
    pub beyond_share: f64,
    /// Beyond the assumptions: distance and bearing ranges.
    pub beyond_distance_m: Range,
    pub beyond_bearing_deg: Range,
    /// Gate yaw relative to the direction it is approached from, degrees.
    pub gate_yaw_deg: Range,
    /// Tag sizes (black square), m; one drawn per gate.
    pub tag_sizes_m: Vec<f64>,
    /// Tag centre height above the floor, m.
    pub tag_height_m: Range,
    /// Cylinders between consecutive gates, inclusive, 0..=3.
    pub obstacles: [u32; 2],
    /// Cylinder radius, m.
    pub obstacle_radius_m: Range,
    /// Cylinder position along the leg (fraction of the way from the exit to the tag).
    pub obstacle_along: Range,
    /// Cylinder offset from the leg's line, m, by magnitude (side at random).
    pub obstacle_offset_m: Range,
    /// Light: brightness multiplier and ambient share.
    pub brightness: Range,
    pub ambient: Range,
    /// Mean wind speed, m/s (direction at random), and gust standard deviation, m/s.
    pub wind_m_s: Range,
    pub gust_sigma_m_s: Range,
    /// Camera sensor noise, grey levels (standard deviation).
    pub noise_sigma: Range,
    /// The depth source's rate (Hz) and latency (s): one pair drawn per arena.
    pub depth: Vec<DepthTiming>,
    /// What the autopilot's GPS-denied estimator gets wrong, drawn per arena (the rest of
    /// `sim::estimator::EstimatorParams` keeps its defaults).
    pub estimator: EstimatorSpec,
    /// The texture families drawn from, one per arena, uniformly (`lab`, `wood`, `brick`,
    /// `camo`; see `sim::arena::TextureFamily`).
    pub families: Vec<sim::arena::TextureFamily>,
    /// Moving obstacles: the share of arenas with one, its kind, speed and path (see
    /// [`crate::eval::movers`]); without the table, none.
    pub movers: crate::eval::movers::MoverSpec,
}

/// Ranges of the estimator's errors (see `sim::estimator`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSpec {
    /// Optical flow's noise (EKF2_OF_N_MIN is 0.15; a poor floor texture more), rad/s.
    pub flow_noise_rad_s: Range,
    /// Horizontal velocity scale error (drawn over the range as written).
    pub scale_error: Range,
    /// Wandering horizontal velocity bias, 1σ, m/s.
    pub velocity_bias_m_s: Range,
    /// Age of the estimate, s.
    pub delay_s: Range,
    /// Range sensor dropouts per second.
    pub range_dropout_per_s: Range,
    /// Heading drift, rad/s, by magnitude (its sign at random).
    pub yaw_drift_rad_s: Range,
}

impl Default for EstimatorSpec {
    fn default() -> Self {
        EstimatorSpec {
            flow_noise_rad_s: [0.15, 0.3],
            scale_error: [-0.05, 0.05],
            velocity_bias_m_s: [0.0, 0.04],
            delay_s: [0.01, 0.04],
            range_dropout_per_s: [0.0, 0.1],
            yaw_drift_rad_s: [0.0, 0.001],
        }
    }
}

/// How fast and how late depth results come.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthTiming {
    pub rate_hz: f64,
    pub latency_s: f64,
}

impl Default for Spec {
    fn default() -> Self {
        Spec {
            gates: [2, 5],
            first_distance_m: [2.8, 3.6],
            first_offset_m: [-0.3, 0.3],
            distance_m: [3.0, 4.0],
            bearing_deg: [0.0, 60.0],
            beyond_share: 0.2,
            beyond_distance_m: [4.0, 5.5],
            beyond_bearing_deg: [60.0, 90.0],
            gate_yaw_deg: [-15.0, 15.0],
            tag_sizes_m: vec![0.12, 0.16, 0.2],
            tag_height_m: [0.85, 1.05],
            obstacles: [0, 2],
            obstacle_radius_m: [0.1, 0.2],
            obstacle_along: [0.15, 0.85],
            obstacle_offset_m: [0.25, 0.6],
            brightness: [0.7, 1.3],
            ambient: [0.35, 0.55],
            wind_m_s: [0.0, 0.4],
            gust_sigma_m_s: [0.05, 0.25],
            noise_sigma: [1.5, 3.0],
            depth: vec![DepthTiming { rate_hz: 10.0, latency_s: 0.1 }, DepthTiming { rate_hz: 4.0, latency_s: 0.25 }],
            estimator: EstimatorSpec::default(),
            families: vec![sim::arena::TextureFamily::Lab],
            movers: crate::eval::movers::MoverSpec::default(),
        }
    }
}

/// A spec that cannot be used: which field and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: `{field}` {reason}")]
pub struct SpecError {
    pub file: String,
    pub field: String,
    pub reason: String,
}

impl Spec {
    /// Parses and checks a spec file; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Spec, SpecError> {
        let spec: Spec = toml::from_str(text).map_err(|e| SpecError {
            file: file.into(),
            field: "(file)".into(),
            reason: e.message().trim().replace('\n', " "),
        })?;
        spec.validate(file)?;
        Ok(spec)
    }

    fn validate(&self, file: &str) -> Result<(), SpecError> {
        let bad = |field: &str, reason: String| Err(SpecError { file: file.into(), field: field.into(), reason });
        let e = &self.estimator;
        let ranges: [(&str, Range, f64, f64); 23] = [
            ("first_distance_m", self.first_distance_m, 1.5, 8.0),
            ("first_offset_m", self.first_offset_m, -2.0, 2.0),
            ("distance_m", self.distance_m, 1.5, 8.0),
            ("bearing_deg", self.bearing_deg, 0.0, 120.0),
            ("beyond_distance_m", self.beyond_distance_m, 1.5, 10.0),
            ("beyond_bearing_deg", self.beyond_bearing_deg, 0.0, 150.0),
            ("gate_yaw_deg", self.gate_yaw_deg, -45.0, 45.0),
            ("tag_height_m", self.tag_height_m, 0.6, 1.15),
            ("obstacle_radius_m", self.obstacle_radius_m, 0.05, 0.4),
            ("obstacle_along", self.obstacle_along, 0.1, 0.9),
            ("obstacle_offset_m", self.obstacle_offset_m, 0.0, 1.5),
            ("brightness", self.brightness, 0.3, 2.0),
            ("ambient", self.ambient, 0.1, 0.9),
            ("wind_m_s", self.wind_m_s, 0.0, 3.0),
            ("gust_sigma_m_s", self.gust_sigma_m_s, 0.0, 1.5),
            ("noise_sigma", self.noise_sigma, 0.0, 10.0),
            ("beyond_share", [self.beyond_share, self.beyond_share], 0.0, 1.0),
            ("estimator.flow_noise_rad_s", e.flow_noise_rad_s, 0.0, 2.0),
            ("estimator.scale_error", e.scale_error, -0.5, 0.5),
            ("estimator.velocity_bias_m_s", e.velocity_bias_m_s, 0.0, 1.0),
            ("estimator.delay_s", e.delay_s, 0.0, 0.5),
            ("estimator.range_dropout_per_s", e.range_dropout_per_s, 0.0, 10.0),
            ("estimator.yaw_drift_rad_s", e.yaw_drift_rad_s, 0.0, 0.1),
        ];
        for (field, r, lo, hi) in ranges {
            if !(r[0].is_finite() && r[1].is_finite() && lo <= r[0] && r[0] <= r[1] && r[1] <= hi) {
                return bad(field, format!("= {r:?} must be [min, max] within [{lo}, {hi}]"));
            }
        }
        if !(1 <= self.gates[0] && self.gates[0] <= self.gates[1] && self.gates[1] <= 8) {
            return bad("gates", format!("= {:?} must be [min, max] within 1..=8", self.gates));
        }
        if self.obstacles[0] > self.obstacles[1] || self.obstacles[1] > 3 {
            return bad("obstacles", format!("= {:?} must be [min, max] within 0..=3", self.obstacles));
        }
        if self.tag_sizes_m.is_empty() || self.tag_sizes_m.iter().any(|s| !(0.06..=0.2).contains(s)) {
            return bad("tag_sizes_m", "must list sizes in [0.06, 0.2] m (what fits on a gate's panel)".into());
        }
        if self.depth.is_empty() || self.depth.iter().any(|d| !(d.rate_hz > 0.5 && d.rate_hz <= 30.0)) {
            return bad("depth", "must list { rate_hz in (0.5, 30], latency_s } pairs".into());
        }
        if self.families.is_empty() {
            return bad("families", "must list at least one texture family (lab, wood, brick, camo)".into());
        }
        if self.depth.iter().any(|d| !(0.0..=1.0).contains(&d.latency_s)) {
            return bad("depth", "latency_s must be in [0, 1] s".into());
        }
        if let Err((field, reason)) = self.movers.check() {
            return Err(SpecError { file: file.into(), field, reason });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_spec_round_trips_through_toml() {
        let text = toml::to_string(&Spec::default()).expect("toml");
        assert_eq!(Spec::from_toml_str(&text, "spec.toml"), Ok(Spec::default()));
    }

    #[test]
    fn an_empty_file_is_the_default() {
        assert_eq!(Spec::from_toml_str("", "spec.toml"), Ok(Spec::default()));
    }

    #[test]
    fn a_bad_range_names_its_field() {
        let e = Spec::from_toml_str("distance_m = [5.0, 3.0]\n", "s.toml").expect_err("min > max").to_string();
        assert!(e.starts_with("s.toml: `distance_m`"), "{e}");
    }

    #[test]
    fn an_unknown_field_is_refused() {
        assert!(Spec::from_toml_str("gatez = [2, 3]\n", "s.toml").is_err());
    }
}
