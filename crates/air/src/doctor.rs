//! `air doctor`: the checks of `flight::doctor`, run against the real parts (the camera,
//! the model, ONNX Runtime, PX4 over the configured wire). PX4 is probed first (the probe
//! and a simulated camera's link take the same address one after the other), but the
//! lines come out in the order a user fixes them: config, camera, tag, intrinsics, model,
//! ONNX Runtime, PX4.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Result;

use common::camera::CameraIntrinsics;
use common::config::Config;
use common::link::LinkAddress;
use flight::clock::{Clock, WallClock};
use flight::doctor::{CameraFacts, Report, exposure, judge_camera, judge_px4, probe_px4};
use flight::setup::{intrinsics_of, load_config};
use vision::camera::{CameraSource, RawImage};
use vision::detect::TagDetector;

use crate::cli::DoctorArgs;

/// Runs every check; the report, for printing.
pub fn doctor(a: &DoctorArgs) -> Result<Report> {
    let mut report = Report::default();
    let config = match load_config(Some(&a.config)) {
        Ok(c) => {
            let tags: Vec<String> = c.mission.gates.iter().map(|g| g.tag_id.to_string()).collect();
            report.ok("config", format!("{}: {} gates, tags {}", a.config.display(), tags.len(), tags.join(", ")));
            c
        }
        Err(e) => {
            report.fail(
                "config",
                format!("{e:#}"),
                "fix the field it names; `air check-config FILE` prints every default",
            );
            return Ok(report);
        }
    };
    let link: Option<LinkAddress> = match a.mavlink.parse() {
        Ok(l) => Some(l),
        Err(e) => {
            report.fail("PX4 link", e.to_string(), "use the syntax other MAVLink tools use");
            None
        }
    };
    // PX4 first: it frees the address for the simulated camera's link.
    let mut px4 = Report::default();
    if let Some(l) = &link {
        probe(l, &config, a.px4_timeout_s, &mut px4);
    }
    let intrinsics = intrinsics_of(&config, &a.config);
    let mut camera_lines = Report::default();
    match &intrinsics {
        Ok(k) => check_camera(a, &config, k, link.as_ref(), &mut camera_lines),
        Err(_) => {
            camera_lines.warn("camera", "not checked: the intrinsics did not load (below)", "fix the intrinsics first")
        }
    }
    report.lines.extend(camera_lines.lines);
    check_intrinsics(a, &config, &intrinsics, &mut report);
    check_depth(a, &mut report);
    report.lines.extend(px4.lines);
    Ok(report)
}

/// What `air run` checks before it flies (the camera and the model are already open, and
/// failed loudly if they could not be): PX4 heard and its parameters. Printed, and told
/// to each ground station that connects.
pub fn preflight(config_file: &Path, link: &LinkAddress, config: &Config) -> Report {
    let mut report = Report::default();
    report.ok("config", format!("{}: {} gates", config_file.display(), config.mission.gates.len()));
    probe(link, config, PREFLIGHT_PX4_TIMEOUT_S, &mut report);
    report
}

/// How long `air run` listens for PX4 before it reports it unheard and starts anyway (its
/// link keeps listening; the mission waits for it).
pub const PREFLIGHT_PX4_TIMEOUT_S: f64 = 3.0;

fn probe(link: &LinkAddress, config: &Config, timeout_s: f64, report: &mut Report) {
    let timeout = Duration::from_secs_f64(timeout_s.clamp(0.1, 120.0));
    match probe_px4(link, timeout) {
        Ok(Some(facts)) => judge_px4(&facts, link, config, report),
        Ok(None) => report.fail(
            "PX4 heard",
            format!("no autopilot heartbeat on {link} in {timeout_s:.0} s"),
            match link {
                LinkAddress::Serial { .. } => {
                    "check the wiring (TX to RX), the baud rate (SER_TEL2_BAUD), MAV_1_CONFIG = TELEM 2, and that PX4 is powered"
                }
                _ => "check that PX4 (or PX4 SITL, or `sim px4`) runs and sends to this address; udpin waits for it to speak first",
            },
        ),
        Err(e) => report.fail("PX4 heard", format!("{e:#}"), "fix the address or the device it names"),
    }
}

