#!/usr/bin/env python3
"""Oracle test: smsnav's camera model against OpenCV's projectPoints (PyPI
`opencv-python-headless`).

For both default cameras (with and without radial-tangential distortion) and hundreds of random
poses and points in front of them, `smsnav camera-project` must give the same pixels as
cv2.projectPoints and the same ∂(u, v)/∂p_cam as the tvec columns of OpenCV's Jacobian, to
1e-12 relative (measured: <= 6e-16). A missing result or a non-finite value fails. Run as `python3 tests/oracle/opencv_oracle.py --smsnav PATH` (own virtual
environment, shared with the Pinocchio oracle).
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle_env import ensure_venv  # noqa: E402

TOL = 1e-12  # measured worst: 6e-16 (README)


def main() -> int:
    ensure_venv(__file__)
    import cv2
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--smsnav", required=True)
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--seed", type=int, default=20261213)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    cameras = [  # the default scenario's base and EE cameras
        dict(fx=1662.8, fy=1662.8, cx=960.0, cy=600.0),
        dict(fx=2637.6, fy=2637.6, cx=960.0, cy=600.0),
    ]
    distortions = [[0.0] * 5, [-0.12, 0.03, 4e-4, -6e-4, -0.004]]
    cases = []
    for _ in range(args.cases):
        cam = cameras[rng.integers(2)]
        dist = distortions[rng.integers(2)]
        # a pose that keeps the points in front of the camera: 8–25 m ahead
        rvec = rng.normal(scale=0.5, size=3)
        points = rng.uniform(-1.5, 1.5, size=(8, 3))
        tvec = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(8, 25)])
        cases.append(dict(**cam, distortion=dist, size_px=[1920, 1200], rvec=rvec.tolist(), tvec=tvec.tolist(),
                          points=points.tolist()))
    proc = subprocess.run([args.smsnav, "camera-project"], input=json.dumps({"cases": cases}),
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"smsnav camera-project failed:\n{proc.stderr}")
    results = json.loads(proc.stdout)["results"]
    if len(results) != len(cases):  # zip() would silently drop what the tool did not return
        raise SystemExit(f"{len(results)} results for {len(cases)} cases")
    worst_uv = worst_j = 0.0

    def rel(ours, ref):
        ours, ref = np.asarray(ours, float), np.asarray(ref, float)
        if ours.shape != ref.shape or not (np.all(np.isfinite(ours)) and np.all(np.isfinite(ref))):
            raise SystemExit(f"bad result: shape {ours.shape} vs {ref.shape}, or a non-finite value")
        return float(np.max(np.abs(ours - ref)) / np.max(np.abs(ref)))

    for case, res in zip(cases, results):
        K = np.array([[case["fx"], 0, case["cx"]], [0, case["fy"], case["cy"]], [0, 0, 1.0]])
        uv, jac = cv2.projectPoints(np.array(case["points"]), np.array(case["rvec"]), np.array(case["tvec"]), K,
                                    np.array(case["distortion"]))
        uv = uv.reshape(-1, 2)
        n = len(case["points"])
        if len(res["uv"]) != n or len(res["jacobian"]) != n:
            raise SystemExit(f"{len(res['uv'])} pixels, {len(res['jacobian'])} Jacobians for {n} points")
        for k, (ours_uv, ours_j) in enumerate(zip(res["uv"], res["jacobian"])):
            worst_uv = max(worst_uv, rel(ours_uv, uv[k]))
            j_cv = jac[2 * k:2 * k + 2, 3:6]  # columns: rvec (3), tvec (3), f, c, distortion
            worst_j = max(worst_j, rel(ours_j, j_cv))
    failed = 0
    for name, err in [("pixels", worst_uv), ("jacobian d(u,v)/dp_cam", worst_j)]:
        ok = err <= TOL
        failed += not ok
        print(f"oracle opencv {name:22s} max relative difference {err:.2e} over {args.cases * 8} points: "
              f"{'ok' if ok else 'FAIL'}", flush=True)
    print(f"opencv oracle: {2 - failed} checks ok, {failed} failed (tolerance {TOL:g}, OpenCV {cv2.__version__})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
