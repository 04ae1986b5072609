//! Image moments: exact moments of a polygon from its vertices (Green's theorem), and
//! moments of a pixel mask.
//!
//! # Conventions
//! - `m_ij = ∬ x^i y^j dx dy` over the region. Polygon moments are independent of vertex
//!   order (clockwise or counter-clockwise): a negative signed area is flipped.
//! - Central moments `mu_ij` are taken about the centroid and are not divided by the area.
//! - Mask moments treat each set pixel as a unit square centred on its integer (u, v).

/// Moments up to order two.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Moments {
    pub m00: f64,
    pub m10: f64,
    pub m01: f64,
    pub m20: f64,
    pub m11: f64,
    pub m02: f64,
}

impl Moments {
    /// Exact moments of a simple polygon given by its vertices.
    pub fn of_polygon(vertices: &[(f64, f64)]) -> Moments {
        let n = vertices.len();
        let mut m = Moments::default();
        if n < 3 {
            return m;
        }
        for i in 0..n {
            let (x0, y0) = vertices[i];
            let (x1, y1) = vertices[(i + 1) % n];
            let c = x0 * y1 - x1 * y0;
            m.m00 += c;
            m.m10 += (x0 + x1) * c;
            m.m01 += (y0 + y1) * c;
            m.m20 += (x0 * x0 + x0 * x1 + x1 * x1) * c;
            m.m02 += (y0 * y0 + y0 * y1 + y1 * y1) * c;
            m.m11 += (x0 * y1 + 2.0 * x0 * y0 + 2.0 * x1 * y1 + x1 * y0) * c;
        }
        m.m00 /= 2.0;
        m.m10 /= 6.0;
        m.m01 /= 6.0;
        m.m20 /= 12.0;
        m.m02 /= 12.0;
        m.m11 /= 24.0;
        if m.m00 < 0.0 {
            m = m.scaled(-1.0);
        }
        m
    }

    /// Moments of the pixels where `mask[v * width + u]` is true.
    pub fn of_mask(mask: &[bool], width: usize) -> Moments {
        let mut m = Moments::default();
        if width == 0 {
            return m;
        }
        for (v, row) in mask.chunks(width).enumerate() {
            let vf = v as f64;
            let (mut n, mut su, mut suu) = (0.0, 0.0, 0.0);
            for (u, _) in row.iter().enumerate().filter(|(_, set)| **set) {
                let uf = u as f64;
                n += 1.0;
                su += uf;
                // A unit square's own second moment about its centre is 1/12.
                suu += uf * uf + 1.0 / 12.0;
            }
            m.m00 += n;
            m.m10 += su;
            m.m01 += n * vf;
            m.m20 += suu;
            m.m11 += su * vf;
            m.m02 += n * (vf * vf + 1.0 / 12.0);
        }
        m
    }

    fn scaled(self, s: f64) -> Moments {
        Moments {
            m00: self.m00 * s,
            m10: self.m10 * s,
            m01: self.m01 * s,
            m20: self.m20 * s,
            m11: self.m11 * s,
            m02: self.m02 * s,
        }
    }

    /// Centroid (xg, yg); `None` for an empty region.
    pub fn centroid(&self) -> Option<(f64, f64)> {
        (self.m00 > 0.0).then(|| (self.m10 / self.m00, self.m01 / self.m00))
    }

    /// Central moments (mu20, mu11, mu02).
    pub fn central(&self) -> Option<(f64, f64, f64)> {
        let (xg, yg) = self.centroid()?;
        Some((self.m20 - self.m00 * xg * xg, self.m11 - self.m00 * xg * yg, self.m02 - self.m00 * yg * yg))
    }
}

