//! AprilTag bit patterns, taken from the AprilTag C library itself.
//!
//! The `apriltag-sys` crate builds the reference C library, whose family tables hold the
//! codes; `apriltag_to_image` lays a code out as the printed tag. Using it (instead of a
//! copied table) guarantees that the simulator renders exactly what the detector decodes.

#![allow(unsafe_code)]

use apriltag_sys as sys;

/// One tag as printed: `cells x cells` squares, `true` = white, row-major from the top-left.
/// The outer ring is the white border, the next ring black; `black_cells` is the width of
/// the black square (the "tag size" a user measures).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TagPattern {
    pub id: u32,
    pub cells: usize,
    pub black_cells: usize,
    pub white: Vec<bool>,
}

impl TagPattern {
    /// The pattern of tag36h11 `id`; `None` when the family has no such id (0..=586).
    pub fn tag36h11(id: u32) -> Option<TagPattern> {
        // SAFETY: tag36h11_create returns a freshly allocated family (never null in the C
        // code) that we destroy below; we read `ncodes` and `width_at_border` from it, and
        // apriltag_to_image allocates an image we copy out of (width*height within
        // stride*height) and then free. Nothing escapes this block.
        unsafe {
            let fam = sys::tag36h11_create();
            if fam.is_null() {
                return None;
            }
            let result = if id < (*fam).ncodes {
                let black_cells = (*fam).width_at_border as usize;
                // id < ncodes (587), so it fits the C int.
                let im = sys::apriltag_to_image(fam, id.try_into().unwrap_or(0));
                if im.is_null() {
                    None
                } else {
                    let (w, h, stride) = ((*im).width as usize, (*im).height as usize, (*im).stride as usize);
                    let buf = std::slice::from_raw_parts((*im).buf, stride * h);
                    let white = (0..h)
                        .flat_map(|r| (0..w).map(move |c| (r, c)))
                        .map(|(r, c)| buf[r * stride + c] > 127)
                        .collect();
                    sys::image_u8_destroy(im);
                    (w == h).then_some(TagPattern { id, cells: w, black_cells, white })
                }
            } else {
                None
            };
            sys::tag36h11_destroy(fam);
            result
        }
    }

    /// Whether the cell at (row, col) is white.
    pub fn is_white(&self, row: usize, col: usize) -> bool {
        self.white[row * self.cells + col]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tag36h11_has_a_white_border_a_black_ring_and_data() {
        let t = TagPattern::tag36h11(0).expect("tag 0");
        assert_eq!((t.cells, t.black_cells), (10, 8));
        for i in 0..10 {
            assert!(t.is_white(0, i) && t.is_white(9, i) && t.is_white(i, 0) && t.is_white(i, 9), "white border");
        }
        for i in 1..9 {
            assert!(!t.is_white(1, i) && !t.is_white(8, i) && !t.is_white(i, 1) && !t.is_white(i, 8), "black ring");
        }
        let data_white = (2..8).flat_map(|r| (2..8).map(move |c| (r, c))).filter(|(r, c)| t.is_white(*r, *c)).count();
        assert!(data_white > 5 && data_white < 31, "a real code has both colours: {data_white}");
        assert_ne!(TagPattern::tag36h11(1), Some(t));
        assert!(TagPattern::tag36h11(586).is_some());
        assert!(TagPattern::tag36h11(587).is_none());
    }
}
