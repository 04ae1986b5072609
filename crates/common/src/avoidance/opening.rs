//! A gate's opening seen in a depth map from in front of it, at the pass altitude: the two
//! posts either side of the far run of columns through the opening. It closes the pass's
//! loop where the tag has left the view (below the image once the climb begins): the
//! climb's end, the wait and the forward leg were flown on PX4's estimate alone, and an
//! optical-flow estimate's bias moved the vehicle 0.3 m sideways in the 3-4 s they take,
//! into a post.
//!
//! The posts are found by their shape, not by a distance: a post is a narrow run of
//! columns that stands out nearer than the opening's interior, by more than the interior's
//! own spread. That holds in any units a positive affine map of inverse depth gives, so it
//! needs no calibration. It had read the posts against the obstacle memory's reach in
//! metres instead, which only the simulator's oracle met: a network's map calibrated on
//! the floor is nonsense in front of a gate (the gate's panel hides the floor, and the fit
//! then scales the map by a factor of a hundred and puts the room behind the opening
//! below zero), and in the pass, from 1 m or more before the gate, the network's opening
//! was found in 150 of 849 maps and was 0.14 m wrong at the median
//! (`docs/eval/opening-29000/`).
//!
//! What a view gives is the bearing of each post's inner edge, as a tangent. The gate's
//! known width then places the opening in metres without the map's scale
//! ([`OpeningView::centre_m`]).

/// The middle rows the opening is looked for in, fractions of the height: clear of the
/// top and bottom bars (0.4 m above and below the camera) from 1 m in.
const ROWS: (f64, f64) = (0.35, 0.65);
/// A post stands out by more than this many times the interior's median absolute
/// deviation from its median.
const PROMINENCE_MADS: f64 = 6.0;
/// A post's edge is where the profile crosses this fraction of the way from the interior
/// up to the post's peak.
const EDGE_LEVEL: f64 = 0.5;
/// A post is narrower than this share of the map's width (a 6 cm post fills 5 % of the
/// view from 1 m; the network blurs it to about 8 %); anything wider that does not reach
/// the map's edge is a wall or a panel, not a post.
const POST_MAX_SHARE: f64 = 0.19;
/// The view's distance to the posts, from their spread and the gate's width, may differ
/// from the distance expected by this fraction; a view farther off has found something
/// else.
const DEPTH_TOLERANCE: f64 = 0.25;

/// The bearings of the posts' inner edges, as tangents (right of the camera's axis
/// positive), of the posts that are in view.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct OpeningView {
    #[serde(default)]
    pub left_tan: Option<f64>,
    #[serde(default)]
    pub right_tan: Option<f64>,
}

impl OpeningView {
    /// The opening's centre right of the camera's axis, m, for an opening `width_m` wide
    /// whose plane is expected `distance_m` ahead. With both posts in view the centre
    /// follows from their bearings and the width alone, `w (l + r) / 2 (r - l)`, and the
    /// distance they imply, `w / (r - l)`, must be within [`DEPTH_TOLERANCE`] of the
    /// expected one; with one post, the centre is half the width beside its inner edge at
    /// the expected distance. `None` when neither post is in view or the posts' spread
    /// does not fit a gate of that width at that distance.
    pub fn centre_m(&self, width_m: f64, distance_m: f64) -> Option<f64> {
        let half = width_m / 2.0;
        match (self.left_tan, self.right_tan) {
            (Some(l), Some(r)) => {
                let spread = r - l;
                let implied = (spread > 1e-6).then(|| width_m / spread)?;
                ((implied / distance_m - 1.0).abs() <= DEPTH_TOLERANCE).then(|| half * (l + r) / spread)
            }
            (Some(l), None) => Some(distance_m * l + half),
            (None, Some(r)) => Some(distance_m * r - half),
            (None, None) => None,
        }
    }
}

/// The opening in `map` (inverse depth in any units: larger is nearer), looked for from
/// the centre column outward. `tangent(b)` is the tangent of the bearing of the boundary
/// `b` columns from the map's left edge (the camera's intrinsics). `None` when the centre
/// stands out itself (something stands in the opening, or the view is of a panel or a
/// wall) or no post is in view.
pub fn opening_of(map: &[f32], width: usize, height: usize, tangent: &dyn Fn(f64) -> f64) -> Option<OpeningView> {
    if width < 8 || height < 4 || map.len() < width * height {
        return None;
    }
    let (v0, v1) = ((ROWS.0 * height as f64) as usize, ((ROWS.1 * height as f64) as usize).max(1));
    let mut column = Vec::with_capacity(v1 - v0);
    let profile: Vec<f32> = (0..width)
        .map(|u| {
            column.clear();
            column.extend((v0..v1).map(|v| map[v * width + u]));
            let mid = column.len() / 2;
            *column.select_nth_unstable_by(mid, f32::total_cmp).1
        })
        .collect();
    let base = median(&profile);
    let spread = median(&profile.iter().map(|p| (p - base).abs()).collect::<Vec<f32>>());
    let centre = width / 2;
    let max_post = ((POST_MAX_SHARE * width as f64) as usize).max(2);
    // Walks one side from the centre outward: the inner edge of the first post met.
    let post = |outward: &[usize]| -> Option<usize> {
        let peak = outward.iter().map(|&u| profile[u]).fold(f32::NEG_INFINITY, f32::max);
        let prominence = peak - base;
        if !(prominence > PROMINENCE_MADS as f32 * spread && prominence > 0.0) {
            return None;
        }
        let level = base + EDGE_LEVEL as f32 * prominence;
        if profile[centre] > level || profile[centre - 1] > level {
            return None;
        }
        let k = outward.iter().position(|&u| profile[u] > level)?;
        let rest = &outward[k..];
        let falls_back = rest.iter().take(max_post).any(|&u| profile[u] <= level);
        (falls_back || rest.len() <= max_post).then_some(outward[k])
    };
    let left: Vec<usize> = (0..centre).rev().collect();
    let right: Vec<usize> = (centre..width).collect();
    let view = OpeningView {
        left_tan: post(&left).map(|u| tangent(u as f64 + 1.0)),
        right_tan: post(&right).map(|u| tangent(u as f64)),
    };
    (view.left_tan.is_some() || view.right_tan.is_some()).then_some(view)
}

