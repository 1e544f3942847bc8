//! The image chain's extraction judged against the camera model's exact projections (filled
//! by the in-process camera step, which sees both).

use nalgebra::Vector2;

/// One extracted feature checked against the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuditedFeature {
    /// Frame time, ns.
    pub t_ns: u64,
    /// Camera.
    pub camera: usize,
    /// Marker id.
    pub marker_id: u32,
    /// Extracted minus exact image, px.
    pub error_px: Vector2<f64>,
    /// The extractor's covariance `[uu, uv, vv]`, px².
    pub cov_px2: [f64; 3],
    /// Range from the camera to the marker, m.
    pub range_m: f64,
    /// Incidence of the best-facing lit face of the marker, deg.
    pub incidence_deg: f64,
    /// The narrow side of one printed cell of that face's tag in the image, px (the smaller
    /// singular value of the projected cell's two edges from the vertex).
    pub cell_px: f64,
}

/// Cells narrower than this in the image cannot be read by any decoder of one frame: a code of
/// independent binary cells sampled at less than one pixel a cell (half a cycle of its finest
/// pattern) aliases — the sampling theorem's limit, below the detector's practical ≈ 2–3 px.
pub const READABLE_CELL_PX: f64 = 1.0;

/// The extraction against the camera model, over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageAudit {
    /// Per camera: markers the projected camera reports visible.
    pub visible: [u64; 2],
    /// Per camera: of those, extracted with their identity.
    pub detected: [u64; 2],
    /// Per camera: extracted markers the projected camera does not report, at their true image
    /// (true detections the model leaves out: a face lit only by the ambient light, the margin).
    pub extra: [u64; 2],
    /// Per camera: extracted identities more than 3 px from that marker's true image.
    pub wrong_identity: [u64; 2],
    /// Per camera: decoded codes the target does not carry.
    pub unknown_tags: [u64; 2],
    /// Per camera: markers dropped because their tags disagreed.
    pub inconsistent: [u64; 2],
    /// Per camera: decoded tags whose border could not be measured (too small or thin).
    pub unrefined_tags: [u64; 2],
    /// Per camera: decoded tags rejected for a saturated border (the Sun, a glint).
    pub saturated_tags: [u64; 2],
    /// Per camera: decoded tags rejected for a blurred border (defocus).
    pub blurred_tags: [u64; 2],
    /// Every extracted feature of a visible marker, with its error.
    pub features: Vec<AuditedFeature>,
    /// Every visible marker not extracted (its `error_px` and covariance zero).
    pub missed: Vec<AuditedFeature>,
    /// Per camera: wall time spent rendering, s (diagnostics: not part of any output).
    pub render_s: [f64; 2],
    /// Per camera: wall time spent extracting, s.
    pub extract_s: [f64; 2],
    /// Per camera: the longest render + extraction of one frame, s.
    pub max_frame_s: [f64; 2],
    /// Per camera: every frame's render + extraction, s, in frame order.
    pub frame_s: [Vec<f64>; 2],
    /// Per camera: frames rendered.
    pub frames: [u64; 2],
    /// Frames refused whole for an invalid (corrupted) header: no features published.
    pub refused_frames: u64,
}

impl ImageAudit {
    /// Per camera: bias and σ of the extraction error (u, v), px, over the features of markers
    /// at most `max_range_m` away.
    pub fn error_stats(&self, camera: usize, max_range_m: f64) -> Option<([f64; 2], [f64; 2])> {
        let e: Vec<_> = self
            .features
            .iter()
            .filter(|f| f.camera == camera && f.range_m <= max_range_m)
            .map(|f| f.error_px)
            .collect();
        if e.len() < 2 {
            return None;
        }
        let n = e.len() as f64;
        let mean = e.iter().sum::<Vector2<f64>>() / n;
        let var = e
            .iter()
            .map(|x| (x - mean).component_mul(&(x - mean)))
            .sum::<Vector2<f64>>()
            / (n - 1.0);
        Some(([mean.x, mean.y], [var.x.sqrt(), var.y.sqrt()]))
    }

    /// Per camera: the visible markers whose best lit face shows cells of at least `min_cell_px`,
    /// and how many of those were extracted.
    pub fn with_cells_of(&self, camera: usize, min_cell_px: f64) -> (usize, usize) {
        let wide = |f: &&AuditedFeature| f.camera == camera && f.cell_px >= min_cell_px;
        let found = self.features.iter().filter(wide).count();
        (found + self.missed.iter().filter(wide).count(), found)
    }

