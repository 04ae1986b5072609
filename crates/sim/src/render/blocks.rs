//! Adaptive sampling: blocks traced at their corners and filled from them where that is
//! exact enough, the rest traced pixel by pixel.

use nalgebra::Vector3;

use super::*;

/// A buffer a renderer reuses from frame to frame (a clone starts without one).
#[derive(Debug, Default)]
pub(crate) struct Scratch(std::sync::Mutex<Vec<[f32; 4]>>);

impl Clone for Scratch {
    fn clone(&self) -> Self {
        Scratch::default()
    }
}

impl Scratch {
    /// The buffer, `n` long (last frame's contents, zero beyond them); a renderer used
    /// from two threads at once gives the second a new one.
    pub(crate) fn take(&self, n: usize) -> Vec<[f32; 4]> {
        let mut v = self.0.try_lock().map(|mut g| std::mem::take(&mut *g)).unwrap_or_default();
        v.resize(n, [0.0; 4]);
        v
    }

    pub(crate) fn put(&self, v: Vec<[f32; 4]>) {
        if let Ok(mut g) = self.0.try_lock() {
            *g = v;
        }
    }
}

/// Edge of the blocks of adaptive sampling, pixels.
pub const BLOCK: usize = 4;

/// A shape counts as behind a block's surface patch when its nearest point is farther
/// than this times the patch's farthest corner. The margin covers what the corners miss:
/// the lens bends a block's edges a little, and a cylinder's side bulges toward the camera
/// (which only brings the patch nearer).
pub(crate) const BEHIND_MARGIN: f64 = 1.05;

/// A coarse block is filled from its corners only where its diagonal on the surface is at
/// most this fraction of the texture's finest detail.
pub(crate) const COARSE_DETAIL: f64 = 0.5;

/// How far (linear colour, where 1/255 is a grey level at nominal exposure) a coarse
/// block's centre may be from what interpolating its corners predicts for it to be
/// filled anyway.
pub(crate) const CENTRE_TOLERANCE: f64 = 1.0 / 255.0;

impl Renderer {
    /// The hit of the ray through undistorted normalized point (x, y) (`cands` is scratch).
    /// `order` lists the shapes to consider, front to back (`vis.order` or a part of it).
    pub(crate) fn trace_ray(
        &self,
        pose: &CameraPose,
        vis: &Visible,
        order: &[u32],
        x: f64,
        y: f64,
        cands: &mut Vec<u32>,
    ) -> Hit {
        cands.clear();
        cands.extend(order.iter().copied().filter(|&k| overlaps(vis.bounds[k as usize], (x, x, y, y))));
        self.scene.trace(&pose.position, &(pose.r_world_cam * Vector3::new(x, y, 1.0)), cands)
    }

    /// Columns `cols.0..cols.1` of rows `v0..` of the linear frame (`out` holds whole rows);
    /// `coarse` holds the hits at the corners of the coarse blocks (`2 * BLOCK` square), row
    /// by row, when sampling is adaptive (those of the columns drawn, at least).
    pub(crate) fn render_rows(
        &self,
        pose: &CameraPose,
        vis: &Visible,
        coarse: &[Hit],
        v0: usize,
        cols: (usize, usize),
        out: &mut [[f32; 4]],
    ) {
        let (bounds, order) = (&vis.bounds[..], &vis.order[..]);
        let (w, h) = (self.intrinsics.width as usize, self.intrinsics.height as usize);
        let rows = out.len() / w.max(1);
        let aligned = [w, h, v0, rows, cols.0, cols.1].iter().all(|n| n.is_multiple_of(2 * BLOCK));
        if self.adaptive && aligned && !coarse.is_empty() {
            return self.render_blocks(pose, vis, coarse, v0, cols, out);
        }
        let mut row_shapes: Vec<u32> = Vec::new();
        for (dv, row) in out.chunks_mut(w).enumerate() {
            let v = v0 + dv;
            let (fx0, fx1, fy0, fy1) = self.footprint(0, v, w, 1);
            row_shapes.clear();
            row_shapes.extend(order.iter().copied().filter(|&i| overlaps(bounds[i as usize], (fx0, fx1, fy0, fy1))));
            for (u, px) in row.iter_mut().enumerate().take(cols.1).skip(cols.0) {
                *px = self.pixel(pose, u, v, vis, &row_shapes);
            }
        }
    }

