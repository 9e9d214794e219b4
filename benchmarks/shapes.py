"""The shape pipeline on every within-class pair of the shared TOSCA meshes.

For each pair: the paper's pipeline (``qapcorr.match_shapes`` with the default solver and the
vertex-level refinement), its primary error before refinement (the IQP's sample-to-sample map)
and its primary and symmetric geodesic errors after it (Eq. 30, units of √area(X)), whether
the estimated sign sequences equal the ground-truth ones, per-stage times, and -- on the same
sampled points and scored the same way -- POT's semi-relaxed fused Gromov--Wasserstein (square
loss; |φ| descriptors, estimated signs, ground-truth signs), qapcorr's ``frank-wolfe`` solver
when it is registered, and the sampling floor (best available y for each x).

It also asks whether a miss is the model's or the search's: ``dev`` is the pair's departure
from isometry at the ground truth (mean relative difference of the heat-geodesic distances
between the x samples and between their true images), and ``oracle`` is the primary error when
the refinement starts from the true images instead of the IQP's -- what a perfect IQP would
give; ``Dis``/``Dis_or`` are the vertex-level objective of the returned map and of the oracle's.
A returned map with the lower objective but the larger error is the model's miss; one with the
higher objective is the search's. ``Dis_s``/``Dis_fl`` ask the same at the IQP's own level:
the sample-level objective of the IQP's map and of the floor map (each x to its best y sample
by the ground truth).

Run: ``python benchmarks/shapes.py`` (all pairs) or ``--quick`` (wolf only); ``--metric``
chooses the IQP's distances (default ``heat``), ``--n-x``/``--n-y`` the sample counts
(default 20 x 40).
Needs the shared data (``--data``, default ``../shared/data/meshes`` next to the repo) and POT.
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from qapcorr.correspondence.evaluation import (
    GroundTruth,
    error_matrix,
    evaluate_match,
    ground_truth_images,
    load_vts,
    pair_errors,
)
from qapcorr.correspondence.pipeline import match_shapes
from qapcorr.shapes.descriptors import descriptor_distance
from qapcorr.shapes.mesh import from_original_ids, to_original_ids
from qapcorr.solvers import REGISTRY, solve

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"

TOSCA = [("wolf0", "wolf1"), ("wolf0", "wolf2"), ("centaur0", "centaur1"),
         ("centaur0", "centaur2"), ("cat0", "cat1"), ("cat0", "cat2")]
R5K = [("cat0", "cat1"), ("cat0", "cat2"), ("cat1", "cat2"), ("michael0", "michael1"),
       ("michael0", "michael2"), ("michael1", "michael2")]


def pairs(data: Path, quick: bool):
    for a, b in TOSCA:
        if quick and not a.startswith("wolf"):
            continue
        yield dict(name=f"{a}-{b}", x=data / "tosca" / f"{a}.off", y=data / "tosca" / f"{b}.off",
                   gt="identity", sym=None)
    if quick:
        return
    c = data / "tosca_r5k" / "corres"
    for a, b in R5K:
        yield dict(name=f"r5k {a}-{b}", x=data / "tosca_r5k" / f"{a}.off",
                   y=data / "tosca_r5k" / f"{b}.off", gt=(c / f"{a}.vts", c / f"{b}.vts"),
                   sym=(c / f"{a}.vts", c / f"{b}.sym.vts"))


def ground_truth(r, spec) -> GroundTruth:
    if spec == "identity":
        return GroundTruth.identity(r.x.mesh, r.y.mesh)
    return GroundTruth.from_vts(r.x.mesh, r.y.mesh, *spec)


def gt_signs(r, spec, k: int) -> np.ndarray:
    """Signs of Y's eigenfunctions under the ground-truth map (correlation over GT rows)."""
    if spec == "identity":
        ix = iy = np.arange(r.x.mesh.n_vertices)
    else:
        ix = from_original_ids(r.x.mesh, load_vts(spec[0]))
        iy = from_original_ids(r.y.mesh, load_vts(spec[1]))
        ok = (ix >= 0) & (iy >= 0)
        ix, iy = ix[ok], iy[ok]
    w = r.x.spectrum.mass[ix]
    c = np.einsum("n,nk,nk->k", w, r.x.spectrum.evecs[ix, 1:k + 1], r.y.spectrum.evecs[iy, 1:k + 1])
    return np.where(c >= 0, 1, -1)


