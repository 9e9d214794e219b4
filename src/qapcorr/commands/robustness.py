"""``qapcorr robustness MESH``: the paper's Table 2 on a user's null shape.

Each SHREC'10-style transformation (:mod:`qapcorr.studies.transforms`) at each strength is
applied to MESH, the result matched back from MESH with the pipeline and scored against the
transformation's ground truth; the table is the paper's cumulative layout
(:func:`qapcorr.studies.robustness.cumulative_table`). ``isometry`` needs another pose of the
same shape with the same vertex numbering (``--pose``); without one it is left out of the
default list.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from .match import add_run_options, add_sampling_options
from .sweep import EXIT_INTERRUPTED

NAME = "robustness"
HELP = ("Table 2: apply the SHREC'10-style transformations (holes, noise, scaling, ...) to a "
        "mesh at strengths 1-5, match each back and tabulate the errors")


def add_arguments(p) -> None:
    """Register the options of ``qapcorr robustness``."""
    p.add_argument("mesh", help="the null shape (.off/.obj/.ply)")
    p.add_argument("--pose", default=None, metavar="FILE",
                   help="another pose of the same shape, same vertex numbering (enables the "
                        "isometry transformation)")
    p.add_argument("--transforms", default=None, metavar="A,B,...",
                   help="comma-separated transformations (default: all; isometry only with "
                        "--pose)")
    p.add_argument("--strengths", default="1,2,3,4,5", metavar="1,2,...",
                   help="comma-separated strengths in 1..5 (default: all)")
    p.add_argument("--methods", default="default", metavar="A,B,...",
                   help="comma-separated methods: default (the verified pipeline), paper "
                        "(the paper's: verify=False, ZoomOut), graph (graph Laplacian), commute "
                        "(commute-time metric), wide-switch (eigenfunction orders searched "
                        "within 20%%); the last three are paper with one change; default: "
                        "default")
    p.add_argument("--no-dense", dest="dense", action="store_false",
                   help="score the sample-level map only (no dense map: faster)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="cells run at once, one process each (default 1; -1 = all cores)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run the cells on a dask.distributed scheduler (e.g. tcp://host:8786), "
                        "as qapcorr sweep --dask does")
    p.add_argument("--log", default=None, metavar="FILE",
                   help="JSON-lines log of the cells: cells already in it are not run again, "
                        "new ones are appended as they end (rerun the same command to resume)")
    add_sampling_options(p)
    add_run_options(p)


def _names(spec: str, option: str) -> list[str]:
    names = [s.strip() for s in spec.split(",")]
    if not all(names):
        raise ValueError(f"{option} must be a comma-separated list, got {spec!r}")
    return names


def _strengths(spec: str) -> list[int]:
    out = []
    for s in _names(spec, "--strengths"):
        try:
            out.append(int(s))
        except ValueError:
            raise ValueError(f"--strengths must be integers in 1..5, got {s!r}") from None
    return out


def selection(args) -> tuple[list[str], list[int], list[str]]:
    """The transformations, strengths and methods asked for, checked (``ValueError``)."""
    from ..studies._parallel import check_jobs
    from ..studies.robustness import check_selection
    from ..studies.transforms import TRANSFORMS

    if args.transforms is None:
        transforms = [t for t in TRANSFORMS if t != "isometry" or args.pose is not None]
    else:
        transforms = _names(args.transforms, "--transforms")
    strengths, methods = _strengths(args.strengths), _names(args.methods, "--methods")
    check_selection(transforms, strengths, methods)
    if args.jobs is not None:
        check_jobs(args.jobs)
        if args.dask is not None:
            raise ValueError("give --jobs or --dask, not both (a dask cluster sets its own "
                             "parallelism)")
    if "isometry" in transforms and args.pose is None:
        raise ValueError("--transforms isometry needs --pose (another pose of the same shape)")
    return transforms, strengths, methods


def run(args) -> int:
    """Run the cells, one progress line each on stderr, then print the table (or JSON)."""
    from ..correspondence.config import MatchConfig
    from ..shapes.mesh import load_mesh
    from ..studies.robustness import cumulative_table, run_cells, table_markdown

    for f in (args.mesh, args.pose):
        if f is not None and not Path(f).is_file():
            raise FileNotFoundError(f"no such mesh file: {f}")
    transforms, strengths, methods = selection(args)
    if args.time_limit is not None and math.isinf(args.time_limit):
        args.time_limit = None
    config = MatchConfig(n_x=args.n_x, n_y=args.n_y, k=args.k, lam=args.lam, seed=args.seed,
                         n_coarse=args.n_coarse, cache=args.cache, time_limit=args.time_limit,
                         progress=False)
    null = load_mesh(args.mesh)
    pose = load_mesh(args.pose) if args.pose is not None else None

    def progress(c: dict) -> None:
        if not getattr(args, "quiet", False):
            d = c["dense_error"]
            print(f"{c['method']} {c['transform']} {c['strength']}: error {c['error']:.4f}"
                  + ("" if d is None else f", dense {d:.4f}") + f" ({c['time_s']:.1f} s)",
                  file=sys.stderr, flush=True)

    try:
        cells = run_cells(null, transforms, strengths, methods, pose=pose, seed=args.seed,
                          config=config, dense=args.dense, n_jobs=args.jobs,
                          dask_address=args.dask, log=args.log, on_cell=progress)
    except KeyboardInterrupt:
        if args.log is None:
            raise
        print(f"qapcorr: robustness interrupted; the finished cells are logged in {args.log}: "
              "run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    tables = {v: cumulative_table(cells, v) for v in ("error", "dense_error")}
    if args.json:
        print(json.dumps({"mesh": str(args.mesh), "cells": cells, "tables": tables}))
        return 0
    print(f"Eq. 30 error of the primary alignment, units of sqrt(area) of {null.name}; column "
          "'<= k' = mean over strengths 1..k\n")
    print(table_markdown(tables["error"]))
    if args.dense:
        print("\ndense error of the primary alignment (units of sqrt(area) of the transformed "
              "mesh)\n")
        print(table_markdown(tables["dense_error"]))
    return 0
