//! Pinhole camera with OpenCV's radial-tangential distortion (`[k1, k2, p1, p2, k3]`, the
//! order of `cv2.projectPoints`), its analytic Jacobian, and marker visibility.
//!
//! Camera frame: optical convention, z along the boresight, x right, y down; pixel (0, 0) is
//! the top-left corner of the image (OpenCV).

use nalgebra::{Isometry3, Matrix2x3, Point3, Vector2, Vector3};

/// Intrinsics of one camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal lengths, px.
    pub fx: f64,
    /// Focal length along v, px.
    pub fy: f64,
    /// Principal point, px.
    pub cx: f64,
    /// Principal point v, px.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    /// Image width and height, px.
    pub size_px: [u32; 2],
}

impl Intrinsics {
    /// From the scenario's camera section.
    pub fn from_config(c: &smsnav_config::Camera) -> Intrinsics {
        Intrinsics {
            fx: c.fx_px,
            fy: c.fy_px,
            cx: c.cx_px,
            cy: c.cy_px,
            distortion: c.distortion,
            size_px: c.resolution_px,
        }
    }

    /// Pixel coordinates of a point given in the camera frame (m); `None` at or behind the
    /// image plane (z ≤ 0).
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        let (x, y) = (p.x / p.z, p.y / p.z);
        let (xd, yd) = self.distort(x, y);
        Some(Vector2::new(self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// `∂(u, v)/∂p` at a point in the camera frame (px/m), the measurement Jacobian.
    pub fn jacobian(&self, p: &Vector3<f64>) -> Matrix2x3<f64> {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (p.x / p.z, p.y / p.z);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let d_radial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2); // ∂radial/∂(r²)
        // ∂(xd, yd)/∂(x, y)
        let dxd_dx = radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x;
        let dxd_dy = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dx = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dy = radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x;
        // ∂(x, y)/∂p
        let iz = 1.0 / p.z;
        let dn = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
        let dd = nalgebra::Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy);
        nalgebra::Matrix2::new(self.fx, 0.0, 0.0, self.fy) * dd * dn
    }

    /// Whether the lens has no distortion (a pinhole: straight lines image straight).
    pub fn is_pinhole(&self) -> bool {
        self.distortion == [0.0; 5]
    }

    /// The normalized image coordinates `(x/z, y/z)` of the ray through pixel `uv`: the inverse
    /// of [`Intrinsics::project`] (distortion inverted by fixed-point iteration, exact to
    /// ≈ 1e-12 for the distortions a camera calibration gives).
    pub fn unproject(&self, uv: &Vector2<f64>) -> Vector2<f64> {
        let xd = (uv.x - self.cx) / self.fx;
        let yd = (uv.y - self.cy) / self.fy;
        if self.is_pinhole() {
            return Vector2::new(xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (dx, dy) = self.distort(x, y);
            let (ex, ey) = (dx - xd, dy - yd);
            x -= ex;
            y -= ey;
            if ex.abs().max(ey.abs()) < 1e-14 {
                break;
            }
        }
        Vector2::new(x, y)
    }

    /// Whether a pixel lies inside the image with at least `margin_px` to every border.
    pub fn inside(&self, uv: &Vector2<f64>, margin_px: f64) -> bool {
        let [w, h] = self.size_px;
        uv.x >= margin_px
            && uv.y >= margin_px
            && uv.x <= w as f64 - margin_px
            && uv.y <= h as f64 - margin_px
    }
}

/// Why a marker was not reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// At or behind the camera's image plane.
    BehindCamera,
    /// Projects outside the image (or within the margin).
    OutsideImage,
    /// None of the faces it lies on is turned towards the camera (self-occlusion of the box).
    FaceTurnedAway,
    /// Its faces towards the camera are not lit (Sun behind them, or the target in eclipse).
    Unlit,
    /// An arm link (capsule) lies between the marker and the lens.
    OccludedByArm,
}

/// A capsule (segment with a radius) standing for an arm link, in LVLH.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// Segment ends, m.
    pub a: Vector3<f64>,
    /// Other end, m.
    pub b: Vector3<f64>,
    /// Radius, m.
    pub radius: f64,
}

