//! Which way a board was printed, found from the views: every [`Layout`] (where the first
//! id sits, how the tags are turned) is fitted to every view with a plane homography, and
//! the one that fits is kept. A board printed by `calib board`, by OpenCV's aruco module or
//! laid out as Kalibr's aprilgrid is read without the user knowing which convention it
//! follows; the board file may also name it (`numbering`, `tag_turn_deg`).
//!
//! Two layouts that differ by turning the whole board 180° (numbering from the opposite
//! corner, tags turned a further 180°) give the same points up to the board's own pose, so
//! they fit equally and calibrate to the same intrinsics; the first in
//! [`Layout::all`]'s order is kept.

use anyhow::{Result, bail};
use nalgebra::{DMatrix, Matrix3, SymmetricEigen, Vector3};

use vision::board::{Board, Layout};

/// One image's board tags as the detector saw them: (id, corners in pixels).
#[derive(Debug, Clone)]
pub struct Detections {
    pub name: String,
    pub tags: Vec<(u32, [[f64; 2]; 4])>,
}

/// How well one layout fits: the median over views of each view's homography RMS, px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    pub layout: Layout,
    pub median_rms_px: f64,
}

/// The layout used and how it was chosen.
#[derive(Debug, Clone)]
pub struct Choice {
    pub layout: Layout,
    /// Named in the board file (true) or found from the views.
    pub given: bool,
    /// Every layout's fit, best first.
    pub fits: Vec<Fit>,
}

impl Choice {
    /// For the report: "numbering from the bottom-left, tags turned 180° (found: 0.21 px;
    /// next numbering from ..., 38.5 px)".
    pub fn describe(&self) -> String {
        let own = self.fits.iter().find(|f| f.layout == self.layout).map_or(f64::NAN, |f| f.median_rms_px);
        let next = self.fits.iter().find(|f| !same_fit(f.median_rms_px, own));
        let how = if self.given { "from the board file" } else { "found from the views" };
        match next {
            Some(n) => format!(
                "{} ({how}: homography RMS {own:.2} px; next best, {}: {:.1} px)",
                self.layout, n.layout, n.median_rms_px
            ),
            None => format!("{} ({how}: homography RMS {own:.2} px)", self.layout),
        }
    }
}

/// A distinct layout must fit this many times worse than the chosen one.
const MARGIN: f64 = 3.0;

fn same_fit(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.02 * a.max(b) + 1e-9
}

/// Fits every layout to the views with two or more board tags and picks one: `given`
/// when the board file names it (with a warning in `warnings` when another fits far
/// better), else the one that fits clearly better than every distinct other. Refuses
/// when none does.
pub fn choose(
    board: &Board,
    views: &[Detections],
    given: Option<Layout>,
    image_diagonal_px: f64,
    warnings: &mut Vec<String>,
) -> Result<Choice> {
    let usable: Vec<&Detections> = views.iter().filter(|v| v.tags.len() >= 2).collect();
    let mut fits: Vec<Fit> = Layout::all()
        .into_iter()
        .map(|layout| {
            let mut per_view: Vec<f64> =
                usable.iter().filter_map(|v| view_rms(board, v, layout)).filter(|r| r.is_finite()).collect();
            per_view.sort_by(f64::total_cmp);
            let median_rms_px = if per_view.is_empty() { f64::NAN } else { per_view[per_view.len() / 2] };
            Fit { layout, median_rms_px }
        })
        .collect();
    // Stable: ties keep Layout::all()'s order of preference.
    fits.sort_by(|a, b| a.median_rms_px.total_cmp(&b.median_rms_px));
    if let Some(layout) = given {
        let own = fits.iter().find(|f| f.layout == layout).map_or(f64::NAN, |f| f.median_rms_px);
        if let Some(best) = fits.first()
            && best.median_rms_px * MARGIN < own
        {
            warnings.push(format!(
                "the board file says {layout} ({own:.1} px), but {} fits the views far better ({:.2} px): check `numbering` and `tag_turn_deg`",
                best.layout, best.median_rms_px
            ));
        }
        return Ok(Choice { layout, given: true, fits });
    }
    if usable.is_empty() {
        // One tag per view (a single-tag board): every layout fits; the board file's own.
        return Ok(Choice { layout: Layout::OURS, given: false, fits });
    }
    let best = fits[0];
    // The first in preference order among those that fit as well as the best.
    let chosen = Layout::all()
        .into_iter()
        .find(|l| fits.iter().any(|f| f.layout == *l && same_fit(f.median_rms_px, best.median_rms_px)))
        .unwrap_or(best.layout);
    let runner_up = fits.iter().find(|f| !same_fit(f.median_rms_px, best.median_rms_px));
    let fits_at_all = best.median_rms_px.is_finite() && best.median_rms_px < 0.02 * image_diagonal_px;
    let clear = runner_up.is_none_or(|r| r.median_rms_px > MARGIN * best.median_rms_px);
    if !fits_at_all || !clear {
        let table: Vec<String> =
            fits.iter().take(4).map(|f| format!("{}: {:.1} px", f.layout, f.median_rms_px)).collect();
        bail!(
            "the board file does not match the views: no board layout fits them clearly ({}); check rows, cols, first_id and spacing in the board file, or name the layout there (`numbering: top-left|bottom-left|top-right|bottom-right`, `tag_turn_deg: 0|90|180|270`)",
            table.join("; ")
        );
    }
    Ok(Choice { layout: chosen, given: false, fits })
}

