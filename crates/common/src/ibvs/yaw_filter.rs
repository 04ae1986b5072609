//! The low-pass on the yaw feature that keeps its noise out of the commands.

/// A first-order low-pass on the vanishing-point yaw feature.
///
/// The yaw feature is read from the small difference in direction between the tag's top and
/// bottom edges, so the corners' noise moves it far more than the others: in the default
/// mission, with the tag 2-3 m away (33-49 pixels across at f = 615 px), it jumps by
/// 0.08 rad RMS from frame to frame while the centroid features move by 0.003, and through
/// the inverse of L̂ (rotating about the vertical while keeping the tag centred is a
/// sideways slide) each jump became a lateral velocity and a yaw-rate command of the same
/// size: about 0.09 m/s and 0.05 rad/s RMS from frame to frame, a shake a real airframe
/// feels. The servo's own time constant is 1/λ (1.7 s at λ = 0.6), so a filter of a few
/// tenths of a second removes most of that noise and little of the loop's phase margin.
/// After a gap in the tag's sightings longer than [`YawFilter::RESTART_AFTER_S`] (a new
/// tag, a search, an avoidance manoeuvre) the filter starts again from the first new value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawFilter {
    time_constant_s: f64,
    /// The last filtered value and its time.
    last: Option<(f64, f64)>,
}

impl YawFilter {
    /// A longer gap than this restarts the filter, s.
    pub const RESTART_AFTER_S: f64 = 0.5;

    pub fn new(time_constant_s: f64) -> YawFilter {
        YawFilter { time_constant_s, last: None }
    }

    /// The filtered value of a yaw feature measured at `now_s`.
    pub fn update(&mut self, now_s: f64, yaw: f64) -> f64 {
        let filtered = match self.last {
            Some((t, y)) if self.time_constant_s > 0.0 && now_s >= t && now_s - t <= Self::RESTART_AFTER_S => {
                y + (1.0 - (-(now_s - t) / self.time_constant_s).exp()) * (yaw - y)
            }
            _ => yaw,
        };
        self.last = Some((now_s, filtered));
        filtered
    }

    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::VirtualCameraTwist;
    use crate::ibvs::{Corners, DesiredFeatures, IbvsController, IbvsParams};

    #[test]
    fn the_filter_follows_a_step_with_its_time_constant_and_restarts_after_a_gap() {
        let mut f = YawFilter::new(0.4);
        assert_eq!(f.update(0.0, 0.0), 0.0);
        let mut y = 0.0;
        for k in 1..=12 {
            y = f.update(f64::from(k) / 30.0, 1.0);
        }
        // 0.4 s after the step: 1 - e^-1 of it.
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{y}");
        // A gap longer than the restart time takes the new value as it is.
        assert_eq!(f.update(0.4 + YawFilter::RESTART_AFTER_S + 0.01, -0.3), -0.3);
        // Time going backwards (a new run) restarts it too, and 0 is no filter.
        assert_eq!(f.update(0.0, 0.7), 0.7);
        let mut off = YawFilter::new(0.0);
        off.update(0.0, 1.0);
        assert_eq!(off.update(0.033, -1.0), -1.0);
    }

    #[test]
    fn filtering_the_yaw_feature_calms_the_lateral_and_yaw_commands() {
        // A tag 2.5 m ahead, faced squarely, whose corners jitter by 0.3 px (f = 600 px):
        // the raw law's lateral and yaw-rate commands jump from frame to frame, the
        // filtered law's by several times less.
        let desired = DesiredFeatures::facing(0.16, 1.2);
        let ctl = IbvsController::new(IbvsParams::default(), desired).expect("controller");
        let h = 0.08 / 2.5;
        let square: Corners = [(-h, h), (h, h), (h, -h), (-h, -h)];
        let mut rng = crate::rng::SplitMix64::new(7);
        let mut filter = YawFilter::new(0.4);
        let (mut raw_prev, mut filt_prev) = (None, None);
        let (mut raw_sq, mut filt_sq) = (0.0, 0.0);
        for k in 0..300 {
            let c: Corners = std::array::from_fn(|i| {
                (square[i].0 + 0.3 / 600.0 * rng.normal(), square[i].1 + 0.3 / 600.0 * rng.normal())
            });
            let raw = ctl.step(&c).expect("raw").twist;
            let filt = ctl.step_filtered(f64::from(k) / 30.0, &c, &mut filter).expect("filtered").twist;
            if let (Some(r), Some(f)) = (raw_prev, filt_prev) {
                let (r, f): (VirtualCameraTwist, VirtualCameraTwist) = (r, f);
                raw_sq += (raw.vx_m_s - r.vx_m_s).powi(2) + (raw.wy_rad_s - r.wy_rad_s).powi(2);
                filt_sq += (filt.vx_m_s - f.vx_m_s).powi(2) + (filt.wy_rad_s - f.wy_rad_s).powi(2);
            }
            (raw_prev, filt_prev) = (Some(raw), Some(filt));
        }
        assert!(filt_sq * 16.0 < raw_sq, "raw {raw_sq:.4}, filtered {filt_sq:.4}");
    }
}
