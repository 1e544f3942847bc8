//! Synthetic camera images of the target: the box's faces lit by the Sun (Lambert + ambient, dark
//! in the Earth's shadow), the fiducials of [`smsnav_vision::fiducials`] printed on them, the arm's
//! links (the visibility model's capsules) in front of the base camera, a Gaussian point-spread
//! function, photon and read noise, 8-bit output written into the caller's buffer (a loaned
//! shared-memory sample in the render process: no copy).
//!
//! The geometry is the camera model's ([`smsnav_sensors::Intrinsics`], the [`Scene`] of the
//! visibility check): each sample ray is the model's unprojection of a pixel position, so a point
//! the model projects to `uv` is drawn at `uv` (test `a_vertex_is_drawn_where_the_camera_model_projects_it`).
//!
//! Cost: only the target's image rectangle (its eight vertices' projections, widened by the PSF)
//! is traced. Through a pinhole a block clear of the arm that its corners prove flat is filled
//! and a pixel of the other blocks takes its exact area coverage of the faces and their tags
//! (the `coverage` module); behind a distorting lens, or where a link may pass, a pixel whose
//! corners and centre see the same flat patch takes the centre's value and the others are
//! supersampled with `n²` rays. The rest of the frame is black sky with read noise from a
//! quantile table (a random byte a pixel). The arm is drawn only inside that rectangle, where
//! it can hide the target; elsewhere in the base camera's view it is left out. Criterion
//! benchmark: `cargo bench -p smsnav-render` (the EE camera's late-run view).

use image::{ImageBuffer, Luma};
use nalgebra::{Matrix3, Vector2, Vector3};
use rand::RngCore;
use smsnav_config::random::{Stream, stream};
use smsnav_config::{ImageFault, Images};
use smsnav_sensors::noise::{CameraFault, Windowed, camera_faults};
use smsnav_sensors::{Capsule, Intrinsics, Scene};
use smsnav_vision::fiducials::{CELLS, Layout};

mod coverage;
use coverage::BlockView;

/// What the renderer says about a frame (the image's header in shared memory).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameHeader {
    /// Frame time, ns.
    pub t_ns: u64,
    /// Frame index of this camera (`t_ns / period`).
    pub frame_index: u64,
    /// Camera (0 base, 1 EE).
    pub camera: u32,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Exposure, s.
    pub exposure_s: f64,
    /// Gain, electrons per DN.
    pub electrons_per_dn: f64,
}

/// Bookkeeping of one rendering (diagnostics, not part of the image).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RenderStats {
    /// The ray-traced rectangle `[x0, y0, x1, y1)`, px (empty when the target is out of view).
    pub roi: [u32; 4],
    /// Pixels on an edge: mixed by their exact coverage (two cells of one colour count), or
    /// supersampled.
    pub edge_pixels: u32,
}

/// A face of the box in the camera frame.
#[derive(Debug, Clone)]
struct Face {
    n: Vector3<f64>,
    nc: f64,
    ea: Vector3<f64>,
    eb: Vector3<f64>,
    /// `ea·c`, `eb·c` of the face centre `c`.
    eac: f64,
    ebc: f64,
    half: [f64; 2],
    /// Irradiance as a fraction of face-on sunlight.
    light: f64,
    /// The tags at the face's corners.
    tags: Vec<FaceTag>,
    id: u32,
}

/// A tag as its face sees it, in face coordinates `(a, b)`.
#[derive(Debug, Clone, Copy)]
struct FaceTag {
    /// Index into the layout.
    index: usize,
    /// The tag's x and y axes.
    x: [f64; 2],
    y: [f64; 2],
    /// The box vertex it sits against.
    vertex: [f64; 2],
}

/// A link capsule in the camera frame.
#[derive(Debug, Clone, Copy)]
struct Link {
    a: Vector3<f64>,
    b: Vector3<f64>,
    r: f64,
    /// A rectangle of normalized image coordinates outside which no ray meets it
    /// (`[x0, y0, x1, y1]`; everything when an end is near or behind the lens).
    bounds: [f64; 4],
}

impl Link {
    fn new(a: Vector3<f64>, b: Vector3<f64>, r: f64) -> Link {
        let mut bounds = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in [a, b] {
            if p.z <= 2.0 * r {
                bounds = [
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::INFINITY,
                ];
                break;
            }
            // a sphere of radius r at p subtends at most asin(r/|p|) off its centre's ray;
            // in normalized coordinates that is within r / (z − r) · (1 + |x| + |y|)
            let (x, y) = (p.x / p.z, p.y / p.z);
            let k = r / (p.z - r) * (1.0 + x.abs() + y.abs()) * 1.5;
            bounds = [
                bounds[0].min(x - k),
                bounds[1].min(y - k),
                bounds[2].max(x + k),
                bounds[3].max(y + k),
            ];
        }
        Link { a, b, r, bounds }
    }

    /// Whether the ray through normalized coordinates `(x, y)` can meet it.
    fn may_hit(&self, x: f64, y: f64) -> bool {
        x >= self.bounds[0] && y >= self.bounds[1] && x <= self.bounds[2] && y <= self.bounds[3]
    }

