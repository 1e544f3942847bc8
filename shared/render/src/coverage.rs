//! Exact pixel coverage of the printed faces (pinhole cameras).
//!
//! Through a pinhole, a face's plane maps to the image by a homography, so every edge printed
//! on it (a tag cell's side, a tag's border) is a straight line in pixel coordinates. A pixel
//! that lies on one face, clear of the arm, is therefore the exact area-weighted mean of the
//! albedos it covers: the pixel square clipped by each cell's four sides, whose half-planes are
//! affine in `(u, v)`. This replaces the `n²` rays of the supersampling on those pixels (most
//! of a frame's edge pixels: the tag cells), which resolved an edge to `1/n²` of a pixel.
//!
//! Tag coordinates: for a pixel corner `(u, v)` and its ray `d = ((u − cx)/fx, (v − cy)/fy, 1)`
//! the face point is `λd` with `λ = n·c / n·d`, and the tag's `tx = λ (g·d) − h` (`g`, `h` from
//! the tag's axes on the face). With `N = n·d` (negative on a front face) and `P = (n·c)(g·d)`,
//! both affine in `(u, v)`, `tx ≥ X` is `(h + X) N − P ≥ 0`: a half-plane. A function of that
//! form is extremal over a convex polygon at its vertices, so a pixel whose four corners lie in
//! one cell lies in it entirely, and a block whose corners see one face lies on it.

use super::{CELLS, Face, FaceTag, Frame};
use smsnav_sensors::Intrinsics;

/// An affine function of pixel coordinates: `a u + b v + c`.
#[derive(Debug, Clone, Copy)]
struct Affine([f64; 3]);

impl Affine {
    fn at(&self, u: f64, v: f64) -> f64 {
        self.0[0] * u + self.0[1] * v + self.0[2]
    }

    /// `k·self − other`.
    fn scaled_minus(&self, k: f64, other: &Affine) -> Affine {
        Affine(std::array::from_fn(|i| k * self.0[i] - other.0[i]))
    }

    fn neg(&self) -> Affine {
        Affine(self.0.map(|x| -x))
    }
}

/// `x·d` as an affine function of pixel coordinates, for `d` the ray of `(u, v)`.
fn ray_dot(x: &nalgebra::Vector3<f64>, k: &Intrinsics) -> Affine {
    Affine([
        x.x / k.fx,
        x.y / k.fy,
        x.z - x.x * k.cx / k.fx - x.y * k.cy / k.fy,
    ])
}

/// A coordinate on a face's plane as a ratio of affine functions of pixel coordinates:
/// `x = P / N − h`, so `x ≥ X` is `(h + X) N − P ≥ 0` where `N < 0`.
#[derive(Debug, Clone, Copy)]
struct Coord {
    p: Affine,
    h: f64,
}

impl Coord {
    fn new(face: &Face, axis_a: f64, axis_b: f64, h: f64, k: &Intrinsics) -> Coord {
        let g = face.ea * axis_a + face.eb * axis_b;
        let a = ray_dot(&g, k);
        Coord {
            p: Affine(a.0.map(|x| face.nc * x)),
            h,
        }
    }

    fn at(&self, u: f64, v: f64, inv_n: f64) -> f64 {
        self.p.at(u, v) * inv_n - self.h
    }

    /// `x ≥ x0` (`upper` false) or `x ≤ x0` (`upper` true), `≥ 0` form.
    fn bound(&self, n: &Affine, x0: f64, upper: bool) -> Affine {
        let l = n.scaled_minus(self.h + x0, &self.p);
        if upper { l.neg() } else { l }
    }
}

/// A tag on a face: its `(tx, ty)`.
struct TagMap<'a> {
    tag: &'a FaceTag,
    x: Coord,
    y: Coord,
}

/// A front face's plane in pixel coordinates: `N`, the face coordinates `(a, b)` and its tags'.
pub(super) struct FaceMap<'a> {
    face: &'a Face,
    n: Affine,
    a: Coord,
    b: Coord,
    tags: Vec<TagMap<'a>>,
}

