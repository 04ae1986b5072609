//! `air ibvs-demo`: the kinematic closed loop from one start pose, printed as a table.

use std::fmt::Write as _;

use anyhow::{Context, Result, bail};
use common::ibvs::{DesiredFeatures, Gain, IbvsController, IbvsParams, InteractionModel};
use common::kinematic::{KinematicCamera, Sample, fly};

/// What `air ibvs-demo` flies (the command line's flags, checked by [`run`]).
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Start distance from the tag, m.
    pub distance_m: f64,
    /// Start bearing off the tag's normal, degrees (positive: to the tag's right).
    pub bearing_deg: f64,
    /// Start height below the tag centre, m (positive: below).
    pub height_m: f64,
    /// Heading error added to looking straight at the tag, degrees.
    pub heading_error_deg: f64,
    /// Tag edge, m.
    pub tag_size_m: f64,
    /// Desired distance z*, m.
    pub z_star_m: f64,
    /// Servo gain lambda, 1/s.
    pub gain: f64,
    /// Interaction-matrix estimate.
    pub interaction: InteractionModel,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// A row every this many seconds.
    pub every_s: f64,
    /// Give up after this long, s.
    pub max_s: f64,
}

/// Checks the arguments' ranges; the error names the flag.
fn check(a: &DemoOptions) -> Result<()> {
    for (name, v, lo, hi) in [
        ("--distance-m", a.distance_m, 0.3, 20.0),
        ("--tag-size-m", a.tag_size_m, 0.01, 5.0),
        ("--z-star-m", a.z_star_m, 0.2, 20.0),
        ("--gain", a.gain, 1e-3, 10.0),
        ("--rate-hz", a.rate_hz, 1.0, 1000.0),
        ("--every-s", a.every_s, 1e-3, 60.0),
        ("--max-s", a.max_s, 0.1, 3600.0),
    ] {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            bail!("{name} = {v} is out of range; use a value between {lo} and {hi}");
        }
    }
    Ok(())
}

/// One row of the table.
fn row(out: &mut String, s: &Sample) {
    let _ = writeln!(
        out,
        "{:>6.2} {:>8.4} | {:>+8.4} {:>+8.4} {:>+8.4} {:>+8.4} | {:>+7.3} {:>+7.3} {:>+7.3} {:>+8.3}{}",
        s.time_s,
        s.error_norm,
        s.error[0],
        s.error[1],
        s.error[2],
        s.error[3],
        s.twist.vz_m_s,
        s.twist.vx_m_s,
        s.twist.vy_m_s,
        s.twist.wy_rad_s,
        if s.saturated { "  (saturated)" } else { "" }
    );
}

/// Runs the demo and returns the text to print.
pub fn run(a: &DemoOptions) -> Result<String> {
    check(a)?;
    let interaction = a.interaction;
    let params = IbvsParams { gain: Gain::Constant { lambda: a.gain }, interaction, ..IbvsParams::default() };
    let desired = DesiredFeatures::facing(a.tag_size_m, a.z_star_m);
    let ctl = IbvsController::new(params, desired).context("building the controller")?;
    let mut cam = KinematicCamera::on_bearing(
        a.distance_m,
        a.bearing_deg.to_radians(),
        a.height_m,
        a.heading_error_deg.to_radians(),
        a.tag_size_m,
    );
    if cam.corners().is_none() {
        bail!("the tag is behind the camera at this start pose; reduce --bearing-deg or --heading-error-deg");
    }
    let dt = 1.0 / a.rate_hz;
    let samples = fly(&ctl, &mut cam, dt, a.max_s, 1e-3)
        .context("the servo lost the tag (it left the front of the camera); try a smaller --bearing-deg")?;

    let mut out = String::new();
    let _ = writeln!(
        out,
        "IBVS closed loop on an ideal camera: start {:.2} m from a {:.2} m tag, {:+.1} deg off its normal, {:+.2} m below, heading error {:+.1} deg",
        a.distance_m, a.tag_size_m, a.bearing_deg, a.height_m, a.heading_error_deg
    );
    let _ = writeln!(
        out,
        "goal z* = {:.2} m, a* = {:.5}; lambda = {} 1/s, L = {:?}, {} Hz; features q = [xn yn an yaw]",
        desired.z_star_m, desired.a_star, a.gain, interaction, a.rate_hz
    );
    let _ = writeln!(
        out,
        "{:>6} {:>8} | {:>8} {:>8} {:>8} {:>8} | {:>7} {:>7} {:>7} {:>8}",
        "t_s", "|e|", "e_xn", "e_yn", "e_an", "e_yaw", "fwd", "right", "down", "yaw_r/s"
    );
    let every = (a.every_s / dt).round().max(1.0) as usize;
    for s in samples.iter().step_by(every) {
        row(&mut out, s);
    }
    let last = samples.last().context("no samples")?;
    if samples.len() % every != 1 {
        row(&mut out, last);
    }
    if last.error_norm < 1e-3 {
        let _ = writeln!(
            out,
            "converged in {:.2} s: error {:.4} -> {:.5}; camera ends {:.3} m in front of the tag, {:+.3} m to its side, heading {:+.2} deg",
            last.time_s,
            samples[0].error_norm,
            last.error_norm,
            -cam.position.z,
            cam.position.x,
            cam.yaw_rad.to_degrees()
        );
    } else {
        let _ = writeln!(
            out,
            "did not converge within {:.0} s: error {:.4} -> {:.4}",
            a.max_s, samples[0].error_norm, last.error_norm
        );
    }
    Ok(out)
}