    /// Whether a ray through the rectangle `lo`–`hi` of normalized coordinates can meet it:
    /// inside its bounds, and not wholly outside one side of the rays' pyramid (a plane through
    /// the lens and two neighbouring corner rays).
    fn may_cross(&self, lo: (f64, f64), hi: (f64, f64)) -> bool {
        if hi.0 < self.bounds[0]
            || hi.1 < self.bounds[1]
            || lo.0 > self.bounds[2]
            || lo.1 > self.bounds[3]
        {
            return false;
        }
        if self.a.z < -self.r && self.b.z < -self.r {
            return false; // behind the lens
        }
        let corners = [
            Vector3::new(lo.0, lo.1, 1.0),
            Vector3::new(hi.0, lo.1, 1.0),
            Vector3::new(hi.0, hi.1, 1.0),
            Vector3::new(lo.0, hi.1, 1.0),
        ];
        let centre = Vector3::new((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0, 1.0);
        (0..4).all(|k| {
            let m = corners[k].cross(&corners[(k + 1) % 4]).normalize();
            let m = if m.dot(&centre) > 0.0 { -m } else { m }; // outward
            m.dot(&self.a) <= self.r || m.dot(&self.b) <= self.r
        })
    }
}

/// The scene of one frame in the camera frame.
struct Frame<'a> {
    faces: Vec<Face>,
    links: Vec<Link>,
    sun: Vector3<f64>,
    lit: bool,
    layout: &'a Layout,
    img: &'a Images,
}

// A surface id: the face in bits 12.., the tag slot in 9..12, the tag cell in 2..9 and the
// albedo class in 0..2 (0 plain face, 1 white cell, 2 black cell); links apart.
const SKY: u32 = 0;
const LINK: u32 = 1 << 30;
const CELL_SHIFT: u32 = 2;
const SLOT_SHIFT: u32 = 9;
const FACE_SHIFT: u32 = 12;
/// The id with the cell index cleared: patches of one albedo on one tag compare equal.
fn class(id: u32) -> u32 {
    if id >= LINK {
        id
    } else {
        id & !(0x7f << CELL_SHIFT)
    }
}

impl Frame<'_> {
    /// Surface id and signal (DN before noise) seen along normalized image coordinates `(x, y)`.
    fn sample(&self, x: f64, y: f64) -> (u32, f32) {
        let d = Vector3::new(x, y, 1.0);
        let mut best = f64::INFINITY;
        let mut out = (SKY, 0.0f32);
        for f in &self.faces {
            let nd = f.n.dot(&d);
            if nd >= 0.0 {
                continue;
            }
            // the ray meets the face's plane at λd; its face coordinates ea·(λd − c), eb·(λd − c)
            let lambda = f.nc / nd;
            let a = lambda * f.ea.dot(&d) - f.eac;
            let b = lambda * f.eb.dot(&d) - f.ebc;
            if a.abs() > f.half[0] || b.abs() > f.half[1] {
                continue;
            }
            best = lambda;
            let (id, albedo) = self.face_albedo(f, a, b);
            out = (id, (albedo * f.light * self.img.sun_signal_dn) as f32);
            break; // a convex box: one front face per ray
        }
        if self.links.iter().any(|l| l.may_hit(x, y)) {
            let dn = d / d.norm();
            for (k, l) in self.links.iter().enumerate() {
                if !l.may_hit(x, y) {
                    continue;
                }
                if let Some(t) = capsule_hit(&dn, l)
                    && t * dn.z < best * d.z
                {
                    best = t * dn.z / d.z;
                    let p = dn * t;
                    let ba = l.b - l.a;
                    let h = ((p - l.a).dot(&ba) / ba.norm_squared()).clamp(0.0, 1.0);
                    let normal = (p - (l.a + ba * h)) / l.r;
                    let light = if self.lit {
                        self.img.ambient_fraction + normal.dot(&self.sun).max(0.0)
                    } else {
                        0.0
                    };
                    out = (
                        LINK + k as u32,
                        (self.img.arm_albedo * light * self.img.sun_signal_dn) as f32,
                    );
                }
            }
        }
        out
    }

    /// The albedo of a tag cell.
    fn cell_albedo(&self, white: bool) -> f64 {
        if white {
            self.img.tag_white_albedo
        } else {
            self.img.tag_black_albedo
        }
    }

    fn face_albedo(&self, f: &Face, a: f64, b: f64) -> (u32, f64) {
        let s = self.layout.tag_size_m;
        let cells_per_m = CELLS as f64 / s;
        // only the tag of the corner on this quadrant's side can hold the point
        for (i, t) in f
            .tags
            .iter()
            .enumerate()
            .filter(|(_, t)| t.vertex[0] * a >= 0.0 && t.vertex[1] * b >= 0.0)
        {
            let (da, db) = (a - t.vertex[0], b - t.vertex[1]);
            let tx = t.x[0] * da + t.x[1] * db;
            let ty = t.y[0] * da + t.y[1] * db;
            if (0.0..s).contains(&tx) && (0.0..s).contains(&ty) {
                let col = ((tx * cells_per_m) as usize).min(CELLS - 1);
                let row = ((ty * cells_per_m) as usize).min(CELLS - 1);
                let white = self.layout.tags[t.index].white[row][col];
                let id = f.id
                    | (i as u32) << SLOT_SHIFT
                    | ((row * CELLS + col) as u32) << CELL_SHIFT
                    | if white { 1 } else { 2 };
                return (id, self.cell_albedo(white));
            }
        }
        (f.id, self.img.face_albedo)
    }
}