fn check_camera(
    a: &DoctorArgs,
    config: &Config,
    k: &CameraIntrinsics,
    link: Option<&LinkAddress>,
    report: &mut Report,
) {
    let Some(spec) = a.camera.as_deref() else {
        report.warn(
            "camera",
            "not checked (no --camera)",
            "pass --camera as to `air run` (/dev/video0, 0, a file, sim)",
        );
        return;
    };
    let clock: Arc<dyn Clock> = WallClock::new();
    let stop = Arc::new(AtomicBool::new(false));
    let mut link_worker = None;
    let source: Result<Box<dyn CameraSource>> = match spec {
        "sim" => match link {
            Some(l) => {
                let px4 = flight::runtime::Realtime::px4_link(config);
                match flight::runtime::spawn_link(l, Arc::clone(&px4), Arc::clone(&clock), Arc::clone(&stop)) {
                    Ok(w) => {
                        link_worker = Some(w);
                        sim_camera(a, config, k, &px4, &clock)
                    }
                    Err(e) => Err(e),
                }
            }
            None => Err(anyhow::anyhow!("--camera sim needs a valid --mavlink address")),
        },
        other => Ok(crate::real_camera(other)),
    };
    let result = source.and_then(|mut s| {
        s.open()?;
        Ok((s.describe(), look(s.as_mut(), a.camera_s)))
    });
    stop.store(true, Ordering::Relaxed);
    if let Some(w) = link_worker {
        w.join();
    }
    let (name, (facts, frames)) = match result {
        Ok(r) => r,
        Err(e) => {
            report.fail(
                "camera",
                format!("{e:#}"),
                "check the device or file (`air detect --camera` shows what it gives)",
            );
            return;
        }
    };
    let intrinsics_name = if config.camera.intrinsics.is_empty() {
        "built-in 640x480".to_string()
    } else {
        config.camera.intrinsics.clone()
    };
    judge_camera(&facts, &name, (k.width, k.height), &intrinsics_name, config.runtime.camera_rate_hz, report);
    if facts.frames > 0 {
        check_tag(config, k, &frames, report);
    }
}

#[cfg(feature = "sim")]
fn sim_camera(
    a: &DoctorArgs,
    config: &Config,
    k: &CameraIntrinsics,
    px4: &Arc<std::sync::Mutex<flight::px4_link::Px4Link>>,
    clock: &Arc<dyn Clock>,
) -> Result<Box<dyn CameraSource>> {
    Ok(lab::commands::telemetry_camera(a.arena.as_deref(), config, k, px4, clock)?.0)
}

#[cfg(not(feature = "sim"))]
fn sim_camera(
    _: &DoctorArgs,
    _: &Config,
    _: &CameraIntrinsics,
    _: &Arc<std::sync::Mutex<flight::px4_link::Px4Link>>,
    _: &Arc<dyn Clock>,
) -> Result<Box<dyn CameraSource>> {
    anyhow::bail!("--camera sim needs the simulator: this is the flight build (built without the `sim` feature)")
}

