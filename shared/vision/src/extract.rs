//! The extractor: detection, refinement, fusion.

use crate::fiducials::{Layout, Tag, VERTEX_TAG_XY};
use crate::pose::{self, Pinhole};
use kornia_apriltag::family::TagFamilyKind;
use kornia_apriltag::{AprilTagDecoder, DecodeTagsConfig};
use kornia_image::{Image, ImageSize};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use std::sync::Arc;

/// One extracted marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature {
    /// Marker id (the box corner).
    pub marker_id: u32,
    /// Image of the vertex, px (the feature contract's: 0 is the left edge of the first column).
    pub uv: Vector2<f64>,
    /// Its covariance, px².
    pub cov_px2: Matrix2<f64>,
    /// Tags fused into it (1–3).
    pub tags: u8,
    /// Of those, tags identified by the target's geometry (measured where the pose of the
    /// decoded tags puts them), not by their code.
    pub by_pose: u8,
}

/// One tag's own estimate of its vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagVertex {
    /// AprilTag code.
    pub tag_id: u16,
    /// Its marker.
    pub marker_id: u32,
    /// The vertex, px.
    pub uv: Vector2<f64>,
    /// Its covariance, px².
    pub cov_px2: Matrix2<f64>,
    /// The re-measured black border's corners, tag coordinates (−1,−1), (1,−1), (1,1), (−1,1).
    pub corners: [Vector2<f64>; 4],
}

/// One frame's extraction.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Extraction {
    /// The markers found, in marker-id order.
    pub features: Vec<Feature>,
    /// Every refined tag (fused into `features` unless its marker was inconsistent).
    pub tags: Vec<TagVertex>,
    /// Tags decoded.
    pub tags_decoded: u32,
    /// Decoded codes the target does not carry (false detections), rejected.
    pub unknown_tags: u32,
    /// Tags whose border could not be re-measured (too small, too few edge points), rejected.
    pub unrefined_tags: u32,
    /// Tags with a saturated pixel on a border edge (the Sun, a glint), rejected.
    pub saturated_tags: u32,
    /// Tags whose border is blurred beyond [`MAX_BLUR_PX`] (defocus, smear), rejected.
    pub blurred_tags: u32,
    /// Markers whose tags disagreed beyond the gate, rejected whole.
    pub inconsistent_markers: u32,
    /// Tags not decoded but measured where the decoded tags' pose puts them (identified by the
    /// target's geometry; 0 without a pinhole or a pose).
    pub tags_by_pose: u32,
}

/// Why a frame cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VisionError {
    /// The image is not the camera's size.
    #[error("image of {got} bytes for a {width} × {height} camera")]
    ImageSize {
        /// Bytes given.
        got: usize,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
    },
    /// The detector failed.
    #[error("AprilTag detector: {0}")]
    Detector(String),
}

/// A pixel this bright is clipped (8-bit output).
const SATURATED_DN: f64 = 254.0;
/// The largest edge blur (optics and pixel, 1σ) of a tag that is measured, px: the nominal
/// optics give 0.8; beyond this the tag is out of focus or smeared and its edges unreliable.
pub const MAX_BLUR_PX: f64 = 2.5;

/// How far a re-measured border corner may lie from the detector's, px (the detector's
/// corners are good to a few tenths of a pixel).
const CORNER_SHIFT_PX: f64 = 2.0;

/// Why a detected tag was not measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reject {
    Unmeasurable,
    Saturated,
    Blurred,
}

/// The black border's corners in tag coordinates, in the order the border edges join them.
const TAG_CORNERS: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
/// 1σ per axis of what the fit's covariance leaves out (the renderer's anti-aliasing, the
/// edge model's Gaussian blur for the optics and the pixel), px: sized on the constructed views
/// of `shared/render/tests/chain.rs` (systematic errors 0.01–0.07 px at 8–20 m, 16–79°
/// incidence; there the 2-dof NEES is 1.1–1.5 with it), not on the default run (1.8–1.9).
const MODEL_FLOOR_PX: f64 = 0.02;
/// χ²₂ gate (99.9 %) on a tag's vertex against its marker's fused vertex.
const CONSISTENCY_CHI2: f64 = 13.82;
/// Edge samples closer than this to a border corner (tag units of the 2-wide border) are left out.
const CORNER_CLEARANCE: f64 = 0.15;