/// Ray `t·d` (|d| = 1) against a capsule: the nearest positive `t`.
fn capsule_hit(d: &Vector3<f64>, l: &Link) -> Option<f64> {
    let ba = l.b - l.a;
    let oa = -l.a;
    let baba = ba.dot(&ba);
    let bard = ba.dot(d);
    let baoa = ba.dot(&oa);
    let rdoa = d.dot(&oa);
    let oaoa = oa.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - l.r * l.r * baba;
    let h = b * b - a * c;
    if h < 0.0 || a <= 0.0 {
        return None;
    }
    let t = (-b - h.sqrt()) / a;
    let y = baoa + t * bard;
    if y > 0.0 && y < baba {
        return (t > 0.0).then_some(t);
    }
    let oc = if y <= 0.0 { oa } else { -l.b };
    let b = d.dot(&oc);
    let c = oc.dot(&oc) - l.r * l.r;
    let h = b * b - c;
    if h <= 0.0 {
        return None;
    }
    let t = -b - h.sqrt();
    (t > 0.0).then_some(t)
}

/// Renders both cameras of a scenario.
pub struct Renderer {
    layout: Layout,
    img: Images,
    intrinsics: [Intrinsics; 2],
    seed: u64,
    sky: [u8; 256],
    /// Per camera: the scenario's camera faults (the image ones act here).
    faults: [Vec<Windowed>; 2],
    /// Pixels clear of the arm take their exact coverage (pinhole cameras); off, every edge
    /// pixel is supersampled (tests compare the two).
    exact_coverage: bool,
    /// Through a pinhole, blocks proven flat from their corners are filled; off, every 4 × 4
    /// block takes its exact coverage (tests compare the two).
    block_cull: bool,
    /// The f32 planes of the last frame, reused by the next.
    pool: std::sync::Mutex<Vec<Vec<f32>>>,
}

/// Why a frame cannot be rendered.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RenderError {
    /// The output buffer is not width × height bytes.
    #[error("image buffer of {got} bytes for a {width} × {height} camera")]
    BufferSize {
        /// Bytes given.
        got: usize,
        /// Camera width, px.
        width: u32,
        /// Camera height, px.
        height: u32,
    },
}

impl Renderer {
    /// The renderer of `scenario`'s cameras and target.
    pub fn new(scenario: &smsnav_config::Scenario) -> Renderer {
        let f = &scenario.file;
        let img = f.sensors.images.clone();
        let faults = [0, 1].map(|c| camera_faults(&f.faults, c));
        normal_table(); // built now, not in the first frame
        Renderer {
            layout: Layout::new(&f.target, &img),
            intrinsics: [&f.sensors.cameras.base, &f.sensors.cameras.ee]
                .map(Intrinsics::from_config),
            seed: f.run.seed,
            sky: sky_table(&img),
            img,
            faults,
            exact_coverage: true,
            block_cull: true,
            pool: std::sync::Mutex::new(Vec::new()),
        }
    }

