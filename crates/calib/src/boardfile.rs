//! The board file (YAML) and printable boards (PNG, SVG, PDF).
//!
//! Our keys: `rows`, `cols`, `tag_size_m`, `spacing`, `first_id`, `family`, and the
//! layout, optional: `numbering` (top-left, bottom-left, top-right, bottom-right: the
//! corner of the first id) and `tag_turn_deg` (0, 90, 180, 270: how each printed tag is
//! turned clockwise against the AprilTag library's image of it; OpenCV's aruco draws
//! tag36h11 turned 180°). Without them `calib intrinsics` finds the layout from the views
//! (`crate::layout`). Kalibr's aprilgrid keys are accepted as input: `tagRows`,
//! `tagCols`, `tagSize`, `tagSpacing` (`target_type: aprilgrid`). Kalibr's own printed
//! grids use a 2-bit border that the AprilTag 3 detector does not find; the same grid
//! drawn with a 1-bit border (OpenCV's aruco, `calib board`) is found.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};
use yaml_rust2::{Yaml, YamlLoader};

use vision::board::{Board, Layout, Numbering};

/// A board file: the board, and its layout when the file names it.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardFile {
    pub board: Board,
    /// `numbering` and `tag_turn_deg`, when both are given; `None`: find it from the views.
    pub layout: Option<Layout>,
}

fn number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Integer(i) => Some(*i as f64),
        Yaml::Real(s) => s.parse().ok(),
        _ => None,
    }
}

/// Parses a board file; errors name the file and the field.
pub fn parse(text: &str, file: &str) -> Result<BoardFile> {
    let docs = YamlLoader::load_from_str(text).map_err(|e| anyhow::anyhow!("{file}: not valid YAML: {e}"))?;
    let d = docs.first().with_context(|| format!("{file}: empty board file"))?;
    let get = |ours: &str, kalibr: &str| -> Option<f64> {
        let a = &d[ours];
        let b = &d[kalibr];
        if !a.is_badvalue() {
            number(a)
        } else if !b.is_badvalue() {
            number(b)
        } else {
            None
        }
    };
    let need = |ours: &str, kalibr: &str| -> Result<f64> {
        get(ours, kalibr)
            .with_context(|| format!("{file}: field `{ours}` (or Kalibr's `{kalibr}`) is missing or not a number"))
    };
    if let Some(f) = d["family"].as_str()
        && f != "tag36h11"
    {
        bail!("{file}: family `{f}` is not supported; boards are tag36h11");
    }
    let rows = need("rows", "tagRows")?;
    let cols = need("cols", "tagCols")?;
    let tag = need("tag_size_m", "tagSize")?;
    let spacing = need("spacing", "tagSpacing")?;
    let first = get("first_id", "first_id").unwrap_or(0.0);
    if !((0.0..=586.0).contains(&first) && first.fract() == 0.0) {
        bail!("{file}: `first_id` = {first} must be a tag36h11 id, a whole number in 0..=586");
    }
    let whole = |v: f64, name: &str| -> Result<u32> {
        if (1.0..=50.0).contains(&v) && v.fract() == 0.0 {
            Ok(v as u32)
        } else {
            bail!("{file}: `{name}` = {v} must be a whole number in 1..=50")
        }
    };
    let board = Board {
        rows: whole(rows, "rows")?,
        cols: whole(cols, "cols")?,
        tag_size_m: tag,
        spacing,
        first_id: first as u32,
    };
    if !(tag > 0.001 && tag < 2.0) {
        bail!("{file}: `tag_size_m` = {tag} must be the black square's edge in metres, e.g. 0.04");
    }
    if !(0.25..=5.0).contains(&spacing) {
        bail!("{file}: `spacing` = {spacing} must be at least 0.25 (room for the white borders) and at most 5");
    }
    if board.first_id + board.rows * board.cols > 587 {
        bail!(
            "{file}: the board needs ids up to {}, beyond tag36h11's 586",
            board.first_id + board.rows * board.cols - 1
        );
    }
    let numbering = match &d["numbering"] {
        Yaml::BadValue => None,
        y => Some(y.as_str().and_then(Numbering::parse).with_context(|| {
            format!("{file}: `numbering` must be one of top-left, bottom-left, top-right, bottom-right (the corner of the first id)")
        })?),
    };
    let turn = match &d["tag_turn_deg"] {
        Yaml::BadValue => None,
        y => Some(
            number(y)
                .filter(|t| [0.0, 90.0, 180.0, 270.0].contains(t))
                .map(|t| (t / 90.0) as u8)
                .with_context(|| format!("{file}: `tag_turn_deg` must be 0, 90, 180 or 270"))?,
        ),
    };
    let layout = match (numbering, turn) {
        (Some(numbering), Some(quarter_turns_cw)) => Some(Layout { numbering, quarter_turns_cw }),
        (None, None) => None,
        _ => bail!("{file}: give both `numbering` and `tag_turn_deg`, or neither (then the views decide)"),
    };
    Ok(BoardFile { board, layout })
}

/// Reads a board file.
pub fn load(path: &Path) -> Result<BoardFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read board file {}", path.display()))?;
    parse(&text, &path.display().to_string())
}