impl<'a> FaceMap<'a> {
    /// The map of `face`; `None` for a face with more than four tags (one per corner).
    pub(super) fn new(face: &'a Face, k: &Intrinsics) -> Option<FaceMap<'a>> {
        if face.tags.len() > 4 {
            return None;
        }
        let tags = face
            .tags
            .iter()
            .map(|t| {
                let h =
                    |w: [f64; 2]| w[0] * (face.eac + t.vertex[0]) + w[1] * (face.ebc + t.vertex[1]);
                TagMap {
                    tag: t,
                    x: Coord::new(face, t.x[0], t.x[1], h(t.x), k),
                    y: Coord::new(face, t.y[0], t.y[1], h(t.y), k),
                }
            })
            .collect();
        Some(FaceMap {
            face,
            n: ray_dot(&face.n, k),
            a: Coord::new(face, 1.0, 0.0, face.eac, k),
            b: Coord::new(face, 0.0, 1.0, face.ebc, k),
            tags,
        })
    }
}

/// Whether four points all lie beyond one side of the rectangle `[x0, x1] × [y0, y1]` (for a
/// convex region's corners: the region misses the rectangle).
fn off_rect(c: &[(f64, f64); 4], [x0, x1]: [f64; 2], [y0, y1]: [f64; 2]) -> bool {
    c.iter().all(|p| p.0 < x0)
        || c.iter().all(|p| p.0 > x1)
        || c.iter().all(|p| p.1 < y0)
        || c.iter().all(|p| p.1 > y1)
}

/// Lattice values at a block's pixel corners.
const MAX: usize = 5;
type Lattice = [[(f64, f64); MAX]; MAX];

/// The smallest and largest of the pair's two components at a pixel's four corners.
fn extent(c: &Lattice, i: usize, j: usize) -> ([f64; 2], [f64; 2]) {
    bounds(&[c[j][i], c[j][i + 1], c[j + 1][i], c[j + 1][i + 1]])
}

/// The smallest and largest of the pair's two components over four points.
fn bounds(corners: &[(f64, f64); 4]) -> ([f64; 2], [f64; 2]) {
    corners.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p.0), lo[1].min(p.1)],
                [hi[0].max(p.0), hi[1].max(p.1)],
            )
        },
    )
}

/// The tag cell (row or column) holding tag coordinate `x` for cells `cell` wide (a saturating
/// cast: below 0 is cell 0, as `floor().max(0.0)` gives).
fn cell_index(x: f64, cell: f64) -> usize {
    ((x / cell) as usize).min(CELLS - 1)
}

/// The sides of the rectangle `[x0, x1] × [y0, y1]` that cross a pixel whose corners span
/// `lo`–`hi`, in the pixel's local coordinates (the others hold at all four corners, so on the
/// whole pixel), and how many there are.
fn crossing_sides(
    n: &Affine,
    (x, y): (&Coord, &Coord),
    ([x0, x1], [y0, y1]): ([f64; 2], [f64; 2]),
    (lo, hi): ([f64; 2], [f64; 2]),
    (u, v): (f64, f64),
) -> ([Affine; 4], usize) {
    let mut out = [Affine([0.0; 3]); 4];
    let mut len = 0;
    let mut push = |l: Affine| {
        out[len] = Affine([l.0[0], l.0[1], l.at(u, v)]);
        len += 1;
    };
    if lo[0] < x0 {
        push(x.bound(n, x0, false));
    }
    if hi[0] > x1 {
        push(x.bound(n, x1, true));
    }
    if lo[1] < y0 {
        push(y.bound(n, y0, false));
    }
    if hi[1] > y1 {
        push(y.bound(n, y1, true));
    }
    (out, len)
}

/// What a rectangle of pixels shows, decided from its four corners alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum BlockView {
    /// No front face reaches it.
    Sky,
    /// One flat patch covers it all (a tag cell's colour or the plain face): its signal, DN.
    Flat(f32),
    /// Anything else, or not provably one of the above.
    Mixed,
}