def sample_data(r, k: int):
    sx, sy = r.x, r.y
    n_x, n_y = r.params["n_x"], r.params["n_y"]
    ix, iy = sx.samples.indices[:n_x], sy.samples.indices[:n_y]
    DX = np.asarray(sx.samples.distances[:n_x][:, ix], dtype=float)
    DY = np.asarray(sy.samples.distances[:n_y][:, iy], dtype=float)
    return (0.5 * (DX + DX.T), 0.5 * (DY + DY.T), sx.spectrum.evecs[ix, 1:k + 1],
            sy.spectrum.evecs[iy, 1:k + 1])


def model_check(r, rows_x, DX, g: GroundTruth) -> dict[str, float]:
    """``dev``, ``oracle``, ``dis``, ``dis_or``, ``reloc``, ``dis_rl`` (``DX``: the x samples'
    symmetrised distances).

    Non-isometry at the truth, the error a perfect IQP would reach, the vertex-level objective
    of the returned and of that oracle map, and the error and objective after a stronger search
    of the same objective from the returned map (``refine_from(..., relocate=True)``).

    ``oracle`` is the primary error after refining from the true images of the x samples
    (:meth:`~qapcorr.correspondence.results.MatchResult.refine_from`): where the model's own
    optimum near the
    truth lies. Where ``dis < dis_oracle`` the model prefers the returned map to the one near
    the truth, so a better search of the same objective would not fix the miss.
    """
    truth = ground_truth_images(rows_x, g)
    DT = r.y.heat.from_vertices(truth)[:, truth]
    DT = 0.5 * (DT + DT.T)
    off = ~np.eye(len(truth), dtype=bool)
    dev = float(np.mean(np.abs(DT - DX)[off] / DX[off]))
    ref = r.refine_from(to_original_ids(r.y.mesh, truth))
    rel = r.refine_from(r.primary.pairs[:, 1], relocate=True)
    return dict(dev=dev, oracle=mean_error(r, rows_x, ref.vertices, g),
                dis=r.primary.refinement.dis, dis_or=ref.dis,
                reloc=mean_error(r, rows_x, rel.vertices, g), dis_rl=rel.dis)


def mean_error(r, rows_x, y_vertices, g: GroundTruth) -> float:
    """Eq. 30 of ``x_i -> y_vertices[i]`` (ids of the Y mesh), units of √area(X)."""
    return float(np.nanmean(pair_errors(rows_x, y_vertices, g))) / r.x.sqrt_area