    /// The image faults of camera `c` acting at `t_ns`.
    pub fn faults_at(&self, c: usize, t_ns: u64) -> impl Iterator<Item = ImageFault> + '_ {
        self.faults[c]
            .iter()
            .filter(move |w| w.active(t_ns))
            .filter_map(|w| match w.fault {
                CameraFault::Image(k) => Some(k),
                _ => None,
            })
    }

    /// The image chain's settings (`[sensors.images]`).
    pub fn image_config(&self) -> &Images {
        &self.img
    }

    /// The fiducial layout drawn.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Camera `c`'s intrinsics.
    pub fn intrinsics(&self, c: usize) -> &Intrinsics {
        &self.intrinsics[c]
    }

    /// Renders camera `camera`'s frame `frame_index` at `t_ns` of `scene` into `out` (row-major,
    /// width × height bytes, 8-bit). `omega_cam_rad_s`: the camera's angular rate in its own
    /// axes, which smears the image over the exposure when `motion_blur` is on.
    pub fn render(
        &self,
        camera: usize,
        frame_index: u64,
        t_ns: u64,
        scene: &Scene,
        omega_cam_rad_s: &Vector3<f64>,
        out: &mut [u8],
    ) -> Result<(FrameHeader, RenderStats), RenderError> {
        let intr = &self.intrinsics[camera];
        let [w, h] = intr.size_px;
        if out.len() != w as usize * h as usize {
            return Err(RenderError::BufferSize {
                got: out.len(),
                width: w,
                height: h,
            });
        }
        let header = FrameHeader {
            t_ns,
            frame_index,
            camera: camera as u32,
            width: w,
            height: h,
            exposure_s: self.img.exposure_s,
            electrons_per_dn: self.img.electrons_per_dn,
        };
        let mut rng = stream(
            self.seed,
            Stream::Image,
            (camera as u64) << 48 | frame_index,
        );
        // black sky: a random byte a pixel through the read noise's quantile table
        rng.fill_bytes(out);
        for px in out.iter_mut() {
            *px = self.sky[*px as usize];
        }
        let faults: Vec<ImageFault> = self.faults_at(camera, t_ns).collect();
        if faults.contains(&ImageFault::BlackFrame) {
            return Ok((header, RenderStats::default()));
        }
        let psf = faults
            .iter()
            .find_map(|f| match f {
                ImageFault::Blur { blur_px } => Some(*blur_px),
                _ => None,
            })
            .unwrap_or(self.img.psf_sigma_px);
        let frame = self.frame(scene);
        let smear = if self.img.motion_blur {
            self.smear_px(intr, scene, omega_cam_rad_s)
        } else {
            Vector2::zeros()
        };
        let Some(roi) = self.roi(intr, scene, &frame, psf + smear.norm()) else {
            return Ok((header, RenderStats::default()));
        };
        // the frame's f32 planes come from buffers kept between frames: a fresh 1.7 MB
        // allocation costs its page faults every frame (≈ 1 ms each on this machine)
        let mut pool = self.pool.lock().unwrap_or_else(|e| e.into_inner());
        let (mut signal, edge_pixels) =
            self.trace(intr, &frame, roi, pool.pop().unwrap_or_default());
        for f in &faults {
            light_fault(&mut signal, *f);
        }
        if smear.norm() >= MIN_SMEAR_PX {
            let smeared = motion_blur(&signal, smear);
            pool.push(std::mem::replace(&mut signal, smeared).into_raw());
        }
        if psf > 0.0 {
            let (across, out) = (
                pool.pop().unwrap_or_default(),
                pool.pop().unwrap_or_default(),
            );
            let blurred = gaussian_blur_into(&signal, psf as f32, across, out);
            pool.push(blurred.1);
            pool.push(std::mem::replace(&mut signal, blurred.0).into_raw());
        }
        // photon and read noise: the mean and σ in DN of a pixel's signal, once per run of
        // equal signals (a flat patch's pixels are equal after the blur too)
        let g = self.img.electrons_per_dn;
        let read2 = self.img.read_noise_e * self.img.read_noise_e;
        let (mut last, mut mean, mut sd) = (f32::NAN, 0.0, 0.0);
        let normal = normal_table();
        let (mut bits, mut left) = (0u64, 0);
        for (y, row) in signal.chunks_exact(signal.width() as usize).enumerate() {
            let start = (roi[1] as usize + y) * w as usize + roi[0] as usize;
            for (px, s) in out[start..].iter_mut().zip(row) {
                if s.to_bits() != last.to_bits() {
                    last = *s;
                    let e = (*s as f64 * g).max(0.0);
                    (mean, sd) = (self.img.black_level_dn + e / g, (e + read2).sqrt() / g);
                }
                if left == 0 {
                    (bits, left) = (rng.next_u64(), 4);
                }
                let n = normal[(bits & 0xffff) as usize] as f64;
                (bits, left) = (bits >> 16, left - 1);
                let v = mean + sd * n;
                *px = (v.clamp(0.0, 255.0) + 0.5) as u8; // rounded (v ≥ 0)
            }
        }
        pool.push(signal.into_raw());
        pool.truncate(3); // the trace's, the blur's two (a motion blur's plane is a fresh one)
        Ok((header, RenderStats { roi, edge_pixels }))
    }

    /// How far the target's centre moves in the image over the exposure while the camera turns
    /// at `omega` (camera axes; a static point moves as ṗ = −ω × p in them), px.
    fn smear_px(&self, intr: &Intrinsics, scene: &Scene, omega: &Vector3<f64>) -> Vector2<f64> {
        let p = scene
            .camera
            .inverse_transform_point(&nalgebra::Point3::origin())
            .coords;
        if p.z <= 1e-3 {
            return Vector2::zeros();
        }
        intr.jacobian(&p) * (-omega.cross(&p)) * self.img.exposure_s
    }

    /// The scene in the camera frame: front faces with their light and tags, the links.
    fn frame<'a>(&'a self, scene: &Scene) -> Frame<'a> {
        let r_cl = scene.camera.rotation.inverse();
        let r_ct = r_cl * scene.target;
        let centre = r_cl * -scene.camera.translation.vector;
        let sun = r_cl * scene.sun_dir;
        let half = self.layout.half_size_m;
        let mut faces = Vec::new();
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                let mut nb = Vector3::zeros();
                nb[axis] = sign;
                let n = r_ct * nb;
                let c = centre + n * half[axis];
                let nc = n.dot(&c);
                if nc >= 0.0 {
                    continue; // turned away
                }
                let (ka, kb) = ((axis + 1) % 3, (axis + 2) % 3);
                let (ea, eb) = (r_ct * unit(ka), r_ct * unit(kb));
                let light = if scene.in_shadow {
                    0.0
                } else {
                    self.img.ambient_fraction + n.dot(&sun).max(0.0)
                };
                let tags = self
                    .layout
                    .tags
                    .iter()
                    .enumerate()
                    .filter(|(_, t)| t.axis == axis && t.normal_body[axis] == sign)
                    .map(|(index, t)| FaceTag {
                        index,
                        x: [t.x_body[ka], t.x_body[kb]],
                        y: [t.y_body[ka], t.y_body[kb]],
                        vertex: [t.vertex_body[ka], t.vertex_body[kb]],
                    })
                    .collect();
                let id = (1 + 2 * axis as u32 + (sign < 0.0) as u32) << FACE_SHIFT;
                faces.push(Face {
                    n,
                    nc,
                    eac: ea.dot(&c),
                    ebc: eb.dot(&c),
                    ea,
                    eb,
                    half: [half[ka], half[kb]],
                    light,
                    tags,
                    id,
                });
            }
        }
        let links = scene
            .occluders
            .iter()
            .map(|c: &Capsule| {
                Link::new(
                    r_cl * (c.a - scene.camera.translation.vector),
                    r_cl * (c.b - scene.camera.translation.vector),
                    c.radius,
                )
            })
            .collect();
        Frame {
            faces,
            links,
            sun,
            lit: !scene.in_shadow,
            layout: &self.layout,
            img: &self.img,
        }
    }

    /// The rectangle holding the target's image, widened for the PSF; `None` out of view.
    fn roi(
        &self,
        intr: &Intrinsics,
        scene: &Scene,
        frame: &Frame,
        psf_px: f64,
    ) -> Option<[u32; 4]> {
        if frame.faces.is_empty() {
            return None;
        }
        let [w, h] = intr.size_px;
        let half = self.layout.half_size_m;
        let (mut lo, mut hi) = (
            Vector2::repeat(f64::INFINITY),
            Vector2::repeat(f64::NEG_INFINITY),
        );
        for k in 0..8 {
            let v = Vector3::new(
                if k & 1 == 0 { half.x } else { -half.x },
                if k & 2 == 0 { half.y } else { -half.y },
                if k & 4 == 0 { half.z } else { -half.z },
            );
            let p = scene
                .camera
                .inverse_transform_point(&nalgebra::Point3::from(scene.target * v))
                .coords;
            match intr.project(&p) {
                Some(uv) if p.z > 1e-3 => {
                    lo = lo.inf(&uv);
                    hi = hi.sup(&uv);
                }
                // a vertex behind the lens: the whole frame
                _ => {
                    lo = Vector2::zeros();
                    hi = Vector2::new(w as f64, h as f64);
                }
            }
        }
        let pad = 4.0 * psf_px + 2.0;
        let x0 = (lo.x - pad).floor().clamp(0.0, w as f64) as u32;
        let y0 = (lo.y - pad).floor().clamp(0.0, h as f64) as u32;
        let x1 = (hi.x + pad).ceil().clamp(0.0, w as f64) as u32;
        let y1 = (hi.y + pad).ceil().clamp(0.0, h as f64) as u32;
        (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
    }

    /// Signal (DN) of every pixel of `roi`, and how many pixels were on an edge.
    ///
    /// Coarse to fine. Through a pinhole, a block of the ROI (from 32 × 32 pixels down) whose
    /// four corners prove it one flat patch or sky, clear of the arm, is filled
    /// ([`Frame::block_view`]); any other is split in four, and a 4 × 4 block that is still
    /// mixed takes each pixel's exact coverage (`coverage`) where the arm cannot cross it.
    /// Behind a distorting lens, or where the arm may pass, a 4 × 4 block whose 3 × 3 lattice
    /// of corner samples (every second pixel corner) sees one flat patch is filled with it (a
    /// patch narrower than two pixels can hide inside it: at that size no tag cell is
    /// readable); in the others each pixel whose four corners and centre see one albedo takes
    /// it, and the rest are supersampled.
    fn trace(
        &self,
        intr: &Intrinsics,
        frame: &Frame,
        roi: [u32; 4],
        mut buffer: Vec<f32>,
    ) -> (ImageBuffer<Luma<f32>, Vec<f32>>, u32) {
        const B: usize = 4;
        const TOP: usize = 8 * B;
        let [x0, y0, x1, y1] = roi;
        let (nx, ny) = ((x1 - x0) as usize, (y1 - y0) as usize);
        let pinhole = intr.is_pinhole();
        let (ifx, ify) = (1.0 / intr.fx, 1.0 / intr.fy);
        let at = |u: f64, v: f64| {
            if pinhole {
                frame.sample((u - intr.cx) * ifx, (v - intr.cy) * ify)
            } else {
                let xy = intr.unproject(&Vector2::new(u, v));
                frame.sample(xy.x, xy.y)
            }
        };
        // pixel (i, j) covers [i, i + 1) × [j, j + 1) (the feature contract's pixel coordinates:
        // 0 is the left edge of the first column); lattice point (i, j) is the corner (x0 + i, y0 + j)
        let corner = |i: usize, j: usize| at(x0 as f64 + i as f64, y0 as f64 + j as f64);
        // the top-left pixel corner of pixel (pi, pj) of the ROI
        let origin = |pi: usize, pj: usize| ((x0 as usize + pi) as f64, (y0 as usize + pj) as f64);
        let rooks = rooks(self.img.supersampling.max(1) as usize);
        buffer.clear();
        buffer.resize(nx * ny, 0.0);
        let mut img = ImageBuffer::from_raw(nx as u32, ny as u32, buffer).expect("nx × ny values");
        // through a pinhole, the printed edges are straight: the faces' exact coverage maps
        let maps: Option<Vec<coverage::FaceMap>> = (pinhole && self.exact_coverage)
            .then(|| {
                frame
                    .faces
                    .iter()
                    .map(|f| coverage::FaceMap::new(f, intr))
                    .collect()
            })
            .flatten();
        // the normalized image rectangle of pixels [pi, pi + w) × [pj, pj + h) of the ROI,
        // and whether the arm may cross it
        let clear_of_arm = |pi: usize, pj: usize, w: usize, h: usize| {
            let (u0, v0) = origin(pi, pj);
            let lo = ((u0 - intr.cx) / intr.fx, (v0 - intr.cy) / intr.fy);
            let hi = (
                (u0 + w as f64 - intr.cx) * ifx,
                (v0 + h as f64 - intr.cy) * ify,
            );
            !frame.links.iter().any(|l| l.may_cross(lo, hi))
        };
        let fill = |img: &mut ImageBuffer<Luma<f32>, Vec<f32>>, pi, pj, wx, wy, value| {
            for j in 0..wy {
                let start = (pj + j) * nx + pi;
                (**img)[start..start + wx].fill(value);
            }
        };
        // a 4 × 4 block: each pixel's exact coverage where that holds (a pinhole, the arm clear
        // of the block, no horizon in it); else the block is filled if its 3 × 3 lattice of
        // corner samples (every second pixel corner) sees one flat patch (a patch narrower than
        // two pixels can hide inside it: at that size no tag cell is readable), and otherwise a
        // pixel whose four corners and centre see one albedo takes it, the others supersampled
        let block = |img: &mut ImageBuffer<Luma<f32>, Vec<f32>>, pi: usize, pj: usize| {
            let (wx, wy) = (B.min(nx - pi), B.min(ny - pj));
            if let Some(maps) = &maps
                && clear_of_arm(pi, pj, B, B)
                && let Some(n) = frame.exact_block(maps, origin(pi, pj), (wx, wy), |i, j, x| {
                    img.put_pixel((pi + i) as u32, (pj + j) as u32, Luma([x]))
                })
            {
                return n;
            }
            let mut fine = [(0u32, 0f32); (B + 1) * (B + 1)];
            for j in (0..=B).step_by(2) {
                for i in (0..=B).step_by(2) {
                    fine[j * (B + 1) + i] = corner(pi + i, pj + j);
                }
            }
            let first = fine[0];
            let uniform = first.0 < LINK
                && (0..=B).step_by(2).all(|j| {
                    (0..=B)
                        .step_by(2)
                        .all(|i| class(fine[j * (B + 1) + i].0) == class(first.0))
                });
            if uniform {
                fill(img, pi, pj, wx, wy, first.1);
                return 0;
            }
            for j in 0..=B {
                for i in 0..=B {
                    if i % 2 == 1 || j % 2 == 1 {
                        fine[j * (B + 1) + i] = corner(pi + i, pj + j);
                    }
                }
            }
            let mut edges = 0;
            for j in 0..wy {
                for i in 0..wx {
                    let (u, v) = (
                        (x0 as usize + pi + i) as f64 + 0.5,
                        (y0 as usize + pj + j) as f64 + 0.5,
                    );
                    let centre = at(u, v);
                    // one albedo at the four corners and the centre: a flat pixel
                    let f = |a: usize, b: usize| class(fine[(j + b) * (B + 1) + i + a].0);
                    let same = [f(0, 0), f(1, 0), f(0, 1), f(1, 1)]
                        .iter()
                        .all(|id| *id == class(centre.0));
                    let value = if same {
                        centre.1
                    } else {
                        edges += 1;
                        let sum: f32 = rooks.iter().map(|(du, dv)| at(u + du, v + dv).1).sum();
                        sum / rooks.len() as f32
                    };
                    img.put_pixel((pi + i) as u32, (pj + j) as u32, Luma([value]));
                }
            }
            edges
        };
        let mut edges = 0;
        if let Some(maps) = maps.as_ref().filter(|_| self.block_cull) {
            // coarse to fine by what a block's corners prove it shows: a block of one flat
            // patch (or sky) is filled, any other is split in four down to 4 × 4 pixels
            let mut stack: Vec<(usize, usize, usize)> = (0..ny.div_ceil(TOP))
                .flat_map(|j| (0..nx.div_ceil(TOP)).map(move |i| (TOP * i, TOP * j, TOP)))
                .collect();
            while let Some((pi, pj, size)) = stack.pop() {
                let (wx, wy) = (size.min(nx - pi), size.min(ny - pj));
                let (u0, v0) = origin(pi, pj);
                let view = if clear_of_arm(pi, pj, wx, wy) {
                    frame.block_view(maps, (u0, v0), (u0 + wx as f64, v0 + wy as f64))
                } else {
                    BlockView::Mixed
                };
                match view {
                    BlockView::Sky => {} // the image starts black
                    BlockView::Flat(x) => fill(&mut img, pi, pj, wx, wy, x),
                    BlockView::Mixed if size > B => {
                        let half = size / 2;
                        for (di, dj) in [(0, 0), (half, 0), (0, half), (half, half)] {
                            if pi + di < nx && pj + dj < ny {
                                stack.push((pi + di, pj + dj, half));
                            }
                        }
                    }
                    BlockView::Mixed => edges += block(&mut img, pi, pj),
                }
            }
            return (img, edges);
        }
        // behind a distorting lens (or with the culling off): block by block
        for pj in (0..ny).step_by(B) {
            for pi in (0..nx).step_by(B) {
                edges += block(&mut img, pi, pj);
            }
        }
        (img, edges)
    }
}

