#!/usr/bin/env python3
"""The paper's Fig. 5 for a scenario: visible markers per camera over time, from the CSV of
`smsnav visibility` (one row per camera frame). Run as
`python3 tests/oracle/plot_visibility.py --csv visibility.csv --png fig5.png` (own virtual
environment, shared with the oracles)."""

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle_env import ensure_venv  # noqa: E402


def main() -> int:
    ensure_venv(__file__)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--csv", required=True)
    ap.add_argument("--png", required=True)
    args = ap.parse_args()
    rows = list(csv.DictReader(open(args.csv)))
    if not rows:
        raise SystemExit(f"{args.csv}: no rows")
    t = [float(r["t_s"]) for r in rows]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for ax, cam, label in [(axes[0], "base", "base camera"), (axes[1], "ee", "end-effector camera")]:
        ax.step(t, [int(r[f"{cam}_visible"]) for r in rows], where="post", color="tab:blue", label="visible")
        for reason, colour in [("Unlit", "tab:orange"), ("FaceTurnedAway", "tab:gray"), ("OccludedByArm", "tab:red")]:
            key = f"{cam}_{reason}"
            if key in rows[0]:
                ax.step(t, [int(r[key]) for r in rows], where="post", color=colour, alpha=0.6, lw=0.8, label=reason)
        ax.set_ylabel(f"markers\n({label})")
        ax.set_ylim(-0.3, 8.3)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[1].set_xlabel("time [s]")
    fig.suptitle("Visible target markers per camera (cf. Faraco et al., Fig. 5)")
    fig.tight_layout()
    Path(args.png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=110)
    print(f"visibility plot: {args.png} ({len(rows)} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
