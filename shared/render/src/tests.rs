use super::*;
use nalgebra::{Isometry3, UnitQuaternion};
use smsnav_sensors::TargetBox;

fn scenario() -> smsnav_config::Scenario {
    smsnav_config::Scenario::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml"),
    )
    .unwrap()
}

/// A renderer whose images carry the signal alone: no noise, no PSF, no black level.
fn exact(mut s: smsnav_config::Scenario, uniform: bool) -> Renderer {
    let i = &mut s.file.sensors.images;
    i.read_noise_e = 0.0;
    i.electrons_per_dn = 1e12;
    i.black_level_dn = 0.0;
    i.psf_sigma_px = 0.0;
    if uniform {
        i.tag_white_albedo = i.face_albedo;
        i.tag_black_albedo = i.face_albedo;
    }
    Renderer::new(&s)
}

/// The base camera 10 m out along the target's +x axis, rolled by `roll_deg` about its boresight.
fn camera_on_x(roll_deg: f64) -> Isometry3<f64> {
    let eye = Vector3::new(10.0, 0.0, 0.0);
    let pose = look_at(&eye, &Vector3::zeros(), &Vector3::z());
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians());
    Isometry3::from_parts(pose.translation, pose.rotation * roll)
}

struct Setup {
    camera: Isometry3<f64>,
    target: UnitQuaternion<f64>,
    boxed: TargetBox,
    sun: Vector3<f64>,
    in_shadow: bool,
    links: Vec<Capsule>,
}

impl Setup {
    fn new(r: &Renderer, camera: Isometry3<f64>, sun: Vector3<f64>) -> Setup {
        Setup {
            camera,
            target: UnitQuaternion::identity(),
            boxed: TargetBox {
                half_size_m: r.layout().half_size_m,
            },
            sun: sun.normalize(),
            in_shadow: false,
            links: Vec::new(),
        }
    }

    fn render(&self, r: &Renderer, frame: u64) -> (Vec<u8>, RenderStats) {
        self.render_turning(r, frame, &Vector3::zeros())
    }

    fn scene(&self) -> Scene<'_> {
        Scene {
            camera: &self.camera,
            target: &self.target,
            target_box: &self.boxed,
            sun_dir: &self.sun,
            in_shadow: self.in_shadow,
            occluders: &self.links,
        }
    }

    /// The signal of the target's rectangle (no PSF, no noise), and how many pixels were on
    /// an edge.
    fn trace(&self, r: &Renderer) -> (ImageBuffer<Luma<f32>, Vec<f32>>, u32) {
        let scene = self.scene();
        let intr = *r.intrinsics(0);
        let frame = r.frame(&scene);
        let roi = r.roi(&intr, &scene, &frame, 0.0).unwrap();
        r.trace(&intr, &frame, roi, Vec::new())
    }

    /// The frame with the camera turning at `omega` (camera axes).
    fn render_turning(
        &self,
        r: &Renderer,
        frame: u64,
        omega: &Vector3<f64>,
    ) -> (Vec<u8>, RenderStats) {
        let scene = self.scene();
        let [w, h] = r.intrinsics(0).size_px;
        let mut out = vec![0u8; (w * h) as usize];
        let (_, stats) = r
            .render(0, frame, frame * 1_000_000_000, &scene, omega, &mut out)
            .unwrap();
        (out, stats)
    }

    fn project(&self, r: &Renderer, body: &Vector3<f64>) -> Vector2<f64> {
        let p = self
            .camera
            .inverse_transform_point(&nalgebra::Point3::from(self.target * body));
        r.intrinsics(0).project(&p.coords).unwrap()
    }
}

