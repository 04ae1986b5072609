//! What a renderer precomputes from its camera alone, shared by the renderers of one camera.

use std::sync::{Arc, Mutex};

use super::*;

/// What a renderer precomputes from its camera alone: every pixel's ray and the blocks'
/// footprints. Building it undistorts about 600,000 points at 640x480; renderers of equal
/// intrinsics share one (a batch of missions flies one camera), kept for the last few
/// cameras asked for.
#[derive(Debug)]
pub(crate) struct Rays {
    /// Undistorted normalized ray (x, y) at every pixel centre.
    pub(crate) centre: Vec<(f64, f64)>,
    /// Rays at pixel corners: (width + 1) x (height + 1), corner (i, j) at (i - 0.5, j - 0.5).
    pub(crate) corner: Vec<(f64, f64)>,
    /// Rays at every `BLOCK`-th pixel centre, (width / BLOCK + 1) x (height / BLOCK + 1).
    pub(crate) grid: Vec<(f64, f64)>,
    /// The normalized rectangle each block covers, row by row of blocks.
    pub(crate) block_footprints: Vec<Rect>,
    /// The same for the coarse blocks (`2 * BLOCK` square).
    pub(crate) coarse_footprints: Vec<Rect>,
    /// For each row of coarse blocks, the rectangle its pixels and its grid points cover:
    /// the shapes that reach it are the only candidates of its blocks.
    pub(crate) coarse_row_rects: Vec<Rect>,
}

impl Rays {
    /// The rays of a camera with intrinsics `k`, built or shared.
    pub(crate) fn of(k: &CameraIntrinsics) -> Arc<Rays> {
        static CACHE: Mutex<Vec<(CameraIntrinsics, Arc<Rays>)>> = Mutex::new(Vec::new());
        const KEPT: usize = 4;
        let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, rays)) = cache.iter().find(|(c, _)| c == k) {
            return rays.clone();
        }
        let rays = Arc::new(Rays::build(k));
        if cache.len() == KEPT {
            cache.remove(0);
        }
        cache.push((k.clone(), rays.clone()));
        rays
    }

    fn build(k: &CameraIntrinsics) -> Rays {
        let (w, h) = (k.width as usize, k.height as usize);
        let centre = (0..h)
            .flat_map(|v| (0..w).map(move |u| (u, v)))
            .map(|(u, v)| k.pixel_to_normalized(u as f64, v as f64))
            .collect();
        let corner: Vec<(f64, f64)> = (0..=h)
            .flat_map(|j| (0..=w).map(move |i| (i, j)))
            .map(|(i, j)| k.pixel_to_normalized(i as f64 - 0.5, j as f64 - 0.5))
            .collect();
        let grid: Vec<(f64, f64)> = (0..=h / BLOCK)
            .flat_map(|j| (0..=w / BLOCK).map(move |i| (i * BLOCK, j * BLOCK)))
            .map(|(u, v)| k.pixel_to_normalized(u as f64, v as f64))
            .collect();
        let fp = |u0, v0, nu, nv| footprint(&corner, w, u0, v0, nu, nv);
        let block_footprints = (0..h / BLOCK)
            .flat_map(|j| (0..w / BLOCK).map(move |i| (i, j)))
            .map(|(i, j)| fp(i * BLOCK, j * BLOCK, BLOCK, BLOCK))
            .collect();
        let c = 2 * BLOCK;
        let coarse_footprints =
            (0..h / c).flat_map(|j| (0..w / c).map(move |i| (i, j))).map(|(i, j)| fp(i * c, j * c, c, c)).collect();
        let gw = w / BLOCK + 1;
        let coarse_row_rects = (0..h / c)
            .map(|jc| {
                let (x0, x1, y0, y1) = fp(0, jc * c, w, c);
                // The grid points of the row's blocks: its top, middle and bottom grid rows.
                let points = &grid[2 * jc * gw..(2 * jc + 3) * gw];
                points.iter().fold((x0, x1, y0, y1), |b, &(x, y)| (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y)))
            })
            .collect();
        Rays { centre, corner, grid, block_footprints, coarse_footprints, coarse_row_rects }
    }
}

/// The rectangle in normalized coordinates that pixels `u0..u0+nu` x `v0..v0+nv` of an
/// image `w` wide cover, from the `corner` rays along its border.
pub(crate) fn footprint(corner: &[(f64, f64)], w: usize, u0: usize, v0: usize, nu: usize, nv: usize) -> Rect {
    let mut b = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut take = |i: usize, j: usize| {
        let (x, y) = corner[j * (w + 1) + i];
        b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
    };
    for i in u0..=u0 + nu {
        take(i, v0);
        take(i, v0 + nv);
    }
    for j in v0..=v0 + nv {
        take(u0, j);
        take(u0 + nu, j);
    }
    b
}
