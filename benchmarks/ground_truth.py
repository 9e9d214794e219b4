"""Consistency of the shared tosca_r5k ground truth (``.vts`` / ``.sym.vts``), and what it does to
the scores.

For every shape S of a class and each of its two files, the rows whose
:func:`~qapcorr.correspondence.evaluation.row_consistency` is
above ``--threshold`` against *both* other shapes
of the class (the direct files of the other two as X): rows where S's file, not a pose pair, is
at fault. Then, for every pair with Y = a shape with flagged rows, the benchmark's match
(``match_shapes`` defaults, seed 0) scored with every row and without the flagged ones.

Run: ``python benchmarks/ground_truth.py [--threshold 0.3] [--no-match]``; needs the shared data.
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np
from _harness import SHARED

from qapcorr.correspondence.evaluation import GroundTruth, load_vts, pair_errors, row_consistency
from qapcorr.shapes.mesh import from_original_ids, load_mesh

CLASSES = {"cat": ("cat0", "cat1", "cat2"), "michael": ("michael0", "michael1", "michael2")}


def flagged(d, shapes, threshold: float) -> dict[tuple[str, str], np.ndarray]:
    meshes = {s: load_mesh(d / f"{s}.off") for s in shapes}
    out = {}
    for s in shapes:
        for suffix in (".vts", ".sym.vts"):
            sets, medians = [], []
            for o in shapes:
                if o == s:
                    continue
                sc = row_consistency(meshes[o], meshes[s], load_vts(d / "corres" / f"{o}.vts"),
                                     load_vts(d / "corres" / f"{s}{suffix}"), seed=1)
                sets.append(sc > threshold)
                medians.append(float(np.nanmedian(sc)))
            bad = np.flatnonzero(np.logical_and(*sets))
            out[(s, suffix)] = bad
            print(f"{s}{suffix:<9} median row score {min(medians):.3f}-{max(medians):.3f}; rows "
                  f"above {threshold:g} against both others: {bad.size}", flush=True)
    return out


def rescore(d, bad, x: str, y: str) -> None:
    from qapcorr.correspondence.pipeline import match_shapes

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = match_shapes(d / f"{x}.off", d / f"{y}.off", seed=0)
    rows = np.asarray(r.x.samples.distances[: r.params["n_x"]], dtype=float)
    for a, suffix in ((r.primary, ".vts"), (r.symmetric, ".sym.vts")):
        if a is None:
            continue
        ix, iy = load_vts(d / "corres" / f"{x}.vts"), load_vts(d / "corres" / f"{y}{suffix}")
        keep = np.setdiff1d(np.arange(ix.size), bad[(y, suffix)])
        v = from_original_ids(r.y.mesh, a.pairs[:, 1])
        e = [pair_errors(rows, v, GroundTruth.from_pairs(r.x.mesh, r.y.mesh, ix[k], iy[k]))
             / r.x.sqrt_area for k in (slice(None), keep)]
        print(f"{x}-{y} {a.kind:<9} error with every row {np.nanmean(e[0]):.4f} (worst point "
              f"{np.nanmax(e[0]):.3f}); without {y}{suffix}'s {bad[(y, suffix)].size} flagged "
              f"rows {np.nanmean(e[1]):.4f} (worst {np.nanmax(e[1]):.3f})", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threshold", type=float, default=0.3)
    ap.add_argument("--no-match", action="store_true", help="only the row check")
    args = ap.parse_args(argv)
    d = SHARED / "meshes" / "tosca_r5k"
    if not (d / "corres").is_dir():
        print(f"shared tosca_r5k data not found under {d}", file=sys.stderr)
        return 2
    print(f"$ python benchmarks/ground_truth.py {' '.join(argv or sys.argv[1:])}".rstrip())
    for shapes in CLASSES.values():
        bad = flagged(d, shapes, args.threshold)
        if args.no_match:
            continue
        for i, x in enumerate(shapes):
            for y in shapes[i + 1:]:
                if bad[(y, ".vts")].size or bad[(y, ".sym.vts")].size:
                    rescore(d, bad, x, y)
    return 0


if __name__ == "__main__":
    sys.exit(main())
