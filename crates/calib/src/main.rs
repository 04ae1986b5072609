//! `calib`: camera calibration from AprilTag captures and the desired IBVS features.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use calib::boardfile::BoardFile;
use calib::{boardfile, desired, intrinsics};
use vision::board::Board;
use vision::camera::CameraSource;
use vision::capture::{FolderSource, VideoCaptureSource};
use vision::detect::{DetectorConfig, TagDetector};

/// Calibrate a camera from AprilTag board captures, and compute the desired IBVS features
/// (z*, a*) from a capture at the goal pose.
#[derive(Debug, Parser)]
#[command(name = "calib", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Generate a printable AprilTag grid board (tag36h11) and its board file beside it.
    Board {
        #[arg(long, default_value_t = 6)]
        rows: u32,
        #[arg(long, default_value_t = 6)]
        cols: u32,
        /// Edge of each tag's black square, metres, at 100 % print scale. Measure the print
        /// and correct the board file if your printer scales.
        #[arg(long, default_value_t = 0.04)]
        tag_size: f64,
        /// Gap between tags as a fraction of the tag edge (at least 0.25).
        #[arg(long, default_value_t = 0.3)]
        spacing: f64,
        /// First tag id.
        #[arg(long, default_value_t = 0)]
        first_id: u32,
        /// Resolution of a PNG output.
        #[arg(long, default_value_t = 300.0)]
        dpi: f64,
        /// Output: .pdf, .png or .svg; the board file (.yaml) is written beside it.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// Capture calibration frames from a camera (or a folder of images): live detections
    /// and a coverage map in the terminal; a frame is saved when it adds coverage, or when
    /// you press Enter. Type q and Enter to stop.
    Capture {
        /// Camera: index, /dev/videoN, a GStreamer pipeline, a video file, or a folder.
        #[arg(long, default_value = "0")]
        device: String,
        /// Board file.
        #[arg(long, value_name = "FILE")]
        board: PathBuf,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Stop after saving this many frames.
        #[arg(long, default_value_t = 40)]
        max_frames: usize,
    },
    /// Calibrate intrinsics from a folder of captures; writes OpenCV YAML (--out), ROS
    /// camera_info YAML beside it (<out>_ros.yaml) and a PNG report (<out>_report.png).
    Intrinsics {
        /// Board file (YAML; Kalibr's aprilgrid keys are accepted too).
        #[arg(long, value_name = "FILE")]
        board: PathBuf,
        /// Folder of captures.
        dir: PathBuf,
        #[arg(long, value_name = "FILE", default_value = "camera.yaml")]
        out: PathBuf,
        /// Fewest usable views accepted.
        #[arg(long, default_value_t = 6)]
        min_views: usize,
        /// Lens model: pinhole (radial-tangential k1 k2 p1 p2 k3, what `air` uses) or
        /// fisheye (OpenCV's equidistant k1..k4, for wide lenses; `air` does not read it).
        #[arg(long, value_enum, default_value_t = LensModel::Pinhole)]
        model: LensModel,
    },
    /// Compute z*, a* and q* from a capture at the goal pose; prints a [[mission.gates]] snippet.
    Desired {
        #[arg(long, value_name = "FILE")]
        intrinsics: PathBuf,
        /// Tag edge (black square), metres.
        #[arg(long)]
        tag_size: f64,
        /// Which tag, when several are in view.
        #[arg(long)]
        id: Option<u32>,
        image: PathBuf,
    },
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum LensModel {
    Pinhole,
    Fisheye,
}

fn board_cmd(rows: u32, cols: u32, tag_size: f64, spacing: f64, first_id: u32, dpi: f64, out: &Path) -> Result<()> {
    let yaml = boardfile::to_yaml(&Board { rows, cols, tag_size_m: tag_size, spacing, first_id });
    let board = boardfile::parse(&yaml, "--rows/--cols/--tag-size/--spacing")?.board;
    if !(50.0..=2400.0).contains(&dpi) {
        bail!("--dpi = {dpi} must be in [50, 2400]");
    }
    let what = boardfile::write_board(&board, out, dpi)?;
    let board_file = out.with_extension("yaml");
    std::fs::write(&board_file, yaml).with_context(|| format!("writing {}", board_file.display()))?;
    println!("wrote {} ({what}) and {}", out.display(), board_file.display());
    println!(
        "print it at 100 % (no \"fit to page\"), measure a black square, and set tag_size_m in {} if it is not {:.1} mm",
        board_file.display(),
        tag_size * 1000.0
    );
    Ok(())
}

fn intrinsics_cmd(board: &Path, dir: &Path, out: &Path, min_views: usize, model: LensModel) -> Result<()> {
    let BoardFile { board, layout } = boardfile::load(board)?;
    let mut warnings = Vec::new();
    let mut progress = |done: usize, total: usize| {
        let w = 30;
        let filled = done * w / total.max(1);
        eprint!("\rdetecting [{}{}] {done}/{total}", "#".repeat(filled), ".".repeat(w - filled));
        let _ = std::io::stderr().flush();
    };
    let collected = intrinsics::collect_views(dir, &board, layout, &mut progress, &mut warnings)?;
    eprintln!();
    for w in &warnings {
        eprintln!("calib: warning: {w}");
    }
    println!("board layout: {}", collected.layout.describe());
    if collected.cut_tags > 0 {
        println!("{} tags cut by the image edge left out", collected.cut_tags);
    }
    let (views, size) = (collected.views, collected.size);
    eprintln!("calibrating with {} views…", views.len());
    if board.rows * board.cols == 1 {
        eprintln!(
            "calib: warning: a single tag gives 4 points per view and weakly conditioned intrinsics; a grid board is better"
        );
    }
    if let LensModel::Fisheye = model {
        let f = intrinsics::calibrate_fisheye(&views, size, min_views)?;
        println!(
            "fisheye: fx {:.3} fy {:.3} cx {:.3} cy {:.3}  k1..k4 {:?}  RMS {:.3} px",
            f.fx, f.fy, f.cx, f.cy, f.k, f.rms_px
        );
        std::fs::write(out, f.to_opencv_yaml()).with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {} (distortion_model: fisheye; `air` reads the pinhole model only)", out.display());
        return Ok(());
    }
    let c = intrinsics::calibrate(&views, size, min_views)?;
    let k = &c.camera;
    let s = &c.std_dev;
    println!("image {}x{}, {} views, {} corners", size.0, size.1, views.len(), c.residuals.len());
    println!(
        "fx {:.3} ± {:.3}  fy {:.3} ± {:.3}  cx {:.3} ± {:.3}  cy {:.3} ± {:.3} px",
        k.fx, s[0], k.fy, s[1], k.cx, s[2], k.cy, s[3]
    );
    let d = k.distortion;
    println!(
        "k1 {:+.5} ± {:.5}  k2 {:+.5} ± {:.5}  p1 {:+.6}  p2 {:+.6}  k3 {:+.5}",
        d.k1, s[4], d.k2, s[5], d.p1, d.p2, d.k3
    );
    println!("RMS reprojection error {:.3} px; coverage of the image {:.0} %", c.rms_px, c.coverage * 100.0);
    for (name, e, kept) in &c.per_view {
        println!("  {:6.3} px {}{}", e, name, if *kept { "" } else { "  (dropped as an outlier)" });
    }
    if c.coverage < 0.6 {
        eprintln!(
            "calib: warning: corners cover only {:.0} % of the image; add views near the edges and corners",
            c.coverage * 100.0
        );
    }
    // The fit travels with the matrix (OpenCV's calibration sample writes the same RMS
    // key); `air doctor` warns on a poor one.
    let yaml =
        format!("{}avg_reprojection_error: {:.6}\ncalib_coverage: {:.4}\n", k.to_opencv_yaml(), c.rms_px, c.coverage);
    std::fs::write(out, yaml).with_context(|| format!("writing {}", out.display()))?;
    let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or("camera");
    let ros = out.with_file_name(format!("{stem}_ros.yaml"));
    std::fs::write(&ros, k.to_ros_yaml(stem)).with_context(|| format!("writing {}", ros.display()))?;
    let report = out.with_file_name(format!("{stem}_report.png"));
    intrinsics::write_report(&c, &report)?;
    println!("wrote {}, {} and {}", out.display(), ros.display(), report.display());
    Ok(())
}

fn capture_cmd(device: &str, board: &Path, out: &Path, max_frames: usize) -> Result<()> {
    let board = boardfile::load(board)?.board;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut src: Box<dyn CameraSource> = if Path::new(device).is_dir() {
        Box::new(FolderSource::new(Path::new(device)))
    } else {
        Box::new(VideoCaptureSource::new(device))
    };
    src.open()?;
    let mut det = TagDetector::new(DetectorConfig { decimation: 2.0, ..DetectorConfig::default() })?;
    // Enter on stdin asks for a save; "q" stops.
    let (tx, keys) = std::sync::mpsc::sync_channel::<String>(8);
    let _ = std::thread::Builder::new().name("keys".into()).spawn(move || {
        for line in std::io::stdin().lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let (gx, gy) = (16usize, 12usize);
    let mut covered = vec![0u32; gx * gy];
    let mut saved = 0;
    while saved < max_frames {
        let Some(img) = src.grab()? else { break };
        let gray: Vec<u8> = common::camera::rgb_to_luma(&img.rgb);
        let dets: Vec<_> =
            det.detect(&gray, img.width, img.height, &[]).into_iter().filter(|d| board.ids().contains(&d.id)).collect();
        let cell = |p: [f64; 2]| {
            let i = ((p[0] / img.width as f64) * gx as f64).floor().clamp(0.0, (gx - 1) as f64) as usize;
            let j = ((p[1] / img.height as f64) * gy as f64).floor().clamp(0.0, (gy - 1) as f64) as usize;
            j * gx + i
        };
        let new_cells = dets
            .iter()
            .flat_map(|d| d.corners_px)
            .map(cell)
            .filter(|c| covered[*c] == 0)
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        let mut wanted = false;
        let mut quit = false;
        for k in keys.try_iter() {
            if k.trim() == "q" {
                quit = true;
            } else {
                wanted = true;
            }
        }
        if quit {
            break;
        }
        let save = dets.len() >= 4 && (wanted || new_cells >= 3);
        if save {
            let path = out.join(format!("capture_{saved:03}.png"));
            vision::image::RgbImage { width: img.width, height: img.height, data: img.rgb.clone() }.write_png(&path)?;
            for d in &dets {
                for p in d.corners_px {
                    covered[cell(p)] += 1;
                }
            }
            saved += 1;
        }
        // The terminal view: tags seen, frames saved, and the coverage map.
        let mut screen = String::from("\x1b[H\x1b[2J");
        screen.push_str(&format!(
            "calib capture: {} board tags in view, {saved}/{max_frames} saved (Enter: save, q Enter: stop)\n",
            dets.len()
        ));
        for j in 0..gy {
            for i in 0..gx {
                screen.push(match covered[j * gx + i] {
                    0 => '.',
                    1..=3 => '+',
                    _ => '#',
                });
            }
            screen.push('\n');
        }
        print!("{screen}");
        let _ = std::io::stdout().flush();
    }
    let share = covered.iter().filter(|c| **c > 0).count() as f64 / covered.len() as f64;
    println!("saved {saved} frames in {}; coverage {:.0} % of the image", out.display(), share * 100.0);
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Board { rows, cols, tag_size, spacing, first_id, dpi, out } => {
            board_cmd(*rows, *cols, *tag_size, *spacing, *first_id, *dpi, out)
        }
        Command::Capture { device, board, out, max_frames } => capture_cmd(device, board, out, *max_frames),
        Command::Intrinsics { board, dir, out, min_views, model } => {
            intrinsics_cmd(board, dir, out, *min_views, *model)
        }
        Command::Desired { intrinsics, tag_size, id, image } => vision::intrinsics::load_intrinsics(intrinsics)
            .map_err(anyhow::Error::from)
            .and_then(|cam| desired::measure(image, &cam, *tag_size, *id).map(|d| print!("{}", d.toml(*tag_size)))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("calib: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