/// `n²` sample offsets in a pixel, one in each row and each column of an `n² × n²` grid (a
/// rank-1 lattice with a golden-ratio generator): an edge close to a pixel row or column is
/// resolved to 1/n² of a pixel, where an `n × n` grid would resolve it to 1/n and bias a line
/// fitted along it (the coverage errors of neighbouring pixels along such an edge agree).
fn rooks(n: usize) -> Vec<(f64, f64)> {
    let count = n * n;
    let gcd = |mut a: usize, mut b: usize| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let golden = count as f64 / 1.618_033_988_749_895;
    let generator = (1..count.max(2))
        .filter(|g| gcd(*g, count) == 1)
        .min_by(|a, b| {
            (*a as f64 - golden)
                .abs()
                .total_cmp(&(*b as f64 - golden).abs())
        })
        .unwrap_or(1);
    (0..count)
        .map(|k| {
            (
                (k as f64 + 0.5) / count as f64 - 0.5,
                ((k * generator) % count) as f64 / count as f64 + 0.5 / count as f64 - 0.5,
            )
        })
        .collect()
}

/// `imageproc::filter::gaussian_blur_f32` bit for bit (its kernel of radius ⌈2σ⌉, normalized
/// in f32; each pass a correlation padded by the edge pixels, summed in kernel order), on the
/// raw rows: its generic per-pixel accessors cost 3 ms on a 1000 × 300 region, this 0.4 ms
/// (test `the_blur_is_imageproc_s_bit_for_bit`).
#[cfg(test)]
fn gaussian_blur(
    image: &ImageBuffer<Luma<f32>, Vec<f32>>,
    sigma: f32,
) -> ImageBuffer<Luma<f32>, Vec<f32>> {
    gaussian_blur_into(image, sigma, Vec::new(), Vec::new()).0
}

