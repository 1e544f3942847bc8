#!/usr/bin/env python3
"""Figures of a Monte-Carlo campaign (`smsnav campaign run|merge|resume` output directory).

* ensemble_base.png, ensemble_ee.png (the paper's Fig. 8): per error component, the ensemble
  ±3σ about the ensemble mean error (red) against the mean filter ±3σ (black);
* errors.png (the paper's Figs. 6-7, over the ensemble): ensemble RMS of the base and EE
  position and attitude error norms with the mean filter 3σ of the norm, log scale;
* consistency.png: average NEES with its chi-square 95 % band, average NIS over its degrees of
  freedom with its band, share of runs inside ±3σ per quantity, runs flagged inconsistent;
* runs.png: per-run steady-state RMS (last 200 s) across the runs, with the kinematic
  reconstruction of the EE and, with --compare, other campaigns (e.g. the UKF).

The visible markers of the scenario (the paper's Fig. 5) are drawn by
tests/oracle/plot_visibility.py from `smsnav visibility`.

Run as `python3 scripts/plot_campaign.py DIR [--compare DIR ...] [--out FIGDIR]` (own virtual
environment, the test oracles' one).
"""

import argparse
import csv
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "oracle"))
from oracle_env import ensure_venv  # noqa: E402

QUANTITIES = [("att", "attitude", "deg"), ("pos", "position", "mm"),
              ("rate", "rate", "deg/s"), ("vel", "velocity", "mm/s")]


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no rows")
    return rows


