"""Partial shapes: the shared SHREC'16 cuts and holes matched into their full shapes.

For every partial shape of ``shrec16_partial/`` (``cuts/``: a plane cut away; ``holes/``:
irregular holes; other poses of the class, remeshed) against its class's full shape
(``null/<class>.off``), each method's dense map part -> full is scored by the SHREC'16
protocol: for every vertex of the part, the geodesic distance on the full shape between its
image and its true point (the full-shape vertex nearest it: the largest barycentric weight of
its ``.baryc_gt`` row), averaged over the part's vertices, over √area(full)
(:func:`qapcorr.correspondence.dense_eval.dense_errors`); ``sym`` is the same against the
mirrored truth (``.baryc_gt_sym``). ``iou``: the overlap of the covered region with the true
one, each region the full-shape vertices within two of the part's mean edge lengths (along the
full shape's edges) of the map's images, resp. of the true points.

Methods (``--methods``):

* ``partial`` -- ``qapcorr.match_partial(part, full)`` with its defaults (the part's interior
  samples, injective IQPs on the distortion and a heat-kernel signature, landmark dense maps,
  the hypothesis chosen by fresh-point distortion and orientation); its ``mask`` is the
  covered region scored by ``iou``;
* ``qapcorr`` -- ``qapcorr.match_shapes(part, full, dense=True)`` with its defaults (the
  full-shape pipeline: nothing in it knows the part is a part), its primary map;
* ``pyfmaps`` -- pyfmaps (``pyFM``) as its README runs it (``TriMesh(area_normalize=True)``,
  WKS descriptors, ``fit(K=(35, 35))``, ZoomOut 15 steps), the part as its mesh 2.

Run: ``python benchmarks/partial.py`` (every shared pair), ``--kinds cuts``, ``--classes
cat,wolf``, ``--shapes 1,2`` (shape numbers), ``--methods pyfmaps``, ``--json FILE`` (rows kept;
a cut run resumes where it stopped). Needs the shared data (``--data``).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import re  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import SHARED, append_row, header, markdown_table, read_rows  # noqa: E402

from qapcorr.correspondence.dense import to_file_numbering  # noqa: E402
from qapcorr.correspondence.dense_eval import dense_errors  # noqa: E402
from qapcorr.correspondence.evaluation import load_baryc_gt  # noqa: E402
from qapcorr.correspondence.partial import covered_region, region_radius  # noqa: E402
from qapcorr.shapes.distances import HeatGeodesics  # noqa: E402
from qapcorr.shapes.mesh import from_original_ids  # noqa: E402
from qapcorr.shapes.prepare import as_mesh  # noqa: E402

METHODS = ("partial", "qapcorr", "pyfmaps")
KINDS = ("cuts", "holes")


def pairs(data: Path, kinds, classes, shapes) -> list[dict]:
    """The shared partial pairs, in a fixed order (kind, class, shape number)."""
    out = []
    for kind in kinds:
        for off in sorted((data / kind).glob(f"{kind}_*_shape_*.off"),
                          key=lambda p: _key(p.stem)):
            cls, num = _key(off.stem)[1:]
            if (classes and cls not in classes) or (shapes and num not in shapes):
                continue
            out.append({"name": off.stem, "kind": kind, "cls": cls, "part": off,
                        "full": data / "null" / f"{cls}.off",
                        "gt": off.with_suffix(".baryc_gt"),
                        "sym": off.with_suffix(".baryc_gt_sym")})
    return out


def _key(stem: str) -> tuple[str, str, int]:
    m = re.fullmatch(r"(cuts|holes)_(\w+?)_shape_(\d+)", stem)
    if m is None:
        raise SystemExit(f"unexpected partial shape name {stem!r}")
    return m.group(1), m.group(2), int(m.group(3))


def pyfmaps_map(part, full) -> np.ndarray:
    """pyfmaps' README pipeline, part -> full (mesh ids)."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    m1 = TriMesh(full.vertices, full.faces, area_normalize=True, center=False)
    m2 = TriMesh(part.vertices, part.faces, area_normalize=True, center=False)
    model = FunctionalMapping(m1, m2)
    model.preprocess(n_descr=100, descr_type="WKS", subsample_step=5)
    model.fit(K=(35, 35), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=0)
    fm = model.zoomout_refine(nit=15, step=1)  # returns the map; the model keeps the old one
    return np.asarray(model.get_p2p(FM=fm))  # mesh 2 (the part) -> mesh 1 (the full shape)


def qapcorr_map(pr, args) -> np.ndarray:
    """The default pipeline's primary dense map, part -> full (file ids)."""
    from qapcorr.correspondence.pipeline import match_shapes

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = match_shapes(pr["part"], pr["full"], dense=True, seed=args.seed,
                         time_limit=args.time_limit)
    return r.primary.dense


def partial_map(pr, args):
    """``qapcorr.match_partial``: its dense map (file ids) and covered region (mesh ids)."""
    from qapcorr.correspondence.partial import match_partial

    limit = {} if args.time_limit is None else {"time_limit": args.time_limit}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = match_partial(pr["part"], pr["full"], seed=args.seed, **limit)
    return r.dense, from_original_ids(r.full, np.flatnonzero(r.mask)), r.orientation