impl Frame<'_> {
    /// What the pixel rectangle `[u0, u1] × [v0, v1]` (pixel-corner coordinates) shows of the
    /// faces, ignoring the arm. A front face's coordinates are a projective map of `(u, v)` with
    /// `N` of one sign over the rectangle, so the rectangle's preimage on the face's plane is
    /// the convex quadrilateral of its corners' images (and on a tag, affine in them): that
    /// quadrilateral inside the face, and its bounding box inside one colour of cells (or off
    /// every tag), makes the rectangle one flat patch; beyond one side of every front face it is
    /// sky. Everything else is `Mixed` (conservative: a rectangle touching an edge's bounding box
    /// is never called flat).
    pub(super) fn block_view(
        &self,
        maps: &[FaceMap],
        (u0, v0): (f64, f64),
        (u1, v1): (f64, f64),
    ) -> BlockView {
        let s = self.layout.tag_size_m;
        let cell = s / CELLS as f64;
        let corners = [(u0, v0), (u1, v0), (u0, v1), (u1, v1)];
        let mut flat = None;
        for map in maps {
            let n = corners.map(|(u, v)| map.n.at(u, v));
            if n.iter().all(|n| *n >= 0.0) {
                continue; // the rectangle looks away from the plane
            }
            if n.iter().any(|n| *n >= 0.0) {
                return BlockView::Mixed; // the plane's horizon crosses it
            }
            let image = |x: &Coord, y: &Coord| -> [(f64, f64); 4] {
                std::array::from_fn(|k| {
                    let (u, v) = corners[k];
                    let inv_n = 1.0 / n[k];
                    (x.at(u, v, inv_n), y.at(u, v, inv_n))
                })
            };
            let half = map.face.half;
            let ab = image(&map.a, &map.b);
            if off_rect(&ab, [-half[0], half[0]], [-half[1], half[1]]) {
                continue;
            }
            let on_face = ab
                .iter()
                .all(|p| p.0.abs() < half[0] && p.1.abs() < half[1]);
            if !on_face || flat.is_some() {
                return BlockView::Mixed;
            }
            let mut albedo = self.img.face_albedo;
            for t in &map.tags {
                let c = image(&t.x, &t.y);
                if off_rect(&c, [0.0, s], [0.0, s]) {
                    continue;
                }
                let (lo, hi) = bounds(&c);
                if lo[0] < 0.0 || lo[1] < 0.0 || hi[0] >= s || hi[1] >= s {
                    return BlockView::Mixed; // across the tag's outline
                }
                let index = |x: f64| cell_index(x, cell);
                let white = &self.layout.tags[t.tag.index].white;
                let first = white[index(lo[1])][index(lo[0])];
                let one_colour = (index(lo[1])..=index(hi[1]))
                    .all(|r| (index(lo[0])..=index(hi[0])).all(|c| white[r][c] == first));
                if !one_colour {
                    return BlockView::Mixed;
                }
                albedo = self.cell_albedo(first);
            }
            // as the rays and the exact coverage see a flat patch (albedo × light × Sun)
            flat = Some((albedo * map.face.light * self.img.sun_signal_dn) as f32);
        }
        flat.map_or(BlockView::Sky, BlockView::Flat)
    }

    /// Signal (DN before noise) of the `w × h` pixels of a block whose top-left corner is pixel
    /// corner `(u0, v0)`, clear of the arm, each the exact mean over its area of the front
    /// faces and their tags (the sky is 0); `put(i, j, value)` receives pixel `(u0 + i, v0 + j)`.
    /// Returns how many pixels cover more than one albedo patch, or `None` (nothing put) when
    /// a face's plane has its horizon inside the block.
    pub(super) fn exact_block(
        &self,
        maps: &[FaceMap],
        (u0, v0): (f64, f64),
        (w, h): (usize, usize),
        mut put: impl FnMut(usize, usize, f32),
    ) -> Option<u32> {
        let s = self.layout.tag_size_m;
        let cell = s / CELLS as f64;
        let at = |i: usize, j: usize| (u0 + i as f64, v0 + j as f64);
        // per face in the block: 1/N, its (a, b), and its tags' (tx, ty) near the block
        struct InBlock<'m, 'a> {
            map: &'m FaceMap<'a>,
            ab: Lattice,
            tags: [Option<Lattice>; 4],
        }
        let mut present: Vec<InBlock> = Vec::with_capacity(3);
        for map in maps {
            let corner_n = [(0, 0), (w, 0), (0, h), (w, h)].map(|(i, j)| {
                let (u, v) = at(i, j);
                map.n.at(u, v)
            });
            if corner_n.iter().all(|n| *n >= 0.0) {
                continue; // the block looks away from the plane
            }
            if corner_n.iter().any(|n| *n >= 0.0) {
                return None; // the plane's horizon crosses the block
            }
            let mut inv_n = [[0.0; MAX]; MAX];
            for (j, row) in inv_n.iter_mut().enumerate().take(h + 1) {
                for (i, x) in row.iter_mut().enumerate().take(w + 1) {
                    let (u, v) = at(i, j);
                    *x = 1.0 / map.n.at(u, v);
                }
            }
            let lattice = |x: &Coord, y: &Coord| -> Lattice {
                let mut l = [[(0.0, 0.0); MAX]; MAX];
                for (j, row) in l.iter_mut().enumerate().take(h + 1) {
                    for (i, p) in row.iter_mut().enumerate().take(w + 1) {
                        let (u, v) = at(i, j);
                        *p = (x.at(u, v, inv_n[j][i]), y.at(u, v, inv_n[j][i]));
                    }
                }
                l
            };
            let half = map.face.half;
            let ab = lattice(&map.a, &map.b);
            let block_corners = [ab[0][0], ab[0][w], ab[h][0], ab[h][w]];
            if off_rect(&block_corners, [-half[0], half[0]], [-half[1], half[1]]) {
                continue;
            }
            let mut tags = [None; 4];
            for (slot, t) in map.tags.iter().enumerate() {
                let corners = [(0, 0), (w, 0), (0, h), (w, h)].map(|(i, j)| {
                    let (u, v) = at(i, j);
                    (t.x.at(u, v, inv_n[j][i]), t.y.at(u, v, inv_n[j][i]))
                });
                if !off_rect(&corners, [0.0, s], [0.0, s]) {
                    tags[slot] = Some(lattice(&t.x, &t.y));
                }
            }
            present.push(InBlock { map, ab, tags });
        }
        let mut edges = 0;
        for j in 0..h {
            for i in 0..w {
                let (u, v) = at(i, j);
                // the pixel in local coordinates (s, t) ∈ [0, 1]²: L(u + s, v + t)
                let area = |(lines, len): ([Affine; 4], usize)| {
                    if len == 0 {
                        1.0
                    } else {
                        clipped_area(&lines[..len])
                    }
                };
                let mut total = 0.0;
                let mut flat = None;
                let mut mixed = false;
                for f in &present {
                    let face = f.map.face;
                    let half = face.half;
                    let (lo, hi) = extent(&f.ab, i, j);
                    if hi[0] < -half[0] || lo[0] > half[0] || hi[1] < -half[1] || lo[1] > half[1] {
                        continue;
                    }
                    let sides = crossing_sides(
                        &f.map.n,
                        (&f.map.a, &f.map.b),
                        ([-half[0], half[0]], [-half[1], half[1]]),
                        (lo, hi),
                        (u, v),
                    );
                    let whole = sides.1 == 0;
                    let on_face = area(sides);
                    if on_face <= 0.0 {
                        continue;
                    }
                    let mut sum = 0.0; // Σ area · albedo over the tags' cells
                    let mut on_tags = 0.0; // their area
                    for (slot, t) in f.map.tags.iter().enumerate() {
                        let Some(c) = &f.tags[slot] else { continue };
                        let (lo, hi) = extent(c, i, j);
                        if hi[0] < 0.0 || hi[1] < 0.0 || lo[0] >= s || lo[1] >= s {
                            continue; // off this tag
                        }
                        let index = |x: f64| cell_index(x, cell);
                        let (c0, c1) = (index(lo[0]), index(hi[0]));
                        let (r0, r1) = (index(lo[1]), index(hi[1]));
                        let white = &self.layout.tags[t.tag.index].white;
                        let albedo = |r: usize, c: usize| self.cell_albedo(white[r][c]);
                        let inside = lo[0] >= 0.0 && lo[1] >= 0.0 && hi[0] < s && hi[1] < s;
                        if inside && c0 == c1 && r0 == r1 {
                            flat = Some(albedo(r0, c0) * face.light);
                            break;
                        }
                        // the tag's part of the pixel, and that of its cells of the colour
                        // fewer of them have (the rest is the other colour)
                        let cells = (r0..=r1).flat_map(|r| (c0..=c1).map(move |c| (r, c)));
                        let whites = cells.clone().filter(|(r, c)| white[*r][*c]).count();
                        let minority = 2 * whites <= (r1 - r0 + 1) * (c1 - c0 + 1);
                        let tag = area(crossing_sides(
                            &f.map.n,
                            (&t.x, &t.y),
                            ([0.0, s], [0.0, s]),
                            (lo, hi),
                            (u, v),
                        ));
                        let mut part = 0.0;
                        for (r, c) in cells.filter(|(r, c)| white[*r][*c] == minority) {
                            let x = [c as f64 * cell, (c + 1) as f64 * cell];
                            let y = [r as f64 * cell, (r + 1) as f64 * cell];
                            part += area(crossing_sides(
                                &f.map.n,
                                (&t.x, &t.y),
                                (x, y),
                                (lo, hi),
                                (u, v),
                            ));
                        }
                        let (white_area, black_area) = if minority {
                            (part, (tag - part).max(0.0))
                        } else {
                            ((tag - part).max(0.0), part)
                        };
                        sum += white_area * self.img.tag_white_albedo
                            + black_area * self.img.tag_black_albedo;
                        on_tags += tag;
                    }
                    if flat.is_some() {
                        break;
                    }
                    if whole && on_tags == 0.0 {
                        flat = Some(self.img.face_albedo * face.light);
                        break;
                    }
                    mixed = true;
                    total +=
                        (sum + (on_face - on_tags).max(0.0) * self.img.face_albedo) * face.light;
                }
                let value = match flat {
                    // as the rays see a flat patch (albedo × light × Sun)
                    Some(x) => (x * self.img.sun_signal_dn) as f32,
                    None => (total * self.img.sun_signal_dn) as f32,
                };
                edges += u32::from(mixed);
                put(i, j, value);
            }
        }
        Some(edges)
    }
}