fn segment_segment_distance(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> f64 {
    // Ericson, Real-Time Collision Detection, §5.1.9
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (s, t) = if a <= 1e-15 && e <= 1e-15 {
        (0.0, 0.0)
    } else if a <= 1e-15 {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= 1e-15 {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > 1e-15 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    ((p1 + d1 * s) - (p2 + d2 * t)).norm()
}

/// The arm's links as capsules in the frame of `base_pose` (LVLH for the visibility check):
/// each moving body spans from its frame origin to its first child's (leaf bodies: to twice
/// their CoM offset), with `radius_m`. Computed with the nominal model and the link angles, so
/// calibration errors (millimetres) are ignored.
pub fn arm_capsules(
    model: &smsnav_multibody::Model,
    ws: &mut smsnav_multibody::Workspace,
    base_pose: &Isometry3<f64>,
    q: &[f64],
    radius_m: f64,
) -> Vec<Capsule> {
    let zero = nalgebra::Vector6::zeros();
    let qd = vec![0.0; q.len()];
    let st = smsnav_multibody::State {
        base_pose,
        base_twist: &zero,
        q,
        qd: &qd,
    };
    if ws.kinematics(model, &st).is_err() {
        return Vec::new();
    }
    (1..model.bodies.len())
        .map(|i| {
            let a = ws.world_from_body(i).translation.vector;
            let b = match model.children(i).first() {
                Some(c) => ws.world_from_body(*c).translation.vector,
                None => {
                    (ws.world_from_body(i) * Point3::from(model.bodies[i].inertia.com() * 2.0))
                        .coords
                }
            };
            Capsule {
                a,
                b,
                radius: radius_m,
            }
        })
        .collect()
}

/// The target box as the visibility check sees it (target body frame, origin at the centre).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetBox {
    /// Half edge lengths, m.
    pub half_size_m: Vector3<f64>,
}

impl TargetBox {
    /// Outward normals (target body axes) of the faces the point lies on.
    pub fn faces_of(&self, p_body: &Vector3<f64>) -> impl Iterator<Item = Vector3<f64>> + '_ {
        let p = *p_body;
        (0..3).flat_map(move |k| {
            let on = (p[k].abs() - self.half_size_m[k]).abs() < 1e-6;
            let mut n = Vector3::zeros();
            n[k] = p[k].signum();
            on.then_some(n)
        })
    }
}

/// Everything one visibility test needs about the scene, in LVLH.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Camera pose `lvlh_from_cam`.
    pub camera: &'a Isometry3<f64>,
    /// Target attitude `lvlh_from_target` (the target centre is the LVLH origin).
    pub target: &'a nalgebra::UnitQuaternion<f64>,
    /// The box.
    pub target_box: &'a TargetBox,
    /// Unit vector towards the Sun, LVLH.
    pub sun_dir: &'a Vector3<f64>,
    /// Whether the target is in the Earth's shadow.
    pub in_shadow: bool,
    /// Arm links that can hide markers (empty when the camera ignores occlusion).
    pub occluders: &'a [Capsule],
}

