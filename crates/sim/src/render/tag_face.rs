//! One tag seen from one eye: which cell a ray lands in, and its colour.

use nalgebra::Vector3;

use super::*;

/// The tag printed on one box as seen from one camera position: which cell a ray meets.
pub(crate) struct TagFace<'a> {
    pub(crate) b: &'a YawBox,
    pub(crate) decal: &'a Decal,
    /// The camera position in the box's frame (n, u, up).
    pub(crate) lo: [f64; 3],
    /// The shaded grey of its black and white cells (see [`tag_levels`]).
    pub(crate) levels: [f64; 2],
}

impl<'a> TagFace<'a> {
    /// The tag on shape `shape` seen from `o`, if that shape is a box with a tag.
    pub(crate) fn new(scene: &'a Scene, shape: u32, o: &Vector3<f64>) -> Option<TagFace<'a>> {
        let Some(Shape::Box(b)) = scene.shapes.get(shape as usize) else { return None };
        let decal = b.decal.as_ref()?;
        let rel = o - b.centre;
        let lo = [b.cos * rel.x + b.sin * rel.y, -b.sin * rel.x + b.cos * rel.y, -rel.z];
        Some(TagFace { b, decal, lo, levels: tag_levels(scene, b) })
    }

    /// The cell (column from the left, row from the top, as the drone sees it) where the
    /// ray from the camera along `d` meets the printed square, if it meets it in front.
    /// Cells are convex, so rays at a footprint's four corners in one cell put the whole
    /// footprint in it.
    pub(crate) fn cell(&self, d: &Vector3<f64>) -> Option<(i64, i64)> {
        self.plane(d).and_then(|p| self.cell_at(p))
    }

    /// Where the ray from the camera along `d` meets the face's plane, in the printed
    /// square's frame: (u, up) from its centre, metres; `None` unless in front.
    pub(crate) fn plane(&self, d: &Vector3<f64>) -> Option<(f64, f64)> {
        let (b, decal, lo) = (self.b, self.decal, &self.lo);
        let ld = [b.cos * d.x + b.sin * d.y, -b.sin * d.x + b.cos * d.y, -d.z];
        if ld[0] <= 1e-12 {
            return None;
        }
        let t = (-b.half[0] - lo[0]) / ld[0];
        if t <= 1e-9 {
            return None;
        }
        Some((lo[1] + ld[1] * t - decal.centre_u, lo[2] + ld[2] * t - decal.centre_up))
    }

    /// The cell at point (u, up) of the face's plane (see [`TagFace::plane`]), if the
    /// point is on the printed square.
    pub(crate) fn cell_at(&self, (u, up): (f64, f64)) -> Option<(i64, i64)> {
        let decal = self.decal;
        let half = decal.printed_m / 2.0;
        if u.abs() > half || up.abs() > half {
            return None;
        }
        let n = decal.pattern.cells as f64;
        Some((floor_i64(((u + half) / decal.printed_m) * n), floor_i64(((half - up) / decal.printed_m) * n)))
    }

    /// The shaded colour of a cell.
    pub(crate) fn colour(&self, (col, row): (i64, i64)) -> [f64; 3] {
        cell_colour(self.levels, self.decal, col, row)
    }
}

/// The shaded colour of cell (col, row) of the tag on box `b` (clamped into the tag): the
/// face is flat and evenly lit, so each cell has one colour.
pub(crate) fn tag_cell_colour(scene: &Scene, b: &YawBox, decal: &Decal, col: i64, row: i64) -> [f64; 3] {
    cell_colour(tag_levels(scene, b), decal, col, row)
}

/// The shaded grey of the black and of the white cells of the tag on box `b`.
pub(crate) fn tag_levels(scene: &Scene, b: &YawBox) -> [f64; 2] {
    // The face's outward normal is -n.
    let normal = Vector3::new(-b.cos, -b.sin, 0.0);
    let lit = scene.ambient + (1.0 - scene.ambient) * normal.dot(&scene.light_dir).max(0.0);
    [0.04, 0.95].map(|v| v * lit.max(0.6) * scene.brightness)
}

/// Cell (col, row) (clamped into the tag) in the greys `levels` of [`tag_levels`].
pub(crate) fn cell_colour(levels: [f64; 2], decal: &Decal, col: i64, row: i64) -> [f64; 3] {
    let cells = decal.pattern.cells as i64;
    let (col, row) = (col.clamp(0, cells - 1) as usize, row.clamp(0, cells - 1) as usize);
    let k = levels[usize::from(decal.pattern.is_white(row, col))];
    [k, k, k]
}