/// Area of the unit square `[0, 1]²` where every `lines[k](s, t) ≥ 0`.
fn clipped_area(lines: &[Affine]) -> f64 {
    const MAX_VERTICES: usize = 12;
    let mut buf = [[(0.0, 0.0); MAX_VERTICES]; 2];
    buf[0][..4].copy_from_slice(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
    let (mut cur, mut len) = (0, 4);
    for l in lines {
        let (src, dst) = if cur == 0 {
            let (a, b) = buf.split_at_mut(1);
            (&a[0], &mut b[0])
        } else {
            let (a, b) = buf.split_at_mut(1);
            (&b[0], &mut a[0])
        };
        let mut m = 0;
        let mut prev = src[len - 1];
        let mut f_prev = l.at(prev.0, prev.1);
        for &p in &src[..len] {
            let f_p = l.at(p.0, p.1);
            if (f_prev >= 0.0) != (f_p >= 0.0) {
                let t = f_prev / (f_prev - f_p);
                dst[m] = (prev.0 + t * (p.0 - prev.0), prev.1 + t * (p.1 - prev.1));
                m += 1;
            }
            if f_p >= 0.0 {
                dst[m] = p;
                m += 1;
            }
            (prev, f_prev) = (p, f_p);
        }
        if m < 3 {
            return 0.0;
        }
        cur = 1 - cur;
        len = m;
    }
    let poly = &buf[cur][..len];
    let mut twice = 0.0;
    for k in 0..len {
        let (a, b) = (poly[k], poly[(k + 1) % len]);
        twice += a.0 * b.1 - b.0 * a.1;
    }
    (twice / 2.0).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Setup: half-planes through the unit square. Expected: the areas of the trapezoids and
    /// triangles they cut off, and the intersection of two of them.
    #[test]
    fn clipped_areas_are_the_polygons_cut_from_the_pixel() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-15;
        // s ≥ 0.3
        assert!(close(clipped_area(&[Affine([1.0, 0.0, -0.3])]), 0.7));
        // s + t ≤ 0.5: the triangle of legs 0.5
        assert!(close(clipped_area(&[Affine([-1.0, -1.0, 0.5])]), 0.125));
        // t ≥ 0.25 and s ≤ 0.5
        let both = [Affine([0.0, 1.0, -0.25]), Affine([-1.0, 0.0, 0.5])];
        assert!(close(clipped_area(&both), 0.375));
        // outside and all over
        assert_eq!(clipped_area(&[Affine([1.0, 0.0, -2.0])]), 0.0);
        assert_eq!(clipped_area(&[Affine([1.0, 1.0, 0.0])]), 1.0);
        // a slanted line through the centre halves it
        assert!(close(clipped_area(&[Affine([0.3, -1.0, 0.35])]), 0.5));
    }
}