/// Pixel coordinates of a marker (target body coordinates) if this camera sees it, else why not.
pub fn observe(
    intr: &Intrinsics,
    margin_px: f64,
    scene: &Scene,
    marker_body: &Vector3<f64>,
) -> Result<Vector2<f64>, Rejection> {
    let p_lvlh = scene.target * marker_body;
    let p_cam = scene
        .camera
        .inverse_transform_point(&Point3::from(p_lvlh))
        .coords;
    let uv = intr.project(&p_cam).ok_or(Rejection::BehindCamera)?;
    if !intr.inside(&uv, margin_px) {
        return Err(Rejection::OutsideImage);
    }
    let cam_pos = scene.camera.translation.vector;
    let to_cam = cam_pos - p_lvlh;
    let mut facing = false;
    let mut lit = false;
    for n_body in scene.target_box.faces_of(marker_body) {
        let n = scene.target * n_body;
        if n.dot(&to_cam) > 0.0 {
            facing = true;
            if !scene.in_shadow && n.dot(scene.sun_dir) > 0.0 {
                lit = true;
            }
        }
    }
    if !facing {
        return Err(Rejection::FaceTurnedAway);
    }
    if !lit {
        return Err(Rejection::Unlit);
    }
    if scene
        .occluders
        .iter()
        .any(|c| segment_segment_distance(&p_lvlh, &cam_pos, &c.a, &c.b) < c.radius)
    {
        return Err(Rejection::OccludedByArm);
    }
    Ok(uv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Translation3, UnitQuaternion};

    fn cam(distortion: [f64; 5]) -> Intrinsics {
        Intrinsics {
            fx: 1662.8,
            fy: 1650.0,
            cx: 960.0,
            cy: 600.0,
            distortion,
            size_px: [1920, 1200],
        }
    }

    #[test]
    fn projection_matches_hand_computation() {
        let c = cam([0.0; 5]);
        let uv = c.project(&Vector3::new(1.0, -0.5, 10.0)).unwrap();
        assert_relative_eq!(
            uv,
            Vector2::new(960.0 + 166.28, 600.0 - 82.5),
            epsilon = 1e-9
        );
        assert_eq!(c.project(&Vector3::new(0.0, 0.0, -1.0)), None);
        // with distortion: x' = 0.1, y' = -0.05, r² = 0.0125
        let d = cam([-0.2, 0.05, 1e-3, -2e-3, 0.01]);
        let (x, y, r2) = (0.1f64, -0.05f64, 0.0125f64);
        let radial = 1.0 - 0.2 * r2 + 0.05 * r2 * r2 + 0.01 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * 1e-3 * x * y + -2e-3 * (r2 + 2.0 * x * x);
        let yd = y * radial + 1e-3 * (r2 + 2.0 * y * y) + 2.0 * -2e-3 * x * y;
        let uv = d.project(&Vector3::new(1.0, -0.5, 10.0)).unwrap();
        assert_relative_eq!(
            uv,
            Vector2::new(1662.8 * xd + 960.0, 1650.0 * yd + 600.0),
            epsilon = 1e-9
        );
    }

    /// Cameras without and with distortion, each with points across its field.
    fn cases() -> impl Iterator<Item = (Intrinsics, Vector3<f64>)> {
        [[0.0; 5], [-0.2, 0.05, 1e-3, -2e-3, 0.01]]
            .into_iter()
            .flat_map(|d| {
                [
                    Vector3::new(1.0, -0.5, 10.0),
                    Vector3::new(-3.0, 2.0, 8.0),
                    Vector3::new(0.01, 0.02, 15.0),
                ]
                .map(|p| (cam(d), p))
            })
    }

    #[test]
    fn unprojection_inverts_projection() {
        for (c, p) in cases() {
            let xy = c.unproject(&c.project(&p).unwrap());
            assert_relative_eq!(xy, Vector2::new(p.x / p.z, p.y / p.z), epsilon = 1e-11);
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for (c, p) in cases() {
            let j = c.jacobian(&p);
            let h = 1e-6;
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = h;
                let fd = (c.project(&(p + e)).unwrap() - c.project(&(p - e)).unwrap()) / (2.0 * h);
                assert_relative_eq!(
                    j.column(k).into_owned(),
                    fd,
                    epsilon = 1e-5,
                    max_relative = 1e-7
                );
            }
        }
    }

    /// A camera 10 m along +x of the target looking back at it, image up = +z.
    fn looking_at_target_from_x() -> Isometry3<f64> {
        let z = -Vector3::x(); // boresight towards the target
        let y = -Vector3::z(); // image down
        let x = y.cross(&z);
        let r =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
        Isometry3::from_parts(
            Translation3::new(10.0, 0.0, 0.0),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    fn scene<'a>(
        camera: &'a Isometry3<f64>,
        q: &'a UnitQuaternion<f64>,
        b: &'a TargetBox,
        sun: &'a Vector3<f64>,
        occ: &'a [Capsule],
    ) -> Scene<'a> {
        Scene {
            camera,
            target: q,
            target_box: b,
            sun_dir: sun,
            in_shadow: false,
            occluders: occ,
        }
    }

    #[test]
    fn visibility_on_constructed_geometries() {
        let c = cam([0.0; 5]);
        let b = TargetBox {
            half_size_m: Vector3::new(1.0, 0.8, 0.6),
        };
        let camera = looking_at_target_from_x();
        let q = UnitQuaternion::identity();
        let sun = Vector3::x(); // behind the camera: the +x face is lit
        let near = Vector3::new(1.0, 0.8, 0.6); // corner on the +x face
        let far = Vector3::new(-1.0, 0.8, 0.6); // corner on the −x face, +y and +z faces only edge-on
        assert!(observe(&c, 10.0, &scene(&camera, &q, &b, &sun, &[]), &near).is_ok());
        // the far corner's faces: −x turned away, +y and +z seen exactly edge-on from the x axis
        assert_eq!(
            observe(&c, 10.0, &scene(&camera, &q, &b, &sun, &[]), &far),
            Err(Rejection::FaceTurnedAway)
        );
        // lit and unlit: the Sun behind the target
        let sun_behind = -Vector3::x();
        assert_eq!(
            observe(&c, 10.0, &scene(&camera, &q, &b, &sun_behind, &[]), &near),
            Err(Rejection::Unlit)
        );
        // eclipse darkens everything
        let mut s = scene(&camera, &q, &b, &sun, &[]);
        s.in_shadow = true;
        assert_eq!(observe(&c, 10.0, &s, &near), Err(Rejection::Unlit));
        // behind the camera: a camera between the target and a marker seen backwards
        let behind = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.0), camera.rotation);
        assert_eq!(
            observe(&c, 10.0, &scene(&behind, &q, &b, &sun, &[]), &near),
            Err(Rejection::BehindCamera)
        );
        // outside the image: a camera close enough that the corner leaves the field of view
        let close = Isometry3::from_parts(Translation3::new(1.3, 0.0, 0.0), camera.rotation);
        assert_eq!(
            observe(&c, 10.0, &scene(&close, &q, &b, &sun, &[]), &near),
            Err(Rejection::OutsideImage)
        );
        // the arm in front of the lens
        let arm = [Capsule {
            a: Vector3::new(5.0, -1.0, 0.3),
            b: Vector3::new(5.0, 2.0, 0.3),
            radius: 0.2,
        }];
        assert_eq!(
            observe(&c, 10.0, &scene(&camera, &q, &b, &sun, &arm), &near),
            Err(Rejection::OccludedByArm)
        );
        // a turned target shows the far face: rotate the box by 180° about z
        let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        assert!(observe(&c, 10.0, &scene(&camera, &turned, &b, &sun, &[]), &far).is_ok());
    }
}
