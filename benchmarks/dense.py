"""Dense maps on the shared pairs, the verified pipeline beside the paper's and pyfmaps'.

The sets (``--sets``): ``r5k`` (6 remeshed TOSCA pairs), ``tosca`` (6 identity pairs),
``faust`` (the 20 pairs of ``faust_r5k/pairs.txt``, 15 between two people), ``noniso`` (the
14 man/woman pairs of ``tosca_noniso_r5k/pairs.txt``) and ``synthetic`` (five shared pairs with
Y deformed far from an isometry, :data:`DEFORMATIONS`, the ground truth kept). For each pair:
``qapcorr.match_shapes(..., dense=True)`` with the defaults (map hypotheses verified on their
dense maps, ``correspondence/verify.py``) and again with ``verify=False`` (the paper's
pipeline: one IQP per kept sign sequence, ZoomOut from each); the dense error (ZoomOut / BCICP
protocol, :mod:`qapcorr.correspondence.dense_eval`: mean geodesic distance on Y between the
image of each ground-truth row's X vertex and its Y vertex, over √area(Y)) of the primary
against the direct truth and of the symmetric against the mirrored truth; whether the primary
label is on the lower-error alignment (against the direct truth); the hypotheses and
candidates, the kept primary's score margin to the best different map; times per stage; and
pyfmaps (``pyFM``) run as its README does
-- ``TriMesh(area_normalize=True)``, ``preprocess(n_descr=100, descr_type="WKS",
subsample_step=5)``, ``fit(K=(35, 35), w_descr=1, w_lap=1e-2, w_dcomm=1e-1, w_orient=0)``,
ZoomOut 15 steps -- scored the same way in the same run. pyFM's ``p2p_21`` maps its mesh 2 to
its mesh 1, so mesh 1 is our Y and mesh 2 our X: its map is X -> Y like ours.

The stage cache is off, so stages 1--3 are timed on every pair.

Run: ``python benchmarks/dense.py`` (every set), ``--sets faust,noniso``, ``--quick`` (r5k
only), ``--time-limit`` seconds per IQP (default: the pipeline's, 10), ``--pairs`` a subset by
name, ``--max-rows`` rows scored per truth (default 2000, a seeded subset: the tosca identity
truths have up to 28k rows; r5k and FAUST have 5000, noniso 900), ``--no-paper`` / ``--no-pyfm``
skip those columns, ``--dense-method`` sets the verified pipeline's, ``--alternatives`` adds
the dense methods from the same sparse map (r5k), ``--json FILE`` keeps the rows (a cut run
resumes where it stopped). Needs the shared data (``--data``); pyfmaps
is a dependency of qapcorr.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from _harness import append_row, header, markdown_table, read_rows

from qapcorr.correspondence.config import IQP_TIME_LIMIT, MatchConfig
from qapcorr.correspondence.dense import DenseMapper, to_file_numbering
from qapcorr.correspondence.dense_eval import dense_errors
from qapcorr.correspondence.evaluation import load_vts
from qapcorr.correspondence.pipeline import match_shapes

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"
R5K = [("cat0", "cat1"), ("cat0", "cat2"), ("cat1", "cat2"), ("michael0", "michael1"),
       ("michael0", "michael2"), ("michael1", "michael2")]
TOSCA = [("wolf0", "wolf1"), ("wolf0", "wolf2"), ("centaur0", "centaur1"),
         ("centaur0", "centaur2"), ("cat0", "cat1"), ("cat0", "cat2")]


SETS = ("r5k", "tosca", "faust", "noniso", "synthetic")

#: The synthetic set: Y of a shared pair deformed far from an isometry, the ground truth kept.
#: (set, X, Y) of the pairs deformed, and the deformations (name: what it does).
SYNTHETIC_PAIRS = [("tosca_r5k", "michael0", "michael1"), ("tosca_r5k", "cat0", "cat1"),
                   ("faust_r5k", "tr_reg_000", "tr_reg_001"),
                   ("faust_r5k", "tr_reg_000", "tr_reg_020"),
                   ("tosca_noniso_r5k", "8_man_01", "8_woman_01")]
DEFORMATIONS = {
    "thick": "two regions scaled x2 about seeded centres (local-scale 5, seeds 0 and 1)",
    "tall": "stretched x1.3 along its longest principal axis",
}


def deform(mesh, how: str):
    """``mesh`` deformed by :data:`DEFORMATIONS` ``how``; its vertices keep their numbering
    (the mesh's internal one, which the ground truth is mapped to)."""
    from qapcorr.shapes.mesh import make_mesh
    from qapcorr.studies.transforms import apply_transform

    if how == "thick":
        m, _ = apply_transform("local-scale", mesh, 5, seed=0)
        m, _ = apply_transform("local-scale", m, 5, seed=1)
        return make_mesh(m.vertices, m.faces, f"{mesh.name}-thick")
    if how == "tall":
        V = mesh.vertices - mesh.vertices.mean(axis=0)
        axis = np.linalg.svd(V, full_matrices=False)[2][0]
        V = V + 0.3 * np.outer(V @ axis, axis)
        return make_mesh(V, mesh.faces, f"{mesh.name}-tall")
    raise ValueError(f"unknown deformation {how!r}")


def _synthetic(data: Path):
    from qapcorr.shapes.mesh import load_mesh

    for folder, a, b in SYNTHETIC_PAIRS:
        c = data / folder / "corres"
        my = load_mesh(data / folder / f"{b}.off")
        to_internal = my.original_to_internal
        gt_b, sym_b = load_vts(c / f"{b}.vts"), load_vts(c / f"{b}.sym.vts")
        for how in DEFORMATIONS:
            y = deform(my, how)
            yield dict(name=f"synthetic {a}-{b}-{how}", key=f"{a}-{b}-{how}",
                       x=data / folder / f"{a}.off", y=y,
                       gt=(load_vts(c / f"{a}.vts"), to_internal[gt_b]),
                       sym=(load_vts(c / f"{a}.vts"), to_internal[sym_b]))


def _listed(folder: Path, tag: str):
    c = folder / "corres"
    for line in (folder / "pairs.txt").read_text().splitlines():
        if not line.strip():
            continue
        a, b = line.split()
        yield dict(name=f"{tag} {a}-{b}", key=f"{a}-{b}", x=folder / f"{a}.off",
                   y=folder / f"{b}.off", gt=(load_vts(c / f"{a}.vts"), load_vts(c / f"{b}.vts")),
                   sym=(load_vts(c / f"{a}.vts"), load_vts(c / f"{b}.sym.vts")))


def pairs(data: Path, sets):
    """The benchmark's pairs of each set, in order."""
    if "r5k" in sets:
        c = data / "tosca_r5k" / "corres"
        for a, b in R5K:
            yield dict(name=f"r5k {a}-{b}", key=f"{a}-{b}", x=data / "tosca_r5k" / f"{a}.off",
                       y=data / "tosca_r5k" / f"{b}.off",
                       gt=(load_vts(c / f"{a}.vts"), load_vts(c / f"{b}.vts")),
                       sym=(load_vts(c / f"{a}.vts"), load_vts(c / f"{b}.sym.vts")))
    if "tosca" in sets:
        for a, b in TOSCA:
            yield dict(name=f"{a}-{b}", key=None, x=data / "tosca" / f"{a}.off",
                       y=data / "tosca" / f"{b}.off", gt="identity", sym=None)
    if "faust" in sets:
        yield from _listed(data / "faust_r5k", "faust")
    if "noniso" in sets:
        yield from _listed(data / "tosca_noniso_r5k", "noniso")
    if "synthetic" in sets:
        yield from _synthetic(data)


#: (method, dense_k) scored on the primary of each r5k pair: the alternatives' comparison
ALTERNATIVES = [("landmarks", 60), ("landmarks2", 60), ("zoomout", 40), ("zoomout", 60),
                ("landmarks2+zoomout", 60), ("landmarks2+zoomout", 80), ("oriented", 60)]


def true_seeds(r, gt) -> np.ndarray:
    """The ground truth's images of X's matched samples: for each sample, the Y vertex of the
    ground-truth row whose X vertex is geodesically nearest to it (mesh ids)."""
    from qapcorr.shapes.mesh import from_original_ids

    lx, ly = (from_original_ids(m, np.asarray(g)) for m, g in zip((r.x.mesh, r.y.mesh), gt,
                                                                    strict=True))
    ok = (lx >= 0) & (ly >= 0)
    rows = r.x.samples.distances[:r.params["n_x"]][:, lx[ok]]
    return ly[ok][np.argmin(rows, axis=1)]


def alternatives(r, gt, seed: int) -> dict:
    """Every dense method on the primary's sparse map, one mapper (spectra computed once); and
    the default method seeded by the true images of the same samples (``true seeds``: what the
    extension reaches when the sparse map is perfect)."""
    from qapcorr.shapes.mesh import from_original_ids

    cfg = MatchConfig().with_(n_x=r.params["n_x"], dense_k=max(k for _, k in ALTERNATIVES))
    mapper = DenseMapper.of(r.x, r.y, cfg)
    mapper.spectra()
    y = from_original_ids(r.y.mesh, r.primary.pairs[:, 1])
    maps, times = [], []
    for method, k in ALTERNATIVES:
        mapper.k = k
        t0 = time.perf_counter()
        maps.append(mapper.map(y, method))
        times.append(time.perf_counter() - t0)
    mapper.k = MatchConfig().dense_k
    t0 = time.perf_counter()
    maps.append(mapper.map(true_seeds(r, gt), MatchConfig().dense_method))
    times.append(time.perf_counter() - t0)
    err = dense_errors(maps, r.x.mesh, r.y.mesh, *gt, heat=r.y.heat, unit=r.y.sqrt_area,
                       seed=seed)["error"]
    names = [f"{m}/{k}" for m, k in ALTERNATIVES] + [
        f"true seeds: {MatchConfig().dense_method}/{MatchConfig().dense_k}"]
    return {n: (e, t) for n, e, t in zip(names, err, times, strict=True)}


def pyfmaps_map(r) -> tuple[np.ndarray, float]:
    """pyfmaps' README pipeline on the two loaded meshes -> dense map X -> Y (file ids)."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    t0 = time.perf_counter()
    m1 = TriMesh(r.y.mesh.vertices, r.y.mesh.faces, area_normalize=True, center=False)
    m2 = TriMesh(r.x.mesh.vertices, r.x.mesh.faces, area_normalize=True, center=False)
    model = FunctionalMapping(m1, m2)
    model.preprocess(n_descr=100, descr_type="WKS", subsample_step=5)
    model.fit(K=(35, 35), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=0)
    fm = model.zoomout_refine(nit=15, step=1)  # returns the map; the model keeps the old one
    p2p_21 = model.get_p2p(FM=fm)  # mesh 2 (our X) -> mesh 1 (our Y)
    dt = time.perf_counter() - t0
    return to_file_numbering(np.asarray(p2p_21), r.x.mesh, r.y.mesh), dt


def _match(pr, args, **over):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return match_shapes(pr["x"], pr["y"], time_limit=args.time_limit, seed=args.seed,
                            dense=True, cache=False, **over)  # stages 1-3 timed, not read


def _errors(r, maps, truth, kw) -> list[float]:
    return dense_errors(maps, r.x.mesh, r.y.mesh, *truth, **kw)["error"]


def run_pair(pr, args) -> dict:
    r = _match(pr, args, **({} if args.dense_method is None else
                            {"dense_method": args.dense_method}))
    prim, sym = r.primary, r.symmetric
    n = r.x.mesh.n_original
    gt = (np.arange(n), np.arange(n)) if pr["gt"] == "identity" else pr["gt"]
    kw = dict(heat=r.y.heat, unit=r.y.sqrt_area, seed=args.seed, max_rows=args.max_rows)
    maps = [prim.dense] + ([sym.dense] if sym is not None else [])
    e = _errors(r, maps, gt, kw)
    e_prim, e_sym_direct = e[0], (e[1] if sym is not None else float("nan"))
    e_sym = float("nan")
    if pr["sym"] is not None and sym is not None:
        e_sym = _errors(r, [sym.dense], pr["sym"], kw)[0]
    row = dict(pair=pr["name"], nv=r.x.mesh.n_vertices, prim=e_prim, sym=e_sym,
               sym_direct=e_sym_direct, label_ok=bool(e_prim <= e_sym_direct))
    if r.verification is not None:
        v = r.verification
        row.update(n_hyp=len({c.hypothesis for c in v.candidates}), n_cand=len(v.candidates),
                   kept=f"{prim_source(v.decision.primary)}",
                   margin=v.decision.margins.get("primary", float("nan")),
                   margin_sym=v.decision.margins.get("symmetric", float("nan")))
    if r.verification is not None and prim.dense_method == "shells":
        row.update(_unaligned(r, gt, pr["sym"], kw))
    if not args.no_paper:
        rp = _match(pr, args, verify=False, dense_method="zoomout")
        row["paper"] = _errors(rp, [rp.primary.dense], gt, kw)[0]
        row["t_paper"] = rp.timings["total"]
    if not args.no_pyfm:
        fm, t_fm = pyfmaps_map(r)
        row["pyfm"] = _errors(r, [fm], gt, kw)[0]
        row["beats"] = bool(e_prim < row["pyfm"])
        row["t_pyfm"] = t_fm
    t = r.timings
    row.update(t_prep=t["prepare"], t_signs=t["signs"], t_iqp=sum(t["iqp"]),
               t_ref=sum(t["refine"]), t_verify=t.get("verify", sum(t["dense"])),
               t_shells=t.get("dense_shells", 0.0), t_total=t["total"])
    row["alt"] = alternatives(r, gt, args.seed) if args.alternatives and pr["key"] else {}
    return row


def _unaligned(r, gt, sym, kw) -> dict:
    """The kept candidates' maps without the shells' alignment (``"oriented"``: the same seed,
    the same screening): what the last step gains, measured on the same sparse map."""
    import dataclasses

    mapper = DenseMapper.of(r.x, r.y, MatchConfig())
    out = {}
    for name, c, truth in (("oriented", r.verification.decision.primary, gt),
                           ("oriented_sym", r.verification.decision.symmetric, sym)):
        if c is None or truth is None:
            continue
        local = mapper.finish(dataclasses.replace(c.screened, shells=False))
        out[name] = _errors(r, [to_file_numbering(local, r.x.mesh, r.y.mesh)], truth, kw)[0]
    return out


def prim_source(c) -> str:
    """``source`` of the kept candidate with its orientation, e.g. ``signs/+``."""
    if c is None:
        return "—"
    return f"{c.hypothesis.source}/{'+' if c.requested >= 0 else '-'}"


def _set_of(name: str) -> str:
    head = name.split()[0]
    return head if head in SETS else "tosca"


def summary(rows) -> list[str]:
    """One line per set: the goals' figures."""
    out = []
    for s in SETS:
        rs = [r for r in rows if _set_of(r["pair"]) == s]
        if not rs:
            continue
        prim = [r["prim"] for r in rs]
        line = (f"{s}: {len(rs)} pairs, primary dense error median "
                f"{statistics.median(prim):.4f}, max {max(prim):.4f}, <= 0.05 on "
                f"{sum(p <= 0.05 for p in prim)}/{len(rs)}; primary label on the lower-error "
                f"map {sum(r['label_ok'] for r in rs)}/{len(rs)}")
        if "pyfm" in rs[0]:
            line += f"; below pyfmaps {sum(r['beats'] for r in rs)}/{len(rs)}"
        if "oriented" in rs[0]:
            line += (f"; without the shells (oriented) median "
                     f"{statistics.median(r['oriented'] for r in rs):.4f}")
        if "paper" in rs[0]:
            line += f"; paper pipeline median {statistics.median(r['paper'] for r in rs):.4f}"
        t = [r["t_total"] for r in rs]
        line += f"; total {min(t):.1f}-{max(t):.1f} s"
        out.append(line)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=",".join(SETS),
                    help=f"comma-separated sets among {', '.join(SETS)} (default: all)")
    ap.add_argument("--quick", action="store_true", help="r5k pairs only")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--time-limit", type=float, default=IQP_TIME_LIMIT,
                    help=f"seconds per IQP (default {IQP_TIME_LIMIT:g}, the pipeline's; inf: "
                         "until proven)")
    ap.add_argument("--max-rows", type=int, default=2000,
                    help="rows scored per truth (seeded subset)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pairs", default=None,
                    help="comma-separated pair names to run, e.g. 'r5k cat0-cat1,cat0-cat2'")
    ap.add_argument("--no-paper", action="store_true", help="skip the paper-pipeline column")
    ap.add_argument("--no-pyfm", action="store_true", help="skip pyfmaps")
    ap.add_argument("--dense-method", default=None,
                    help="the verified pipeline's dense method (default: the pipeline's)")
    ap.add_argument("--alternatives", action="store_true",
                    help="the dense methods from the same sparse map (r5k)")
    ap.add_argument("--json", type=Path, default=None,
                    help="JSON-lines file of the rows: each row appended when done, the rows "
                         "already in it not run again (a cut run resumes)")
    args = ap.parse_args(argv)
    sets = ["r5k"] if args.quick else [q.strip() for q in args.sets.split(",") if q.strip()]
    bad = [q for q in sets if q not in SETS]
    if bad:
        print(f"dense.py: error: unknown set {bad[0]!r} (known: {', '.join(SETS)})",
              file=sys.stderr)
        return 2
    only = None if args.pairs is None else {q.strip() for q in args.pairs.split(",")}
    print(header("qapcorr dense maps vs the paper's pipeline and pyfmaps"))
    if not args.data.is_dir():
        print(f"shared data not found at {args.data}", file=sys.stderr)
        return 2
    done = read_rows(args.json)
    rows = []
    for pr in pairs(args.data, sets):
        if only is not None and pr["name"] not in only:
            continue
        row = done.get(pr["name"])
        if row is None:
            row = run_pair(pr, args)
            append_row(args.json, row)
        rows.append(row)
        print(f"{row['pair']:<30} prim {row['prim']:.4f} sym {row['sym']:.4f} "
              f"paper {row.get('paper', float('nan')):.4f} pyfm "
              f"{row.get('pyfm', float('nan')):.4f} label "
              f"{'ok' if row['label_ok'] else 'WRONG'} kept {row.get('kept', '-')} margin "
              f"{row.get('margin', float('nan')):.3f} total {row['t_total']:.1f}s", flush=True)
    if not rows:
        return 0
    cols = [c for c in ["pair", "nv", "prim", "sym", "sym_direct", "label_ok", "oriented",
                        "oriented_sym", "paper", "pyfm", "beats", "n_hyp", "n_cand", "kept",
                        "margin", "margin_sym", "t_prep", "t_signs", "t_iqp", "t_ref",
                        "t_verify", "t_shells", "t_total", "t_paper", "t_pyfm"]
            if c in rows[0]]
    print()
    print(markdown_table(rows, cols))
    alt_rows = [dict(pair=r["pair"], **{m: f"{e:.4f} ({t:.1f} s)" for m, (e, t) in
                                         r["alt"].items()}) for r in rows if r["alt"]]
    if alt_rows:
        print()
        print("dense methods on the primary's sparse map (error vs the direct truth; seconds "
              "after the spectra, which are shared):")
        print()
        print(markdown_table(alt_rows, list(alt_rows[0])))
    print()
    print("\n".join(summary(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
