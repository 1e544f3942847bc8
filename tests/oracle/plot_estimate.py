#!/usr/bin/env python3
"""Figures of one `smsnav estimate` run (the paper's Figs. 6 and 7):

* errors.png: base and EE position (mm) and attitude (deg) error norms over time, with the
  filter's 3-sigma (3 x sqrt of the trace of the block) and the posterior Cramer-Rao bound of its
  model along the truth (3 x sqrt trace), log scale;
* innovations.png: the innovations of every feature over time (px), and the normalized
  autocorrelation of each (camera, marker, axis) series over lags 0-20.

Run as `python3 tests/oracle/plot_estimate.py --dir DIR` (DIR holds estimates.csv,
innovations.csv and bound.csv); own virtual environment, shared with the oracles.
"""

import argparse
import csv
import math
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle_env import ensure_venv  # noqa: E402


def quat_angle_deg(a, b):
    dot = abs(sum(x * y for x, y in zip(a, b)))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def main() -> int:
    ensure_venv(__file__)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dir", required=True)
    args = ap.parse_args()
    d = Path(args.dir)
    rows = list(csv.DictReader(open(d / "estimates.csv")))
    bound = list(csv.DictReader(open(d / "bound.csv")))
    innov = list(csv.DictReader(open(d / "innovations.csv")))
    if not rows or not bound or not innov:
        raise SystemExit(f"{d}: empty outputs")
    t = np.array([float(r["t_s"]) for r in rows])
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for col, (body, s_att, s_pos) in enumerate([("base", 0, 3), ("ee", 12, 15)]):
        pos = np.array([math.dist([float(r[f"{body}_true_r{c}"]) for c in "xyz"],
                                  [float(r[f"{body}_est_r{c}"]) for c in "xyz"]) for r in rows]) * 1e3
        att = np.array([quat_angle_deg([float(r[f"{body}_true_q{c}"]) for c in "xyzw"],
                                       [float(r[f"{body}_est_q{c}"]) for c in "xyzw"]) for r in rows])
        s3p = np.array([math.sqrt(sum(float(r[f"sigma3_{s_pos + k}"]) ** 2 for k in range(3))) for r in rows]) * 1e3
        s3a = np.degrees([math.sqrt(sum(float(r[f"sigma3_{s_att + k}"]) ** 2 for k in range(3))) for r in rows])
        tb = np.array([float(r["t_s"]) for r in bound])
        lim = {k: (np.array([3 * float(r[f"{body}_{k}_pos_m"]) for r in bound]) * 1e3,
                   np.degrees([3 * float(r[f"{body}_{k}_att_rad"]) for r in bound]))
               for k in ("limit", "learn")}
        for row, (err, s3, unit) in enumerate([(pos, s3p, "mm"), (att, s3a, "deg")]):
            ax = axes[row][col]
            ax.semilogy(t, err, lw=0.8, label="error")
            ax.semilogy(t, s3, "k", lw=1.0, label="filter 3σ")
            ax.semilogy(tb, lim["learn"][row], "r--", lw=1.0, label="3σ limit, calibration unknown")
            ax.semilogy(tb, lim["limit"][row], "m:", lw=1.0, label="3σ information limit")
            ax.set_ylabel(f"{body.upper()} {'position' if row == 0 else 'attitude'} error ({unit})")
            ax.grid(True, which="both", alpha=0.3)
            if row == 1:
                ax.set_xlabel("time (s)")
            if row == 0 and col == 0:
                ax.legend(loc="upper right")
    fig.suptitle("USQUE on the default scenario: error norms, filter 3σ and the information limits")
    fig.tight_layout()
    fig.savefig(d / "errors.png", dpi=110)

    series = defaultdict(list)
    for r in innov:
        if r["accepted"] != "1":
            continue
        for axis, nu, s in [(0, "nu_u_px", "s_uu_px2"), (1, "nu_v_px", "s_vv_px2")]:
            series[(r["camera"], r["marker_id"], axis)].append((float(r["t_s"]), float(r[nu]), float(r[s])))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for key, v in sorted(series.items()):
        ts, nu, _ = zip(*v)
        a1.plot(ts, nu, ".", ms=1.5)
        x = np.array(nu) / np.sqrt([s for _, _, s in v])
        if len(x) >= 50:
            x = x - x.mean()
            den = float((x * x).sum())
            lags = range(0, 21)
            a2.plot(list(lags), [float((x[: len(x) - k] * x[k:]).sum()) / den for k in lags], lw=0.6)
    a1.set_xlabel("time (s)")
    a1.set_ylabel("innovation (px)")
    a1.set_title("innovations of every feature component")
    a1.grid(True, alpha=0.3)
    a2.set_xlabel("lag (updates of that feature)")
    a2.set_ylabel("normalized autocorrelation")
    a2.set_title("whiteness: one line per (camera, marker, axis)")
    a2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(d / "innovations.png", dpi=110)
    print(f"figures: {d / 'errors.png'}, {d / 'innovations.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