def fgw(DX, DY, FX, FY, alpha: float) -> np.ndarray:
    """POT semi-relaxed FGW on the samples; each x goes to the y of largest mass."""
    import ot

    M = descriptor_distance(FX, FY)
    M = M / M.max()
    T = ot.gromov.semirelaxed_fused_gromov_wasserstein(
        M, DX / DX.max(), DY / DY.max(), loss_fun="square_loss", alpha=alpha)
    return np.asarray(T).argmax(axis=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="wolf pairs only")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per IQP")
    ap.add_argument("--alpha", type=float, default=0.5, help="FGW trade-off")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--metric", default="heat", help="distances of the IQP (match_shapes)")
    ap.add_argument("--scale", default="area", help="scale normalisation (match_shapes)")
    ap.add_argument("--n-x", type=int, default=20, help="matching samples of X")
    ap.add_argument("--n-y", type=int, default=40, help="matching samples of Y")
    args = ap.parse_args(argv)
    print("$ python " + " ".join(shlex.quote(a) for a in [sys.argv[0], *(argv or sys.argv[1:])]))
    if not args.data.is_dir():
        print(f"shared data not found at {args.data}", file=sys.stderr)
        return 2
    k = 6
    print(f"{args.n_x}x{args.n_y} FPS samples, k={k}, lambda=0.3, metric {args.metric}, scale "
          f"{args.scale}, solver "
          "pruned-milp "
          f"+ refinement, IQP time limit {args.time_limit:g}s, seed {args.seed}; errors in "
          "units of sqrt(area(X)); FGW alpha="
          f"{args.alpha:g}")
    have_fw = "frank-wolfe" in REGISTRY
    head = (f"{'pair':<20} {'floor':>6} {'iqp':>6} {'prim':>6} {'sym':>6} {'signs':>6} "
            f"{'FGW|f|':>7} {'FGWest':>7} {'FGWgt':>7} {'FW':>6}  "
            f"{'lbo':>5} {'geo':>5} {'samp':>5} {'sign':>5} {'iqp':>11} {'ref':>4} "
            f"{'total':>6}  {'dev':>5} {'oracle':>6} {'Dis':>5} {'Dis_or':>6} {'reloc':>6} "
            f"{'Dis_rl':>6}  {'Dis_s':>5} {'Dis_fl':>6}")
    print(head)
    print("-" * len(head))
    rows = []
    for pr in pairs(args.data, args.quick):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = match_shapes(pr["x"], pr["y"], time_limit=args.time_limit, seed=args.seed,
                             metric=args.metric, scale=args.scale, n_x=args.n_x, n_y=args.n_y)
        g = ground_truth(r, pr["gt"])
        gs = ground_truth(r, pr["sym"]) if pr["sym"] else None
        pm = evaluate_match(r, g, gs)
        prim = r.primary
        sym = r.symmetric
        truth = gt_signs(r, pr["gt"], k)
        found = "P" if prim.signs is not None and np.array_equal(prim.signs, truth) else "p"
        if gs is not None:
            mirror = gt_signs(r, pr["sym"], k)
            found += "S" if sym is not None and np.array_equal(sym.signs, mirror) else "s"
        else:
            found += "S" if sym is not None else "-"
        # same samples, other methods, same error
        DX, DY, PX, PY = sample_data(r, k)
        rows_x = np.asarray(r.x.samples.distances[: r.params["n_x"]], dtype=float)
        iy = from_original_ids(r.y.mesh, r.samples_y)
        E = error_matrix(rows_x, iy, g) / r.x.sqrt_area

        def score(a, E=E):
            return float(np.nanmean(E[np.arange(len(a)), a]))

        f_abs = score(fgw(DX, DY, np.abs(PX), np.abs(PY), args.alpha))
        f_est = score(fgw(DX, DY, PX, PY * np.asarray(prim.signs), args.alpha))
        f_gt = score(fgw(DX, DY, PX, PY * truth, args.alpha))
        prob = r.pair.problem(prim.signs, lam=r.params["lam"],
                              constraints=r.params["constraints"])
        fw = float("nan")
        if have_fw:
            fw = score(solve(prob, "frank-wolfe", seed=args.seed).assignment)
        # the floor map (best y sample of each x by the ground truth) under the IQP's objective
        floor_map = np.nanargmin(E, axis=1)
        dis_s, dis_fl = prob.objective(prim.assignment), prob.objective(floor_map)
        t = r.timings
        iqp_err = mean_error(r, rows_x, from_original_ids(r.y.mesh, prim.pairs_iqp[:, 1]), g)
        mc = model_check(r, rows_x, DX, g)
        row = dict(pair=pr["name"], floor=pm["sampling_floor"], iqp=iqp_err, **mc,
                   dis_s=dis_s, dis_fl=dis_fl,
                   prim=prim.scores["geodesic_error"],
                   sym=(sym.scores.get("geodesic_error_sym", float("nan"))
                        if sym is not None else float("nan")),
                   found=found, f_abs=f_abs, f_est=f_est, f_gt=f_gt, fw=fw, t=t,
                   status=[a.status for a in r.alignments], wall=time.perf_counter() - t0,
                   nv=r.x.mesh.n_vertices)
        rows.append(row)
        iqp = "+".join(f"{v:.1f}" for v in t["iqp"])
        print(f"{row['pair']:<20} {row['floor']:6.3f} {row['iqp']:6.3f} {row['prim']:6.3f} "
              f"{row['sym']:6.3f} {found:>6} {f_abs:7.3f} {f_est:7.3f} {f_gt:7.3f} {fw:6.3f}  "
              f"{t['lbo']:5.1f} {t['geodesics']:5.1f} {t['sampling']:5.1f} {t['signs']:5.1f} "
              f"{iqp:>11} {sum(t['refine']):4.1f} {t['total']:6.1f}  {mc['dev']:5.3f} "
              f"{mc['oracle']:6.3f} {mc['dis']:5.2f} {mc['dis_or']:6.2f} {mc['reloc']:6.3f} "
              f"{mc['dis_rl']:6.2f}  {dis_s:5.2f} {dis_fl:6.2f}", flush=True)
        if any(s != "optimal" for s in row["status"]):
            print(f"{'':<20} statuses: {', '.join(row['status'])}")
    print()
    print("signs: P/p = primary sign sequence equals / differs from the ground-truth one; "
          "S/s = symmetric one equals / differs from the mirrored ground truth's (S = found, "
          "unscored, on tosca/)")
    print("iqp = primary error of the IQP's own (sample-to-sample) pairs; prim/sym = after the "
          "vertex-level refinement; FGW and FW are scored on samples, like iqp")
    print("dev = mean |d_Y - d_X| / d_X over the x samples and their true images (0 = isometric);"
          " oracle = primary error when the refinement starts from the true images; Dis / Dis_or ="
          " vertex-level Eq. 11 of the returned primary map / of the oracle's; reloc / Dis_rl ="
          " error / Eq. 11 after unanchored single-point moves from the returned map; Dis_s /"
          " Dis_fl = the IQP's objective (Eq. 11 on the samples) of its own map / of the floor"
          " map (each x to its best y sample by the ground truth)")
    prim = [r["prim"] for r in rows]
    iqps = [r["iqp"] for r in rows]
    print(f"primary error: median {statistics.median(prim):.4f}, max {max(prim):.4f}, "
          f"{sum(p <= 0.05 for p in prim)}/{len(prim)} pairs <= 0.05 "
          f"(goal: <= 0.05 each, median <= 0.045); before refinement: median "
          f"{statistics.median(iqps):.4f}, max {max(iqps):.4f}")
    syms = [r["sym"] for r in rows if r["sym"] == r["sym"]]
    if syms:
        print(f"symmetric error vs .sym.vts: max {max(syms):.4f} (goal <= 0.05)")
    pref = [r["pair"] for r in rows if r["dis"] < r["dis_or"] and r["prim"] > r["oracle"]]
    print(f"the model prefers the returned map to the oracle's, which is more accurate, on "
          f"{len(pref)}/{len(rows)} pairs" + (f" ({', '.join(pref)})" if pref else ""))
    fl = [r["pair"] for r in rows if r["dis_s"] < r["dis_fl"]]
    print(f"the IQP's objective prefers its own map to the floor map on {len(fl)}/{len(rows)} "
          "pairs")
    bad = [r["pair"] for r in rows if r["oracle"] > 0.05]
    print(f"oracle start: median {statistics.median(r['oracle'] for r in rows):.4f}; above 0.05 on"
          f" {len(bad)}/{len(rows)} pairs" + (f" ({', '.join(bad)})" if bad else ""))
    lower = [r for r in rows if r["dis_rl"] < r["dis"] - 1e-9]
    print(f"relocation lowers Dis on {len(lower)}/{len(rows)} pairs; the error on "
          f"{sum(r['reloc'] < r['prim'] - 1e-9 for r in lower)} of them, raises it on "
          f"{sum(r['reloc'] > r['prim'] + 1e-9 for r in lower)}; median with it "
          f"{statistics.median(r['reloc'] for r in rows):.4f}")
    big = [r for r in rows if r["nv"] > 20000]
    for r in big:
        print(f"{r['pair']}: whole pipeline {r['t']['total']:.1f}s, stages 1-3 "
              f"{r['t']['prepare']:.1f}s wall (goal <= 60 s; paper 241 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
