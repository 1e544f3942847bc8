use super::*;
use smsnav_msgs::{FLAG_END_OF_RUN, Validate};
use smsnav_plant::Options;

fn scenario(edit: impl FnOnce(String) -> String) -> smsnav_config::Scenario {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let text = edit(std::fs::read_to_string(&path).unwrap());
    smsnav_config::Scenario::from_toml(&text, &path).unwrap()
}

/// Regression (review issue, camera noise keyed by the base camera's frame index): with the
/// base camera at 0.5 Hz and the EE camera at 1 Hz, two consecutive EE frames of the same scene
/// must carry different noise; the base camera appears only every 2 s.
#[test]
fn cameras_at_different_rates_draw_their_own_noise() {
    let s = scenario(|t| {
        t.replacen(
            "rate_hz = 1.0                 # frames per second (paper: intervals ≥ 1 s)",
            "rate_hz = 0.5",
            1,
        )
    });
    assert_eq!(s.camera_period_ns, [2_000_000_000, 1_000_000_000]);
    let mut truth = truth::TruthRun::new(&s, Options::default()).unwrap();
    let (_, mut state, _, _) = truth.next_sample().unwrap().unwrap();
    let mut step = CameraStep::new(&s).unwrap();
    let mut ee_frames = Vec::new();
    for k in 0..3u64 {
        // the same scene, presented at frame times 0, 1 and 2 s
        state.header.t_sim_ns = k * 1_000_000_000;
        let (h, f) = step.on_truth(&state, false).unwrap().expect("a frame time");
        assert_eq!(h.camera_mask & 1 != 0, k % 2 == 0, "base camera at 0.5 Hz");
        assert!(
            k % 2 == 0 || f.iter().all(|x| x.camera != 0),
            "no base features off its frame times"
        );
        let ee: Vec<(u32, f64, f64)> = f
            .iter()
            .filter(|x| x.camera == 1)
            .map(|x| (x.marker_id, x.u_px, x.v_px))
            .collect();
        assert!(!ee.is_empty(), "the EE camera sees the target at t = 0");
        ee_frames.push(ee);
    }
    for w in ee_frames.windows(2) {
        assert_eq!(w[0].len(), w[1].len(), "same scene, same markers");
        for (a, b) in w[0].iter().zip(&w[1]) {
            assert_eq!(a.0, b.0);
            assert!(a.1 != b.1 && a.2 != b.2, "EE noise repeated: {a:?} {b:?}");
            assert!((a.1 - b.1).abs() < 10.0, "same scene within noise");
        }
    }
}

/// A truth sample with a joint count other than the scenario's is refused by both steps
/// (the encoders used to index out of bounds, the camera lost its occlusion silently).
#[test]
fn steps_refuse_a_sample_of_another_arm() {
    let s = scenario(|t| t);
    let mut truth = truth::TruthRun::new(&s, Options::default()).unwrap();
    let (_, mut state, _, _) = truth.next_sample().unwrap().unwrap();
    state.n_joints = 6;
    assert_eq!(state.validate(), Ok(()), "a valid payload all the same");
    assert!(matches!(
        EncoderStep::new(&s).on_truth(&state, false),
        Err(StepError::Encoders(_))
    ));
    assert!(matches!(
        CameraStep::new(&s).unwrap().on_truth(&state, false),
        Err(StepError::Rig(_))
    ));
}

/// The truth sequence: samples 0 … N at seq × period, only the last flagged end of run.
#[test]
fn truth_run_numbers_its_samples_and_flags_the_last() {
    let s = scenario(|t| t.replacen("duration_s = 600.0", "duration_s = 0.05", 1));
    let mut truth = truth::TruthRun::new(&s, Options::default()).unwrap();
    let mut seen = Vec::new();
    while let Some(r) = truth.next_sample() {
        let (_, st, cmd, _) = r.unwrap();
        assert_eq!(st.header.seq, cmd.header.seq);
        seen.push((st.header.seq, st.header.t_sim_ns, st.header.flags));
    }
    let expected: Vec<(u64, u64, u32)> = (0..=5)
        .map(|k| (k, k * 10_000_000, if k == 5 { FLAG_END_OF_RUN } else { 0 }))
        .collect();
    assert_eq!(seen, expected);
}