/// A camera's extractor.
pub struct Extractor {
    layout: Layout,
    decoder: AprilTagDecoder,
    size: [u32; 2],
    pinhole: Option<Pinhole>,
}

/// How far inside the image a tag predicted by the pose must lie to be measured, px.
const PREDICTED_MARGIN_PX: f64 = 3.0;

impl Extractor {
    /// An extractor for `width × height` images of the fiducials of `layout`.
    pub fn new(layout: Layout, width: u32, height: u32) -> Result<Extractor, VisionError> {
        let mut config = DecodeTagsConfig::new(vec![TagFamilyKind::Tag36H11])
            .map_err(|e| VisionError::Detector(e.to_string()))?;
        // quads are found on the image decimated by 2 (kornia's default, which finds large tags
        // that its full-resolution pass misses); the refinement below reads the full image
        config.min_white_black_difference = 8;
        let size = ImageSize {
            width: width as usize,
            height: height as usize,
        };
        let decoder =
            AprilTagDecoder::new(config, size).map_err(|e| VisionError::Detector(e.to_string()))?;
        Ok(Extractor {
            layout,
            decoder,
            size: [width, height],
            pinhole: None,
        })
    }

    /// This extractor with the camera's pinhole: it then also measures the tags it could not
    /// decode where the pose of the decoded ones puts them.
    pub fn with_pinhole(mut self, pinhole: Pinhole) -> Extractor {
        self.pinhole = Some(pinhole);
        self
    }

    /// The markers in `image` (row-major 8-bit, the camera's size).
    pub fn extract(&mut self, image: &[u8]) -> Result<Extraction, VisionError> {
        let [w, h] = self.size;
        if image.len() != w as usize * h as usize {
            return Err(VisionError::ImageSize {
                got: image.len(),
                width: w,
                height: h,
            });
        }
        let size = ImageSize {
            width: w as usize,
            height: h as usize,
        };
        // SAFETY: `image` holds width × height bytes and outlives `view`, which is dropped at
        // the end of this block; the detector only reads it.
        let detections = {
            let view = unsafe {
                Image::<u8, 1>::from_borrowed_host_readonly(size, image.as_ptr(), Arc::new(()))
            }
            .map_err(|e| VisionError::Detector(e.to_string()))?;
            self.decoder.clear();
            let d = self
                .decoder
                .decode(&view)
                .map_err(|e| VisionError::Detector(e.to_string()))?;
            drop(view);
            d
        };
        let img = Gray {
            data: image,
            w: w as usize,
            h: h as usize,
        };
        let mut out = Extraction {
            tags_decoded: detections.len() as u32,
            ..Default::default()
        };
        // per marker: (vertex, covariance) of each of its tags
        let mut per_marker: Vec<(u32, Vec<Estimate>)> = Vec::new();
        for d in &detections {
            let Some(tag) = self.layout.tag(d.id) else {
                out.unknown_tags += 1;
                continue;
            };
            // the detector's tag → image map at the four border corners
            let corners = TAG_CORNERS.map(|[x, y]| {
                // the detector's pixel centres are at integers, ours at half-integers
                let p = d.quad.homography_project(x as f32, y as f32);
                Vector2::new(p.x as f64 + 0.5, p.y as f64 + 0.5)
            });
            let refined = homography(&corners)
                .ok_or(Reject::Unmeasurable)
                .and_then(|h| refine_vertex(&img, &h));
            let (uv, cov, corners) = match refined {
                Ok(r) => r,
                Err(Reject::Unmeasurable) => {
                    out.unrefined_tags += 1;
                    continue;
                }
                Err(Reject::Saturated) => {
                    out.saturated_tags += 1;
                    continue;
                }
                Err(Reject::Blurred) => {
                    out.blurred_tags += 1;
                    continue;
                }
            };
            out.tags.push(TagVertex {
                tag_id: d.id,
                marker_id: tag.marker_id,
                uv,
                cov_px2: cov,
                corners,
            });
            add(&mut per_marker, tag.marker_id, (uv, cov, false));
        }
        let decoded: Vec<u16> = detections.iter().map(|d| d.id).collect();
        if let Some(cam) = self.pinhole {
            for (tag, uv, cov, corners) in self.by_pose(&img, &cam, &out.tags, &decoded) {
                out.tags_by_pose += 1;
                out.tags.push(TagVertex {
                    tag_id: tag.tag_id,
                    marker_id: tag.marker_id,
                    uv,
                    cov_px2: cov,
                    corners,
                });
                add(&mut per_marker, tag.marker_id, (uv, cov, true));
            }
        }
        per_marker.sort_by_key(|(m, _)| *m);
        for (marker_id, obs) in per_marker {
            let info: Matrix2<f64> = obs.iter().map(|(_, c, _)| inv2(c)).sum();
            let cov = inv2(&info);
            let uv = cov
                * obs
                    .iter()
                    .map(|(z, c, _)| inv2(c) * z)
                    .sum::<Vector2<f64>>();
            let consistent = obs.iter().all(|(z, c, _)| {
                let e = z - uv;
                // the residual's covariance: own minus the fused one
                let s = c - cov;
                obs.len() == 1
                    || e.dot(&(inv2(&(s + Matrix2::identity() * 1e-12)) * e)) < CONSISTENCY_CHI2
            });
            if !consistent {
                out.inconsistent_markers += 1;
                continue;
            }
            out.features.push(Feature {
                marker_id,
                uv,
                cov_px2: cov,
                tags: obs.len() as u8,
                by_pose: obs.iter().filter(|o| o.2).count() as u8,
            });
        }
        Ok(out)
    }
}