/// [`gaussian_blur`] in the buffers `across` and `out` (any length): the blurred image, and
/// `across` for reuse.
fn gaussian_blur_into(
    image: &ImageBuffer<Luma<f32>, Vec<f32>>,
    sigma: f32,
    mut across: Vec<f32>,
    mut out: Vec<f32>,
) -> (ImageBuffer<Luma<f32>, Vec<f32>>, Vec<f32>) {
    let radius = (2.0 * sigma).ceil() as usize;
    let pdf = |x: f32| {
        (sigma * (2.0 * std::f32::consts::PI).sqrt()).recip()
            * (-x.powi(2) / (2.0 * sigma.powi(2))).exp()
    };
    let mut kernel = vec![0.0f32; 2 * radius + 1];
    for i in 0..=radius {
        kernel[radius + i] = pdf(i as f32);
        kernel[radius - i] = pdf(i as f32);
    }
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let (w, h) = (image.width() as usize, image.height() as usize);
    let src = image.as_raw();
    // across: each row padded by its edge values, the taps added in kernel order (the
    // accumulation order of imageproc's per-pixel loop, so the same sums), vectorized along x
    across.clear();
    across.resize(w * h, 0.0);
    let mut padded = vec![0.0f32; w + 2 * radius];
    for (row, dst) in src.chunks_exact(w).zip(across.chunks_exact_mut(w)) {
        for (k, p) in padded.iter_mut().enumerate() {
            *p = row[k.saturating_sub(radius).min(w - 1)];
        }
        for (i, k) in kernel.iter().enumerate() {
            for (d, p) in dst.iter_mut().zip(&padded[i..i + w]) {
                *d += p * k;
            }
        }
    }
    // down: the same along the columns, whole rows at a time
    out.clear();
    out.resize(w * h, 0.0);
    for (y, dst) in out.chunks_exact_mut(w).enumerate() {
        for (i, k) in kernel.iter().enumerate() {
            let sy = (y + i).saturating_sub(radius).min(h - 1);
            for (d, p) in dst.iter_mut().zip(&across[sy * w..(sy + 1) * w]) {
                *d += p * k;
            }
        }
    }
    (
        ImageBuffer::from_raw(w as u32, h as u32, out).expect("w × h values"),
        across,
    )
}

