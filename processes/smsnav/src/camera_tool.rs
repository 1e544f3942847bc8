//! `smsnav camera-project`: the camera model behind a JSON interface, for the OpenCV oracle.
//! Thin: parsing and printing only; the numbers come from `smsnav-sensors`.

use anyhow::Context as _;
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use smsnav_runtime::ProcessError;
use smsnav_sensors::Intrinsics;
use std::io::Read;

/// Conventions of the JSON interface (shown in --help).
pub const CONVENTIONS: &str = r#"Input (stdin): {"cases": [{"fx", "fy", "cx", "cy": px, "distortion": [k1, k2, p1, p2, k3],
  "size_px": [w, h], "rvec": [3] (rotation vector, rad), "tvec": [3] (m),
  "points": [[x, y, z], ...] (m)}]}
  A point p is seen at p_cam = R(rvec) p + tvec in the camera frame (OpenCV's projectPoints
  convention: z along the boresight, x right, y down, pixel (0, 0) at the top-left corner).
Output: {"results": [{"uv": [[u, v] | null, ...], "jacobian": [[[du/dx, du/dy, du/dz],
  [dv/dx, dv/dy, dv/dz]] | null, ...]}]}: pixels and ∂(u, v)/∂p_cam (px/m; equal to
  OpenCV's ∂(u, v)/∂tvec); null for points at or behind the image plane."#;

#[derive(clap::Args)]
#[command(after_long_help = CONVENTIONS)]
pub struct CameraArgs {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion: [f64; 5],
    size_px: [u32; 2],
    rvec: [f64; 3],
    tvec: [f64; 3],
    points: Vec<[f64; 3]>,
}

#[derive(Serialize)]
struct Output {
    results: Vec<CaseOut>,
}

#[derive(Serialize)]
struct CaseOut {
    uv: Vec<Option<[f64; 2]>>,
    jacobian: Vec<Option<[[f64; 3]; 2]>>,
}

pub fn run(_: &CameraArgs) -> Result<(), ProcessError> {
    let mut text = String::new();
    std::io::stdin()
        .read_to_string(&mut text)
        .context("reading stdin")?;
    let input: Input = serde_json::from_str(&text)
        .map_err(|e| ProcessError::BadInput(format!("input JSON: {e}")))?;
    let results = input
        .cases
        .iter()
        .map(|c| {
            let cam = Intrinsics {
                fx: c.fx,
                fy: c.fy,
                cx: c.cx,
                cy: c.cy,
                distortion: c.distortion,
                size_px: c.size_px,
            };
            let r = Rotation3::from_scaled_axis(Vector3::from(c.rvec));
            let t = Vector3::from(c.tvec);
            let cam_points: Vec<Vector3<f64>> =
                c.points.iter().map(|p| r * Vector3::from(*p) + t).collect();
            CaseOut {
                uv: cam_points
                    .iter()
                    .map(|p| cam.project(p).map(|uv| [uv.x, uv.y]))
                    .collect(),
                jacobian: cam_points
                    .iter()
                    .map(|p| {
                        (p.z > 0.0).then(|| {
                            let j = cam.jacobian(p);
                            [
                                [j[(0, 0)], j[(0, 1)], j[(0, 2)]],
                                [j[(1, 0)], j[(1, 1)], j[(1, 2)]],
                            ]
                        })
                    })
                    .collect(),
            }
        })
        .collect();
    println!(
        "{}",
        serde_json::to_string(&Output { results }).context("serializing")?
    );
    Ok(())
}
