//! The target's fiducials as printed: an AprilTag 36h11 tag on each face of every marker (a box
//! corner), flush in the corner, so that a marker is seen exactly when the projected camera model
//! says it is (one of its faces turned towards the camera and lit). The renderer draws this
//! catalogue and the extractor reads it: it is the interface between the target and the camera.
//!
//! Tag coordinates are AprilTag's: `(x, y) ∈ [−1, 1]²` spans the tag's black border square (8
//! cells), x along the printed image's rows, y down its columns; the white border is the ring out
//! to ±1.25. The tag's white corner `(−1.25, −1.25)` sits on the box vertex, so the vertex is a
//! point of the tag's plane with known tag coordinates and its image is the tag homography's
//! image of [`VERTEX_TAG_XY`].

use kornia_apriltag::family::TagFamily;
use nalgebra::Vector3;

/// Tag coordinates of the box vertex (both axes).
pub const VERTEX_TAG_XY: f64 = -1.25;
/// Cells across a 36h11 tag including its white border.
pub const CELLS: usize = 10;

/// One printed tag.
#[derive(Debug, Clone, PartialEq)]
pub struct Tag {
    /// AprilTag 36h11 code index.
    pub tag_id: u16,
    /// The marker (box corner) it locates.
    pub marker_id: u32,
    /// Body axis of the face's normal (0 x, 1 y, 2 z).
    pub axis: usize,
    /// The box vertex, target body frame, m.
    pub vertex_body: Vector3<f64>,
    /// The tag's x axis in the body frame (along a face edge from the vertex into the face).
    pub x_body: Vector3<f64>,
    /// The tag's y axis in the body frame (along the other edge).
    pub y_body: Vector3<f64>,
    /// Outward normal of the face, body frame.
    pub normal_body: Vector3<f64>,
    /// Whether each cell is white, `[row][column]`, rows and columns −1..=8 stored from 0.
    pub white: [[bool; CELLS]; CELLS],
}

impl Tag {
    /// Body point of tag coordinates `(x, y)`, m.
    pub fn body_point(&self, size_m: f64, x: f64, y: f64) -> Vector3<f64> {
        let s = size_m / 2.5;
        self.vertex_body + self.x_body * ((x + 1.25) * s) + self.y_body * ((y + 1.25) * s)
    }
}

/// Every tag of the target.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Tag edge including the white border, m.
    pub tag_size_m: f64,
    /// Half edge lengths of the box, m.
    pub half_size_m: Vector3<f64>,
    /// The tags, `3 × marker index + face axis`.
    pub tags: Vec<Tag>,
}

/// The 36h11 family as the detector knows it.
pub fn family() -> TagFamily {
    TagFamily::tag36_h11().expect("the 36h11 family is built in")
}

/// The printed cells of code `tag_id` (white = true), border included.
pub fn cells(family: &TagFamily, tag_id: u16) -> [[bool; CELLS]; CELLS] {
    let mut w = [[false; CELLS]; CELLS];
    for (r, row) in w.iter_mut().enumerate() {
        for (c, cell) in row.iter_mut().enumerate() {
            // the white ring at −1 and 8; the black ring at 0 and 7
            *cell = r == 0 || c == 0 || r == CELLS - 1 || c == CELLS - 1;
        }
    }
    let code = family.code_data[tag_id as usize];
    for i in 0..family.nbits {
        let bit = (code >> (family.nbits - 1 - i)) & 1 == 1;
        let (x, y) = (family.bit_x[i] as usize + 1, family.bit_y[i] as usize + 1);
        w[y][x] = bit;
    }
    w
}

impl Layout {
    /// The layout of a target whose markers are all box corners (checked by the scenario's
    /// validation when `sensors.pipeline = "images"`).
    pub fn new(target: &smsnav_config::Target, images: &smsnav_config::Images) -> Layout {
        let fam = family();
        let half = Vector3::from(target.size_m) / 2.0;
        let mut tags = Vec::with_capacity(3 * target.markers.len());
        for (m, marker) in target.markers.iter().enumerate() {
            let v = Vector3::from(marker.position_body_m);
            for axis in 0..3 {
                let mut n = Vector3::zeros();
                n[axis] = v[axis].signum();
                let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut ea = Vector3::zeros();
                ea[a] = -v[a].signum();
                let mut eb = Vector3::zeros();
                eb[b] = -v[b].signum();
                // printed image seen from outside: x × y points into the face
                let (x, y) = if ea.cross(&eb).dot(&n) < 0.0 {
                    (ea, eb)
                } else {
                    (eb, ea)
                };
                let tag_id = (3 * m + axis) as u16;
                tags.push(Tag {
                    tag_id,
                    marker_id: marker.id,
                    axis,
                    vertex_body: v,
                    x_body: x,
                    y_body: y,
                    normal_body: n,
                    white: cells(&fam, tag_id),
                });
            }
        }
        Layout {
            tag_size_m: images.tag_size_m,
            half_size_m: half,
            tags,
        }
    }

    /// One unit of tag coordinates (half the black border's edge), m.
    pub fn tag_unit_m(&self) -> f64 {
        self.tag_size_m / 2.5
    }

    /// The tag with code `tag_id`, if the target carries it.
    pub fn tag(&self, tag_id: u16) -> Option<&Tag> {
        self.tags.get(tag_id as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> Layout {
        let s = smsnav_config::Scenario::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml"),
        )
        .unwrap();
        Layout::new(&s.file.target, &s.file.sensors.images)
    }

    #[test]
    fn every_tag_lies_in_its_face_flush_in_the_corner_and_reads_from_outside() {
        let l = layout();
        assert_eq!(l.tags.len(), 24);
        for t in &l.tags {
            // the vertex at (−1.25, −1.25), the far white corner a tag edge into the face
            assert!((t.body_point(l.tag_size_m, -1.25, -1.25) - t.vertex_body).norm() < 1e-12);
            let far = t.body_point(l.tag_size_m, 1.25, 1.25);
            assert!(
                (far[t.axis] - t.vertex_body[t.axis]).abs() < 1e-12,
                "in the face plane"
            );
            for k in (0..3).filter(|k| *k != t.axis) {
                assert!(far[k].abs() < l.half_size_m[k], "inside the face");
                assert!(
                    ((far[k] - t.vertex_body[k]).abs() - l.tag_size_m).abs() < 1e-12,
                    "one tag edge from the vertex"
                );
            }
            // a right-handed printed image seen from outside
            assert!(t.x_body.cross(&t.y_body).dot(&t.normal_body) < 0.0);
        }
    }

    #[test]
    fn printed_cells_carry_the_family_s_code_inside_a_black_and_a_white_ring() {
        let fam = family();
        let w = cells(&fam, 5);
        let ring = |k: usize| (0..CELLS - 2 * k).map(move |i| (k, k + i));
        for (r, c) in ring(0) {
            let last = CELLS - 1;
            assert!(
                w[r][c] && w[last - r][c] && w[c][r] && w[c][last - r],
                "white ring"
            );
        }
        for (r, c) in ring(1) {
            let last = CELLS - 1;
            assert!(
                !w[r][c] && !w[last - r][c] && !w[c][r] && !w[c][last - r],
                "black ring"
            );
        }
        // read the code back in the detector's bit order
        let mut code = 0usize;
        for i in 0..fam.nbits {
            code = code << 1 | w[fam.bit_y[i] as usize + 1][fam.bit_x[i] as usize + 1] as usize;
        }
        assert_eq!(code, fam.code_data[5]);
        assert_ne!(cells(&fam, 5), cells(&fam, 6));
    }
}