/// Smears shorter than this are not applied, px.
const MIN_SMEAR_PX: f64 = 0.05;

/// The mean of `signal` over a straight smear of `smear` px centred on each pixel (one sample
/// a pixel of its length or more, bilinear; outside the rectangle: its border value).
fn motion_blur(
    signal: &ImageBuffer<Luma<f32>, Vec<f32>>,
    smear: Vector2<f64>,
) -> ImageBuffer<Luma<f32>, Vec<f32>> {
    let (w, h) = (signal.width() as i64, signal.height() as i64);
    let n = (smear.norm().ceil() as usize + 1).max(2);
    let at = |x: i64, y: i64| {
        signal
            .get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32)
            .0[0]
    };
    let offsets: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let f = k as f64 / (n - 1) as f64 - 0.5;
            (f * smear.x, f * smear.y)
        })
        .collect();
    ImageBuffer::from_fn(signal.width(), signal.height(), |x, y| {
        let mut sum = 0.0f32;
        for (dx, dy) in &offsets {
            let (sx, sy) = (x as f64 + dx, y as f64 + dy);
            let (x0, y0) = (sx.floor(), sy.floor());
            let (fx, fy) = ((sx - x0) as f32, (sy - y0) as f32);
            let (x0, y0) = (x0 as i64, y0 as i64);
            sum += at(x0, y0) * (1.0 - fx) * (1.0 - fy)
                + at(x0 + 1, y0) * fx * (1.0 - fy)
                + at(x0, y0 + 1) * (1.0 - fx) * fy
                + at(x0 + 1, y0 + 1) * fx * fy;
        }
        Luma([sum / n as f32])
    })
}