/// Setup: the default scenario's truth over 1.5 s three ways: in-process with its own flight
/// software; driven by those commands through their payloads (the truth process's path); and
/// driven, snapshotted at sample 50, written to bytes, read back into a fresh plant and
/// continued (a restarted truth). Expected: the same states to the bit every sample
/// (DriveCommand ↔ Commands round trip exact, restore continues the integration exactly).
#[test]
fn a_driven_truth_and_a_restored_snapshot_reproduce_the_in_process_truth() {
    let s = scenario(|t| t);
    let mut own = truth::TruthRun::new(&s, Options::default()).unwrap();
    let mut samples = Vec::new();
    for _ in 0..150 {
        let (_, state, cmd, drive) = own.next_sample().unwrap().unwrap();
        cmd.validate().unwrap();
        assert_eq!(smsnav_gnc::DriveCommand::from_msg(&cmd), drive);
        samples.push((state, cmd));
    }
    let mut driven = truth::TruthRun::driven(&s, Options::default()).unwrap();
    let mut saved = None;
    for (k, (state, cmd)) in samples.iter().enumerate() {
        let (_, st) = driven.next_state().unwrap().unwrap();
        assert_eq!(st, *state, "driven truth at sample {k}");
        if k == 50 {
            saved = Some(driven.snapshot().unwrap().to_bytes());
        }
        driven.apply(cmd).unwrap();
    }
    let snap = truth::TruthSnapshot::from_bytes(&saved.unwrap()).expect("a whole snapshot");
    assert_eq!(snap.seq, 50);
    let mut restored = truth::TruthRun::driven(&s, Options::default()).unwrap();
    restored.restore(&snap).unwrap();
    assert!(
        restored.next_state().is_some_and(|r| r.is_err()),
        "commands of 50 first"
    );
    let mut restored = truth::TruthRun::driven(&s, Options::default()).unwrap();
    restored.restore(&snap).unwrap();
    for (k, (state, cmd)) in samples.iter().enumerate().skip(50) {
        if k > 50 {
            let (_, st) = restored.next_state().unwrap().unwrap();
            assert_eq!(st, *state, "restored truth at sample {k}");
        }
        restored.apply(cmd).unwrap();
    }
    assert!(
        restored.apply(&samples[10].1).is_err(),
        "commands of another sample"
    );
    assert!(truth::TruthSnapshot::from_bytes(&[0u8; 40]).is_none());
}

/// The image chain in the camera step: the features of a frame come from rendered images with
/// the extractor's covariance, within a small fraction of a pixel of the noise-free
/// projections, the same bytes from two steps (a restarted camera process renders what its
/// predecessor did), and an outage delivers no image.
#[test]
fn the_image_chain_gives_covariance_carrying_features_at_the_projections() {
    let s = scenario(|t| {
        t.replacen(
            "[sensors.cameras.base]",
            "[sensors]\npipeline = \"images\"\n\n[sensors.cameras.base]",
            1,
        )
    });
    assert_eq!(
        s.file.sensors.pipeline,
        smsnav_config::SensorPipeline::Images
    );
    // the same scene without pixel noise, through the projected camera
    let exact = scenario(|t| t.replace("pixel_sigma_px = 1.0", "pixel_sigma_px = 0.0"));
    // a mid-run view (the first minute shows few markers)
    let mut truth = truth::TruthRun::new(&s, Options::default()).unwrap();
    let state = loop {
        let (_, state, _, _) = truth.next_sample().unwrap().unwrap();
        if state.header.t_sim_ns == 200_000_000_000 {
            break state;
        }
    };
    let (mut a, mut b) = (CameraStep::new(&s).unwrap(), CameraStep::new(&s).unwrap());
    let (_, fa) = a.on_truth(&state, false).unwrap().unwrap();
    let fa = fa.to_vec();
    let (_, fb) = b.on_truth(&state, false).unwrap().unwrap();
    assert_eq!(fa, fb, "a frame is a function of its inputs");
    let mut p = CameraStep::new(&exact).unwrap();
    let (_, fp) = p.on_truth(&state, false).unwrap().unwrap();
    assert!(fa.len() >= 5, "the view shows markers: {fa:?}");
    for f in &fa {
        assert!(f.has_covariance() && f.check().is_ok(), "{f:?}");
        let q = fp
            .iter()
            .find(|x| x.camera == f.camera && x.marker_id == f.marker_id)
            .expect("the projected camera reports it too");
        let e = ((f.u_px - q.u_px).powi(2) + (f.v_px - q.v_px).powi(2)).sqrt();
        assert!(e < 0.3, "{f:?} is {e} px from its projection");
        assert!(
            f.cov_px2[0].sqrt() < 0.2 && f.cov_px2[2].sqrt() < 0.2,
            "{f:?}"
        );
    }
    assert!(fp.iter().all(|f| !f.has_covariance()));
    let audit = a.image_audit().unwrap();
    assert_eq!(audit.frames, [1, 1]);
    assert_eq!(audit.wrong_identity, [0, 0]);
    // the audit's cell size (finite differences of the projection) against the camera's
    // analytic Jacobian of every tag facing each camera, and against the closed form
    // cell · f · cos(incidence) / range, which the off-axis perspective can only enlarge (by
    // at most 1/cos² of the ray's angle from the axis)
    let layout = smsnav_vision::Layout::new(&s.file.target, &s.file.sensors.images);
    let cell_m = layout.tag_size_m / smsnav_vision::fiducials::CELLS as f64;
    let poses = crate::sensors::Poses::of(&state).unwrap();
    let truth = poses.truth();
    let mut rig = smsnav_sensors::CameraRig::new(&s).unwrap();
    rig.prepare(state.header.t_sim_ns, &truth).unwrap();
    let mut checked = 0;
    for c in 0..2 {
        let scene = rig.scene(c, &truth);
        let (intr, _) = rig.intrinsics(c);
        for t in &layout.tags {
            let p = scene.target * t.vertex_body;
            let p_cam = scene
                .camera
                .inverse_transform_point(&nalgebra::Point3::from(p))
                .coords;
            let to_cam = scene.camera.translation.vector - p;
            let view = (scene.target * t.normal_body).dot(&to_cam.normalize());
            if p_cam.z <= 0.0 || view <= 0.05 || intr.project(&p_cam).is_none() {
                continue;
            }
            let r = scene.camera.rotation.inverse() * scene.target;
            let edges = nalgebra::Matrix3x2::from_columns(&[r * t.x_body, r * t.y_body]) * cell_m;
            let analytic = (intr.jacobian(&p_cam) * edges).singular_values().min();
            let numeric = crate::images::cell_px(intr, &scene, t, cell_m);
            assert!(
                (numeric / analytic - 1.0).abs() < 0.02,
                "camera {c} tag {}: {numeric} px by differences, {analytic} px analytic",
                t.tag_id
            );
            let closed = cell_m * intr.fx * view / to_cam.norm();
            let off_axis = p_cam.z / p_cam.norm();
            assert!(
                numeric > 0.98 * closed && numeric < 1.02 * closed / (off_axis * off_axis),
                "camera {c} tag {}: {numeric} px, closed form {closed} px",
                t.tag_id
            );
            checked += 1;
        }
    }
    assert!(checked >= 10, "{checked} tags facing the cameras");
    // a camera outage: no image, no bit in the mask
    let out = scenario(|t| {
        t.replacen(
            "[sensors.cameras.base]",
            "[sensors]\npipeline = \"images\"\n\n[sensors.cameras.base]",
            1,
        ) + "\n[[faults]]\nkind = \"camera_outage\"\ncamera = \"ee\"\nstart_s = 190.0\nend_s = 210.0\n"
    });
    let mut step = CameraStep::new(&out).unwrap();
    let (h, f) = step.on_truth(&state, false).unwrap().unwrap();
    assert_eq!(h.camera_mask, 0b01);
    assert!(f.iter().all(|x| x.camera == 0));
}