/// Derivatives of (m00, m10, m01) of a polygon with respect to each vertex's x and y:
/// `out[j] = [[dm00/dxj, dm00/dyj], [dm10/dxj, dm10/dyj], [dm01/dxj, dm01/dyj]]`.
/// The vertices must be in counter-clockwise order (positive signed area) for the signs to
/// match [`Moments::of_polygon`]; pass them as they are and this flips the sign otherwise.
pub fn polygon_moment_jacobian(vertices: &[(f64, f64)]) -> Vec<[[f64; 2]; 3]> {
    let n = vertices.len();
    let signed_area: f64 =
        (0..n).map(|i| vertices[i].0 * vertices[(i + 1) % n].1 - vertices[(i + 1) % n].0 * vertices[i].1).sum();
    let sign = if signed_area < 0.0 { -1.0 } else { 1.0 };
    (0..n)
        .map(|j| {
            let (xp, yp) = vertices[(j + n - 1) % n];
            let (x, y) = vertices[j];
            let (xn, yn) = vertices[(j + 1) % n];
            let c_prev = xp * y - x * yp;
            let c = x * yn - xn * y;
            let dm00 = [0.5 * (yn - yp), 0.5 * (xp - xn)];
            let dm10 = [(c + (x + xn) * yn + c_prev - (xp + x) * yp) / 6.0, (-(x + xn) * xn + (xp + x) * xp) / 6.0];
            let dm01 = [((y + yn) * yn - (yp + y) * yp) / 6.0, (c - (y + yn) * xn + c_prev + (yp + y) * xp) / 6.0];
            let s = |d: [f64; 2]| [d[0] * sign, d[1] * sign];
            [s(dm00), s(dm10), s(dm01)]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_square_at_offset() {
        let sq = [(1.0, 2.0), (3.0, 2.0), (3.0, 4.0), (1.0, 4.0)];
        let m = Moments::of_polygon(&sq);
        assert!((m.m00 - 4.0).abs() < 1e-12);
        let (xg, yg) = m.centroid().expect("area");
        assert!((xg - 2.0).abs() < 1e-12 && (yg - 3.0).abs() < 1e-12);
        let (mu20, mu11, mu02) = m.central().expect("area");
        // A 2x2 square: mu20 = a * w^2 / 12 = 4 * 4 / 12.
        assert!((mu20 - 4.0 / 3.0).abs() < 1e-12 && mu11.abs() < 1e-12 && (mu02 - 4.0 / 3.0).abs() < 1e-12);
        // Reversed order gives the same moments.
        let mut rev = sq;
        rev.reverse();
        let r = Moments::of_polygon(&rev);
        assert!((r.m11 - m.m11).abs() < 1e-12 && (r.m00 - m.m00).abs() < 1e-12);
    }

    #[test]
    fn triangle_matches_closed_form() {
        // Right triangle (0,0) (2,0) (0,1): area 1, centroid (2/3, 1/3), m11 = b^2 h^2 / 24.
        let m = Moments::of_polygon(&[(0.0, 0.0), (2.0, 0.0), (0.0, 1.0)]);
        assert!((m.m00 - 1.0).abs() < 1e-12);
        assert!((m.m10 - 2.0 / 3.0).abs() < 1e-12 && (m.m01 - 1.0 / 3.0).abs() < 1e-12);
        assert!((m.m11 - 4.0 / 24.0).abs() < 1e-12);
    }

    #[test]
    fn mask_of_a_filled_rectangle_matches_the_polygon() {
        let (w, h) = (40, 30);
        let mut mask = vec![false; w * h];
        for v in 5..15 {
            for u in 10..30 {
                mask[v * w + u] = true;
            }
        }
        let m = Moments::of_mask(&mask, w);
        // Pixel u covers [u - 0.5, u + 0.5].
        let p = Moments::of_polygon(&[(9.5, 4.5), (29.5, 4.5), (29.5, 14.5), (9.5, 14.5)]);
        for (a, b) in [(m.m00, p.m00), (m.m10, p.m10), (m.m01, p.m01), (m.m20, p.m20), (m.m11, p.m11), (m.m02, p.m02)] {
            assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{a} vs {b}");
        }
        assert_eq!(Moments::of_mask(&[false; 4], 2).centroid(), None);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let poly = [(0.1, 0.2), (1.3, 0.1), (1.1, 0.9), (0.2, 1.2)];
        for order in [poly, [poly[3], poly[2], poly[1], poly[0]]] {
            let jac = polygon_moment_jacobian(&order);
            let eps = 1e-7;
            for (j, vertex_jac) in jac.iter().enumerate() {
                for k in 0..2 {
                    let mut plus = order;
                    let mut minus = order;
                    if k == 0 {
                        plus[j].0 += eps;
                        minus[j].0 -= eps;
                    } else {
                        plus[j].1 += eps;
                        minus[j].1 -= eps;
                    }
                    let (mp, mm) = (Moments::of_polygon(&plus), Moments::of_polygon(&minus));
                    let fd = [(mp.m00 - mm.m00), (mp.m10 - mm.m10), (mp.m01 - mm.m01)].map(|d| d / (2.0 * eps));
                    for (r, (row, want)) in vertex_jac.iter().zip(fd).enumerate() {
                        assert!((row[k] - want).abs() < 1e-7, "vertex {j} coord {k} row {r}");
                    }
                }
            }
        }
    }
}