def main() -> int:
    ensure_venv(__file__)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="campaign directory (stats.csv, runs.csv, manifest.json)")
    ap.add_argument("--compare", nargs="*", default=[], help="other campaign directories for runs.png")
    ap.add_argument("--out", help="figure directory (default: DIR)")
    args = ap.parse_args()
    d = Path(args.dir)
    out = Path(args.out or d)
    out.mkdir(parents=True, exist_ok=True)
    stats = read_csv(d / "stats.csv")
    manifest = json.loads((d / "manifest.json").read_text())
    n_runs = manifest["runs_here"]
    variant = manifest["variant"].upper()
    rad_per_grp = manifest["rad_per_grp"]
    factor = {"att": math.degrees(rad_per_grp), "pos": 1e3, "rate": math.degrees(1.0), "vel": 1e3}
    t = np.array([float(r["t_s"]) for r in stats])

    def col(name):
        return np.array([float(r[name]) for r in stats])

    for body, title in [("base", "base"), ("ee", "end-effector")]:
        fig, axes = plt.subplots(4, 3, figsize=(14, 11), sharex=True)
        for qi, (q, qname, unit) in enumerate(QUANTITIES):
            for ai, a in enumerate("xyz"):
                k = factor[q]
                name = f"{body}_{q}_{a}"
                m = col(f"mean_{name}") * k
                e3 = 3 * col(f"ens_sigma_{name}") * k
                f3 = 3 * col(f"filter_sigma_{name}") * k
                ax = axes[qi][ai]
                ax.plot(t, m + e3, "r", lw=0.8, label="ensemble mean ± 3σ")
                ax.plot(t, m - e3, "r", lw=0.8)
                ax.plot(t, m, "r:", lw=0.6)
                ax.plot(t, f3, "k", lw=0.8, label="mean filter ±3σ")
                ax.plot(t, -f3, "k", lw=0.8)
                lim = np.nanpercentile(np.abs(np.concatenate([m + e3, m - e3, f3])), 99.5)
                ax.set_ylim(-1.2 * lim, 1.2 * lim)
                ax.set_title(f"{qname} {a} ({unit})", fontsize=9)
                ax.grid(alpha=0.3)
                if qi == 3:
                    ax.set_xlabel("time (s)")
        axes[0][0].legend(fontsize=8, loc="upper right")
        fig.suptitle(f"{title}: ensemble vs filter 3σ over {n_runs} runs ({variant}; the paper's Fig. 8)")
        fig.tight_layout()
        fig.savefig(out / f"ensemble_{body}.png", dpi=90)
        plt.close(fig)

    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for ci, body in enumerate(["base", "ee"]):
        for ri, (q, unit) in enumerate([("pos", "mm"), ("att", "deg")]):
            k = factor[q]
            rms = np.sqrt(sum(col(f"mean_{body}_{q}_{a}") ** 2 + col(f"ens_sigma_{body}_{q}_{a}") ** 2
                              for a in "xyz")) * k
            f3 = 3 * np.sqrt(sum(col(f"filter_sigma_{body}_{q}_{a}") ** 2 for a in "xyz")) * k
            ax = axes[ri][ci]
            ax.semilogy(t, rms, "C0", lw=0.9, label="ensemble RMS of ‖error‖")
            ax.semilogy(t, f3, "k", lw=0.9, label="mean filter 3σ of ‖error‖")
            ax.set_title(f"{'base' if body == 'base' else 'EE'} {'position' if q == 'pos' else 'attitude'} ({unit})")
            ax.grid(alpha=0.3, which="both")
            if ri == 1:
                ax.set_xlabel("time (s)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"errors over {n_runs} runs ({variant})")
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=90)
    plt.close(fig)

    fig, axes = plt.subplots(4, 1, figsize=(12, 11), sharex=True)
    ax = axes[0]
    ax.plot(t, col("nees"), "C0", lw=0.7, label="average NEES (24 states)")
    ax.plot(t, col("nees_lo"), "k--", lw=0.7, label="χ² 95 % band")
    ax.plot(t, col("nees_hi"), "k--", lw=0.7)
    inside = np.mean((col("nees") >= col("nees_lo")) & (col("nees") <= col("nees_hi")))
    ax.set_title(f"average NEES: inside its band on {100 * inside:.1f} % of the steps")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    ax = axes[1]
    upd = col("nis_runs") > 0
    dof = col("nis_dof")[upd]
    ax.plot(t[upd], col("nis")[upd] / dof, "C1.", ms=2, label="average NIS / dof")
    ax.plot(t[upd], col("nis_lo")[upd] / dof, "k--", lw=0.6, label="χ² 95 % band / dof")
    ax.plot(t[upd], col("nis_hi")[upd] / dof, "k--", lw=0.6)
    ax.set_title("average NIS over its degrees of freedom")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[2]
    for body, style in [("base", "-"), ("ee", "--")]:
        for qi, (q, qname, _) in enumerate(QUANTITIES):
            share = np.mean([col(f"inside3_{body}_{q}_{a}") for a in "xyz"], axis=0)
            ax.plot(t, 100 * share, style, color=f"C{qi}", lw=0.7, label=f"{body} {qname}")
    ax.axhline(99.73, color="k", lw=0.6, ls=":")
    ax.set_ylim(0, 102)
    ax.set_title("runs inside ±3σ (%), mean over the axes (dotted: 99.73 %)")
    ax.legend(fontsize=7, ncol=4)
    ax.grid(alpha=0.3)
    ax = axes[3]
    ax.plot(t, col("inconsistent"), "C3", lw=0.8)
    ax.set_title("runs flagged inconsistent (the filter's divergence alarm)")
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "consistency.png", dpi=90)
    plt.close(fig)

    fig, axes = plt.subplots(1, 4, figsize=(15, 4))
    sets = []
    for cdir in [d] + [Path(c) for c in args.compare]:
        rows = [r for r in read_csv(cdir / "runs.csv") if r["status"] == "ok"]
        name = json.loads((cdir / "manifest.json").read_text())["variant"].upper()
        sets.append((name, [[float(r[c]) for r in rows] for c in
                            ["base_rms_mm", "base_rms_deg", "ee_rms_mm", "ee_rms_deg"]]))
        if cdir == d and name == "USQUE":
            sets.append(("kinematic", [[], [], [float(r["kin_ee_rms_mm"]) for r in rows],
                                       [float(r["kin_ee_rms_deg"]) for r in rows]]))
    for i, title in enumerate(["base position (mm)", "base attitude (deg)", "EE position (mm)",
                               "EE attitude (deg)"]):
        data = [(n, v[i]) for n, v in sets if v[i]]
        axes[i].boxplot([v for _, v in data], tick_labels=[n for n, _ in data], showfliers=True)
        axes[i].set_yscale("log")
        axes[i].set_title(title, fontsize=10)
        axes[i].grid(alpha=0.3, which="both")
    fig.suptitle("steady-state RMS per run (last 200 s)")
    fig.tight_layout()
    fig.savefig(out / "runs.png", dpi=90)
    plt.close(fig)
    print(f"figures in {out}: ensemble_base.png, ensemble_ee.png, errors.png, consistency.png, runs.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
