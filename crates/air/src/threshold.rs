//! `air depth-threshold`: samples from captures or rendered views, the fit in
//! `flight::threshold`, and the config line.

use std::path::Path;

use anyhow::{Context, Result, bail};

use flight::depth::DepthEngine;
use flight::setup::{intrinsics_of, load_config};
use flight::threshold::{Sample, fit, report, roi_median};

use crate::cli::DepthThresholdArgs;

/// With --floor-calibration: the map calibrated on the floor of a level camera at the
/// given height (the configured camera's lens and mount), as `[avoidance.mask]
/// floor_calibration` calibrates it in flight.
fn calibrate(a: &DepthThresholdArgs, map: &mut vision::depth::DepthMap, height_m: f64, name: &str) -> Result<()> {
    if !a.floor_calibration {
        return Ok(());
    }
    let config = load_config(a.config.as_deref())?;
    let intrinsics = intrinsics_of(&config, a.config.as_deref().unwrap_or(Path::new("(built-in)")))?;
    let view = common::avoidance::FloorView {
        intrinsics,
        r_level_cam: common::frames::Tilt::default().r_level_body() * config.camera.mount().r_body_cam(),
        height_m,
    };
    let fit = view.fit(&map.data, map.width, map.height).with_context(|| format!("{name}: floor calibration"))?;
    fit.apply(&mut map.data);
    Ok(())
}

pub fn depth_threshold(a: &DepthThresholdArgs) -> Result<String> {
    let model_name = a.model.as_ref().map(|m| m.display().to_string());
    let mut net = match &a.model {
        Some(m) => Some(vision::onnx::DepthNet::load(&vision::depth::DepthConfig {
            model: m.clone(),
            providers: a.providers.clone(),
            ..Default::default()
        })?),
        None => None,
    };
    let (samples, what) = if rendering(a) {
        rendered(a, net.as_mut().map(|n| n as &mut dyn DepthEngine))?
    } else {
        let Some(net) = net.as_mut() else {
            bail!(
                "--model FILE is needed: the threshold is for one model's output (or --render --sim-depth for the simulator's)"
            );
        };
        (captured(a, net)?, model_name.clone().unwrap_or_default())
    };
    let f = fit(&samples, a.distance_m)?;
    let text = report(&samples, &f, &what);
    Ok(if a.floor_calibration {
        text.replace(
            "[avoidance.mask.threshold]",
            "[avoidance.mask]\nfloor_calibration = true\n[avoidance.mask.threshold]",
        )
    } else {
        text
    })
}

#[cfg(feature = "sim")]
fn rendering(a: &DepthThresholdArgs) -> bool {
    a.render
}

#[cfg(not(feature = "sim"))]
fn rendering(_: &DepthThresholdArgs) -> bool {
    false
}

/// `FILE=METRES` captures through the model.
fn captured(a: &DepthThresholdArgs, net: &mut vision::onnx::DepthNet) -> Result<Vec<Sample>> {
    if a.captures.is_empty() {
        bail!("no images: pass captures as FILE=METRES (the obstacle's distance), two distances or more");
    }
    let roi = a.roi.unwrap_or_default();
    let mut out = Vec::new();
    for c in &a.captures {
        let (file, metres) =
            c.rsplit_once('=').with_context(|| format!("`{c}`: expected FILE=METRES, for example near.png=0.8"))?;
        let distance_m: f64 = metres
            .parse()
            .ok()
            .filter(|d: &f64| *d > 0.0 && d.is_finite())
            .with_context(|| format!("`{c}`: the distance `{metres}` must be a positive number of metres"))?;
        let img = vision::capture::read_image(Path::new(file)).with_context(|| format!("`{c}`"))?;
        let mut map = net.infer(&img.rgb, img.width, img.height).with_context(|| format!("{file}: inference"))?;
        if a.floor_calibration {
            let height = a.height_m.context(
                "--floor-calibration with captures needs --height-m (the camera's height above the floor in them)",
            )?;
            calibrate(a, &mut map, height, file)?;
        }
        out.push(Sample { name: file.to_string(), distance_m, raw: roi_median(&map, roi) });
    }
    Ok(out)
}

/// A cylinder rendered at known distances, through the model or the simulator's source.
#[cfg(feature = "sim")]
fn rendered(a: &DepthThresholdArgs, net: Option<&mut dyn DepthEngine>) -> Result<(Vec<Sample>, String)> {
    let config = load_config(a.config.as_deref())?;
    let k = intrinsics_of(&config, a.config.as_deref().unwrap_or(Path::new("(built-in)")))?;
    let mut sim_source;
    let (engine, what): (&mut dyn DepthEngine, String) = match net {
        Some(n) => (n, a.model.as_ref().map(|m| m.display().to_string()).unwrap_or_default()),
        None if a.sim_depth => {
            sim_source = lab::commands::sim_depth(1);
            (sim_source.as_mut(), "the simulator's MiDaS-like source".to_string())
        }
        None => bail!("--render needs --model FILE (or --sim-depth for the simulator's own depth source)"),
    };
    let height_m = a.height_m.unwrap_or(1.0);
    let views = match a.arenas {
        Some(0) => bail!("--arenas 0: give at least one arena, or leave --arenas out for the empty room"),
        Some(n) => lab::commands::threshold_views_in_arenas(&config, &k, height_m, n, a.arena_seed),
        None => lab::commands::threshold_views(&config, &k, height_m),
    };
    let (mut out, mut unfitted) = (Vec::new(), 0);
    for (d, frame, box_roi) in views {
        let mut map = engine
            .infer(&frame)
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .context("the depth source gave no map for a rendered frame")?;
        let calibrated = calibrate(a, &mut map, height_m, &format!("the view at {d:.1} m"));
        if a.arenas.is_some() && calibrated.is_err() {
            unfitted += 1; // a busy scene whose floor the fit refused, as a flight would
            continue;
        }
        calibrated?;
        let roi: flight::threshold::Roi = a.roi.unwrap_or(box_roi);
        out.push(Sample { name: format!("rendered cylinder, {d:.1} m"), distance_m: d, raw: roi_median(&map, roi) });
    }
    if unfitted > 0 {
        eprintln!("air depth-threshold: {unfitted} rendered views left out: their floor could not be fitted");
    }
    Ok((out, what))
}

#[cfg(not(feature = "sim"))]
fn rendered(_: &DepthThresholdArgs, _: Option<&mut dyn DepthEngine>) -> Result<(Vec<Sample>, String)> {
    let _ = (load_config, intrinsics_of);
    bail!("--render needs the simulator: this is the flight build")
}
