//! What a frame can see: each shape's projected bounds and convex hull, and the tests
//! of a block against them.

use nalgebra::Vector3;

use super::*;

/// Whether a shape's bounds reach the rectangle (x0, x1, y0, y1).
pub(crate) fn overlaps(bounds: Option<Rect>, r: Rect) -> bool {
    bounds.is_some_and(|b| r.1 >= b.0 && r.0 <= b.1 && r.3 >= b.2 && r.2 <= b.3)
}

/// What one frame can see: each shape's and each tag's bounds, and the shapes in view
/// from near to far.
pub(crate) struct Visible {
    pub(crate) bounds: Vec<Option<Rect>>,
    /// The smallest camera z of each shape (its nearest point's depth; infinite when out
    /// of view).
    pub(crate) nearest: Vec<f64>,
    /// Each shape's image: the convex hull of its projected corners, as edge lines.
    pub(crate) hulls: Vec<Vec<EdgeLine>>,
    pub(crate) decals: Vec<Option<Rect>>,
    pub(crate) order: Vec<u32>,
    /// Whether the pixels' colour is wanted; without it only their depth is computed (the
    /// same, bit for bit), and the colour left in the linear frame is meaningless. What
    /// decides how a block is filled is computed either way.
    pub(crate) colour: bool,
}

/// A rectangle (x0, x1, y0, y1) in undistorted normalized image coordinates.
pub(crate) type Rect = (f64, f64, f64, f64);

/// The rectangle that holds the image of the convex hull of `corners`, and the hull's
/// smallest camera z (`None`: wholly behind the camera). The part behind the near plane
/// z = 5 cm is clipped off: the hull of the corners in front and of every corner-to-corner
/// segment's crossing of the plane is the clipped solid's hull, so the bound stays exact
/// for a box near or beside the camera.
pub(crate) fn project_bounds(pose: &CameraPose, corners: &[Vector3<f64>]) -> Option<Projected> {
    const NEAR: f64 = 0.05;
    let cam: Vec<Vector3<f64>> = corners.iter().map(|c| pose.to_camera(c)).collect();
    let mut points = Vec::with_capacity(2 * cam.len());
    let mut z_min = f64::INFINITY;
    let mut take = |x: f64, y: f64, z: f64| {
        points.push((x / z, y / z));
        z_min = z_min.min(z);
    };
    for (i, p) in cam.iter().enumerate() {
        if p.z >= NEAR {
            take(p.x, p.y, p.z);
        }
        for q in &cam[i + 1..] {
            if (p.z - NEAR) * (q.z - NEAR) < 0.0 {
                let s = (NEAR - p.z) / (q.z - p.z);
                take(p.x + s * (q.x - p.x), p.y + s * (q.y - p.y), NEAR);
            }
        }
    }
    if points.is_empty() {
        return None;
    }
    let rect =
        points.iter().fold((f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY), |b, &(x, y)| {
            (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y))
        });
    Some(Projected { rect, z_min, hull: convex_hull(points) })
}

/// The image of a convex solid: its bounding rectangle, its convex hull (counter-clockwise
/// in x right, y down... any consistent orientation; see [`hull_overlaps`]) and the depth
/// of its nearest point.
pub(crate) struct Projected {
    pub(crate) rect: Rect,
    pub(crate) z_min: f64,
    pub(crate) hull: Vec<(f64, f64)>,
}

/// The convex hull of `points` (Andrew's monotone chain), with cross((b - a), (p - a)) >= 0
/// for every edge a -> b and every point p inside.
pub(crate) fn convex_hull(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(points.len() + 1);
    for pass in [&points[..], &points.iter().rev().copied().collect::<Vec<_>>()[..]] {
        let start = hull.len();
        for &p in pass {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// One edge of a convex hull as a line: (nx, ny, k) with nx x + ny y >= k on the inside.
pub(crate) type EdgeLine = (f64, f64, f64);

/// The edges of a hull from [`convex_hull`]; none for fewer than three points (a hull
/// without edges reaches everything).
pub(crate) fn edge_lines(hull: &[(f64, f64)]) -> Vec<EdgeLine> {
    if hull.len() < 3 {
        return Vec::new();
    }
    (0..hull.len())
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
            // cross(b - a, p - a) >= 0 inside.
            let (nx, ny) = (a.1 - b.1, b.0 - a.0);
            (nx, ny, nx * a.0 + ny * a.1)
        })
        .collect()
}

/// Whether the convex hull with edges `edges` (from [`edge_lines`]) reaches the rectangle
/// `r`: the separating-axis test with the hull's edges (the rectangle's own axes are the
/// bounding rectangle test, done by the caller). An edge separates the two when even the
/// rectangle's corner farthest inside it is outside.
pub(crate) fn hull_overlaps(edges: &[EdgeLine], r: Rect) -> bool {
    edges.iter().all(|&(nx, ny, k)| {
        let x = if nx >= 0.0 { r.1 } else { r.0 };
        let y = if ny >= 0.0 { r.3 } else { r.2 };
        nx * x + ny * y - k >= -1e-12
    })
}
