"""Mesh intake on damaged copies: does matching a repaired mesh score like the clean one?

For each pair, X is damaged (``_damage.py``: coincident duplicate vertices carrying faces, a
stray component, ~5 % flipped faces, zero-area and vertex-repeating faces, and all four at
once; the file's numbering shuffled, so only the id maps keep the ground truth right), matched
against the clean Y with the default pipeline, and scored against the ground truth re-numbered
into the damaged file. The table lists what intake reported, the primary's Eq. 30 error (and
the dense error when the pipeline has a dense map) of the clean and of the damaged run, and the
change. Target: every change within 0.005·√area. The control ``none`` changes only the
numbering: the FPS start (drawn from the seed among the vertex ids) and so the sample set
change with it, which moves the sample-level error by itself.

Run: ``cd benchmarks && python intake.py [--quick] [--time-limit 60]`` (needs the shared meshes).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
from _damage import KINDS, damage

import qapcorr
from qapcorr.correspondence.evaluation import GroundTruth, evaluate_match, load_vts
from qapcorr.shapes.mesh import load_mesh

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"
PAIRS = [("tosca_r5k", "cat0", "cat1"), ("tosca_r5k", "michael0", "michael1"),
         ("tosca", "wolf0", "wolf1")]


def _truth(folder: str, a: str, b: str) -> tuple[np.ndarray, np.ndarray]:
    """0-based ids of the clean files, row k of X <-> row k of Y."""
    if folder == "tosca":
        n = load_mesh(SHARED / folder / f"{a}.off").n_original
        return np.arange(n), np.arange(n)
    c = SHARED / folder / "corres"
    return load_vts(c / f"{a}.vts"), load_vts(c / f"{b}.vts")


def _score(x_path, y_path, ids_x, ids_y, cfg) -> tuple[dict, object]:
    r = qapcorr.match_shapes(x_path, y_path, cfg)
    gt = GroundTruth.from_pairs(r.x.mesh, r.y.mesh, ids_x, ids_y)
    evaluate_match(r, gt)
    p = r.primary
    return {"error": p.scores["geodesic_error"], "dense": p.scores.get("dense_error")}, r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one pair, two kinds")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kinds", default=None, help="comma-separated damage kinds (default: all, "
                    "with the control 'none')")
    args = ap.parse_args()
    if not (SHARED / "tosca_r5k").is_dir():
        print(f"shared meshes not found under {SHARED}", file=sys.stderr)
        return 2
    fields = {f.name for f in dataclasses.fields(qapcorr.MatchConfig)}
    cfg = qapcorr.MatchConfig(time_limit=args.time_limit, progress=False,
                              **({"dense": True} if "dense" in fields else {}))
    ap_kinds = ("none", *KINDS[:-1])  # the undamaged, renumbered control first
    pairs, kinds = (PAIRS[:1], ("none", "all")) if args.quick else (PAIRS, ap_kinds)
    if args.kinds:
        kinds = tuple(args.kinds.split(","))
    print(f"qapcorr intake on damaged X (shuffled numbering), default pipeline, "
          f"IQP limit {args.time_limit:g} s; errors in √area")
    print("| pair | damage | intake report | error clean | error damaged | Δ | dense clean | "
          "dense damaged | Δ dense |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    worst = {"sample": 0.0, "dense": 0.0}
    with tempfile.TemporaryDirectory(prefix="qapcorr-intake-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for folder, a, b in pairs:
            x, y = SHARED / folder / f"{a}.off", SHARED / folder / f"{b}.off"
            ids_x, ids_y = _truth(folder, a, b)
            clean, _ = _score(x, y, ids_x, ids_y, cfg)
            for kind in kinds:
                text, old_to_new = damage(x, kind, seed=args.seed, shuffle=True)
                path = Path(tmp) / f"{a}-{kind}.off"
                path.write_text(text)
                dam, r = _score(path, y, old_to_new[ids_x], ids_y, cfg)
                d = dam["error"] - clean["error"]
                dd = (None if dam["dense"] is None or clean["dense"] is None
                      else dam["dense"] - clean["dense"])
                worst["sample"] = max(worst["sample"], abs(d))
                worst["dense"] = max(worst["dense"], abs(dd or 0.0))
                fmt = (lambda v: "–" if v is None else f"{v:.4f}")  # noqa: E731
                print(f"| {folder}/{a}-{b} | {kind} | {r.x.mesh.report.summary()} | "
                      f"{clean['error']:.4f} | {dam['error']:.4f} | {d:+.4f} | "
                      f"{fmt(clean['dense'])} | {fmt(dam['dense'])} | "
                      f"{'–' if dd is None else f'{dd:+.4f}'} |", flush=True)
    print(f"largest change: dense {worst['dense']:.4f}·√area (goal ≤ 0.005), sample-level "
          f"{worst['sample']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