impl Extractor {
    /// The tags not `decoded` this frame, measured where the pose fitted to the refined tags
    /// `found` puts them: each facing the camera, inside the image, and re-measured within
    /// [`CORNER_SHIFT_PX`] of its predicted border (`refine_vertex`: what keeps a wrong pose,
    /// such as the other tilt one plane admits, from naming a tag). None unless the pose fits
    /// `found` to [`pose::MAX_POSE_RMS_PX`].
    #[allow(clippy::type_complexity)]
    fn by_pose(
        &self,
        img: &Gray,
        cam: &Pinhole,
        found: &[TagVertex],
        decoded: &[u16],
    ) -> Vec<(&Tag, Vector2<f64>, Matrix2<f64>, [Vector2<f64>; 4])> {
        let layout = &self.layout;
        let tags: Vec<(&Tag, &TagVertex)> = found
            .iter()
            .filter_map(|v| layout.tag(v.tag_id).map(|t| (t, v)))
            .collect();
        if tags.is_empty() {
            return Vec::new();
        }
        let points: Vec<(Vector3<f64>, Vector2<f64>)> = tags
            .iter()
            .flat_map(|(t, v)| {
                TAG_CORNERS
                    .iter()
                    .zip(v.corners)
                    .map(|([x, y], uv)| (t.body_point(layout.tag_size_m, *x, *y), uv))
            })
            .collect();
        // start from the largest tag in the image
        let span = |v: &TagVertex| (v.corners[2] - v.corners[0]).norm();
        let Some((tag0, v0)) = tags.iter().max_by(|a, b| span(a.1).total_cmp(&span(b.1))) else {
            return Vec::new();
        };
        let Some(h0) = homography(&v0.corners) else {
            return Vec::new();
        };
        let Some((camera_from_body, rms)) = pose::fit_pose(cam, layout, tag0, &h0, &points) else {
            return Vec::new();
        };
        if rms > pose::MAX_POSE_RMS_PX {
            return Vec::new();
        }
        let [w, h] = self.size.map(f64::from);
        let inside = |p: Vector2<f64>| {
            p.x >= PREDICTED_MARGIN_PX
                && p.y >= PREDICTED_MARGIN_PX
                && p.x <= w - PREDICTED_MARGIN_PX
                && p.y <= h - PREDICTED_MARGIN_PX
        };
        let mut out = Vec::new();
        for tag in &layout.tags {
            if decoded.contains(&tag.tag_id) || !pose::faces_camera(tag, &camera_from_body) {
                continue;
            }
            let Some(hp) = pose::tag_homography(cam, layout, tag, &camera_from_body) else {
                continue;
            };
            let outline = [[-1.25, -1.25], [1.25, -1.25], [1.25, 1.25], [-1.25, 1.25]];
            if !outline.iter().all(|[x, y]| inside(apply(&hp, *x, *y))) {
                continue;
            }
            if let Ok((uv, cov, corners)) = refine_vertex(img, &hp) {
                out.push((tag, uv, cov, corners));
            }
        }
        out
    }
}