    /// Adaptive sampling, coarse to fine: trace the corners of `2 * BLOCK` square blocks;
    /// a block that [`Renderer::fill_block`] can fill from its corners is done; any other is
    /// split into four `BLOCK` blocks (five more traces, shared with the neighbours), which
    /// are filled the same way or, failing that, traced pixel by pixel. Blocks sit at fixed
    /// image positions, so the result does not depend on the thread count.
    pub(crate) fn render_blocks(
        &self,
        pose: &CameraPose,
        vis: &Visible,
        coarse_hits: &[Hit],
        v0: usize,
        cols: (usize, usize),
        out: &mut [[f32; 4]],
    ) {
        let w = self.intrinsics.width as usize;
        let gw = w / BLOCK + 1;
        let (mut cands, mut row_order, mut block_order): (Vec<u32>, Vec<u32>, Vec<u32>) = Default::default();
        let cw = w / (2 * BLOCK) + 1;
        let rows = out.len() / w;
        let coarse = 2 * BLOCK;
        // Fine grid rows at the top, middle and bottom of the current row of coarse blocks.
        let mut grid: [Vec<Option<Hit>>; 3] = std::array::from_fn(|_| vec![None; gw]);
        for jc in 0..rows / coarse {
            let vc = v0 + jc * coarse;
            let j0 = vc / BLOCK;
            if jc == 0 {
                for i in (0..gw).step_by(2) {
                    grid[0][i] = coarse_hits.get((j0 / 2) * cw + i / 2).copied();
                }
            } else {
                // The bottom row of the blocks above is this row's top.
                grid.swap(0, 2);
            }
            grid[1].fill(None);
            grid[2].fill(None);
            for i in (0..gw).step_by(2) {
                grid[2][i] = coarse_hits.get((j0 / 2 + 1) * cw + i / 2).copied();
            }
            // The shapes that reach this row of blocks, front to back.
            let row_rect = self.rays.coarse_row_rects[vc / coarse];
            row_order.clear();
            row_order.extend(vis.order.iter().copied().filter(|&k| overlaps(vis.bounds[k as usize], row_rect)));
            let order = &row_order[..];
            // The fine grid point (i, j) (every BLOCK pixels), traced once.
            let get = |row: &mut Vec<Option<Hit>>, i: usize, j: usize, cands: &mut Vec<u32>| -> Hit {
                *row[i].get_or_insert_with(|| {
                    let (x, y) = self.rays.grid[j * gw + i];
                    self.trace_ray(pose, vis, order, x, y, cands)
                })
            };
            for ic in cols.0 / coarse..cols.1 / coarse {
                let (uc, i0) = (ic * coarse, 2 * ic);
                let corners = [i0, i0 + 2].map(|i| grid[0][i].unwrap_or(MISS));
                let corners = [corners[0], corners[1], grid[2][i0].unwrap_or(MISS), grid[2][i0 + 2].unwrap_or(MISS)];
                let fp = self.rays.coarse_footprints[(vc / coarse) * (w / coarse) + ic];
                let g = [(i0, j0), (i0 + 2, j0), (i0, j0 + 2), (i0 + 2, j0 + 2)];
                let mut scratch = Vec::new();
                let [_, middle, _] = &mut grid;
                let mut centre = || get(middle, i0 + 1, j0 + 1, &mut scratch);
                let (at, local) = ((uc, vc), (uc, jc * coarse));
                let block = Block { c: corners, grid: g, fp, at, local, n: coarse };
                if self.fill_block(pose, vis, order, &block, w, out, &mut cands, &mut centre) {
                    continue;
                }
                // The shapes that reach this block are the only ones that can reach its
                // quarters.
                block_order.clone_from(&cands);
                for (dj, di) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let (i, ub, vb) = (i0 + di, uc + di * BLOCK, vc + dj * BLOCK);
                    let [g0, g1, g2] = &mut grid;
                    let (upper, lower) = if dj == 0 { (g0, g1) } else { (g1, g2) };
                    let (jt, jb) = (j0 + dj, j0 + dj + 1);
                    let c = [
                        get(upper, i, jt, &mut cands),
                        get(upper, i + 1, jt, &mut cands),
                        get(lower, i, jb, &mut cands),
                        get(lower, i + 1, jb, &mut cands),
                    ];
                    let fp = self.rays.block_footprints[(vb / BLOCK) * (w / BLOCK) + i];
                    let local = (ub, jc * coarse + dj * BLOCK);
                    let g = [(i, jt), (i + 1, jt), (i, jb), (i + 1, jb)];
                    let mut unused = || MISS;
                    let block = Block { c, grid: g, fp, at: (ub, vb), local, n: BLOCK };
                    if !self.fill_block(pose, vis, &block_order, &block, w, out, &mut cands, &mut unused) {
                        for dv in 0..BLOCK {
                            for du in 0..BLOCK {
                                out[(local.1 + dv) * w + ub + du] = self.pixel(pose, ub + du, vb + dv, vis, &cands);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Fills `block` (see [`Block`]; `out` has rows of `w` pixels) from its corner hits,
    /// when that is exact enough:
    /// - the corners hit one convex surface patch (one box face, the cylinder side, one room
    ///   face and floor tile) and no tag: colour is interpolated bilinearly and depth as
    ///   1/z (linear across a plane). Where a shape that could be in front of the patch
    ///   reaches the block (only in `BLOCK` blocks), a pixel whose ray enters that shape
    ///   before the patch's far end is traced instead;
    /// - the corners are on one tag with nothing in front: a pixel whose footprint lies in
    ///   one cell takes the cell's colour, any other is supersampled; depth as above;
    /// - the corners are on the floor, on different tiles, with nothing in front: the
    ///   checker and the depth are exact at every pixel, the rest of the shading is
    ///   interpolated.
    ///
    /// A block larger than `BLOCK` is filled only with nothing that could be in front, all
    /// in one tag cell if on a tag, and where it spans under `COARSE_DETAIL` of the
    /// texture's finest detail or where `centre` (its centre's hit, traced on demand) is
    /// what interpolation predicts within `CENTRE_TOLERANCE`.
    ///
    /// `order` holds the shapes that can reach the block, front to back. Otherwise it
    /// returns false and leaves `cands` holding the shapes that reach the block.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn fill_block(
        &self,
        pose: &CameraPose,
        vis: &Visible,
        order: &[u32],
        block: &Block,
        w: usize,
        out: &mut [[f32; 4]],
        cands: &mut Vec<u32>,
        centre: &mut dyn FnMut() -> Hit,
    ) -> bool {
        let &Block { ref c, fp, n, .. } = block;
        cands.clear();
        cands.extend(
            order
                .iter()
                .copied()
                .filter(|&k| overlaps(vis.bounds[k as usize], fp) && hull_overlaps(&vis.hulls[k as usize], fp)),
        );
        // A shape whose nearest point is beyond the patch cannot hide any of it; the others
        // might.
        let far = c.iter().map(|h| h.t).fold(0.0, f64::max) * BEHIND_MARGIN;
        let mut near = [0u32; 8];
        let mut n_near = 0;
        for &k in cands.iter() {
            if k != c[0].shape && vis.nearest[k as usize] <= far {
                if n_near == near.len() {
                    return false;
                }
                near[n_near] = k;
                n_near += 1;
            }
        }
        let near = &near[..n_near];
        let uniform = c[0].surface != NO_SURFACE
            && c.iter().all(|h| h.surface == c[0].surface && !h.on_tag)
            && vis.decals.get(c[0].shape as usize).is_none_or(|d| !overlaps(*d, fp));
        // Shapes that might be in front are sorted out pixel by pixel, on one surface only.
        let per_pixel = uniform && n == BLOCK;
        if !near.is_empty() && !per_pixel {
            return false;
        }
        let fill = BlockFill { pose, vis, block, w, far };
        if n > BLOCK && c[0].surface != NO_SURFACE && !self.coarse_ok(&fill, uniform, centre) {
            return false;
        }
        if uniform {
            self.fill_patch(&fill, near, out, cands);
            return true;
        }
        if c.iter().all(|h| h.on_tag && h.surface == c[0].surface)
            && let Some(face) = TagFace::new(&self.scene, c[0].shape, &pose.position)
        {
            return self.fill_tag(&fill, &face, out, cands);
        }
        if !c.iter().all(|h| h.surface & ROOM_FACE_BITS == FLOOR_SURFACE) {
            return false;
        }
        self.fill_floor(&fill, out, cands);
        true
    }

    /// The corners' hit points, in the world.
    pub(crate) fn corner_points(&self, f: &BlockFill) -> [Vector3<f64>; 4] {
        let (o, r) = (f.pose.position, &f.pose.r_world_cam);
        let gw = f.w / BLOCK + 1;
        let Block { c, grid, .. } = f.block;
        std::array::from_fn(|k| {
            let (x, y) = self.rays.grid[grid[k].1 * gw + grid[k].0];
            o + r * Vector3::new(x, y, 1.0) * c[k].t
        })
    }

    /// The ray through the centre of pixel (u, v), in the world frame.
    pub(crate) fn centre_ray(&self, f: &BlockFill, u: usize, v: usize) -> Vector3<f64> {
        let (x, y) = self.rays.centre[v * f.w + u];
        f.pose.r_world_cam * Vector3::new(x, y, 1.0)
    }

    /// Interpolated shading keeps texture detail where the block spans a fraction of it, or
    /// where the block's centre shows that it does; finer blocks (`BLOCK`) are left to the
    /// tests' tolerance.
    pub(crate) fn coarse_ok(&self, f: &BlockFill, uniform: bool, centre: &mut dyn FnMut() -> Hit) -> bool {
        let c = &f.block.c;
        let p = self.corner_points(f);
        let span = (p[0] - p[3]).norm().max((p[1] - p[2]).norm());
        if span <= COARSE_DETAIL * self.scene.detail_m(&c[0]) {
            return true;
        }
        let m = centre();
        uniform
            && m.surface == c[0].surface
            && !m.on_tag
            && (0..3).all(|ch| {
                let predicted = c.iter().map(|h| h.colour[ch]).sum::<f64>() / 4.0;
                (m.colour[ch] - predicted).abs() <= CENTRE_TOLERANCE
            })
    }

    /// One surface patch: interpolated, with each pixel's ray tested against the `near`
    /// shapes that might be in front of the patch.
    pub(crate) fn fill_patch(&self, f: &BlockFill, near: &[u32], out: &mut [[f32; 4]], cands: &[u32]) {
        let &Block { ref c, at, local, n, .. } = f.block;
        let (o, w) = (f.pose.position, f.w);
        interpolate(&c.map(|h| with_inverse_depth(h.colour, h.t)), local, n, w, out);
        let pixels = if near.is_empty() { 0 } else { n };
        for (dv, du) in (0..pixels).flat_map(|dv| (0..pixels).map(move |du| (dv, du))) {
            let (u, v) = (at.0 + du, at.1 + dv);
            let d = self.centre_ray(f, u, v);
            // The nearest of the shapes that might be in front, where this ray enters it.
            let mut nearest: Option<(u32, Entry)> = None;
            for &k in near {
                let t_max = nearest.map_or(f.far, |(_, e)| e.t);
                if let Some(e) = self.scene.shape_entry(&self.scene.shapes[k as usize], &o, &d, t_max) {
                    nearest = Some((k, e));
                }
            }
            let px = &mut out[(local.1 + dv) * w + local.0 + du];
            // In front of the patch (whose depth here is interpolated: exact on a plane,
            // within a hair on the cylinder's side) it is what the pixel sees; a tag there
            // wants the full treatment.
            if let Some((k, e)) = nearest.filter(|(_, e)| e.t < f64::from(px[3])) {
                let hit = self.scene.shade_entry(k, &e, &o, &d);
                *px = if hit.on_tag {
                    self.pixel(f.pose, u, v, f.vis, cands)
                } else {
                    [hit.colour[0] as f32, hit.colour[1] as f32, hit.colour[2] as f32, hit.t as f32]
                };
            }
        }
    }

    /// One tag: a block whose outer corners lie in one cell takes that cell's colour; a
    /// `BLOCK` block takes each pixel's colour from the cells at its corners and
    /// supersamples the pixels across a cell edge. False for a larger block across cells.
    pub(crate) fn fill_tag(&self, f: &BlockFill, face: &TagFace, out: &mut [[f32; 4]], cands: &[u32]) -> bool {
        let &Block { ref c, at, local, n, .. } = f.block;
        let (r, w) = (&f.pose.r_world_cam, f.w);
        // The block's outer corners (pixel corners) in one cell put all of it there; the
        // right and bottom hits may be in the next cell: the colour is the top-left one's.
        let outer = |i: usize, j: usize| {
            let (x, y) = self.rays.corner[(at.1 + j) * (w + 1) + at.0 + i];
            face.cell(&(r * Vector3::new(x, y, 1.0)))
        };
        let k = [outer(0, 0), outer(n, 0), outer(0, n), outer(n, n)];
        if k[0].is_some() && k.iter().all(|x| *x == k[0]) {
            interpolate(&c.map(|h| with_inverse_depth(c[0].colour, h.t)), local, n, w, out);
            return true;
        }
        if n > BLOCK {
            return false;
        }
        let inv_z = c.map(|h| with_inverse_depth([0.0; 3], h.t));
        if !f.vis.colour {
            for (dv, du) in (0..BLOCK).flat_map(|dv| (0..BLOCK).map(move |du| (dv, du))) {
                out[(local.1 + dv) * w + local.0 + du] = [0.0, 0.0, 0.0, 1.0 / bilinear(&inv_z, du, dv, BLOCK)[3]];
            }
            return true;
        }
        // Cells at every pixel corner of the block, then pixel by pixel.
        let mut cells = [[None; BLOCK + 1]; BLOCK + 1];
        for (j, row) in cells.iter_mut().enumerate() {
            for (i, cell) in row.iter_mut().enumerate() {
                *cell = outer(i, j);
            }
        }
        for dv in 0..BLOCK {
            for du in 0..BLOCK {
                let k = [cells[dv][du], cells[dv][du + 1], cells[dv + 1][du], cells[dv + 1][du + 1]];
                let colour = match k[0] {
                    Some(cell) if k[1..].iter().all(|x| *x == k[0]) => face.colour(cell),
                    _ => self.supersample(f.pose, at.0 + du, at.1 + dv, Some(face), cands),
                };
                let z = 1.0 / bilinear(&inv_z, du, dv, BLOCK)[3];
                out[(local.1 + dv) * w + local.0 + du] = [colour[0] as f32, colour[1] as f32, colour[2] as f32, z];
            }
        }
        true
    }

    /// The floor across tiles: the checker and the depth exact at every pixel, the rest of
    /// the shading interpolated.
    pub(crate) fn fill_floor(&self, f: &BlockFill, out: &mut [[f32; 4]], cands: &[u32]) {
        let &Block { ref c, at, local, n, .. } = f.block;
        let (o, w) = (f.pose.position, f.w);
        let floor_z = self.scene.room_max.z;
        // The shading apart from the checker, at the corners.
        let points = self.corner_points(f);
        let v: [[f32; 4]; 4] = std::array::from_fn(|k| {
            let base = self.scene.checker(points[k].x, points[k].y);
            [c[k].colour[0] / base, c[k].colour[1] / base, c[k].colour[2] / base, 0.0].map(|x| x as f32)
        });
        for dv in 0..n {
            for du in 0..n {
                let (u, vp) = (at.0 + du, at.1 + dv);
                let d = self.centre_ray(f, u, vp);
                let px = &mut out[(local.1 + dv) * w + local.0 + du];
                if d.z <= 1e-9 {
                    *px = self.pixel(f.pose, u, vp, f.vis, cands);
                    continue;
                }
                let t = (floor_z - o.z) / d.z;
                if !f.vis.colour {
                    *px = [0.0, 0.0, 0.0, t as f32];
                    continue;
                }
                let base = self.scene.checker(o.x + d.x * t, o.y + d.y * t) as f32;
                let q = bilinear(&v, du, dv, n);
                *px = [q[0] * base, q[1] * base, q[2] * base, t as f32];
            }
        }
    }

    /// The rectangle in normalized coordinates that pixels `u0..u0+nu` x `v0..v0+nv` cover
    /// (from the corner rays along its border).
    pub(crate) fn footprint(&self, u0: usize, v0: usize, nu: usize, nv: usize) -> Rect {
        footprint(&self.rays.corner, self.intrinsics.width as usize, u0, v0, nu, nv)
    }

    /// One pixel traced at its centre (supersampled where it straddles a tag cell edge):
    /// linear colour and z-depth. `shapes` must include every shape that reaches it.
    pub(crate) fn pixel(&self, pose: &CameraPose, u: usize, v: usize, vis: &Visible, shapes: &[u32]) -> [f32; 4] {
        let w = self.intrinsics.width as usize;
        let r = &pose.r_world_cam;
        let o = pose.position;
        // Extra candidates cannot change the nearest hit, so the centre is traced against
        // all of `shapes`; the pixel's own corners are only needed on a tag.
        let (x, y) = self.rays.centre[v * w + u];
        if !vis.colour {
            return [0.0, 0.0, 0.0, self.scene.depth(&o, &(r * Vector3::new(x, y, 1.0)), shapes) as f32];
        }
        let hit = self.scene.trace(&o, &(r * Vector3::new(x, y, 1.0)), shapes);
        // Most pixels are not on a tag: look the tag up only for those that are.
        let face = (hit.on_tag && self.supersample > 1).then(|| TagFace::new(&self.scene, hit.shape, &o)).flatten();
        let Some(face) = face else {
            return [hit.colour[0] as f32, hit.colour[1] as f32, hit.colour[2] as f32, hit.t as f32];
        };
        let corner = |i: usize, j: usize| self.rays.corner[j * (w + 1) + i];
        let (c00, c10, c01, c11) = (corner(u, v), corner(u + 1, v), corner(u, v + 1), corner(u + 1, v + 1));
        let cells = [c00, c10, c01, c11].map(|(x, y)| face.cell(&(r * Vector3::new(x, y, 1.0))));
        if cells[0].is_some() && cells.iter().all(|k| *k == cells[0]) {
            return [hit.colour[0] as f32, hit.colour[1] as f32, hit.colour[2] as f32, hit.t as f32];
        }
        let (px0, px1) = (c00.0.min(c01.0), c10.0.max(c11.0));
        let (py0, py1) = (c00.1.min(c10.1), c01.1.max(c11.1));
        let rect = (px0, px1, py0, py1);
        // At most a handful of shapes reach one pixel: keep them on the stack.
        let mut mine = [0u32; 16];
        let mut m = 0;
        for &i in shapes {
            if overlaps(vis.bounds[i as usize], rect) && hull_overlaps(&vis.hulls[i as usize], rect) {
                if m == mine.len() {
                    m = usize::MAX;
                    break;
                }
                mine[m] = i;
                m += 1;
            }
        }
        let pixel_shapes: &[u32] = if m == usize::MAX { shapes } else { &mine[..m] };
        // With nothing but the tag's own box reaching the pixel, or nothing else that could
        // be in front of the tag there, its face is what every sample on the printed
        // square sees.
        let far = hit.t * BEHIND_MARGIN;
        let alone = pixel_shapes.iter().all(|&k| k == hit.shape || vis.nearest[k as usize] > far).then_some(&face);
        let colour = self.supersample(pose, u, v, alone, pixel_shapes);
        [colour[0] as f32, colour[1] as f32, colour[2] as f32, hit.t as f32]
    }

    /// The colour of pixel (u, v) box-filtered over its footprint: `supersample` squared
    /// samples, their rays interpolated from the pixel's corners. With `alone` (a tag
    /// nothing can hide there), a sample that lands on the printed square is read off the
    /// tag directly; any other is traced against `shapes`.
    pub(crate) fn supersample(
        &self,
        pose: &CameraPose,
        u: usize,
        v: usize,
        alone: Option<&TagFace>,
        shapes: &[u32],
    ) -> [f64; 3] {
        let w = self.intrinsics.width as usize;
        let (o, r) = (pose.position, &pose.r_world_cam);
        let corner = |i: usize, j: usize| self.rays.corner[j * (w + 1) + i];
        let (c00, c10, c01, c11) = (corner(u, v), corner(u + 1, v), corner(u, v + 1), corner(u + 1, v + 1));
        let n = self.supersample.max(1);
        // With the tag alone, where the pixel's corners meet the tag's plane: a sample's
        // point there is interpolated between them (across one pixel the perspective is
        // affine to well under a thousandth of a pixel), not intersected ray by ray.
        let dir = |(x, y): (f64, f64)| r * Vector3::new(x, y, 1.0);
        let on_plane = alone.map(|f| [c00, c10, c01, c11].map(|c| f.plane(&dir(c))));
        let mut acc = [0.0; 3];
        for j in 0..n {
            let b = (j as f64 + 0.5) / n as f64;
            for i in 0..n {
                let a = (i as f64 + 0.5) / n as f64;
                let lerp = |p: [f64; 4]| (1.0 - b) * ((1.0 - a) * p[0] + a * p[1]) + b * ((1.0 - a) * p[2] + a * p[3]);
                let sample = || (lerp([c00.0, c10.0, c01.0, c11.0]), lerp([c00.1, c10.1, c01.1, c11.1]));
                let read = match (alone, on_plane) {
                    (Some(f), Some([Some(p00), Some(p10), Some(p01), Some(p11)])) => {
                        let p = (lerp([p00.0, p10.0, p01.0, p11.0]), lerp([p00.1, p10.1, p01.1, p11.1]));
                        f.cell_at(p).map(|cell| f.colour(cell))
                    }
                    (Some(f), _) => f.cell(&dir(sample())).map(|cell| f.colour(cell)),
                    (None, _) => None,
                };
                let colour = match read {
                    Some(c) => c,
                    None => self.scene.trace(&o, &dir(sample()), shapes).colour,
                };
                for c in 0..3 {
                    acc[c] += colour[c];
                }
            }
        }
        acc.map(|c| c / (n * n) as f64)
    }
}

/// What the ways of filling one block share.
pub(crate) struct BlockFill<'a> {
    pub(crate) pose: &'a CameraPose,
    pub(crate) vis: &'a Visible,
    pub(crate) block: &'a Block,
    /// Image width, pixels.
    pub(crate) w: usize,
    /// Beyond this ray parameter nothing can be in front of the block's patch.
    pub(crate) far: f64,
}

/// A square block of the image, as [`Renderer::fill_block`] sees it.
pub(crate) struct Block {
    /// The hits at its corners: top-left, top-right, bottom-left, bottom-right (the right
    /// and bottom ones are the first pixels of the next blocks).
    pub(crate) c: [Hit; 4],
    /// The fine grid points (every `BLOCK` pixels) of those corners.
    pub(crate) grid: [(usize, usize); 4],
    /// The normalized rectangle its pixels cover.
    pub(crate) fp: Rect,
    /// Its top-left pixel in the image, and in the rows being drawn.
    pub(crate) at: (usize, usize),
    pub(crate) local: (usize, usize),
    /// Its edge, pixels.
    pub(crate) n: usize,
}

/// `n` chunks of `len` of `v`, or `n` times `None` without it.
pub(crate) fn optional_chunks(v: Option<&mut Vec<u8>>, len: usize, n: usize) -> Vec<Option<&mut [u8]>> {
    match v {
        Some(v) => v.chunks_mut(len).map(Some).collect(),
        None => (0..n).map(|_| None).collect(),
    }
}

/// Row `dv` (of `w` values) of a band, if there is one.
pub(crate) fn band_row<'a>(band: &'a mut Option<&mut [u8]>, dv: usize, w: usize) -> Option<&'a mut [u8]> {
    band.as_deref_mut().map(|b| &mut b[dv * w..(dv + 1) * w])
}

/// A corner value for [`interpolate`]: linear colour and inverse depth.
pub(crate) fn with_inverse_depth(colour: [f64; 3], t: f64) -> [f32; 4] {
    [colour[0] as f32, colour[1] as f32, colour[2] as f32, (1.0 / t) as f32]
}

/// Fills the `n` x `n` block at `local` in `out` (rows of `w`) bilinearly from its corner
/// values `v` (colour and 1/z, top-left, top-right, bottom-left, bottom-right; the right
/// and bottom ones are the first pixels of the next blocks); depth is the inverse of the
/// interpolated 1/z, which is exact across a plane.
pub(crate) fn interpolate(v: &[[f32; 4]; 4], local: (usize, usize), n: usize, w: usize, out: &mut [[f32; 4]]) {
    let step = 1.0 / n as f32;
    for dv in 0..n {
        let b = dv as f32 * step;
        let left: [f32; 4] = std::array::from_fn(|ch| v[0][ch] + b * (v[2][ch] - v[0][ch]));
        let right: [f32; 4] = std::array::from_fn(|ch| v[1][ch] + b * (v[3][ch] - v[1][ch]));
        let delta: [f32; 4] = std::array::from_fn(|ch| (right[ch] - left[ch]) * step);
        // The row's divisions side by side (they vectorize); lanes past `n` go unused.
        let inv: [f32; 2 * BLOCK] = std::array::from_fn(|du| left[3] + du as f32 * delta[3]);
        let z = inv.map(|x| 1.0 / x);
        let row = (local.1 + dv) * w + local.0;
        for (du, px) in out[row..row + n].iter_mut().enumerate() {
            let a = du as f32;
            *px = [left[0] + a * delta[0], left[1] + a * delta[1], left[2] + a * delta[2], z[du]];
        }
    }
}

/// A grey level rounded to the nearest 8-bit value (saturating). Adding 2^23 leaves the
/// rounded integer in the low mantissa bits, which is much cheaper than a float-to-int
/// conversion with Rust's saturation checks in the post-processing loop.
#[inline]
pub(crate) fn quantize(g: f32) -> u8 {
    ((g.clamp(0.0, 255.0) + 8_388_608.0).to_bits() & 0xFF) as u8
}

/// Bilinear interpolation at pixel (du, dv) of a block between its corner values
/// (top-left, top-right, bottom-left, bottom-right).
#[inline]
pub(crate) fn bilinear(v: &[[f32; 4]; 4], du: usize, dv: usize, n: usize) -> [f32; 4] {
    let (a, b) = (du as f32 / n as f32, dv as f32 / n as f32);
    std::array::from_fn(|ch| {
        let left = v[0][ch] + b * (v[2][ch] - v[0][ch]);
        let right = v[1][ch] + b * (v[3][ch] - v[1][ch]);
        left + a * (right - left)
    })
}