/// Adds what a lighting fault puts in front of the target's rectangle (before the PSF): the Sun
/// (a disk saturating 12 px out, its glare falling as 1/r² over the rectangle) a quarter of the
/// way in from its top-left corner, or a glint (a Gaussian blob peaking far above saturation) at
/// its right edge, half-way down.
fn light_fault(signal: &mut ImageBuffer<Luma<f32>, Vec<f32>>, fault: ImageFault) {
    let (w, h) = (signal.width() as f32, signal.height() as f32);
    match fault {
        ImageFault::SunInView => {
            let (cx, cy, core) = (0.25 * w, 0.25 * h, 12.0f32);
            for (x, y, p) in signal.enumerate_pixels_mut() {
                let r2 = (x as f32 - cx).powi(2) + (y as f32 - cy).powi(2);
                p.0[0] += 4000.0 * (core * core / r2.max(core * core));
            }
        }
        ImageFault::BrightBlob { radius_px } => {
            let (cx, cy, r) = (0.85 * w, 0.5 * h, radius_px as f32);
            for (x, y, p) in signal.enumerate_pixels_mut() {
                let r2 = (x as f32 - cx).powi(2) + (y as f32 - cy).powi(2);
                p.0[0] += 2000.0 * (-r2 / (2.0 * r * r)).exp();
            }
        }
        ImageFault::BlackFrame | ImageFault::Blur { .. } | ImageFault::CorruptHeader => {}
    }
}

fn unit(k: usize) -> Vector3<f64> {
    let mut v = Vector3::zeros();
    v[k] = 1.0;
    v
}

/// Output DN of a dark pixel for each random byte: the quantiles of black level + read noise,
/// rounded and clipped as a lit pixel's value is (the levels' probabilities to 1/256).
/// A standard normal draw from 16 random bits: `Φ⁻¹((k + ½) / 2¹⁶)` for `k = 0 … 2¹⁶ − 1`
/// (equiprobable quantiles; the tails beyond ±4.33σ, 1 draw in 65536 each side, are cut to
/// them), four draws a 64-bit word where the ziggurat took one word and 7 ns a pixel.
fn normal_table() -> &'static [f32] {
    static TABLE: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let cdf = |x: f64| 0.5 * (1.0 + libm::erf(x / std::f64::consts::SQRT_2));
        let pdf = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
        // the upper half by Newton's method from the previous quantile, the lower half its mirror
        let mut upper = Vec::with_capacity(1 << 15);
        let mut x = 0.0f64;
        for k in 1usize << 15..1 << 16 {
            let p = (k as f64 + 0.5) / 65536.0;
            for _ in 0..50 {
                let step = (cdf(x) - p) / pdf(x);
                x -= step;
                if step.abs() < 1e-12 {
                    break;
                }
            }
            upper.push(x as f32);
        }
        upper
            .iter()
            .rev()
            .map(|x| -x)
            .chain(upper.iter().copied())
            .collect()
    })
}

fn sky_table(img: &Images) -> [u8; 256] {
    let sigma = img.read_noise_e / img.electrons_per_dn;
    let cdf = |x: f64| {
        if sigma > 0.0 {
            0.5 * (1.0 + libm::erf((x - img.black_level_dn) / (sigma * std::f64::consts::SQRT_2)))
        } else if x >= img.black_level_dn {
            1.0
        } else {
            0.0
        }
    };
    let mut table = [0u8; 256];
    let mut level = 0u32;
    for (i, t) in table.iter_mut().enumerate() {
        let p = (i as f64 + 0.5) / 256.0;
        // the DN whose rounding interval [level − ½, level + ½) holds quantile p
        while level < 255 && cdf(level as f64 + 0.5) < p {
            level += 1;
        }
        *t = level as u8;
    }
    table
}

/// The pose helper the tests and the rig share: `lvlh_from_cam` looking from `eye` at `target`
/// with image "up" towards `up` (optical frame: z forward, x right, y down).
pub fn look_at(
    eye: &Vector3<f64>,
    target: &Vector3<f64>,
    up: &Vector3<f64>,
) -> nalgebra::Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(up).normalize();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::from(*eye),
        nalgebra::UnitQuaternion::from_rotation_matrix(&r),
    )
}

#[cfg(test)]
mod tests;