/// A tag's vertex and its covariance, px and px², and whether the tag was identified by the
/// target's geometry (the pose pass) rather than by its code.
type Estimate = (Vector2<f64>, Matrix2<f64>, bool);

/// Adds `e` to marker `marker`'s estimates.
fn add(per_marker: &mut Vec<(u32, Vec<Estimate>)>, marker: u32, e: Estimate) {
    match per_marker.iter_mut().find(|(m, _)| *m == marker) {
        Some((_, v)) => v.push(e),
        None => per_marker.push((marker, vec![e])),
    }
}

fn inv2(m: &Matrix2<f64>) -> Matrix2<f64> {
    m.try_inverse()
        .unwrap_or_else(|| Matrix2::identity() * 1e12)
}

/// An 8-bit image (pixel `(x, y)` covers `[x, x + 1) × [y, y + 1)`: its centre is at half-integers).
struct Gray<'a> {
    data: &'a [u8],
    w: usize,
    h: usize,
}

fn apply(h: &Matrix3<f64>, x: f64, y: f64) -> Vector2<f64> {
    let p = h * Vector3::new(x, y, 1.0);
    Vector2::new(p.x / p.z, p.y / p.z)
}

/// A border edge as a line `n·p = rho`, with the covariance of its angle and of its offset at
/// `centroid` (the middle of the pixels it was fitted to).
#[derive(Debug, Clone, Copy)]
struct Line {
    n: Vector2<f64>,
    rho: f64,
    centroid: Vector2<f64>,
    /// Covariance of (angle, offset along `n` at `centroid`), rad² · px².
    cov: Matrix2<f64>,
}

impl Line {
    /// This line turned by `dtheta` about its centroid and moved by `drho` along its normal.
    fn perturbed(&self, dtheta: f64, drho: f64) -> Line {
        let (s, c) = dtheta.sin_cos();
        let n = Vector2::new(c * self.n.x - s * self.n.y, s * self.n.x + c * self.n.y);
        Line {
            n,
            rho: n.dot(&self.centroid) + drho,
            ..*self
        }
    }
}