/// Image faults, each over its own window: the Sun in the base camera's view, black EE frames,
/// a defocused base camera, a glint beside the target in the EE camera, the EE camera's frame
/// headers corrupted. Expected: no panic, no wrong identity published, each fault's effect
/// rejected and counted (saturated or blurred tags, no features from a black frame, the
/// corrupted frames refused whole: no feature frame), and the frames after the faults as
/// before them.
#[test]
fn image_faults_are_rejected_and_counted_never_published_as_wrong_markers() {
    let faults = "\n[sensors]\npipeline = \"images\"\n\
        [[faults]]\nkind = \"sun_in_view\"\ncamera = \"base\"\nstart_s = 200.0\nend_s = 204.0\n\
        [[faults]]\nkind = \"black_frame\"\ncamera = \"ee\"\nstart_s = 204.0\nend_s = 208.0\n\
        [[faults]]\nkind = \"blurred_frame\"\ncamera = \"base\"\nstart_s = 208.0\nend_s = 212.0\nblur_px = 4.0\n\
        [[faults]]\nkind = \"bright_blob\"\ncamera = \"ee\"\nstart_s = 212.0\nend_s = 216.0\nradius_px = 8.0\n\
        [[faults]]\nkind = \"corrupt_image_header\"\ncamera = \"ee\"\nstart_s = 216.0\nend_s = 218.0\n";
    let s = scenario(|t| t + faults);
    let mut truth = truth::TruthRun::new(&s, Options::default()).unwrap();
    let mut step = CameraStep::new(&s).unwrap();
    let mut per_window = std::collections::BTreeMap::<(u64, u32), usize>::new();
    while let Some(sample) = truth.next_sample() {
        let (_, state, _, _) = sample.unwrap();
        let t = state.header.t_sim_ns;
        if t < 196_000_000_000 {
            continue;
        }
        if t > 220_000_000_000 {
            break;
        }
        if t % 1_000_000_000 == 0 && (216..218).contains(&(t / 1_000_000_000)) {
            assert!(step.on_truth(&state, false).unwrap().is_none(), "at {t}");
            continue;
        }
        if let Some((_, f)) = step.on_truth(&state, false).unwrap() {
            for x in f {
                assert!(x.check().is_ok(), "{x:?}");
                *per_window.entry((t / 4_000_000_000, x.camera)).or_default() += 1;
            }
        }
    }
    let a = step.image_audit().unwrap();
    assert_eq!(a.wrong_identity, [0, 0], "{}", a.report());
    assert_eq!(a.refused_frames, 2, "{}", a.report());
    let n = |w: u64, c: u32| per_window.get(&(w, c)).copied().unwrap_or(0);
    // black EE frames over [204, 208) s: nothing from the EE camera
    assert_eq!(n(51, 1), 0, "{per_window:?}");
    assert!(
        n(49, 1) > 0 && n(55, 1) > 0,
        "the EE camera before and after: {per_window:?}"
    );
    // the defocused base camera over [208, 212) s: its tags are rejected as blurred or not
    // decoded at all, never measured
    assert!(n(52, 0) == 0 || a.blurred_tags[0] > 0, "{per_window:?}");
    assert!(
        n(51, 0) > 0 && n(53, 0) > 0,
        "the base camera before and after"
    );
    // what is measured next to the Sun's glare [200, 204) and the glint [212, 216) stays within
    // its own covariance (the edge model's planar background takes the glare)
    for f in a
        .features
        .iter()
        .filter(|f| (200..216).contains(&(f.t_ns / 1_000_000_000)))
    {
        let [uu, uv, vv] = f.cov_px2;
        let (x, y) = (f.error_px.x, f.error_px.y);
        let d2 = (vv * x * x - 2.0 * uv * x * y + uu * y * y) / (uu * vv - uv * uv);
        assert!(d2 < 20.0, "{f:?}: d² = {d2}");
    }
    eprintln!("{}\n{per_window:?}", a.report());
}