    /// Per camera: the mean 2-dof NEES of the extracted features under their own covariance.
    pub fn mean_nees(&self, camera: usize) -> Option<f64> {
        let v: Vec<f64> = self
            .features
            .iter()
            .filter(|f| f.camera == camera)
            .map(|f| {
                let [a, b, c] = f.cov_px2;
                let det = a * c - b * b;
                let (x, y) = (f.error_px.x, f.error_px.y);
                (c * x * x - 2.0 * b * x * y + a * y * y) / det
            })
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

impl ImageAudit {
    /// The audit as text: per camera, detection counts, error by range, NEES, and the cost.
    pub fn report(&self) -> String {
        let mut out = String::new();
        for c in 0..2 {
            let pct = 100.0 * self.detected[c] as f64 / self.visible[c].max(1) as f64;
            out += &format!(
                "camera {c}: {} of {} visible markers extracted ({pct:.1} %), {} more the model does not report, {} wrong identities, {} unknown codes, {} markers with disagreeing tags; tags rejected: {} unmeasurable, {} saturated, {} blurred\n",
                self.detected[c],
                self.visible[c],
                self.extra[c],
                self.wrong_identity[c],
                self.unknown_tags[c],
                self.inconsistent[c],
                self.unrefined_tags[c],
                self.saturated_tags[c],
                self.blurred_tags[c],
            );
            let (readable, found) = self.with_cells_of(c, READABLE_CELL_PX);
            out += &format!(
                "  {readable} of them ({:.1} %: the ceiling of any one-frame code reader) show cells ≥ {READABLE_CELL_PX} px on their best lit face; {found} of those extracted ({:.1} %)\n",
                100.0 * readable as f64 / self.visible[c].max(1) as f64,
                100.0 * found as f64 / readable.max(1) as f64,
            );
            if let Some((b, s)) = self.error_stats(c, f64::INFINITY) {
                out += &format!(
                    "  error: bias ({:+.3}, {:+.3}) px, σ ({:.3}, {:.3}) px, NEES {:.2} (2 expected)\n",
                    b[0],
                    b[1],
                    s[0],
                    s[1],
                    self.mean_nees(c).unwrap_or(f64::NAN)
                );
            }
        }
        if self.refused_frames > 0 {
            out += &format!(
                "{} frames refused whole for a corrupted header\n",
                self.refused_frames
            );
        }
        for c in 0..2 {
            if self.frames[c] > 0 {
                let mut sorted = self.frame_s[c].clone();
                sorted.sort_by(f64::total_cmp);
                let quantile = |q: f64| {
                    sorted
                        .get(((sorted.len() as f64 * q).ceil() as usize).saturating_sub(1))
                        .map_or(f64::NAN, |s| 1e3 * s)
                };
                out += &format!(
                    "camera {c} cost: render {:.1} ms, extraction {:.1} ms a frame; render + extraction median {:.1} ms, 95 % of frames within {:.1} ms, longest {:.1} ms ({} frames, one core)\n",
                    1e3 * self.render_s[c] / self.frames[c] as f64,
                    1e3 * self.extract_s[c] / self.frames[c] as f64,
                    quantile(0.5),
                    quantile(0.95),
                    1e3 * self.max_frame_s[c],
                    self.frames[c]
                );
            }
        }
        out
    }

    /// `images.csv`: every extracted feature of a visible marker with its error, then every
    /// missed one (empty error and covariance).
    pub fn write_csv(&self, path: &std::path::Path) -> std::io::Result<()> {
        use std::io::Write;
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(
            w,
            "t_s,camera,marker_id,err_u_px,err_v_px,cov_uu_px2,cov_uv_px2,cov_vv_px2,range_m,incidence_deg,cell_px"
        )?;
        for f in self.features.iter().chain(&self.missed) {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{}",
                f.t_ns as f64 * 1e-9,
                f.camera,
                f.marker_id,
                if f.cov_px2[0] > 0.0 {
                    f.error_px.x.to_string()
                } else {
                    String::new()
                },
                if f.cov_px2[0] > 0.0 {
                    f.error_px.y.to_string()
                } else {
                    String::new()
                },
                f.cov_px2[0],
                f.cov_px2[1],
                f.cov_px2[2],
                f.range_m,
                f.incidence_deg,
                f.cell_px
            )?;
        }
        w.flush()
    }
}
