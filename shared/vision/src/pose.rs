//! The target's pose from the decoded tags, and from it where the other tags are: the
//! extractor's second pass, which identifies a tag by the target's geometry where its code is
//! too small to read.
//!
//! A tag's border corners are points of the target body at known coordinates; the pose
//! (`camera_from_body`) is the least-squares fit of their images through the pinhole, started
//! from one tag's homography. One plane leaves a pose ambiguous (the two tilts that give
//! nearly the same image at range); a tag predicted by the wrong one is not where its border
//! is looked for, and the extractor's border gate (each corner within 2 px of its prediction)
//! refuses it.

use crate::fiducials::{Layout, Tag};
use nalgebra::{Isometry3, Matrix3, Rotation3, SMatrix, SVector, Translation3, Vector2, Vector3};

/// A pinhole camera: focal lengths and principal point, px (the feature contract's pixel
/// coordinates: 0 is the left edge of the first column).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Focal length along u, px.
    pub fx: f64,
    /// Focal length along v, px.
    pub fy: f64,
    /// Principal point u, px.
    pub cx: f64,
    /// Principal point v, px.
    pub cy: f64,
}

impl Pinhole {
    /// The image of camera-frame point `p`, px (`None` behind the camera).
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        (p.z > 0.0)
            .then(|| Vector2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }
}

/// The largest RMS corner residual of a pose that is used, px (the refined corners are good
/// to a few hundredths of a pixel; a pose this far off has locked onto something wrong).
pub const MAX_POSE_RMS_PX: f64 = 0.5;

/// The map from `tag`'s coordinates to the image under `camera_from_body`: a homography
/// (h33 = 1), or `None` if the tag's plane passes through the camera.
pub fn tag_homography(
    cam: &Pinhole,
    layout: &Layout,
    tag: &Tag,
    camera_from_body: &Isometry3<f64>,
) -> Option<Matrix3<f64>> {
    let s = layout.tag_unit_m();
    let r = camera_from_body.rotation;
    let origin = tag.body_point(layout.tag_size_m, 0.0, 0.0);
    let m = cam.k()
        * Matrix3::from_columns(&[
            r * (tag.x_body * s),
            r * (tag.y_body * s),
            camera_from_body * nalgebra::Point3::from(origin) - nalgebra::Point3::origin(),
        ]);
    (m[(2, 2)].abs() > 1e-12).then(|| m / m[(2, 2)])
}

/// Whether `tag`'s face is turned towards the camera under `camera_from_body`.
pub fn faces_camera(tag: &Tag, camera_from_body: &Isometry3<f64>) -> bool {
    let n = camera_from_body.rotation * tag.normal_body;
    let p = camera_from_body * nalgebra::Point3::from(tag.vertex_body);
    n.dot(&p.coords) < 0.0
}

/// The pose (`camera_from_body`) that best images `points` (body point, measured image px),
/// started from the homography `h0` of tag `tag0` (tag coordinates → image), with its RMS
/// residual, px; `None` if the fit fails.
pub fn fit_pose(
    cam: &Pinhole,
    layout: &Layout,
    tag0: &Tag,
    h0: &Matrix3<f64>,
    points: &[(Vector3<f64>, Vector2<f64>)],
) -> Option<(Isometry3<f64>, f64)> {
    let mut pose = initial_pose(cam, layout, tag0, h0)?;
    let residuals = |pose: &Isometry3<f64>| -> Option<Vec<f64>> {
        let mut r = Vec::with_capacity(2 * points.len());
        for (body, uv) in points {
            let p = cam.project(&(pose * nalgebra::Point3::from(*body)).coords)?;
            r.extend([p.x - uv.x, p.y - uv.y]);
        }
        Some(r)
    };
    let perturbed = |pose: &Isometry3<f64>, d: &SVector<f64, 6>| {
        let rot = Rotation3::new(Vector3::new(d[0], d[1], d[2]));
        Isometry3::from_parts(
            Translation3::from(pose.translation.vector + Vector3::new(d[3], d[4], d[5])),
            nalgebra::UnitQuaternion::from_rotation_matrix(&rot) * pose.rotation,
        )
    };
    let mut r = residuals(&pose)?;
    for _ in 0..10 {
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = SVector::<f64, 6>::zeros();
        const STEP: f64 = 1e-6;
        let mut jac = vec![SVector::<f64, 6>::zeros(); r.len()];
        for k in 0..6 {
            let mut d = SVector::<f64, 6>::zeros();
            d[k] = STEP;
            let rp = residuals(&perturbed(&pose, &d))?;
            for (row, (a, b)) in jac.iter_mut().zip(rp.iter().zip(&r)) {
                row[k] = (a - b) / STEP;
            }
        }
        for (row, ri) in jac.iter().zip(&r) {
            jtj += row * row.transpose();
            jtr += row * *ri;
        }
        let step = jtj.cholesky()?.solve(&(-jtr));
        pose = perturbed(&pose, &step);
        r = residuals(&pose)?;
        if step.norm() < 1e-10 {
            break;
        }
    }
    let rms = (r.iter().map(|x| x * x).sum::<f64>() / points.len() as f64).sqrt();
    rms.is_finite().then_some((pose, rms))
}

/// The pose one tag's homography gives: `K⁻¹ H ∝ [s R x, s R y, R o + t]` for the tag's axes
/// `x`, `y` and origin `o` in the body, orthonormalized.
fn initial_pose(
    cam: &Pinhole,
    layout: &Layout,
    tag: &Tag,
    h: &Matrix3<f64>,
) -> Option<Isometry3<f64>> {
    let s = layout.tag_unit_m();
    let m = cam.k().try_inverse()? * h;
    let (m1, m2, m3) = (m.column(0), m.column(1), m.column(2));
    let mut k = 2.0 * s / (m1.norm() + m2.norm());
    if (m3 * k).z < 0.0 {
        k = -k;
    }
    let (r1, r2) = (m1 * (k / s), m2 * (k / s));
    let image_axes = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let body_axes = Matrix3::from_columns(&[tag.x_body, tag.y_body, tag.x_body.cross(&tag.y_body)]);
    // the rotation nearest to image_axes · body_axesᵀ (polar decomposition)
    let svd = (image_axes * body_axes.transpose()).svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut rot = u * vt;
    if rot.determinant() < 0.0 {
        let mut u = u;
        u.column_mut(2).neg_mut();
        rot = u * vt;
    }
    let rot = Rotation3::from_matrix_unchecked(rot);
    let origin = tag.body_point(layout.tag_size_m, 0.0, 0.0);
    let t = m3 * k - rot * origin;
    Some(Isometry3::from_parts(
        Translation3::from(t),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
    ))
}
