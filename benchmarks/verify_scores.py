"""Which score tells a right map from a wrong one: every candidate of the verification, scored.

For each shared pair with a mirrored ground truth (``--sets``: ``faust``, ``noniso``, ``r5k``;
see ``dense.py``), ``qapcorr.match_shapes(..., time_budget=None)`` with the defaults, and then
*every* candidate map (each hypothesis's seed extended with each orientation, duplicates
dropped) converted on every vertex and scored against the direct and the mirrored truth
(dense error, ZoomOut / BCICP protocol, a seeded subset of ``--max-rows`` rows). Each rule below
then picks one map per face orientation -- the preserving one against the direct truth, the
reversing one against the mirrored -- and a pick is right when its error is within 0.005
√area of the best candidate of that orientation (the oracle):

``score, then dense coverage``  the pipeline's (``verify.select``): of the ``FINALISTS``
                    best by ``score`` (within ``FINALIST_RANGE`` of the best), the map
                    covering the most of Y
``score``           the verification's ranking figure alone (``MapScores.score``)
``commutativity``, ``distortion``, ``-coverage``   one figure alone
``-dense coverage`` the fraction of Y's area hit by the map on every vertex
``no sign-free``    ``score`` among the candidates of the signed hypotheses only
``wks30``, ``wks60``  the wave kernel signature's mean relative change along the map (30 or
                    60 eigenpairs), on the iteration points, and its products with ``score``
``hks30``           the same for the heat kernel signature
``orth``            ``‖CᵀC − I‖`` of the final functional map

Run: ``python benchmarks/verify_scores.py`` (every set), ``--sets faust --pairs "faust
tr_reg_000-tr_reg_004"``, ``--dense-method zoomout`` (one map per seed, as in the paper's
pipeline), ``--json FILE`` keeps every candidate (a cut run
resumes from it). Needs the shared data.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import warnings
from pathlib import Path

import numpy as np
from _harness import append_row, header, markdown_table, read_rows
from dense import DEFAULT_DATA, pairs

from qapcorr.correspondence.config import MatchConfig
from qapcorr.correspondence.dense import DenseMapper, to_file_numbering
from qapcorr.correspondence.dense_eval import dense_errors
from qapcorr.correspondence.orientation import face_orientation
from qapcorr.correspondence.pipeline import match_shapes
from qapcorr.correspondence.verify import FINALIST_RANGE, FINALISTS, dense_coverage
from qapcorr.shapes.descriptors import heat_kernel_signature, wave_kernel_signature

RULES = {
    "score": lambda c: c["score"],
    "commutativity": lambda c: c["commutativity"],
    "distortion": lambda c: c["distortion"],
    "-coverage": lambda c: -c["coverage"],
    "-dense coverage": lambda c: -c["dense_coverage"],
    "no sign-free": lambda c: c["score"] if c["source"] != "sign-free" else np.inf,
    "wks30": lambda c: c["wks30"],
    "wks60": lambda c: c["wks60"],
    "score·wks30": lambda c: c["score"] * c["wks30"],
    "score·wks60": lambda c: c["score"] * c["wks60"],
    "hks30": lambda c: c["hks30"],
    "orth": lambda c: c["orth"],
}


def signatures(spectra, px, py, k: int, signature=wave_kernel_signature):
    """A signature (the WKS; ``k`` eigenpairs) on the iteration points of X and of Y."""
    sx, sy = spectra
    return signature(sx.evals[:k], sx.evecs[px, :k]), signature(sy.evals[:k], sy.evecs[py, :k])


def residual(sig, points) -> float:
    """Mean relative difference of a signature between each point of X and its image."""
    wx, wy = sig
    wy = wy[points]
    return float(np.mean(np.linalg.norm(wx - wy, axis=1) / np.linalg.norm(wx, axis=1)))


def orthogonality(fm) -> float:
    """``‖CᵀC − I‖ / ‖I‖`` of the final functional map (0 for an isometry's)."""
    if fm is None:
        return float("nan")
    eye = np.eye(fm.shape[1])
    return float(np.linalg.norm(fm.T @ fm - eye) / np.linalg.norm(eye))
#: The pipeline's rule (``verify.select``): the FINALISTS best by ``score`` (within
#: FINALIST_RANGE of the best), then the one with the highest dense coverage.
PIPELINE = "score, then dense coverage"
#: A pick within this of the oracle's error (√area) is right.
TOLERANCE = 0.005


def candidates(pr, args) -> list[dict]:
    """Every distinct candidate of one pair, finished, with its scores and its errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = match_shapes(pr["x"], pr["y"], time_budget=None, seed=args.seed,
                         dense_method=args.dense_method)
    cfg = MatchConfig(dense_method=args.dense_method, seed=args.seed)
    mapper = DenseMapper.of(r.x, r.y, cfg)
    spectra = mapper.spectra()
    px, py = mapper.subsamples()
    sigs = {f"wks{k}": signatures(spectra, px, py, k) for k in (30, 60)}
    sigs["hks30"] = signatures(spectra, px, py, 30, heat_kernel_signature)
    out, maps = [], []
    for c in r.candidates:
        if c.duplicate_of is not None:
            continue
        local = mapper.finish(c.screened)
        maps.append(to_file_numbering(local, r.x.mesh, r.y.mesh))
        out.append(dict(source=c.hypothesis.source, requested=c.requested,
                        face=face_orientation(r.x.scaled, r.y.scaled, local),
                        dense_coverage=dense_coverage(mapper, local),
                        score=c.scores.score, **c.scores.to_dict(),
                        **{name: residual(sig, c.screened.points) for name, sig in sigs.items()},
                        orth=orthogonality(c.screened.fm)))
    kw = dict(heat=r.y.heat, unit=r.y.sqrt_area, seed=args.seed, max_rows=args.max_rows)
    direct = dense_errors(maps, r.x.mesh, r.y.mesh, *pr["gt"], **kw)["error"]
    mirror = dense_errors(maps, r.x.mesh, r.y.mesh, *pr["sym"], **kw)["error"]
    for c, d, m in zip(out, direct, mirror, strict=True):
        c.update(direct=d, mirror=m)
    return out


def picks(cands: list[dict]) -> dict:
    """For each rule and orientation: (error of its pick, oracle error)."""
    out = {}
    for side, sign, truth in (("primary", 1, "direct"), ("symmetric", -1, "mirror")):
        pool = [c for c in cands if sign * c["face"] > 0]
        if not pool:
            continue
        oracle = min(c[truth] for c in pool)
        for name, key in RULES.items():
            out[(name, side)] = (min(pool, key=key)[truth], oracle)
        ranked = sorted(pool, key=RULES["score"])
        finalists = [c for c in ranked[:FINALISTS]
                     if c["score"] <= (1 + FINALIST_RANGE) * ranked[0]["score"]]
        out[(PIPELINE, side)] = (max(finalists, key=lambda c: c["dense_coverage"])[truth],
                                 oracle)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="faust,noniso,r5k")
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--pairs", default=None)
    ap.add_argument("--max-rows", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dense-method", default=MatchConfig().dense_method)
    ap.add_argument("--json", type=Path, default=None,
                    help="JSON-lines file: every pair's candidates, appended as each pair ends; "
                         "the pairs already in it are read, not run again (a cut run resumes)")
    args = ap.parse_args(argv)
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    if "tosca" in sets:
        print("verify_scores.py: error: the tosca pairs have no mirrored truth", file=sys.stderr)
        return 2
    only = None if args.pairs is None else {q.strip() for q in args.pairs.split(",")}
    print(header("qapcorr: which score tells a right map from a wrong one"))
    per_set: dict[str, list[dict]] = {}
    done = {k: r["candidates"] for k, r in read_rows(args.json).items()}
    for pr in pairs(args.data, sets):
        if only is not None and pr["name"] not in only:
            continue
        cands = done.get(pr["name"])
        if cands is None:
            cands = candidates(pr, args)
            append_row(args.json, {"pair": pr["name"], "candidates": cands})
        p = picks(cands)
        per_set.setdefault(pr["name"].split()[0], []).append(p)
        best = p.get(("score", "primary"), (float("nan"),) * 2)
        print(f"{pr['name']:<30} {len(cands)} maps; score's primary {best[0]:.4f} (oracle "
              f"{best[1]:.4f})", flush=True)
    rows = []
    for name in [PIPELINE, *RULES]:
        row = {"rule": name}
        for s, ps in per_set.items():
            for side in ("primary", "symmetric"):
                got = [p[(name, side)] for p in ps if (name, side) in p]
                ok = sum(e <= o + TOLERANCE for e, o in got)
                row[f"{s} {side[:3]}"] = f"{ok}/{len(got)}"
            prim = [p[(name, "primary")][0] for p in ps if (name, "primary") in p]
            row[f"{s} median"] = f"{statistics.median(prim):.4f}" if prim else "—"
            row[f"{s} max"] = f"{max(prim):.3f}" if prim else "—"
        rows.append(row)
    oracle = {"rule": "oracle"}
    for s, ps in per_set.items():
        o = [p[("score", "primary")][1] for p in ps if ("score", "primary") in p]
        oracle.update({f"{s} pri": "—", f"{s} sym": "—", f"{s} median":
                       f"{statistics.median(o):.4f}", f"{s} max": f"{max(o):.3f}"})
    rows.append(oracle)
    print()
    print(markdown_table(rows, list(rows[0])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
