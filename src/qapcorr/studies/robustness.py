"""The paper's Table 2: robustness to the SHREC'10 transformations, on a null shape.

Each *cell* is one transformation (:mod:`qapcorr.studies.transforms`) at one strength, matched
from the null shape X to the transformed Y by :func:`qapcorr.match_shapes` with one *method*
(:data:`METHODS`), and scored against the transformation's ground truth: the primary
alignment's Eq. 30 error (:mod:`~qapcorr.correspondence.evaluation`, units of √area(X)) and,
with ``dense=True``, its dense map's error (:mod:`~qapcorr.correspondence.dense_eval`, units of
√area(Y), on a seeded subset of rows).

:func:`cumulative_table` lays the cells out as the paper does: one row per method ×
transformation (and an all-transformations average per method), columns ``1, ≤ 2, .., ≤ 5`` =
the mean error over strengths ``1..k`` (and over the classes in the rows).
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..correspondence.config import MatchConfig
from ..correspondence.dense_eval import score_dense
from ..correspondence.evaluation import GroundTruth, pair_errors
from ..correspondence.pipeline import match_shapes
from ..shapes.cache import entry_key
from ..shapes.mesh import Mesh, from_original_ids
from ._parallel import check_jobs, unordered
from ._sweep.common import canonical
from ._sweep.runner import RunLog, dask_backend
from ._sweep.tables import read_jsonl
from .transforms import STRENGTHS, TRANSFORMS, apply_transform

__all__ = ["METHODS", "run_cell", "run_cells", "cumulative_table", "table_markdown", "COLUMNS",
           "check_selection", "DENSE_ROWS", "cell_key", "CELL_KEY_VERSION"]

#: method -> MatchConfig overrides. ``default``: the package's defaults (robust_laplacian's
#: intrinsic-Delaunay cotangent Laplacian, heat geodesics, map hypotheses verified on their dense
#: maps); ``paper``: the paper's pipeline (one IQP per kept sign sequence, no verification,
#: ZoomOut dense maps), the paper's "cotangent" row; ``graph``: the combinatorial graph
#: Laplacian (the paper's second row); ``commute``: commute-time distances instead of
#: geodesics; ``wide-switch``: eigenfunction orders searched among eigenvalues within 20 %
#: (not 5 %), for removals that move an eigenvalue past its neighbours (holes). The last three
#: change one setting of ``paper``.
_PAPER = {"verify": False, "dense_method": "zoomout"}
METHODS: dict[str, dict[str, Any]] = {
    "default": {},
    "paper": _PAPER,
    "graph": {**_PAPER, "laplacian": "graph"},
    "commute": {**_PAPER, "metric": "commute"},
    "wide-switch": {**_PAPER, "switch_gap": 0.2},
}
#: The cumulative columns of the paper's Table 2.
COLUMNS = ("1", "≤ 2", "≤ 3", "≤ 4", "≤ 5")
#: Rows of the dense error scored per cell (a seeded subset): the 28k-row identity of the
#: cat costs one heat solve per row scored, which would dominate the cell. The subset's
#: spread against all rows is measured in benchmarks/README.md ("robustness.py").
DENSE_ROWS = 500
#: Bumped when the meaning of a cell's key changes, so an old log is not read as new cells.
CELL_KEY_VERSION = 1


def check_selection(transforms: Sequence[str], strengths: Sequence[int],
                    methods: Sequence[str]) -> None:
    """``ValueError`` naming the first unknown transformation, strength or method."""
    for t in transforms:
        if t not in TRANSFORMS:
            raise ValueError(f"unknown transformation {t!r} (known: {', '.join(TRANSFORMS)})")
    for s in strengths:
        if s not in STRENGTHS:
            raise ValueError(f"strength must be in 1..5, got {s!r}")
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r} (known: {', '.join(METHODS)})")
    if not (transforms and strengths and methods):
        raise ValueError("nothing to run: empty list of transformations, strengths or methods")


def run_cell(null: Mesh, transform: str, strength: int, method: str = "default", *,
             pose: Mesh | None = None, seed: int = 0, config: MatchConfig | None = None,
             dense: bool = True, dense_rows: int | None = DENSE_ROWS) -> dict[str, Any]:
    """Transform ``null``, match it to the result, score it: one cell of the table.

    Parameters
    ----------
    null : Mesh
        The null shape X.
    transform, strength, method
        A name of :data:`~qapcorr.studies.transforms.TRANSFORMS`, 1..5, a name of
        :data:`METHODS`.
    pose : Mesh, optional
        The class's other pose (``isometry`` only).
    seed : int
        Seeds the transformation and the pipeline.
    config : MatchConfig, optional
        Base settings (the method's overrides and ``dense`` are applied on top).
    dense : bool
        Also compute and score the dense map.
    dense_rows : int, optional
        Ground-truth rows the dense error scores (seeded subset; None: all).

    Returns
    -------
    dict
        ``transform``, ``strength``, ``method``, ``error`` (primary, Eq. 30), ``error_sym``
        (the other alignment, if any), ``dense_error``, ``status`` of the primary's IQP,
        ``n_y`` (vertices of the transformed mesh), ``time_s`` (transform + match + scoring),
        ``stages`` (seconds: ``transform``, ``prepare`` (stages 1--3), ``signs``, ``iqp`` and
        ``dense`` summed over the alignments, ``score``).
    """
    check_selection([transform], [strength], [method])
    t0 = time.perf_counter()
    y, gt = apply_transform(transform, null, strength, seed, pose=pose)
    t_transform = time.perf_counter() - t0
    cfg = MatchConfig.resolve(config, **METHODS[method], dense=dense, seed=seed)
    r = match_shapes(null, y, cfg)
    t_match = time.perf_counter()
    g = GroundTruth.from_pairs(r.x.mesh, r.y.mesh, gt[:, 0], gt[:, 1], name=transform)
    rows = np.asarray(r.x.samples.distances[:cfg.n_x], dtype=np.float64)
    errs = [float(np.nanmean(pair_errors(rows, from_original_ids(r.y.mesh, a.pairs[:, 1]), g)))
            / r.x.sqrt_area for a in r.alignments]
    dense_error = None
    if dense:
        score_dense(r, g, max_rows=dense_rows, seed=seed, primary_only=True)
        dense_error = r.primary.scores.get("dense_error")
    t_end = time.perf_counter()
    return dict(transform=transform, strength=int(strength), method=method, error=errs[0],
                error_sym=errs[1] if len(errs) > 1 else None, dense_error=dense_error,
                status=r.primary.status, n_y=int(r.y.mesh.n_vertices), time_s=t_end - t0,
                stages=_stages(r.timings, t_transform, t_end - t_match))


def _stages(timings: Mapping[str, Any], t_transform: float, t_score: float) -> dict[str, float]:
    """Seconds per stage of one cell, from the pipeline's timings (lists are summed)."""
    def total(key: str) -> float:
        v = timings.get(key, 0.0)
        return float(sum(v)) if isinstance(v, list) else float(v)

    return {"transform": t_transform, "prepare": total("prepare"), "signs": total("signs"),
            "iqp": total("iqp"), "dense": total("dense"),  # dense_lbo is inside dense
            "score": t_score}


def _mean(values: Iterable) -> float | None:
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return float(np.mean(v)) if v else None


def cumulative_table(cells: Iterable[Mapping], value: str = "error") -> list[dict[str, Any]]:
    """The paper's layout: ``{method, transform, "1", "≤ 2", .., "≤ 5"}`` rows.

    Column ``≤ k`` is the mean of ``value`` over the cells of strengths ``1..k`` (every class
    among ``cells`` included); ``None`` where no such cell was run. Per method, a last row
    ``transform = "average"`` averages the transformations' entries column by column.
    """
    cells = [c for c in cells if c.get(value) is not None]
    methods = list(dict.fromkeys(c["method"] for c in cells))
    transforms = [t for t in TRANSFORMS if any(c["transform"] == t for c in cells)]
    out: list[dict[str, Any]] = []
    for m in methods:
        mine = []
        for t in transforms:
            pts = [c for c in cells if c["method"] == m and c["transform"] == t]
            if not pts:
                continue
            row: dict[str, Any] = {"method": m, "transform": t}
            for k, col in zip(STRENGTHS, COLUMNS, strict=True):
                row[col] = _mean(c[value] for c in pts if c["strength"] <= k)
            mine.append(row)
        if len(mine) > 1:
            mine.append({"method": m, "transform": "average",
                         **{col: _mean(r[col] for r in mine) for col in COLUMNS}})
        out += mine
    return out


def table_markdown(rows: Sequence[Mapping], *, bold_below: float | None = 0.05) -> str:
    """A :func:`cumulative_table` as Markdown (entries ≤ ``bold_below`` in bold)."""
    def cell(v) -> str:
        if v is None:
            return "—"
        s = f"{v:.3f}"
        return f"**{s}**" if bold_below is not None and v <= bold_below else s

    lines = ["| method | transformation | " + " | ".join(COLUMNS) + " |",
             "|---|---|" + "---|" * len(COLUMNS)]
    lines += [f"| {r['method']} | {r['transform']} | "
              + " | ".join(cell(r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def cell_key(null: Mesh, transform: str, strength: int, method: str = "default", *,
             pose: Mesh | None = None, seed: int = 0, config: MatchConfig | None = None,
             dense: bool = True, dense_rows: int | None = DENSE_ROWS) -> str:
    """The stable key of one cell (:func:`run_cell`'s arguments): 16 hex digits of a SHA-256.

    What enters: the transformation, strength, method and seed, every setting of the match
    (:meth:`MatchConfig.params` after the method's overrides), ``dense`` and ``dense_rows``,
    and the null shape's content (vertices, faces, file ids; not its name), the pose's too for
    ``isometry``. A log (:func:`run_cells` ``log=``) keeps cells by this key.
    """
    cfg = MatchConfig.resolve(config, **METHODS[method], dense=dense, seed=seed)
    # the cache's content key of a mesh (its surface and numbering, not its name)
    digest = lambda m: None if m is None else entry_key(m, {})  # noqa: E731
    payload = {"v": CELL_KEY_VERSION, "transform": transform, "strength": int(strength),
               "method": method, "seed": int(seed), "dense": bool(dense),
               "dense_rows": dense_rows, "config": cfg.params(), "null": digest(null),
               "pose": digest(pose) if transform == "isometry" else None}
    return hashlib.sha256(canonical(payload).encode()).hexdigest()[:16]


def run_cells(null: Mesh, transforms: Sequence[str], strengths: Sequence[int],
              methods: Sequence[str], *, pose: Mesh | None = None, seed: int = 0,
              config: MatchConfig | None = None, dense: bool = True, n_jobs: int | None = None,
              client=None, dask_address: str | None = None,
              log: str | os.PathLike | None = None,
              on_cell: Callable[[dict], None] | None = None) -> list[dict[str, Any]]:
    """:func:`run_cell` for every method × transformation × strength.

    The cells run on the engine of :func:`~qapcorr.studies.experiments.run_sweep`: here, in
    joblib worker processes, or on a dask cluster through joblib's dask backend, and with
    ``log`` they resume from a JSON-lines log as a sweep resumes from ``runs.jsonl``.

    Parameters
    ----------
    null : Mesh
        The null shape X.
    transforms, strengths, methods : sequence
        Names of :data:`~qapcorr.studies.transforms.TRANSFORMS`, strengths 1..5, names of
        :data:`METHODS` (``ValueError`` naming the first unknown one, before anything runs).
    pose : Mesh, optional
        The class's other pose (``isometry`` needs it: ``ValueError`` without).
    seed : int
        Seeds the transformations and the pipeline.
    config : MatchConfig, optional
        Base settings of the match (see :func:`run_cell`).
    dense : bool
        Also compute and score each dense map.
    n_jobs : int, optional
        Cells at once: joblib worker processes (default 1, all in this process; -1: one per
        core), or dask workers with ``client``/``dask_address`` (default -1: every worker).
        Each cell's shape preparation stays in its worker.
    client : distributed.Client, optional
        Run the cells on this dask cluster.
    dask_address : str, optional
        Or on the dask scheduler at this address (``tcp://host:8786``); ``OSError`` when it
        cannot be reached.
    log : path, optional
        A JSON-lines file (created with its folder when missing): the cells it holds under
        their :func:`cell_key` are taken from it and not run again, and each new cell is
        appended as it ends, so a killed or interrupted run resumes where it stopped.
    on_cell : callable, optional
        ``on_cell(cell)`` as each new cell ends (a progress line; not for logged cells).

    Returns
    -------
    list of dict
        The cells (:func:`run_cell`'s dicts plus their ``key``), in method × transformation ×
        strength order whatever the engine.
    """
    check_selection(transforms, strengths, methods)
    if "isometry" in transforms and pose is None:
        raise ValueError("isometry needs another pose of the null shape's class (pose)")
    if n_jobs is None:
        n_jobs = -1 if (client is not None or dask_address is not None) else 1
    check_jobs(n_jobs)
    grid = [(m, t, s) for m in methods for t in transforms for s in strengths]
    keys = [cell_key(null, t, s, m, pose=pose, seed=seed, config=config, dense=dense)
            for m, t, s in grid]
    path = None if log is None else Path(log)
    done: dict[str, dict[str, Any]] = {}
    if path is not None:
        if path.is_dir():
            raise IsADirectoryError(f"log {path} is a folder, not a JSON-lines file")
        path.parent.mkdir(parents=True, exist_ok=True)
        wanted = set(keys)
        done = {c["key"]: c for c in read_jsonl(path) if c.get("key") in wanted}
    todo = {k: g for k, g in zip(keys, grid, strict=True) if k not in done}  # once per key
    calls = [(key, null, t, s, m, pose, seed, config, dense) for key, (m, t, s) in todo.items()]
    with dask_backend(dask_address, client) as backend, RunLog(path) as cells_log:
        for c in unordered(_cell, calls, n_jobs, backend):
            cells_log.append(c)
            done[c["key"]] = c
            if on_cell is not None:
                on_cell(c)
    return [done[k] for k in keys]


def _cell(key, null, transform, strength, method, pose, seed, config, dense) -> dict[str, Any]:
    """:func:`run_cell` with positional arguments (what a worker is sent), plus its key."""
    return {"key": key, **run_cell(null, transform, strength, method, pose=pose, seed=seed,
                                   config=config, dense=dense)}
