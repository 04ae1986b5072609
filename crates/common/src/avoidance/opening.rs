//! A gate's opening seen in a depth map from in front of it, at the pass altitude: the
//! run of far columns between the two posts. It closes the pass's loop where the tag has
//! left the view (below the image once the climb begins): the climb's end, the wait and
//! the forward leg were flown on PX4's estimate alone, and an optical-flow estimate's
//! bias moved the vehicle 0.3 m sideways in the 3-4 s they take, into a post.

use super::MemoryParams;

/// The middle rows the opening is looked for in, fractions of the height: clear of the
/// top and bottom bars (0.4 m above and below the camera) from 2.6 m in.
const ROWS: (f64, f64) = (0.35, 0.65);
/// Openings narrower or wider than this are something else, m.
const WIDTH_M: (f64, f64) = (0.5, 2.0);
/// Columns beside an edge whose median gives the post's depth.
const EDGE_COLUMNS: usize = 3;

/// Where the opening is, seen from the camera.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OpeningView {
    /// The opening's centre right of the camera's axis, m (negative: left).
    pub centre_m: f64,
    /// Between the posts' inner edges, m.
    pub width_m: f64,
    /// The posts' mean depth, m.
    pub depth_m: f64,
}

/// The opening in `map` (inverse depth, the memory's units): from the centre column
/// outward, the first columns nearer than the memory's reach on each side are the posts.
/// `None` when the centre itself is near (something stands in the opening, or there is no
/// opening), when a post is out of view, or when the width is not a gate's.
pub fn opening_of(map: &[f32], width: usize, height: usize, p: &MemoryParams) -> Option<OpeningView> {
    if width < 2 * EDGE_COLUMNS + 2 || height < 4 || map.len() < width * height {
        return None;
    }
    let (v0, v1) = ((ROWS.0 * height as f64) as usize, ((ROWS.1 * height as f64) as usize).max(1));
    let mut column = Vec::with_capacity(v1 - v0);
    let medians: Vec<f32> = (0..width)
        .map(|u| {
            column.clear();
            column.extend((v0..v1).map(|v| map[v * width + u]));
            let mid = column.len() / 2;
            *column.select_nth_unstable_by(mid, f32::total_cmp).1
        })
        .collect();
    let cut = p.cut();
    let near = |u: usize| medians[u] > cut;
    let centre = width / 2;
    if near(centre) || near(centre - 1) {
        return None;
    }
    let left = (0..centre).rev().find(|&u| near(u))?;
    let right = (centre..width).find(|&u| near(u))?;
    let depth = |edge: usize, outward: bool| {
        let cols: Vec<usize> = if outward {
            (edge.saturating_sub(EDGE_COLUMNS - 1)..=edge).collect()
        } else {
            (edge..(edge + EDGE_COLUMNS).min(width)).collect()
        };
        let mut vals: Vec<f32> = cols.iter().map(|&u| medians[u]).filter(|&d| d > cut).collect();
        let mid = vals.len() / 2;
        vals.select_nth_unstable_by(mid, f32::total_cmp);
        p.inverse_depth_scale / f64::from(vals[mid])
    };
    let tan_half = (p.hfov_rad / 2.0).tan();
    // The inner edge of a post: the boundary between its first column and the opening.
    let lateral = |boundary: f64, z: f64| z * (2.0 * boundary / width as f64 - 1.0) * tan_half;
    let (zl, zr) = (depth(left, true), depth(right, false));
    let (yl, yr) = (lateral(left as f64 + 1.0, zl), lateral(right as f64, zr));
    let view = OpeningView { centre_m: (yl + yr) / 2.0, width_m: yr - yl, depth_m: (zl + zr) / 2.0 };
    (view.width_m >= WIDTH_M.0 && view.width_m <= WIDTH_M.1).then_some(view)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 256;
    const H: usize = 256;

    /// The map of a gate `depth_m` ahead whose opening's centre is `centre_m` right of the
    /// axis, 1 m wide with 6 cm posts, the room 6 m away behind it.
    fn gate_map(centre_m: f64, depth_m: f64) -> Vec<f32> {
        let p = MemoryParams::default();
        let tan_half = (p.hfov_rad / 2.0).tan();
        let mut m = vec![(1350.0 / 6.0) as f32; W * H];
        for u in 0..W {
            let y = depth_m * (2.0 * (u as f64 + 0.5) / W as f64 - 1.0) * tan_half - centre_m;
            if (0.5..0.56).contains(&y.abs()) {
                for v in 0..H {
                    m[v * W + u] = (1350.0 / depth_m) as f32;
                }
            }
        }
        m
    }

    #[test]
    fn the_opening_is_found_where_it_is() {
        let p = MemoryParams::default();
        for centre in [-0.2, 0.0, 0.12] {
            let o = opening_of(&gate_map(centre, 1.25), W, H, &p).expect("seen");
            assert!((o.centre_m - centre).abs() < 0.02, "{centre}: {o:?}");
            assert!((o.width_m - 1.0).abs() < 0.05 && (o.depth_m - 1.25).abs() < 0.05, "{o:?}");
        }
    }

    #[test]
    fn no_opening_when_blocked_out_of_view_or_not_a_gate() {
        let p = MemoryParams::default();
        // A person in the opening.
        let mut m = gate_map(0.0, 1.25);
        for v in 0..H {
            for u in 120..136 {
                m[v * W + u] = 1350.0;
            }
        }
        assert_eq!(opening_of(&m, W, H, &p), None);
        // A post out of view (too near to see both).
        assert_eq!(opening_of(&gate_map(0.3, 0.5), W, H, &p), None);
        // An empty room.
        assert_eq!(opening_of(&vec![100.0; W * H], W, H, &p), None);
    }
}
