"""Reads a run's Rerun recording back with the Python SDK (rerun-sdk 0.36.3, independent of
the Rust writer) and checks it against the estimates the estimator published.

    check_recording.py --rrd run.rrd [run.1.rrd ...] [--no-footer K ...]
                       [--estimates estimates.csv] [--grp-rad-per-unit 1.0] [--json out.json]

- every segment passes `rerun rrd verify` (`--check-footers=false` only for the segments
  named by --no-footer: a deliberately killed logger's);
- the error and 3σ series hold exactly one row per published estimate over all segments
  together (no estimate lost, none duplicated) and their values are the published ones:
  3σ = `sigma3_k` of estimates.csv, position errors = truth − estimate, in mm;
- every segment carries the default blueprint with the views the logger promises, its 3D view
  opening on an eye that sees the target (the LVLH origin) within 40° of its look direction
  (the default layout's view spans ≈ ±54° across) from closer than 20 m (not the viewer's default: the whole
  scene framed, the target a speck in a corner).
Exit 1 with the reasons on failure.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle_env import ensure_venv  # noqa: E402

ensure_venv(__file__)

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
from collections import defaultdict  # noqa: E402

import pyarrow as pa  # noqa: E402
import rerun as rr  # noqa: E402

VIEWS = [
    "3D scene (LVLH)",
    "base camera",
    "EE camera",
    "base position error (mm)",
    "base attitude error (deg)",
    "EE position error (mm)",
    "EE attitude error (deg)",
    "NIS",
    "visible markers",
    "events",
]


def rerun_cli() -> str:
    exe = Path(sys.prefix) / "bin" / "rerun"
    return str(exe) if exe.exists() else (shutil.which("rerun") or "rerun")


def verify(path: str, footer: bool) -> str | None:
    cmd = [rerun_cli(), "rrd", "verify", path]
    if not footer:
        cmd.insert(3, "--check-footers=false")
    env = dict(os.environ, RERUN_ANALYTICS="false")
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    if r.returncode != 0:
        return f"rerun rrd verify {path}: exit {r.returncode}: {r.stderr.strip()[-800:]}"
    return None


def ns_column(batch: pa.RecordBatch, name: str) -> list[int]:
    col = batch.column(batch.schema.get_field_index(name))
    return col.cast(pa.int64()).to_pylist()


def series(paths: list[str], prefix: str) -> dict[str, list[tuple[int, list[float]]]]:
    """entity -> [(sim_time ns, values)] over every segment, for entities under prefix."""
    out: dict[str, list[tuple[int, list[float]]]] = defaultdict(list)
    for p in paths:
        for ch in rr.experimental.RrdReader(p).stream():
            if not ch.entity_path.startswith(prefix) or ch.is_static:
                continue
            b = ch.to_record_batch()
            if "Scalars:scalars" not in b.schema.names or "sim_time" not in b.schema.names:
                continue
            ts = ns_column(b, "sim_time")
            vals = b.column(b.schema.get_field_index("Scalars:scalars")).to_pylist()
            out[ch.entity_path].extend(zip(ts, vals))
    return out


def images(paths: list[str]) -> dict[str, int]:
    """Camera view -> JPEG images logged (the image chain's previews), each checked to be a
    JPEG file."""
    out: dict[str, int] = defaultdict(int)
    for p in paths:
        for ch in rr.experimental.RrdReader(p).stream():
            if not (ch.entity_path.startswith("/world/cameras/") and ch.entity_path.endswith("/image")):
                continue
            b = ch.to_record_batch()
            col = next((n for n in b.schema.names if n.endswith(":blob")), None)
            if col is None:
                continue
            for v in b.column(b.schema.get_field_index(col)).to_pylist():
                if v is None:
                    continue
                blob = bytes(v[0] if isinstance(v, list) and v and isinstance(v[0], (list, bytes)) else v)
                if blob[:2] != b"\xff\xd8":
                    raise SystemExit(f"{ch.entity_path}: an image that is not a JPEG file")
                out[ch.entity_path.split("/")[3]] += 1
    return dict(out)


def blueprint_names(path: str) -> set[str]:
    """Display names of the views (and containers) of the file's blueprints."""
    reader = rr.experimental.RrdReader(path)
    names: set[str] = set()
    for store in reader.blueprints():
        for ch in reader.stream(store=store):
            b = ch.to_record_batch()
            for name in b.schema.names:
                if name.endswith(":display_name"):
                    for v in b.column(b.schema.get_field_index(name)).to_pylist():
                        names.update(x for x in (v if isinstance(v, list) else [v]) if isinstance(x, str))
    return names


def eye_of_3d_view(path: str) -> tuple[list[float], list[float]] | None:
    """(position, look_target) of the blueprint's 3D view "3D scene (LVLH)", if it sets them."""
    reader = rr.experimental.RrdReader(path)
    views: dict[str, str] = {}
    eyes: dict[str, tuple[list[float], list[float]]] = {}
    for store in reader.blueprints():
        for ch in reader.stream(store=store):
            b = ch.to_record_batch()
            col = lambda n: b.column(b.schema.get_field_index(n)).to_pylist()  # noqa: E731
            path_ = str(ch.entity_path)
            if "ViewBlueprint:display_name" in b.schema.names and "ViewBlueprint:class_identifier" in b.schema.names:
                if col("ViewBlueprint:class_identifier")[0] == ["3D"]:
                    views[col("ViewBlueprint:display_name")[0][0]] = path_
            if "EyeControls3D:position" in b.schema.names and "EyeControls3D:look_target" in b.schema.names:
                eyes[path_.rsplit("/", 1)[0]] = (col("EyeControls3D:position")[0][0], col("EyeControls3D:look_target")[0][0])
    view = views.get("3D scene (LVLH)")
    return eyes.get(view) if view else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rrd", nargs="+", required=True)
    ap.add_argument("--no-footer", nargs="*", type=int, default=[], help="segment indices written by a killed logger")
    ap.add_argument("--estimates", help="estimates.csv of the same run (smsnav estimate)")
    ap.add_argument("--json", help="write what was found here")
    args = ap.parse_args()
    problems: list[str] = []

    for k, p in enumerate(args.rrd):
        msg = verify(p, footer=k not in args.no_footer)
        if msg:
            problems.append(msg)
        missing = [v for v in VIEWS if v not in blueprint_names(p)]
        if missing:
            problems.append(f"{p}: blueprint lacks the views {missing}")
        eye = eye_of_3d_view(p)
        if eye is None:
            problems.append(f"{p}: the 3D view sets no eye (EyeControls3D position and look_target)")
        else:
            pos, look = eye
            to_look = [a - b for a, b in zip(look, pos)]
            to_target = [-x for x in pos]
            dot = sum(a * b for a, b in zip(to_look, to_target))
            na, nb = (sum(x * x for x in v) ** 0.5 for v in (to_look, to_target))
            angle = math.degrees(math.acos(max(-1.0, min(1.0, dot / (na * nb)))))
            if angle > 40.0 or nb > 20.0:
                problems.append(
                    f"{p}: the 3D view's eye sees the target {angle:.1f}° off its look direction from {nb:.1f} m (allowed ≤ 40°, < 20 m)"
                )

    found = series(args.rrd, "/errors/")
    nis = series(args.rrd, "/nis")
    rows = found.get("/errors/base/position", [])
    times = [t for t, _ in rows]
    dup = sorted({t for t in times if times.count(t) > 1}) if len(times) < 5000 else []
    if len(times) != len(set(times)):
        problems.append(f"duplicated estimate rows: {len(times) - len(set(times))} (e.g. at {dup[:5]} ns)")
    report = {
        "segments": len(args.rrd),
        "rows": len(rows),
        "distinct_times": len(set(times)),
        "entities": len(found),
        "nis_rows": sum(len(v) for v in nis.values()),
        "images": images(args.rrd),
    }
    widths = {e: len(v[0][1]) for e, v in found.items() if v}
    for e, w in widths.items():
        if w != 9:
            problems.append(f"{e}: {w} values per row, expected [x, y, z, +3σ x, y, z, −3σ x, y, z]")
    if args.estimates:
        with open(args.estimates) as f:
            ref = list(csv.DictReader(f))
        ref_t = [round(float(r["t_s"]) * 1e9) for r in ref]
        report["published"] = len(ref)
        got = {t: v for t, v in rows}
        missing = [t for t in ref_t if t not in got]
        extra = sorted(set(got) - set(ref_t))
        if missing:
            problems.append(f"{len(missing)} published estimates missing from the recording (first at {missing[:3]} ns)")
        if extra:
            problems.append(f"{len(extra)} rows that no estimate was published for (first at {extra[:3]} ns)")
        worst = 0.0
        comps = [("base", 0, 3, "rx"), ("base", 1, 4, "ry"), ("base", 2, 5, "rz"),
                 ("ee", 0, 15, "rx"), ("ee", 1, 16, "ry"), ("ee", 2, 17, "rz")]
        for body, axis, k, col in comps:
            got_b = {t: v for t, v in found.get(f"/errors/{body}/position", [])}
            for r, t in zip(ref, ref_t):
                if t not in got_b:
                    continue
                v = got_b[t]
                err, plus, minus = v[axis], v[3 + axis], v[6 + axis]
                want_err = (float(r[f"{body}_true_{col}"]) - float(r[f"{body}_est_{col}"])) * 1e3
                want_s3 = float(r[f"sigma3_{k}"]) * 1e3
                d = max(abs(err - want_err), abs(plus - want_s3), abs(minus + want_s3))
                scale = max(1.0, abs(want_err), abs(want_s3))
                worst = max(worst, d / scale)
        report["worst_relative_difference"] = worst
        if worst > 1e-9:
            problems.append(f"recorded errors/3σ differ from the published estimates by {worst:.3e} (relative)")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    print(json.dumps(report))
    for p in problems:
        print(f"FAIL: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