/// The RMS, px, of the homography fitted to one view's board points under `layout`.
fn view_rms(board: &Board, v: &Detections, layout: Layout) -> Option<f64> {
    let mut object = Vec::new();
    let mut image = Vec::new();
    for (id, corners) in &v.tags {
        let obj = board.tag_corners_in(*id, layout)?;
        for k in 0..4 {
            object.push([obj[k].x, obj[k].y]);
            image.push(corners[k]);
        }
    }
    let h = homography(&object, &image)?;
    let sq: f64 = object
        .iter()
        .zip(&image)
        .map(|(o, i)| {
            let p = h * Vector3::new(o[0], o[1], 1.0);
            (p.x / p.z - i[0]).powi(2) + (p.y / p.z - i[1]).powi(2)
        })
        .sum();
    Some((sq / object.len() as f64).sqrt())
}

/// Similarity that moves points to their centroid at mean distance sqrt(2) (Hartley).
fn normalizer(p: &[[f64; 2]]) -> Matrix3<f64> {
    let n = p.len() as f64;
    let (mx, my) = (p.iter().map(|q| q[0]).sum::<f64>() / n, p.iter().map(|q| q[1]).sum::<f64>() / n);
    let d = p.iter().map(|q| (q[0] - mx).hypot(q[1] - my)).sum::<f64>() / n;
    let s = if d > 1e-12 { std::f64::consts::SQRT_2 / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

/// The plane homography from `from` to `to` (normalized DLT); `None` for fewer than four
/// points or a degenerate set.
pub fn homography(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    if from.len() < 4 || from.len() != to.len() {
        return None;
    }
    let (ta, tb) = (normalizer(from), normalizer(to));
    let mut a = DMatrix::<f64>::zeros(2 * from.len(), 9);
    for (k, (p, q)) in from.iter().zip(to).enumerate() {
        let p = ta * Vector3::new(p[0], p[1], 1.0);
        let q = tb * Vector3::new(q[0], q[1], 1.0);
        let (x, y, u, v) = (p.x / p.z, p.y / p.z, q.x / q.z, q.y / q.z);
        let rows = [[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u], [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]];
        for (r, row) in rows.iter().enumerate() {
            for (c, value) in row.iter().enumerate() {
                a[(2 * k + r, c)] = *value;
            }
        }
    }
    let ata = a.transpose() * &a;
    let eig = SymmetricEigen::new(ata);
    let (i, _) = eig.eigenvalues.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = eig.eigenvectors.column(i);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let out = tb.try_inverse()? * hn * ta;
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vision::board::Numbering;

    fn board() -> Board {
        Board { rows: 3, cols: 4, tag_size_m: 0.04, spacing: 0.3, first_id: 0 }
    }

    /// A view of `board` printed as `printed`, seen through a known homography.
    fn seen(printed: Layout) -> Detections {
        let h = Matrix3::new(2400.0, 150.0, 100.0, -90.0, 2500.0, 80.0, 0.1, 0.3, 1.0);
        let b = board();
        let tags = b
            .ids()
            .map(|id| {
                let c = b.tag_corners_in(id, printed).expect("on the board");
                (
                    id,
                    c.map(|p| {
                        let q = h * Vector3::new(p.x, p.y, 1.0);
                        [q.x / q.z, q.y / q.z]
                    }),
                )
            })
            .collect();
        Detections { name: "view".into(), tags }
    }

    #[test]
    fn homography_maps_the_points_it_was_fitted_to() {
        let v = seen(Layout::OURS);
        assert!(view_rms(&board(), &v, Layout::OURS).expect("fits") < 1e-6);
    }

    #[test]
    fn each_layout_is_found_or_its_180_degree_twin() {
        for printed in Layout::all() {
            let views = vec![seen(printed), seen(printed)];
            let c = choose(&board(), &views, None, 800.0, &mut vec![]).expect("found");
            let twin = Layout {
                numbering: match printed.numbering {
                    Numbering::TopLeft => Numbering::BottomRight,
                    Numbering::BottomRight => Numbering::TopLeft,
                    Numbering::TopRight => Numbering::BottomLeft,
                    Numbering::BottomLeft => Numbering::TopRight,
                },
                quarter_turns_cw: (printed.quarter_turns_cw + 2) % 4,
            };
            assert!(c.layout == printed || c.layout == twin, "printed {printed}, found {}", c.layout);
        }
    }

    #[test]
    fn opencv_and_kalibr_layouts_are_named_as_such() {
        let opencv = Layout { numbering: Numbering::TopLeft, quarter_turns_cw: 2 };
        let kalibr_by_opencv = Layout { numbering: Numbering::BottomLeft, quarter_turns_cw: 2 };
        for l in [Layout::OURS, opencv, kalibr_by_opencv] {
            let c = choose(&board(), &[seen(l)], None, 800.0, &mut vec![]).expect("found");
            assert_eq!(c.layout, l);
            assert!(c.describe().contains("found from the views"), "{}", c.describe());
        }
    }

    #[test]
    fn a_given_layout_is_used_and_a_better_one_is_pointed_out() {
        let mut warnings = vec![];
        let c = choose(&board(), &[seen(Layout::OURS)], Some(Layout::OURS), 800.0, &mut warnings).expect("given");
        assert!(c.given && warnings.is_empty());
        let turned = Layout { numbering: Numbering::TopLeft, quarter_turns_cw: 2 };
        let c = choose(&board(), &[seen(turned)], Some(Layout::OURS), 800.0, &mut warnings).expect("given");
        assert_eq!(c.layout, Layout::OURS);
        assert!(warnings.iter().any(|w| w.contains("fits the views far better")), "{warnings:?}");
    }

    #[test]
    fn views_that_fit_no_layout_are_refused_with_the_fix() {
        // Corners scattered at random: nothing fits.
        let mut rng = common::rng::SplitMix64::new(3);
        let mut v = seen(Layout::OURS);
        for t in &mut v.tags {
            for c in &mut t.1 {
                *c = [rng.uniform(0.0, 640.0), rng.uniform(0.0, 480.0)];
            }
        }
        let e = choose(&board(), &[v], None, 800.0, &mut vec![]).expect_err("refused").to_string();
        assert!(
            e.contains("no board layout fits") && e.contains("does not match") && e.contains("tag_turn_deg"),
            "{e}"
        );
    }
}
