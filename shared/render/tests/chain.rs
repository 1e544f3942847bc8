//! The image chain end to end on constructed views: rendered frames, the extractor on them,
//! against the camera model's exact projection of each vertex. These views are also where the
//! extractor's covariance floor was sized (its tuning set); the default run judges it.

use nalgebra::{Isometry3, UnitQuaternion, Vector2, Vector3};
use smsnav_render::{Renderer, look_at};
use smsnav_sensors::{Scene, TargetBox, observe};
use smsnav_vision::{Extractor, Pinhole};

fn scenario() -> smsnav_config::Scenario {
    smsnav_config::Scenario::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml"),
    )
    .unwrap()
}

struct View {
    camera: Isometry3<f64>,
    target: UnitQuaternion<f64>,
    sun: Vector3<f64>,
}

/// Views from three directions (one, two and three faces well in view) at `range_m`.
fn views(range_m: f64) -> Vec<View> {
    [
        Vector3::new(1.0, 0.6, 0.4),
        Vector3::new(1.0, -0.3, 0.5),
        Vector3::new(0.8, 0.8, -0.2),
    ]
    .iter()
    .map(|d| View {
        camera: look_at(&(d.normalize() * range_m), &Vector3::zeros(), &Vector3::z()),
        target: UnitQuaternion::from_euler_angles(0.1, -0.05, 0.3),
        sun: Vector3::new(0.7, 0.5, 0.5).normalize(),
    })
    .collect()
}

#[derive(Default)]
struct Tally {
    visible: usize,
    wrong: usize,
    unknown: u32,
    err: Vec<Vector2<f64>>,
    nees: Vec<f64>,
    /// Errors of the features with a tag identified by the target's geometry.
    by_pose: Vec<Vector2<f64>>,
}

impl Tally {
    fn bias_and_sigma(&self) -> (Vector2<f64>, Vector2<f64>) {
        let n = self.err.len() as f64;
        let mean = self.err.iter().sum::<Vector2<f64>>() / n;
        let var = self
            .err
            .iter()
            .map(|e| (e - mean).component_mul(&(e - mean)))
            .sum::<Vector2<f64>>()
            / (n - 1.0);
        (mean, var.map(f64::sqrt))
    }
}

fn run(r: &Renderer, cam: usize, views: &[View], frames: u64, t: &mut Tally, pose: bool) {
    let intr = *r.intrinsics(cam);
    let [w, h] = intr.size_px;
    let mut ex = Extractor::new(r.layout().clone(), w, h).unwrap();
    if pose {
        ex = ex.with_pinhole(Pinhole {
            fx: intr.fx,
            fy: intr.fy,
            cx: intr.cx,
            cy: intr.cy,
        });
    }
    let boxed = TargetBox {
        half_size_m: r.layout().half_size_m,
    };
    let mut img = vec![0u8; (w * h) as usize];
    for (k, v) in views.iter().enumerate() {
        let scene = Scene {
            camera: &v.camera,
            target: &v.target,
            target_box: &boxed,
            sun_dir: &v.sun,
            in_shadow: false,
            occluders: &[],
        };
        // every marker's exact image, and whether the projected camera reports it
        let exact: Vec<(u32, Vector2<f64>, bool)> = r
            .layout()
            .tags
            .iter()
            .filter(|t| t.axis == 0)
            .map(|t| {
                let p = v
                    .camera
                    .inverse_transform_point(&(v.target * nalgebra::Point3::from(t.vertex_body)));
                let uv = intr.project(&p.coords).unwrap();
                let seen = observe(&intr, 10.0, &scene, &t.vertex_body).is_ok();
                (t.marker_id, uv, seen)
            })
            .collect();
        for f in 0..frames {
            let idx = k as u64 * 1000 + f;
            r.render(cam, idx, idx, &scene, &Vector3::zeros(), &mut img)
                .unwrap();
            let out = ex.extract(&img).unwrap();
            t.unknown += out.unknown_tags;
            t.visible += exact.iter().filter(|e| e.2).count();
            for feat in &out.features {
                let (_, uv, seen) = exact.iter().find(|e| e.0 == feat.marker_id).unwrap();
                let e = feat.uv - uv;
                if e.norm() > 1.0 {
                    t.wrong += 1;
                } else if *seen {
                    if feat.by_pose > 0 {
                        t.by_pose.push(e);
                    }
                    t.err.push(e);
                    t.nees
                        .push(e.dot(&(feat.cov_px2.try_inverse().unwrap() * e)));
                }
            }
        }
    }
}