#[test]
fn a_face_is_drawn_where_the_camera_model_projects_its_vertices() {
    // one face seen alone (+x, the camera on its normal, rolled so no edge is on a pixel row),
    // uniform albedo, signal only: the image's area and centroid are the projected quad's
    let r = exact(scenario(), true);
    let s = Setup::new(&r, camera_on_x(7.0), Vector3::x());
    let (img, stats) = s.render(&r, 0);
    let h = r.layout().half_size_m;
    let quad: Vec<Vector2<f64>> = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
        .iter()
        .map(|(a, b)| s.project(&r, &Vector3::new(h.x, a * h.y, b * h.z)))
        .collect();
    // shoelace area and centroid of the projected quad
    let (mut area, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for k in 0..4 {
        let (p, q) = (quad[k], quad[(k + 1) % 4]);
        let cross = p.x * q.y - q.x * p.y;
        area += cross / 2.0;
        cx += (p.x + q.x) * cross / 6.0;
        cy += (p.y + q.y) * cross / 6.0;
    }
    let centroid = Vector2::new(cx, cy) / area;
    let area = area.abs();
    // an interior pixel is rounded to whole DN
    let level = (r.img.face_albedo * (r.img.ambient_fraction + 1.0) * r.img.sun_signal_dn).round();
    let w = r.intrinsics(0).size_px[0] as usize;
    let (mut sum, mut su, mut sv) = (0.0, 0.0, 0.0);
    for (k, v) in img.iter().enumerate() {
        let v = *v as f64;
        sum += v;
        su += v * ((k % w) as f64 + 0.5);
        sv += v * ((k / w) as f64 + 0.5);
    }
    let drawn = Vector2::new(su, sv) / sum;
    assert!(stats.edge_pixels > 500, "the edges were supersampled");
    assert!(
        (sum / level / area - 1.0).abs() < 2e-3,
        "area drawn {} px², projected {area} px²",
        sum / level
    );
    assert!(
        (drawn - centroid).norm() < 0.01,
        "centroid drawn {drawn:?}, projected {centroid:?}"
    );
}

#[test]
fn a_tag_vertex_is_drawn_where_the_camera_model_projects_it() {
    // the tags' white corners meet at the box vertex: the corner pixel straddles the projected
    // vertex, the pixels around it are white tag or black sky as the projection says
    let r = exact(scenario(), false);
    let s = Setup::new(&r, camera_on_x(0.0), Vector3::x());
    let (img, _) = s.render(&r, 0);
    let w = r.intrinsics(0).size_px[0] as usize;
    let white = r.img.tag_white_albedo * (r.img.ambient_fraction + 1.0) * r.img.sun_signal_dn;
    for m in &r.layout().tags {
        if m.axis != 0 || m.vertex_body.x < 0.0 {
            continue;
        }
        let uv = s.project(&r, &m.vertex_body);
        // towards the face centre from the vertex: white tag border; away from it: sky
        let inward = (s.project(&r, &Vector3::new(1.0, 0.0, 0.0)) - uv).normalize();
        let at = |p: Vector2<f64>| img[p.y.floor() as usize * w + p.x.floor() as usize] as f64;
        assert!(
            (at(uv + inward * 3.0) - white).abs() <= 1.0,
            "white border inside"
        );
        assert_eq!(at(uv - inward * 3.0), 0.0, "sky outside");
    }
}

#[test]
fn faces_are_lambertian_with_ambient_light_and_dark_in_the_earth_s_shadow() {
    let r = exact(scenario(), true);
    let w = r.intrinsics(0).size_px[0] as usize;
    let centre = |s: &Setup| {
        let (img, _) = s.render(&r, 0);
        let uv = s.project(&r, &Vector3::new(r.layout().half_size_m.x, 0.1, 0.1));
        img[uv.y.floor() as usize * w + uv.x.floor() as usize] as f64
    };
    let full = r.img.face_albedo * r.img.sun_signal_dn;
    for deg in [0.0f64, 40.0, 75.0, 100.0] {
        let sun = Vector3::new(deg.to_radians().cos(), deg.to_radians().sin(), 0.0);
        let s = Setup::new(&r, camera_on_x(0.0), sun);
        let expect = full * (r.img.ambient_fraction + deg.to_radians().cos().max(0.0));
        assert!(
            (centre(&s) - expect).abs() <= 0.5,
            "Sun {deg}° off the normal"
        );
    }
    let mut s = Setup::new(&r, camera_on_x(0.0), Vector3::x());
    s.in_shadow = true;
    assert_eq!(centre(&s), 0.0);
}

#[test]
fn pixel_noise_is_read_noise_on_the_sky_and_photon_noise_on_the_target() {
    let mut sc = scenario();
    sc.file.sensors.images.psf_sigma_px = 0.0;
    let r = Renderer::new(&sc);
    let s = Setup::new(&r, camera_on_x(0.0), Vector3::x());
    let (img, stats) = s.render(&r, 3);
    let w = r.intrinsics(0).size_px[0] as usize;
    let i = &r.img;
    let g = i.electrons_per_dn;
    let stats_of = |vals: &[f64]| {
        let m = vals.iter().sum::<f64>() / vals.len() as f64;
        let v = vals.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (vals.len() - 1) as f64;
        (m, v)
    };
    // the sky: rows above the traced rectangle
    let sky: Vec<f64> = img[..stats.roi[1] as usize * w]
        .iter()
        .map(|v| *v as f64)
        .collect();
    let (m, v) = stats_of(&sky);
    let sigma = i.read_noise_e / g;
    assert!((m - i.black_level_dn).abs() < 0.01, "sky mean {m}");
    // rounding adds 1/12 DN² to a σ well above a DN; below it the table is exact
    let expect = rounded_normal_variance(i.black_level_dn, sigma);
    assert!(
        (v / expect - 1.0).abs() < 0.02,
        "sky variance {v}, expected {expect}"
    );
    // a patch of plain face (between the tags): photon + read noise
    let h = r.layout().half_size_m;
    let c = s.project(&r, &Vector3::new(h.x, 0.0, 0.0));
    let mut face = Vec::new();
    for dy in -10..=10 {
        for dx in -10..=10 {
            face.push(img[(c.y as i64 + dy) as usize * w + (c.x as i64 + dx) as usize] as f64);
        }
    }
    let signal = i.face_albedo * (i.ambient_fraction + 1.0) * i.sun_signal_dn;
    let (m, v) = stats_of(&face);
    let expect = (signal * g + i.read_noise_e.powi(2)) / (g * g) + 1.0 / 12.0;
    assert!((m - signal - i.black_level_dn).abs() < 0.3, "face mean {m}");
    assert!(
        (v / expect - 1.0).abs() < 0.25,
        "face variance {v}, expected {expect}"
    );
}

/// Variance of `round(N(mean, σ²))`.
fn rounded_normal_variance(mean: f64, sigma: f64) -> f64 {
    let cdf = |x: f64| 0.5 * (1.0 + libm::erf((x - mean) / (sigma * std::f64::consts::SQRT_2)));
    let (mut m1, mut m2) = (0.0, 0.0);
    for k in 0..256 {
        let p = cdf(k as f64 + 0.5) - if k == 0 { 0.0 } else { cdf(k as f64 - 0.5) };
        m1 += p * k as f64;
        m2 += p * (k * k) as f64;
    }
    m2 - m1 * m1
}

#[test]
fn a_frame_is_a_function_of_its_seed_camera_and_index_alone() {
    let r = Renderer::new(&scenario());
    let s = Setup::new(&r, camera_on_x(5.0), Vector3::new(1.0, 0.3, 0.2));
    let (a, _) = s.render(&r, 11);
    assert_eq!(a, s.render(&r, 11).0, "same frame, same bytes");
    assert_ne!(a, s.render(&r, 12).0, "another frame, other noise");
}

#[test]
fn the_arm_hides_what_is_behind_it() {
    let r = exact(scenario(), true);
    let mut s = Setup::new(&r, camera_on_x(0.0), Vector3::x());
    let w = r.intrinsics(0).size_px[0] as usize;
    let uv = s.project(&r, &Vector3::new(1.0, 0.1, 0.1));
    let at = |img: &[u8]| img[uv.y.floor() as usize * w + uv.x.floor() as usize] as f64;
    let face = at(&s.render(&r, 0).0);
    // a link across the line of sight, 5 m from the camera, lit from the camera's side
    s.links.push(Capsule {
        a: Vector3::new(5.0, -1.0, 0.05),
        b: Vector3::new(5.0, 1.0, 0.05),
        radius: 0.1,
    });
    let arm = at(&s.render(&r, 0).0);
    let expect = r.img.arm_albedo * (r.img.ambient_fraction + 1.0) * r.img.sun_signal_dn;
    assert!((face - arm).abs() > 5.0, "the face ({face}) is hidden");
    assert!(
        (arm - expect).abs() < 0.2 * expect,
        "the link's lit side ({arm}, {expect})"
    );
}

#[test]
fn a_buffer_of_the_wrong_size_is_refused() {
    let r = Renderer::new(&scenario());
    let s = Setup::new(&r, camera_on_x(0.0), Vector3::x());
    let scene = s.scene();
    let mut small = vec![0u8; 100];
    assert_eq!(
        r.render(0, 0, 0, &scene, &Vector3::zeros(), &mut small)
            .unwrap_err(),
        RenderError::BufferSize {
            got: 100,
            width: 1920,
            height: 1200
        }
    );
}

/// Setup: the exact renderer (no noise, no PSF), the camera 10 m from the target turning at
/// 0.5 rad/s about its y axis (the image moves along u: f·ω·T ≈ 1.4 px over 2 ms). Expected:
/// without `motion_blur` the turning camera's frame is the still one, byte for byte; with it,
/// the edges across u soften (the gradient energy Σ(∂u)² falls by more than a fifth) while
/// those across v keep within a tenth, and the image's total signal is kept within 1 % (a
/// smear moves light, it does not make or lose it).
#[test]
fn motion_blur_smears_along_the_image_motion_only_when_asked() {
    let still = exact(scenario(), false);
    let s = Setup::new(&still, camera_on_x(0.0), Vector3::x());
    let omega = Vector3::new(0.0, 0.5, 0.0);
    assert_eq!(s.render(&still, 1).0, s.render_turning(&still, 1, &omega).0);
    let mut sc = scenario();
    sc.file.sensors.images.motion_blur = true;
    let blurred = {
        let i = &mut sc.file.sensors.images;
        i.read_noise_e = 0.0;
        i.electrons_per_dn = 1e12;
        i.black_level_dn = 0.0;
        i.psf_sigma_px = 0.0;
        Renderer::new(&sc)
    };
    let (a, _) = s.render(&blurred, 1);
    let (b, _) = s.render_turning(&blurred, 1, &omega);
    let w = still.intrinsics(0).size_px[0] as usize;
    let grad = |img: &[u8], step: usize| -> f64 {
        (step..img.len())
            .map(|k| (img[k] as f64 - img[k - step] as f64).powi(2))
            .sum()
    };
    let (du_a, du_b) = (grad(&a, 1), grad(&b, 1));
    let (dv_a, dv_b) = (grad(&a, w), grad(&b, w));
    assert!(du_b < 0.8 * du_a, "Σ(∂u)² {du_a} → {du_b}");
    assert!((dv_b / dv_a - 1.0).abs() < 0.1, "Σ(∂v)² {dv_a} → {dv_b}");
    let total = |img: &[u8]| img.iter().map(|v| *v as f64).sum::<f64>();
    assert!((total(&b) / total(&a) - 1.0).abs() < 0.01);
}

/// Setup: a random 37 × 23 signal (and a 3 × 2 one, narrower than the kernel), blurred with σ of
/// 0.7 px (the scenario's PSF), 1.3 px and 4 px. Expected: the renderer's blur equals
/// `imageproc`'s Gaussian blur bit for bit.
#[test]
fn the_blur_is_imageproc_s_bit_for_bit() {
    use rand::Rng;
    let mut rng = stream(7, Stream::Image, 0);
    for (w, h) in [(37, 23), (3, 2)] {
        let img = ImageBuffer::from_fn(w, h, |_, _| Luma([rng.random_range(0.0f32..200.0)]));
        for sigma in [0.7f32, 1.3, 4.0] {
            let ours = gaussian_blur(&img, sigma);
            let theirs = imageproc::filter::gaussian_blur_f32(&img, sigma);
            assert!(
                ours.as_raw()
                    .iter()
                    .zip(theirs.as_raw())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{w} × {h}, σ {sigma}"
            );
        }
    }
}

/// Setup: the box seen obliquely over a vertex (three faces, their tags, slanted edges, the
/// silhouette against the sky), signal before the PSF and the noise: the renderer's pixels with
/// exact coverage and with the rays of the supersampling (4 × 4 at edges, the scenario's), on
/// every third row of the target's rectangle, against a reference of 32 × 32 rays a pixel; and
/// where the two renderings differ by more than 0.5 DN, against a dense 200 × 200 grid.
/// Expected: exact coverage agrees with the dense grid to 0.05 DN where the rays miss it by
/// DNs (a tag cell's corner cutting a pixel between its samples, taken as flat), and with the
/// 1024 rays to about a hundredth of a DN on average and 1e-5 in total light (measured 0.012
/// DN, 1.8e-6: the 1024 rays' own error; with the 3 × 3 lattice that filled the uniform-looking
/// blocks before the blocks were proven flat from their corners, 0.015 DN and −4.5e-5: the
/// slivers it did not see); the rays are off by more (0.21 DN, −9.6e-5).
#[test]
fn exact_coverage_is_what_supersampling_converges_to() {
    let renderer = |exact_coverage: bool| {
        let mut r = exact(scenario(), false);
        r.exact_coverage = exact_coverage;
        r
    };
    let eye = Vector3::new(7.0, 4.0, 3.0);
    let pose = look_at(&eye, &Vector3::zeros(), &Vector3::z());
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
    let camera = Isometry3::from_parts(pose.translation, pose.rotation * roll);
    let r = renderer(true);
    let setup = Setup::new(&r, camera, Vector3::new(1.0, 0.5, 0.3));
    let scene = setup.scene();
    let intr = *r.intrinsics(0);
    let frame = r.frame(&scene);
    let roi = r.roi(&intr, &scene, &frame, 0.0).unwrap();
    let (exact, rays) = (setup.trace(&r).0, setup.trace(&renderer(false)).0);
    // the mean of `n` × `n` samples of pixel (x, y): a rank-1 lattice, or a regular grid
    let mean = |(x, y): (u32, u32), offsets: &[(f64, f64)]| {
        let (u, v) = ((roi[0] + x) as f64 + 0.5, (roi[1] + y) as f64 + 0.5);
        offsets
            .iter()
            .map(|(du, dv)| {
                let xy = ((u + du - intr.cx) / intr.fx, (v + dv - intr.cy) / intr.fy);
                frame.sample(xy.0, xy.1).1 as f64
            })
            .sum::<f64>()
            / offsets.len() as f64
    };
    let lattice = rooks(32);
    let grid: Vec<(f64, f64)> = (0..200 * 200)
        .map(|k| {
            (
                ((k % 200) as f64 + 0.5) / 200.0 - 0.5,
                ((k / 200) as f64 + 0.5) / 200.0 - 0.5,
            )
        })
        .collect();
    let value =
        |img: &ImageBuffer<Luma<f32>, Vec<f32>>, p: (u32, u32)| img.get_pixel(p.0, p.1).0[0] as f64;
    let (mut sum, mut light, mut n) = ([0.0f64; 2], [0.0f64; 3], 0);
    let (mut dense_worst, mut checked) = ([0.0f64; 2], 0);
    for y in (0..exact.height()).step_by(3) {
        for x in 0..exact.width() {
            let reference = mean((x, y), &lattice);
            for (k, img) in [&exact, &rays].iter().enumerate() {
                sum[k] += (value(img, (x, y)) - reference).abs();
                light[k] += value(img, (x, y));
            }
            light[2] += reference;
            n += 1;
            if (value(&exact, (x, y)) - value(&rays, (x, y))).abs() > 0.5 && checked < 300 {
                let dense = mean((x, y), &grid);
                for (k, img) in [&exact, &rays].iter().enumerate() {
                    dense_worst[k] = dense_worst[k].max((value(img, (x, y)) - dense).abs());
                }
                checked += 1;
            }
        }
    }
    let mean_error = sum.map(|s| s / n as f64);
    let light = [light[0] / light[2] - 1.0, light[1] / light[2] - 1.0];
    eprintln!(
        "{n} pixels against 1024 rays each: exact coverage mean {:.4} DN, light {:.1e}; rays mean {:.4} DN, light {:.1e}; {checked} pixels where they differ, against 40000 rays: exact worst {:.3} DN, rays worst {:.2} DN",
        mean_error[0], light[0], mean_error[1], light[1], dense_worst[0], dense_worst[1]
    );
    assert!(checked >= 100, "{checked}");
    assert!(
        dense_worst[0] < 0.05 && dense_worst[1] > 1.0,
        "{dense_worst:?}"
    );
    assert!(
        mean_error[0] < 0.015 && light[0].abs() < 1e-5,
        "{mean_error:?} {light:?}"
    );
    assert!(light[0].abs() < light[1].abs(), "{light:?}");
    assert!(mean_error[1] > 5.0 * mean_error[0], "{mean_error:?}");
}

/// Setup: the signal alone, through a pinhole, from a close oblique view (tags of hundreds of
/// pixels, as the EE camera sees them late in the run), a mid-range one and a grazing one, the
/// Sun on three faces. Expected: the trace that fills the blocks its corners prove flat equals,
/// pixel for pixel and bit for bit, the trace that takes every 4 × 4 block's exact coverage
/// (a block called flat that is not would differ by a cell's contrast).
#[test]
fn blocks_proven_flat_by_their_corners_are_their_exact_coverage() {
    let culled = exact(scenario(), false);
    let mut every_block = exact(scenario(), false);
    every_block.block_cull = false;
    let views = [
        (Vector3::new(2.6, 1.1, 0.7), 0.2),
        (Vector3::new(7.0, 4.0, 3.0), 0.3),
        (Vector3::new(9.0, 0.4, 0.3), -0.1),
    ];
    for (eye, roll) in views {
        let pose = look_at(&eye, &Vector3::new(0.1, -0.2, 0.1), &Vector3::z());
        let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
        let camera = Isometry3::from_parts(pose.translation, pose.rotation * roll);
        let setup = Setup::new(&culled, camera, Vector3::new(1.0, 0.5, 0.3));
        let ((a, a_edges), (b, b_edges)) = (setup.trace(&culled), setup.trace(&every_block));
        let differing = a
            .pixels()
            .zip(b.pixels())
            .filter(|(p, q)| p.0[0].to_bits() != q.0[0].to_bits())
            .count();
        let lit = a.pixels().filter(|p| p.0[0] > 0.0).count();
        eprintln!(
            "eye {eye:?}: ROI {}×{}, {lit} pixels on the target, {differing} differ; edge pixels {a_edges} culled, {b_edges} block by block",
            a.width(),
            a.height()
        );
        assert_eq!(differing, 0, "eye {eye:?}");
        assert!(lit > 20_000, "eye {eye:?}: {lit}");
        // two cells of one colour in one pixel are an edge block by block, not once culled
        assert!(a_edges <= b_edges && a_edges > 0, "{a_edges} {b_edges}");
    }
}

/// Setup: the renderer's table of standard normal draws from 16 random bits. Expected: every
/// entry is the quantile of its probability (Φ within 1e-6 of (k + ½)/2¹⁶), the table is
/// antisymmetric, its mean 0 and its variance 1 less what the cut tails beyond ±4.32σ and the
/// quantiles' spacing take (measured 2.0e-5).
#[test]
fn the_normal_table_holds_the_standard_normal_s_quantiles() {
    let t = normal_table();
    assert_eq!(t.len(), 65536);
    let cdf = |x: f64| 0.5 * (1.0 + libm::erf(x / std::f64::consts::SQRT_2));
    for (k, x) in t.iter().enumerate() {
        let p = (k as f64 + 0.5) / 65536.0;
        assert!((cdf(*x as f64) - p).abs() < 1e-6, "{k}: {x}");
        assert!((x + t[65535 - k]).abs() < 1e-5, "{k}");
    }
    let mean = t.iter().map(|x| *x as f64).sum::<f64>() / 65536.0;
    let var = t.iter().map(|x| (*x as f64).powi(2)).sum::<f64>() / 65536.0;
    eprintln!(
        "mean {mean:.2e}, variance 1 − {:.2e}, extremes ±{}",
        1.0 - var,
        t[65535]
    );
    assert!(mean.abs() < 1e-6, "{mean}");
    assert!(1.0 - var > 0.0 && 1.0 - var < 1e-4, "{var}");
    assert!((4.3..4.4).contains(&t[65535]), "{}", t[65535]);
}