/// The standard normal density and distribution.
fn phi(x: f64) -> (f64, f64) {
    (
        (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt(),
        0.5 * (1.0 + libm::erf(x / std::f64::consts::SQRT_2)),
    )
}

/// The border edge of a tag from tag point `a` to `b` (a side of the black square), fitted to
/// the pixels themselves: each pixel of a band across the edge is `lo + (hi − lo) Φ(d / s)` with
/// `d` its signed distance to the line (positive towards the white ring) and `s` the blur of
/// the optics and the pixel together, plus a background gradient along the edge (glare), by
/// Gauss–Newton over (angle, offset, lo, hi, s, gradient). A model
/// of the pixels, not of interpolated samples: no pull towards the pixel grid. The line's
/// covariance is the fit's, with the residuals' variance.
fn measure_edge(img: &Gray, h: &Matrix3<f64>, a: [f64; 2], b: [f64; 2]) -> Result<Line, Reject> {
    let pa = apply(h, a[0], a[1]);
    let pb = apply(h, b[0], b[1]);
    let along = pb - pa;
    let len = along.norm();
    let dir = along / len;
    // a quarter tag unit (one cell) outwards from the edge's middle, towards the white ring
    let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let out = [
        if mid[0].abs() > 0.5 {
            mid[0].signum()
        } else {
            0.0
        },
        if mid[1].abs() > 0.5 {
            mid[1].signum()
        } else {
            0.0
        },
    ];
    let pm = apply(h, mid[0], mid[1]);
    let cell = apply(h, mid[0] + 0.25 * out[0], mid[1] + 0.25 * out[1]) - pm;
    let mut n0 = Vector2::new(-dir.y, dir.x);
    if n0.dot(&cell) < 0.0 {
        n0 = -n0;
    }
    // the band: half a cell each side across the edge (the black and the white rings are a
    // cell wide), at most 3 px; along the edge, clear of the corners
    let half_width = (0.5 * n0.dot(&cell)).min(3.0);
    if len < 6.0 || half_width < 0.9 {
        return Err(Reject::Unmeasurable);
    }
    let (lo_p, hi_p) = (pa.inf(&pb), pa.sup(&pb));
    let (x0, x1) = ((lo_p.x - half_width).floor(), (hi_p.x + half_width).ceil());
    let (y0, y1) = ((lo_p.y - half_width).floor(), (hi_p.y + half_width).ceil());
    if x0 < 0.0 || y0 < 0.0 || x1 >= img.w as f64 || y1 >= img.h as f64 {
        return Err(Reject::Unmeasurable);
    }
    let mut px: Vec<(Vector2<f64>, f64)> = Vec::new();
    for y in y0 as usize..=y1 as usize {
        for x in x0 as usize..=x1 as usize {
            let p = Vector2::new(x as f64 + 0.5, y as f64 + 0.5);
            let t = (p - pa).dot(&dir) / len;
            let d = (p - pa).dot(&n0);
            if t > CORNER_CLEARANCE && t < 1.0 - CORNER_CLEARANCE && d.abs() <= half_width {
                px.push((p, img.data[y * img.w + x] as f64));
            }
        }
    }
    if px.len() < 12 {
        return Err(Reject::Unmeasurable);
    }
    // a clipped edge is no erf: the Sun, a glint
    if px.iter().any(|(_, v)| *v >= SATURATED_DN) {
        return Err(Reject::Saturated);
    }
    let c: Vector2<f64> = px.iter().map(|(p, _)| p).sum::<Vector2<f64>>() / px.len() as f64;
    let (mut lo, mut hi) = px
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), (_, v)| {
            (l.min(*v), h.max(*v))
        });
    if hi - lo < 8.0 {
        return Err(Reject::Unmeasurable);
    }
    // parameters: the angle's change, the offset (d at c), lo, hi, the blur, and a background
    // gradient along the edge (glare, an uneven light; across it, a gradient is one with the
    // levels on a band a few pixels wide)
    let base = n0.y.atan2(n0.x);
    let t0 = Vector2::new(-n0.y, n0.x);
    let (mut theta, mut off, mut s) = (0.0f64, n0.dot(&(c - pa)), 0.8f64);
    let mut gt = 0.0f64;
    let mut jtj = SMatrix::<f64, 6, 6>::zeros();
    let mut ssr = 0.0;
    for iter in 0..12 {
        let n = Vector2::new((base + theta).cos(), (base + theta).sin());
        let tdir = Vector2::new(-n.y, n.x);
        jtj = SMatrix::zeros();
        let mut jtr = SVector::<f64, 6>::zeros();
        ssr = 0.0;
        for (p, v) in &px {
            let q = p - c;
            let d = n.dot(&q) + off;
            let qt = t0.dot(&q);
            let (pdf, cdf) = phi(d / s);
            let r = v - (lo + (hi - lo) * cdf + gt * qt);
            let k = (hi - lo) * pdf / s;
            // ∂d/∂θ = (∂n/∂θ)·q = tdir·q, ∂d/∂off = 1
            let j = SVector::<f64, 6>::from([k * tdir.dot(&q), k, 1.0 - cdf, cdf, -k * d / s, qt]);
            jtj += j * j.transpose();
            jtr += j * r;
            ssr += r * r;
        }
        let step = jtj.cholesky().ok_or(Reject::Unmeasurable)?.solve(&jtr);
        theta += step[0];
        off += step[1];
        lo += step[2];
        hi += step[3];
        s = (s + step[4]).clamp(0.2, 5.0);
        gt += step[5];
        if iter > 2 && step[1].abs() < 1e-5 && step[0].abs() < 1e-7 {
            break;
        }
    }
    if !(theta.abs() < 0.2 && off.abs() < 3.0 && hi - lo > 4.0) {
        return Err(Reject::Unmeasurable);
    }
    if s > MAX_BLUR_PX {
        return Err(Reject::Blurred);
    }
    let n = Vector2::new((base + theta).cos(), (base + theta).sin());
    let var = ssr / (px.len() - 6) as f64;
    let full = jtj.try_inverse().ok_or(Reject::Unmeasurable)? * var;
    // the line d = 0 passes through c − off·n; moving it by +δ along n is off − δ
    let centroid = c - n * off;
    Ok(Line {
        n,
        rho: n.dot(&centroid),
        centroid,
        cov: Matrix2::new(full[(0, 0)], -full[(0, 1)], -full[(1, 0)], full[(1, 1)]),
    })
}