/// Grabs frames for `seconds` (a simulated camera that has no pose yet is waited for):
/// what they were like, and the last few for the tag check.
fn look(source: &mut dyn CameraSource, seconds: f64) -> (CameraFacts, Vec<RawImage>) {
    let start = Instant::now();
    let limit = Duration::from_secs_f64(seconds.clamp(0.2, 60.0));
    let (mut frames, mut first_at, mut last_at) = (0usize, None, start);
    let mut kept: Vec<RawImage> = Vec::new();
    while start.elapsed() < limit + Duration::from_secs(3) && (first_at.is_none_or(|t: Instant| t.elapsed() < limit)) {
        match source.grab() {
            Ok(Some(img)) => {
                frames += 1;
                first_at.get_or_insert_with(Instant::now);
                last_at = Instant::now();
                kept.push(img);
                if kept.len() > 5 {
                    kept.remove(0);
                }
            }
            Ok(None) => break,
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    let seconds = first_at.map_or(start.elapsed().as_secs_f64(), |t| (last_at - t).as_secs_f64());
    let (width, height, saturated, mean_luma) = match kept.last() {
        Some(img) => {
            let luma = img.luma.clone().unwrap_or_else(|| common::camera::rgb_to_luma(&img.rgb));
            let (s, m) = exposure(&luma);
            (img.width, img.height, s, m)
        }
        None => (0, 0, 0.0, 0.0),
    };
    (CameraFacts { frames, seconds, width, height, saturated, mean_luma }, kept)
}

fn check_tag(config: &Config, k: &CameraIntrinsics, frames: &[RawImage], report: &mut Report) {
    let mut detector = match TagDetector::new(config.detector.clone()) {
        Ok(d) => d,
        Err(e) => return report.fail("tag", e.to_string(), "fix [detector] in the config"),
    };
    let mut others = Vec::new();
    for img in frames.iter().rev() {
        let luma = img.luma.clone().unwrap_or_else(|| common::camera::rgb_to_luma(&img.rgb));
        for d in detector.detect(&luma, img.width, img.height, &[]) {
            match config.mission.gates.iter().position(|g| g.tag_id == d.id) {
                Some(i) => {
                    let size = config.mission.gates[i].tag_size_m;
                    let at = vision::pose::tag_pose(&d, k, size)
                        .map_or(String::new(), |p| format!(" at {:.2} m (tag_size_m {size} m)", p.distance_m));
                    return report.ok(
                        "tag",
                        format!("tag {} of gate {} seen{at}, margin {:.0}", d.id, i + 1, d.decision_margin),
                    );
                }
                None => others.push(d.id),
            }
        }
    }
    if others.is_empty() {
        report.warn(
            "tag",
            "no tag in view",
            "hold a printed tag of the mission in front of the camera (tag36h11, ids as in the config)",
        );
    } else {
        others.dedup();
        report.warn(
            "tag",
            format!("tag(s) {others:?} seen, but no gate of the config uses them"),
            "print the ids the config's gates name, or fix tag_id",
        );
    }
}

fn check_intrinsics(a: &DoctorArgs, config: &Config, k: &Result<CameraIntrinsics>, report: &mut Report) {
    let k = match k {
        Ok(k) => k,
        Err(e) => {
            return report.fail(
                "intrinsics",
                format!("{e:#}"),
                "run `calib intrinsics` and point camera.intrinsics at its file",
            );
        }
    };
    let what = format!("{}x{}, fx {:.1} fy {:.1}", k.width, k.height, k.fx, k.fy);
    if config.camera.intrinsics.is_empty() {
        if a.camera.as_deref() == Some("sim") || a.camera.is_none() {
            report.ok("intrinsics", format!("built-in D435i-like camera ({what}), the simulator's"));
        } else {
            report.warn(
                "intrinsics",
                format!("built-in D435i-like camera ({what}) on a real camera"),
                "calibrate this camera with `calib intrinsics` and set camera.intrinsics",
            );
        }
        return;
    }
    // `calib intrinsics` records its fit beside the matrix (OpenCV's own key for the RMS).
    let text = std::fs::read_to_string(&config.camera.intrinsics).unwrap_or_default();
    let field = |key: &str| {
        text.lines().find_map(|l| l.trim().strip_prefix(key)?.trim().strip_prefix(':')?.trim().parse::<f64>().ok())
    };
    let (rms, coverage) = (field("avg_reprojection_error"), field("calib_coverage"));
    let fit = match (rms, coverage) {
        (Some(r), Some(c)) => format!("; RMS {r:.2} px, coverage {:.0} %", c * 100.0),
        (Some(r), None) => format!("; RMS {r:.2} px"),
        _ => "; fit not recorded".into(),
    };
    if rms.is_some_and(|r| r > 1.0) || coverage.is_some_and(|c| c < 0.6) {
        report.warn(
            "intrinsics",
            format!("{}: {what}{fit}", config.camera.intrinsics),
            "calibrate again with the board over the whole image, corners included, in focus",
        );
    } else {
        report.ok("intrinsics", format!("{}: {what}{fit}", config.camera.intrinsics));
    }
}

fn check_depth(a: &DoctorArgs, report: &mut Report) {
    let cfg = vision::depth::DepthConfig {
        model: a.model.clone().unwrap_or_else(|| vision::depth::DepthConfig::default().model),
        providers: a.providers.clone(),
        ..Default::default()
    };
    if a.no_avoidance {
        report.ok("depth model", "IBVS alone (--no-avoidance): no model needed");
    } else if a.camera.as_deref() == Some("sim") && a.model.is_none() {
        report.ok("depth model", "the simulator's MiDaS-like source (--camera sim, no --model)");
    } else {
        match vision::onnx::DepthNet::load(&cfg) {
            Ok(mut net) => {
                let s = net.signature.clone();
                let input = vec![0.0f32; 3 * s.input_width * s.input_height];
                let start = Instant::now();
                let inferred = net.infer_tensor(input);
                let ms = start.elapsed().as_secs_f64() * 1e3;
                let used = vision::onnx::provider_in_use(&cfg.providers);
                let wanted = cfg.providers.first().copied().unwrap_or(vision::depth::Provider::Cpu);
                match inferred {
                    Ok(_) if used == "CPU" && wanted != vision::depth::Provider::Cpu => report.warn(
                        "depth model",
                        format!(
                            "{}: --providers asks for {wanted:?} first, but this ONNX Runtime library has no such provider: it runs on the CPU ({ms:.1} ms for one inference)",
                            cfg.model.display()
                        ),
                        "install ONNX Runtime's GPU build (on a Jetson, NVIDIA's onnxruntime-gpu wheel) and point ORT_DYLIB_PATH at its library; build air with --features cuda",
                    ),
                    Ok(_) => report.ok(
                        "depth model",
                        format!(
                            "{}: input `{}` {}x{}, output `{}`; one inference {ms:.1} ms on {}",
                            cfg.model.display(),
                            s.input_name,
                            s.input_width,
                            s.input_height,
                            s.output_name,
                            used
                        ),
                    ),
                    Err(e) => report.fail(
                        "depth model",
                        format!("{e:#}"),
                        "export the model again (opset 17, one NCHW input)",
                    ),
                }
            }
            Err(e) => report.fail(
                "depth model",
                format!("{e:#}"),
                "pass the MiDaS small ONNX file with --model, or fly IBVS alone with --no-avoidance",
            ),
        }
    }
    match vision::onnx::runtime_version(&cfg.library) {
        Ok((path, version)) => report.ok("ONNX Runtime", format!("{} (version {version})", path.display())),
        Err(e) => report.fail("ONNX Runtime", format!("{e:#}"), "run scripts/setup.sh, or set ORT_DYLIB_PATH"),
    }
}
