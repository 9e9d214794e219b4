"""The paper's Table 2 on TOSCA: robustness to the SHREC'10 transformations.

Null shapes: pose 0 of each shared TOSCA class (``tosca/{class}0.off``; isometry's other pose is
``{class}2.off``, the farther of the two). Every transformation of
:mod:`qapcorr.studies.transforms` × strength 1..5 × method (:data:`qapcorr.studies.robustness.
METHODS`: ``paper`` = the paper's pipeline with the robust cotangent Laplacian and heat
geodesics, ``default`` = the package's defaults (verified hypotheses), ``graph`` = graph
Laplacian, ``commute`` = commute-time distances; ``pyfmaps`` = pyfmaps' documented pipeline,
dense error only, ``benchmarks/dense.py``'s ``pyfmaps_map``) is one cell: transform, match with
``qapcorr.match_shapes(X, Y, dense=True)``, score the primary alignment (Eq. 30, √area(X)) and its
dense map (ZoomOut protocol, √area(Y), 500 seeded rows).

Cells are appended to a JSON-lines cache (``--cache``, default ``benchmarks/.robustness.jsonl``)
keyed by class/transform/strength/method/seed/time limit/dense rows, so a rerun resumes; one
progress line per cell. Then the cumulative tables (columns ``1, ≤ 2, .., ≤ 5``: mean over
strengths 1..k and the classes run) of the Eq. 30 and the dense error, and the figure of error
against strength (``--figure``).

Run: ``python benchmarks/robustness.py`` (every class, transformation, strength, method),
subsets with ``--classes wolf --transforms holes,noise --strengths 1,2,3 --methods paper``;
``--jobs 2`` runs two cells at once (one process each; the cache is written here only).
The stage cache (``qapcorr cache info``) keeps the null shapes' stages 1--3 between cells.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import warnings
from pathlib import Path
from types import SimpleNamespace

from _harness import header

from qapcorr.correspondence.config import IQP_TIME_LIMIT, MatchConfig
from qapcorr.shapes.mesh import load_mesh
from qapcorr.studies._parallel import unordered
from qapcorr.studies.robustness import (
    DENSE_ROWS,
    METHODS,
    check_selection,
    cumulative_table,
    run_cell,
    table_markdown,
)
from qapcorr.studies.transforms import PARAMETERS, TRANSFORMS, apply_transform

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "tosca"
CLASSES = ("wolf", "centaur", "cat")
PEER = "pyfmaps"


def _list(spec: str, cast=str) -> list:
    return [cast(s.strip()) for s in spec.split(",") if s.strip()]


def key(c) -> str:
    """Cache key of a cell; lines written before the dense rows were keyed scored 1000."""
    return (f"{c['class']}/{c['transform']}/{c['strength']}/{c['method']}/{c['seed']}/{c['tl']}"
            f"/{c.get('rows', 1000)}")


def load_cache(path: Path) -> dict[str, dict]:
    out = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                c = json.loads(line)
                out[key(c)] = c
    return out


def peer_cell(null, t: str, s: int, pose, seed: int) -> dict:
    """pyfmaps' README pipeline on the same transformed pair: dense error only."""
    from dense import pyfmaps_map

    from qapcorr.correspondence.dense_eval import dense_errors

    t0 = time.perf_counter()
    y, gt = apply_transform(t, null, s, seed, pose=pose)
    fm, _ = pyfmaps_map(SimpleNamespace(x=SimpleNamespace(mesh=null), y=SimpleNamespace(mesh=y)))
    e = dense_errors([fm], null, y, gt[:, 0], gt[:, 1], max_rows=DENSE_ROWS, seed=seed)["error"][0]
    return dict(transform=t, strength=s, method=PEER, error=None, error_sym=None,
                dense_error=float(e), status="n/a", n_y=int(y.n_vertices),
                time_s=time.perf_counter() - t0)


_MESHES: dict[str, tuple] = {}