/// The board file text.
pub fn to_yaml(b: &Board) -> String {
    format!(
        "# AprilTag grid board for `calib intrinsics`. Measure the printed black squares and\n# correct tag_size_m if the print is not to scale.\nfamily: tag36h11\nrows: {}\ncols: {}\ntag_size_m: {}\nspacing: {}\nfirst_id: {}\n# As `calib board` prints it: the first id top-left, tags as the AprilTag library draws them.\nnumbering: top-left\ntag_turn_deg: 0\n",
        b.rows, b.cols, b.tag_size_m, b.spacing, b.first_id
    )
}

/// Black squares of the printed board as rectangles (x, y, w, h) in metres from the
/// pattern's top-left corner (outer white border included in the extent).
fn black_cells(b: &Board) -> Result<Vec<(f64, f64, f64, f64)>> {
    let patterns = b.patterns().context("tag patterns")?;
    let cell = b.tag_size_m / 8.0;
    let mut out = Vec::new();
    for (k, t) in patterns.iter().enumerate() {
        let (r, c) = ((k as u32 / b.cols) as f64, (k as u32 % b.cols) as f64);
        // Pattern origin: the outer white border starts one cell before the black square.
        let (x0, y0) = (c * b.pitch_m(), r * b.pitch_m());
        for j in 0..t.cells {
            for i in 0..t.cells {
                if !t.is_white(j, i) {
                    out.push((x0 + i as f64 * cell, y0 + j as f64 * cell, cell, cell));
                }
            }
        }
    }
    Ok(out)
}

/// Writes the board as PNG (at `dpi`), SVG or PDF (true size), by the file's extension.
pub fn write_board(b: &Board, out: &Path, dpi: f64) -> Result<String> {
    let (w, h) = b.extent_m();
    let cells = black_cells(b)?;
    let ext = out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    match ext.as_str() {
        "png" => {
            let ppm = dpi / 0.0254;
            let (pw, ph) = ((w * ppm).round() as usize, (h * ppm).round() as usize);
            if pw * ph > 200_000_000 {
                bail!("{}: {pw}x{ph} px is too large; lower --dpi", out.display());
            }
            let mut img = vision::image::RgbImage { width: pw, height: ph, data: vec![255; pw * ph * 3] };
            for (x, y, cw, ch) in &cells {
                let (u0, v0) = ((x * ppm).round() as usize, (y * ppm).round() as usize);
                let (u1, v1) = (((x + cw) * ppm).round() as usize, ((y + ch) * ppm).round() as usize);
                for v in v0..v1.min(ph) {
                    for u in u0..u1.min(pw) {
                        img.data[(v * pw + u) * 3..(v * pw + u) * 3 + 3].fill(0);
                    }
                }
            }
            img.write_png(out)?;
            Ok(format!("{pw}x{ph} px at {dpi} dpi = {:.1} x {:.1} mm", w * 1000.0, h * 1000.0))
        }
        "svg" => {
            let mut s = format!(
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.3}mm\" height=\"{:.3}mm\" viewBox=\"0 0 {:.6} {:.6}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
                w * 1000.0,
                h * 1000.0,
                w,
                h
            );
            for (x, y, cw, ch) in &cells {
                let _ = writeln!(
                    s,
                    "<rect x=\"{x:.6}\" y=\"{y:.6}\" width=\"{cw:.6}\" height=\"{ch:.6}\" fill=\"black\"/>"
                );
            }
            s.push_str("</svg>\n");
            std::fs::write(out, s).with_context(|| format!("writing {}", out.display()))?;
            Ok(format!("{:.1} x {:.1} mm (print at 100 %)", w * 1000.0, h * 1000.0))
        }
        "pdf" => {
            let pt = 72.0 / 0.0254;
            let (pw, ph) = (w * pt, h * pt);
            let mut content = String::from("0 g\n");
            for (x, y, cw, ch) in &cells {
                let _ = writeln!(content, "{:.3} {:.3} {:.3} {:.3} re f", x * pt, ph - (y + ch) * pt, cw * pt, ch * pt);
            }
            let objects = [
                "<< /Type /Catalog /Pages 2 0 R >>".to_string(),
                "<< /Type /Pages /Kids [3 0 R] /Count 1 >>".to_string(),
                format!("<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {pw:.3} {ph:.3}] /Contents 4 0 R >>"),
                format!("<< /Length {} >>\nstream\n{content}endstream", content.len()),
            ];
            let mut pdf = String::from("%PDF-1.4\n");
            let mut offsets = Vec::new();
            for (i, o) in objects.iter().enumerate() {
                offsets.push(pdf.len());
                let _ = write!(pdf, "{} 0 obj\n{o}\nendobj\n", i + 1);
            }
            let xref = pdf.len();
            let _ = write!(pdf, "xref\n0 {}\n0000000000 65535 f \n", objects.len() + 1);
            for off in offsets {
                let _ = writeln!(pdf, "{off:010} 00000 n ");
            }
            let _ = write!(pdf, "trailer\n<< /Size {} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n", objects.len() + 1);
            std::fs::write(out, pdf).with_context(|| format!("writing {}", out.display()))?;
            Ok(format!("{:.1} x {:.1} mm page (print at 100 %, no scaling)", w * 1000.0, h * 1000.0))
        }
        other => bail!("{}: unknown extension `{other}`; use .png, .svg or .pdf", out.display()),
    }
}