def run_pair(pr, args, methods) -> dict:
    import trimesh

    part, full = as_mesh(pr["part"], "part"), as_mesh(pr["full"], "full")
    faces = trimesh.load(pr["full"], process=False).faces  # the file's numbering
    truth, sym = load_baryc_gt(pr["gt"], faces), load_baryc_gt(pr["sym"], faces)
    heat = HeatGeodesics(full)
    ids = np.arange(part.n_original)
    radius = region_radius(part)
    true_region = covered_region(full, from_original_ids(full, truth), radius)
    row = {"pair": pr["name"], "kind": pr["kind"], "cls": pr["cls"],
           "nv_part": part.n_vertices, "nv_full": full.n_vertices,
           "area_ratio": part.area / full.area}
    for m in methods:
        t0 = time.perf_counter()
        covered = None
        if m == "pyfmaps":
            dense = to_file_numbering(pyfmaps_map(part, full), part, full)
        elif m == "partial":
            dense, covered, row["partial_orientation"] = partial_map(pr, args)
        else:
            dense = qapcorr_map(pr, args)
        row[f"t_{m}"] = time.perf_counter() - t0
        e = dense_errors([dense], part, full, ids, truth, heat=heat)["error"][0]
        es = dense_errors([dense], part, full, ids, sym, heat=heat)["error"][0]
        if covered is None:  # the region a map without a mask covers: around its images
            got = covered_region(full, from_original_ids(full, dense), radius)
        else:
            got = np.zeros(full.n_vertices, dtype=bool)
            got[covered] = True
        row[m] = e
        row[f"{m}_sym"] = es
        row[f"{m}_iou"] = float((got & true_region).sum() / max((got | true_region).sum(), 1))
    return row


def report(rows: list[dict], methods) -> None:
    cols = ["pair", "area_ratio"] + [c for m in methods for c in (m, f"{m}_sym", f"{m}_iou",
                                                                   f"t_{m}")]
    print(markdown_table([{k: (round(v, 4) if isinstance(v, float) else v)
                           for k, v in r.items()} for r in rows], cols))
    print()
    by_class = []
    for kind in KINDS:
        for c in dict.fromkeys(r["cls"] for r in rows if r["kind"] == kind):
            mine = [r for r in rows if r["kind"] == kind and r["cls"] == c]
            row = {"kind": kind, "class": c, "pairs": len(mine)}
            for m in methods:
                got = [r for r in mine if m in r]
                if got:
                    row[m] = statistics.mean(r[m] for r in got)
                    row[f"{m}_iou"] = statistics.mean(r[f"{m}_iou"] for r in got)
            by_class.append(row)
    print(markdown_table(by_class, ["kind", "class", "pairs"]
                         + [c for m in methods for c in (m, f"{m}_iou")]))
    print()
    for kind in KINDS:
        mine = [r for r in rows if r["kind"] == kind]
        if not mine:
            continue
        for m in methods:
            vals = [r[m] for r in mine if m in r]
            if not vals:
                continue
            best = [min(r[m], r[f"{m}_sym"]) for r in mine if m in r]
            per_cls = {c: statistics.mean(r[m] for r in mine if r["cls"] == c and m in r)
                       for c in dict.fromkeys(r["cls"] for r in mine if m in r)}
            worst = max(per_cls, key=per_cls.get)
            print(f"* {kind} {m}: {len(vals)} pairs, mean {statistics.mean(vals):.4f}, "
                  f"median {statistics.median(vals):.4f}, max {max(vals):.4f}; "
                  f"mean of the better of direct / mirrored {statistics.mean(best):.4f}; "
                  f"IoU mean {statistics.mean(r[f'{m}_iou'] for r in mine if m in r):.3f}; "
                  f"worst class {worst} {per_cls[worst]:.4f}; "
                  f"median s {statistics.median(r[f't_{m}'] for r in mine if m in r):.1f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=SHARED / "meshes" / "shrec16_partial")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--classes", default="", help="comma-separated (default: all)")
    ap.add_argument("--shapes", default="", help="comma-separated shape numbers (default: all)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per IQP")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="rows file (resumes)")
    args = ap.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise SystemExit(f"unknown method(s) {', '.join(bad)} (known: {', '.join(METHODS)})")
    if not args.data.is_dir():
        raise SystemExit(f"no shared partial shapes at {args.data}")
    todo = pairs(args.data, args.kinds.split(","), set(filter(None, args.classes.split(","))),
                 {int(s) for s in args.shapes.split(",") if s})
    done = read_rows(args.json) if args.json else {}
    print(header("partial shapes: SHREC'16 cuts and holes into their full shapes"))
    rows = []
    for pr in todo:
        row = done.get(pr["name"]) or run_pair(pr, args, methods)
        if args.json and pr["name"] not in done:
            append_row(args.json, row)
        rows.append(row)
        print(pr["name"], {k: round(v, 4) for k, v in row.items() if isinstance(v, float)},
              flush=True)
    report(rows, methods)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