def bench_cell(data: Path, c: dict) -> dict:
    """One cell of the grid, in whichever process runs it: the cache line it adds."""
    if str(Path(__file__).parent) not in sys.path:  # a worker imports dense.py (the peer row)
        sys.path.insert(0, str(Path(__file__).parent))
    logging.getLogger("qapcorr").setLevel(logging.ERROR)  # intake's repair notes, per cell
    cls = c["class"]
    if cls not in _MESHES:  # once per class and process
        _MESHES[cls] = (load_mesh(data / f"{cls}0.off"), load_mesh(data / f"{cls}2.off"))
    null, pose = _MESHES[cls]
    t, s, m, seed = c["transform"], c["strength"], c["method"], c["seed"]
    cfg = MatchConfig(time_limit=c["tl"], progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = (peer_cell(null, t, s, pose, seed) if m == PEER else
               run_cell(null, t, s, m, pose=pose, seed=seed, config=cfg))
    return {**c, **out}


def print_cell(hit: dict) -> None:
    err = "—" if hit["error"] is None else f"{hit['error']:.4f}"
    print(f"{hit['class']:<8} {hit['method']:<8} {hit['transform']:<13} {hit['strength']}  "
          f"error {err}  dense {hit['dense_error']:.4f}  n_y {hit['n_y']:>6}  "
          f"{hit['time_s']:6.1f} s", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--transforms", default=",".join(TRANSFORMS))
    ap.add_argument("--strengths", default="1,2,3,4,5")
    ap.add_argument("--methods", default=",".join(METHODS) + f",{PEER}")
    ap.add_argument("--time-limit", type=float, default=IQP_TIME_LIMIT)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="cells at once, one process each")
    ap.add_argument("--cache", type=Path, default=Path(__file__).with_name(".robustness.jsonl"))
    ap.add_argument("--figure", type=Path, default=None, help="error vs strength, .png/.svg")
    ap.add_argument("--no-run", action="store_true", help="tables from the cache only")
    args = ap.parse_args(argv)
    classes, transforms = _list(args.classes), _list(args.transforms)
    strengths, methods = _list(args.strengths, int), _list(args.methods)
    check_selection(transforms, strengths, [m for m in methods if m != PEER] or ["default"])
    print(header("qapcorr robustness (paper Table 2, SHREC'10 transformations on TOSCA)"))
    cache = load_cache(args.cache)
    grid = [{"class": cls, "transform": t, "strength": s, "method": m, "seed": args.seed,
             "tl": args.time_limit, "rows": DENSE_ROWS}
            for cls in classes for m in methods for t in transforms for s in strengths]
    cells = [cache[key(c)] for c in grid if key(c) in cache]
    for hit in cells:
        print_cell(hit)
    pending = [] if args.no_run else [c for c in grid if key(c) not in cache]
    t_start = time.perf_counter()
    for hit in unordered(bench_cell, ((args.data, c) for c in pending), args.jobs):
        with args.cache.open("a") as fh:  # only this process writes the cache
            fh.write(json.dumps(hit) + "\n")
        cells.append(hit)
        print_cell(hit)
    wall = time.perf_counter() - t_start
    order = {key(c): i for i, c in enumerate(grid)}
    cells.sort(key=lambda c: order[key(c)])
    print(f"\n{len(cells)} cells ({len(pending)} run now with --jobs {args.jobs}, {wall:.0f} s "
          f"wall; cell times sum {sum(c['time_s'] for c in cells):.0f} s)\n")
    print("Strength parameters: " + "; ".join(
        f"{t} {', '.join(f'{p:g}' for p in PARAMETERS[t])}" for t in transforms) + "\n")
    for value, label in (("error", "Eq. 30 error of the primary (√area(X))"),
                         ("dense_error", "dense error of the primary (√area(Y))")):
        print(f"### {label}, classes {', '.join(classes)}\n")
        print(table_markdown(cumulative_table(cells, value)) + "\n")
    report_goal(cells)
    report_stages(cells)
    if args.figure is not None and cells:
        from qapcorr.viz.figures import robustness_curves

        # one line per method and class when there are several classes
        several = len({c["class"] for c in cells}) > 1
        robustness_curves([{**c, "method": f"{c['method']} {c['class']}"} if several else c
                           for c in cells if c["error"] is not None], args.figure)
        print(f"figure: {args.figure}")
    return 0


def report_goal(cells: list[dict]) -> None:
    """The accuracy target per class: the paper method, strengths <= 3, <= 0.05 √area."""
    goal = [c for c in cells if c["method"] == "paper" and c["strength"] <= 3
            and c["transform"] not in ("topology", "local-scale") and c["error"] is not None]
    for cls in dict.fromkeys(c["class"] for c in goal):
        mine = [c for c in goal if c["class"] == cls]
        misses = [f"{c['transform']} {c['strength']} ({c['error']:.3f})" for c in mine
                  if c["error"] > 0.05]
        print(f"goal {cls} (default, strengths <= 3, error <= 0.05 √area, topology/local "
              f"scale excluded): {len(mine) - len(misses)}/{len(mine)} cells"
              + (f"; misses: {', '.join(misses)}" if misses else ""))


def report_stages(cells: list[dict]) -> None:
    """Seconds per stage summed over the cells that recorded them, per class."""
    for cls in dict.fromkeys(c["class"] for c in cells):
        mine = [c["stages"] for c in cells if c["class"] == cls and c.get("stages")]
        if mine:
            print(f"stages {cls} ({len(mine)} cells, s): " + ", ".join(
                f"{k} {sum(m[k] for m in mine):.0f}" for k in mine[0]))


if __name__ == "__main__":
    sys.exit(main())