#[test]
fn extracted_vertices_are_unbiased_to_hundredths_of_a_pixel_with_a_consistent_covariance() {
    let r = Renderer::new(&scenario());
    for cam in [0, 1] {
        let mut t = Tally::default();
        for range in [8.0, 12.0, 16.0, 20.0] {
            run(&r, cam, &views(range), 3, &mut t, false);
        }
        let (bias, sigma) = t.bias_and_sigma();
        let nees = t.nees.iter().sum::<f64>() / t.nees.len() as f64;
        let found = t.err.len() as f64 / t.visible as f64;
        eprintln!(
            "camera {cam}: {} of {} visible found ({:.0} %), bias ({:.3}, {:.3}) px, σ ({:.3}, {:.3}) px, NEES {nees:.2}",
            t.err.len(),
            t.visible,
            100.0 * found,
            bias.x,
            bias.y,
            sigma.x,
            sigma.y
        );
        assert_eq!(t.wrong, 0, "a wrong identity or a misplaced vertex");
        assert_eq!(t.unknown, 0, "a code the target does not carry");
        assert!(bias.abs().max() < 0.02, "bias {bias:?}");
        assert!(sigma.max() < 0.06, "σ {sigma:?}");
        // the 2-dof NEES of a consistent covariance is 2 on average
        assert!((1.0..3.5).contains(&nees), "NEES {nees}");
        // these views are chosen hard: the misses are markers whose faces are all seen at
        // ≥ 64° or lit at grazing Sun (a planar tag's limit); the default run measures the rate
        assert!(found > 0.65, "found {found}");
    }
}

/// Setup: the same views, the extractor given the camera's pinhole (its second pass: the
/// target's pose from the decoded tags, the undecoded tags measured where it puts them).
/// Expected: no wrong identity and no misplaced vertex, per camera at least as many markers
/// found as by their codes alone and more over both (measured: 40 → 45 and 49 → 49 of 57; a
/// tag found by geometry may join a marker another tag's code found), tags found by the
/// target's geometry in each camera, those features within 0.5 px of their exact image
/// (measured: worst 0.11 px).
#[test]
fn tags_too_small_to_decode_are_found_where_the_decoded_tags_pose_puts_them() {
    let r = Renderer::new(&scenario());
    let (mut before, mut after) = (0, 0);
    for cam in [0, 1] {
        let (mut codes, mut both) = (Tally::default(), Tally::default());
        for range in [12.0, 16.0, 20.0] {
            run(&r, cam, &views(range), 1, &mut codes, false);
            run(&r, cam, &views(range), 1, &mut both, true);
        }
        let worst = both.by_pose.iter().map(|e| e.norm()).fold(0.0, f64::max);
        eprintln!(
            "camera {cam}: {} of {} found by their codes, {} with the pose pass ({} by geometry, worst {worst:.3} px)",
            codes.err.len(),
            codes.visible,
            both.err.len(),
            both.by_pose.len()
        );
        assert_eq!(both.wrong, 0, "a wrong identity or a misplaced vertex");
        assert!(both.err.len() >= codes.err.len());
        assert!(!both.by_pose.is_empty());
        assert!(worst < 0.5, "{worst}");
        (before, after) = (before + codes.err.len(), after + both.err.len());
    }
    assert!(after > before, "{after} vs {before}");
}