fn intersect(l1: &Line, l2: &Line) -> Option<Vector2<f64>> {
    let m = Matrix2::new(l1.n.x, l1.n.y, l2.n.x, l2.n.y);
    m.try_inverse().map(|mi| mi * Vector2::new(l1.rho, l2.rho))
}

/// The homography mapping the four tag corners `(±1, ±1)` to `img` (DLT with h33 = 1).
fn homography(img: &[Vector2<f64>; 4]) -> Option<Matrix3<f64>> {
    let tag = TAG_CORNERS;
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut rhs = SVector::<f64, 8>::zeros();
    for k in 0..4 {
        let ([x, y], (u, v)) = (tag[k], (img[k].x, img[k].y));
        a.row_mut(2 * k)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(2 * k + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        rhs[2 * k] = u;
        rhs[2 * k + 1] = v;
    }
    let hv = a.lu().solve(&rhs)?;
    Some(Matrix3::new(
        hv[0], hv[1], hv[2], hv[3], hv[4], hv[5], hv[6], hv[7], 1.0,
    ))
}

/// The vertex from four border lines (in the order of the corners they join).
fn vertex_of(lines: &[Line; 4]) -> Option<(Vector2<f64>, [Vector2<f64>; 4])> {
    // corner k joins edge k−1 and edge k
    let mut c = [Vector2::zeros(); 4];
    for k in 0..4 {
        c[k] = intersect(&lines[(k + 3) % 4], &lines[k])?;
    }
    let h = homography(&c)?;
    Some((apply(&h, VERTEX_TAG_XY, VERTEX_TAG_XY), c))
}

/// The vertex of a detected tag (detector homography `h`, tag → image, in the detector's pixel
/// convention) and its covariance, from the re-measured border.
#[allow(clippy::type_complexity)]
fn refine_vertex(
    img: &Gray,
    h_detector: &Matrix3<f64>,
) -> Result<(Vector2<f64>, Matrix2<f64>, [Vector2<f64>; 4]), Reject> {
    // the detector samples pixel centres at integers too: its homography is in our convention
    let h = *h_detector;
    // edges: corner k to corner k + 1
    let tag = TAG_CORNERS;
    let mut lines = [None; 4];
    for k in 0..4 {
        lines[k] = Some(measure_edge(img, &h, tag[k], tag[(k + 1) % 4])?);
    }
    let lines = lines.map(|l| l.expect("every edge measured"));
    // edge k runs from corner k to k+1: corner k joins edges k−1 and k
    let (uv, corners) = vertex_of(&lines).ok_or(Reject::Unmeasurable)?;
    // the re-measured border stays where the detector found it: a corner more than
    // `CORNER_SHIFT_PX` off means an edge fit locked onto something else
    for (k, c) in corners.iter().enumerate() {
        if (c - apply(&h, tag[k][0], tag[k][1])).norm() > CORNER_SHIFT_PX {
            return Err(Reject::Unmeasurable);
        }
    }
    // covariance: each line's (angle, offset) covariance through the vertex's Jacobian
    let mut cov = Matrix2::zeros();
    for k in 0..4 {
        let mut jac = Matrix2::zeros();
        for (col, (dt, dr)) in [(0, (1e-5, 0.0)), (1, (0.0, 1e-3))] {
            let mut pert = lines;
            pert[k] = lines[k].perturbed(dt, dr);
            let moved = vertex_of(&pert).ok_or(Reject::Unmeasurable)?.0;
            jac.set_column(col, &((moved - uv) / (dt + dr)));
        }
        cov += jac * lines[k].cov * jac.transpose();
    }
    cov += Matrix2::identity() * MODEL_FLOOR_PX * MODEL_FLOOR_PX;
    Ok((uv, cov, corners))
}