/// Setup: a mid-run frame of the image chain. Expected: its preview holds each camera's image
/// as a JPEG file that decodes to the binned image's size and, at the default quality, to
/// within a DN of the image's 2 × 2 means on average (the recording shows what the extractor
/// read); a frame without images gives an empty preview.
#[test]
fn the_preview_is_each_image_as_a_jpeg_close_to_it() {
    use crate::images::{PREVIEW_BINNING, PREVIEW_QUALITY, RenderStep, preview};
    let s = scenario(|t| t + "\n[sensors]\npipeline = \"images\"\n");
    let mut truth = truth::TruthRun::new(&s, Options::default()).unwrap();
    let state = loop {
        let (_, state, _, _) = truth.next_sample().unwrap().unwrap();
        if state.header.t_sim_ns == 200_000_000_000 {
            break state;
        }
    };
    let mut render = RenderStep::new(&s).unwrap();
    let h = render.due(&state, false).unwrap();
    assert_eq!(h.delivered_mask, 0b11);
    let mut pixels = vec![0u8; h.payload_len()];
    render.render(&state, &h, &mut pixels).unwrap();
    let mut jpeg = Vec::new();
    let p = preview(&h, &pixels, &mut jpeg).unwrap();
    assert_eq!(p.header.seq, h.header.seq);
    assert_eq!(p.jpeg_range(1).end, jpeg.len());
    assert_eq!(smsnav_msgs::validate::validate_preview(&p, &jpeg), Ok(()));
    for c in 0..2 {
        assert_eq!(p.quality[c], PREVIEW_QUALITY as u32);
        let img =
            image::load_from_memory_with_format(&jpeg[p.jpeg_range(c)], image::ImageFormat::Jpeg)
                .unwrap()
                .to_luma8();
        let b = PREVIEW_BINNING;
        assert_eq!(p.binning[c], b);
        assert_eq!(
            [img.width(), img.height()],
            [h.width[c] / b, h.height[c] / b]
        );
        let original = &pixels[h.image_range(c)];
        let w = h.width[c] as usize;
        let mut mad = 0.0;
        for (k, v) in img.as_raw().iter().enumerate() {
            let (x, y) = (k % img.width() as usize * 2, k / img.width() as usize * 2);
            let mean = [0, 1, w, w + 1]
                .iter()
                .map(|d| original[y * w + x + d] as f64)
                .sum::<f64>()
                / 4.0;
            mad += (*v as f64 - mean).abs();
        }
        mad /= img.as_raw().len() as f64;
        assert!(mad < 1.0, "camera {c}: mean |JPEG − 2 × 2 mean| = {mad} DN");
        eprintln!(
            "camera {c}: {} kB, mean |error| {mad:.2} DN",
            p.jpeg_len[c] / 1024
        );
    }
    let mut empty = h;
    (empty.camera_mask, empty.delivered_mask) = (0, 0);
    let q = preview(&empty, &[], &mut jpeg).unwrap();
    assert_eq!((q.jpeg_len, jpeg.len()), ([0, 0], 0));
}