fn median(values: &[f32]) -> f32 {
    let mut v = values.to_vec();
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f32::total_cmp).1
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 256;
    const H: usize = 256;
    /// The simulated camera's half field of view, as a tangent (640 px, fx 615).
    const TAN_HALF: f64 = 320.0 / 615.0;

    fn tangent(b: f64) -> f64 {
        (2.0 * b / W as f64 - 1.0) * TAN_HALF
    }

    /// The exact inverse depth (1 / m) of a gate `depth_m` ahead whose opening's centre is
    /// `centre_m` right of the axis, 1 m wide with 6 cm posts, the room 6 m away behind it.
    fn gate_map(centre_m: f64, depth_m: f64) -> Vec<f32> {
        let mut m = vec![(1.0 / 6.0) as f32; W * H];
        for u in 0..W {
            let y = depth_m * tangent(u as f64 + 0.5) - centre_m;
            if (0.5..0.56).contains(&y.abs()) {
                for v in 0..H {
                    m[v * W + u] = (1.0 / depth_m) as f32;
                }
            }
        }
        m
    }

    #[test]
    fn the_opening_is_found_where_it_is_in_any_units() {
        for centre in [-0.08, 0.0, 0.1] {
            let exact = gate_map(centre, 1.2);
            // A network's map: any positive scale, any shift, even one that puts the far
            // room below zero (a floor fit gone wrong).
            for (scale, shift) in [(1.0, 0.0), (1350.0, 0.0), (80.0, -40.0), (3.0e4, -2.0e4)] {
                let m: Vec<f32> = exact.iter().map(|v| (scale * f64::from(*v) + shift) as f32).collect();
                let o = opening_of(&m, W, H, &tangent).expect("seen");
                let c = o.centre_m(1.0, 1.2).expect("both posts");
                assert!((c - centre).abs() < 0.01, "{centre} {scale}: {o:?} {c}");
                // The expected distance only judges the posts' spread.
                assert_eq!(o.centre_m(1.0, 1.0), Some(c));
                assert_eq!(o.centre_m(1.0, 2.0), None);
            }
        }
    }

    #[test]
    fn one_post_in_view_places_the_opening_from_the_expected_distance() {
        // 0.2 m left of the centre at 1.2 m: the right post is beyond the view's edge.
        let o = opening_of(&gate_map(0.2, 1.2), W, H, &tangent).expect("seen");
        assert!(o.left_tan.is_some() && o.right_tan.is_none(), "{o:?}");
        assert!((o.centre_m(1.0, 1.2).expect("one post") - 0.2).abs() < 0.01, "{o:?}");
        let o = opening_of(&gate_map(-0.2, 1.2), W, H, &tangent).expect("seen");
        assert!(o.left_tan.is_none() && (o.centre_m(1.0, 1.2).expect("one post") + 0.2).abs() < 0.01);
    }

    #[test]
    fn no_opening_when_blocked_out_of_view_or_not_a_gate() {
        // A person in the opening.
        let mut m = gate_map(0.0, 1.2);
        for v in 0..H {
            for u in 120..136 {
                m[v * W + u] = 1.0;
            }
        }
        assert_eq!(opening_of(&m, W, H, &tangent), None);
        // Both posts out of view (too near).
        assert_eq!(opening_of(&gate_map(0.0, 0.8), W, H, &tangent), None);
        // An empty room, and the gate's panel filling the rows (climb not yet done).
        assert_eq!(opening_of(&vec![0.2; W * H], W, H, &tangent), None);
        let mut panel = vec![0.8f32; W * H];
        for v in 0..H {
            panel[v * W] = 0.1;
            panel[v * W + W - 1] = 0.1;
        }
        assert_eq!(opening_of(&panel, W, H, &tangent), None);
        // A wall near on the right half: not a post, and the opening's left post alone.
        let mut m = gate_map(0.0, 1.2);
        for v in 0..H {
            for u in 180..W {
                m[v * W + u] = 0.6;
            }
        }
        let o = opening_of(&m, W, H, &tangent).expect("the left post");
        assert!(o.left_tan.is_some(), "{o:?}");
    }
}
