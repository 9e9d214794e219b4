"""Stages 1--3 of the pipeline for one shape: scale, Laplace--Beltrami eigenpairs, FPS.

:func:`prepare_shape` turns a :class:`~qapcorr.shapes.mesh.Mesh` into a :class:`ShapeData`
(everything the matching stages read); :func:`prepare_shapes` does it for a pair, in two
processes when the meshes are large enough for that to pay. Both keep their results in an
on-disk cache (:mod:`qapcorr.shapes.cache`) unless told not to. :func:`qapcorr.match_shapes`
calls these; they are public so that a notebook or an experiment can run the stages alone.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .cache import entry_key, load_entry, resolve_cache, store_entry
from .distances import HeatGeodesics, geodesic_diameter
from .mesh import Mesh, load_mesh, make_mesh
from .sampling import FPSResult, farthest_point_sampling
from .scale import normalize_scale
from .spectral import Spectrum, spectrum

__all__ = ["ShapeData", "as_mesh", "prepare_shape", "prepare_shapes", "cached_spectrum",
           "SCALES", "PARALLEL_MIN_WORK"]

#: Scale normalisations of :func:`prepare_shape`. ``"mean-distance"`` equalises the mean
#: geodesic distance between the coarse FPS samples (about uniform in area): the metric term
#: compares distances, and a pose change that stretches the surface (TOSCA cat2 and michael2,
#: whose true-map distances are 5--7 % shorter at equal area) moves the area but not the mean
#: distance much. Yet on the shared benchmark it scores worse than area normalisation (README,
#: "What misses, and why"), so the default stays ``"area"``.
SCALES = ("area", "diameter", "mean-distance")

#: ``workers=None`` prepares the two shapes in parallel when both have at least this many
#: vertex x coarse-sample products (the heat solves of the FPS): below it the ~2 s start-up of
#: the worker process (importing numpy, scipy and potpourri3d) costs more than it saves.
PARALLEL_MIN_WORK = 10_000_000

# Seconds the loky worker of prepare_shapes stays alive idle: long enough for the next pair of
# a notebook or a benchmark loop to reuse it, short enough not to hold memory for long.
_WORKER_IDLE = 60


@dataclass(eq=False)
class ShapeData:
    """Everything computed on one shape.

    Attributes
    ----------
    mesh : Mesh
        The loaded mesh (file ids, original scale).
    scaled : Mesh
        The same mesh after scale normalisation (what everything below refers to).
    factor : float
        Coordinates of ``scaled`` = ``factor`` x those of ``mesh``.
    spectrum : Spectrum
        Eigenpairs of ``scaled`` (constant first).
    samples : FPSResult
        Coarse FPS samples of ``scaled`` with their heat-method distance rows.
    heat : HeatGeodesics
        The prefactored heat solver of ``scaled``.
    timings : dict
        Seconds per stage: ``lbo``, ``geodesics`` (heat factorisation and solves), ``sampling``
        (the FPS bookkeeping around the solves); with the cache on, also ``cache``: the
        look-up, plus on a miss writing the entry, plus on a hit reading it. A hit computes
        nothing but the heat solver (a factorisation cannot be stored), so it reports
        ``lbo = sampling = 0.0`` and ``geodesics`` = the time to refactorise.
    """

    mesh: Mesh
    scaled: Mesh
    factor: float
    spectrum: Spectrum
    samples: FPSResult
    heat: HeatGeodesics
    timings: dict[str, float] = field(default_factory=dict)

    def distance_rows(self) -> dict[int, np.ndarray]:
        """``{vertex: its FPS distance row}`` for every coarse sample: the geodesic fields the
        later stages need not solve again."""
        return {int(v): self.samples.distances[j] for j, v in enumerate(self.samples.indices)}

    @property
    def sqrt_area(self) -> float:
        """√area of ``scaled`` (1 for ``scale="area"``)."""
        return float(np.sqrt(self.scaled.area))


def as_mesh(obj, name: str = "mesh") -> Mesh:
    """A :class:`Mesh` from a path or a mesh object (``Mesh`` or anything with vertices/faces)."""
    if isinstance(obj, Mesh):
        return obj
    if isinstance(obj, str | Path):
        return load_mesh(obj)
    if hasattr(obj, "vertices") and hasattr(obj, "faces"):
        return make_mesh(np.asarray(obj.vertices), np.asarray(obj.faces),
                         getattr(obj, "name", None) or name)
    raise TypeError(f"{name}: expected a path or a mesh, got {type(obj).__name__}")


def prepare_shape(mesh: Mesh, *, n_samples: int, n_eigs: int, laplacian: str = "robust",
                  scale: str = "area", seed: int = 0, start: int | None = None,
                  cache: bool | str | os.PathLike | None = True) -> ShapeData:
    """Scale, eigenpairs and FPS of one shape (stages 1--3), from the cache when it has them.

    Parameters
    ----------
    mesh : Mesh
    n_samples : int
        Coarse FPS samples (the matching samples are a prefix).
    n_eigs : int
        Eigenpairs to compute, constant included.
    laplacian : {"robust", "cotan", "graph"}
    scale : {"area", "diameter", "mean-distance"}
        Unit area; unit geodesic diameter (the paper's); or unit mean geodesic distance between
        the ``n_samples`` FPS samples (:data:`SCALES`).
    seed : int
        FPS start vertex seed (ignored when ``start`` is given).
    start : int, optional
        FPS start vertex.
    cache : bool, str or path-like, optional
        True (default): look the result up in, and store it to, :func:`~qapcorr.shapes.cache.
        cache_dir`; a path: that folder instead; False or None: compute, store nothing. A
        result read from the cache equals the computed one array for array; the key is the
        mesh's arrays (not its name) and every parameter above (:mod:`qapcorr.shapes.cache`).

    Returns
    -------
    ShapeData
    """
    check_scale(scale)
    params = _params(n_samples, n_eigs, laplacian, scale, seed, start)
    folder = resolve_cache(cache)
    if folder is None:
        return _compute_shape(mesh, **params)
    hit, key, t_lookup = _lookup(mesh, params, folder)
    if hit is not None:
        return hit
    return _store(_compute_shape(mesh, **params), folder, key, t_lookup)


def _params(n_samples: int, n_eigs: int, laplacian: str = "robust", scale: str = "area",
            seed: int = 0, start: int | None = None) -> dict[str, Any]:
    """Every parameter of :func:`prepare_shape` that changes its result, defaults filled in (the
    cache key; also what a worker receives)."""
    return dict(n_samples=n_samples, n_eigs=n_eigs, laplacian=laplacian, scale=scale, seed=seed,
                start=start)


def _compute_shape(mesh: Mesh, *, n_samples: int, n_eigs: int, laplacian: str, scale: str,
                   seed: int, start: int | None) -> ShapeData:
    """Stages 1--3 computed (no cache; the parameters are :func:`prepare_shape`'s)."""
    t = {}
    t0 = time.perf_counter()
    scaled, f = normalize_scale(mesh, "area")
    heat = HeatGeodesics(scaled)
    t["geodesics"] = time.perf_counter() - t0
    if scale == "diameter":
        t0 = time.perf_counter()
        diam = geodesic_diameter(scaled, heat, seed=seed)
        scaled, f = scaled.scaled(1.0 / diam), f / diam
        heat = HeatGeodesics(scaled)
        t["geodesics"] += time.perf_counter() - t0

    solve_time = [0.0]

    def timed(v: int) -> np.ndarray:
        s = time.perf_counter()
        d = heat.from_vertex(v)
        solve_time[0] += time.perf_counter() - s
        return d

    t0 = time.perf_counter()
    n_samples = min(int(n_samples), scaled.n_vertices)
    # FPS is scale-invariant: the samples are the same under every normalisation
    samples = farthest_point_sampling(timed, scaled.n_vertices, n_samples, seed=seed,
                                      start=start, dtype=np.float32)
    total = time.perf_counter() - t0
    t["geodesics"] += solve_time[0]
    t["sampling"] = total - solve_time[0]
    if scale == "mean-distance" and n_samples > 1:
        t0 = time.perf_counter()
        block = samples.distances[:, samples.indices].astype(np.float64)
        m = float(block.sum() / (n_samples * (n_samples - 1)))
        scaled, f = scaled.scaled(1.0 / m), f / m
        heat = HeatGeodesics(scaled)  # heat-method distances scale exactly with the mesh
        samples = FPSResult(samples.indices, (samples.distances / m).astype(np.float32),
                            samples.radii / m)
        t["geodesics"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    spec = spectrum(scaled, n_eigs, kind=laplacian, seed=seed)
    t["lbo"] = time.perf_counter() - t0
    return ShapeData(mesh, scaled, f, spec, samples, heat, t)


# ---- the cache: ShapeData <-> the arrays of an entry (qapcorr.shapes.cache stores arrays)

def _expected(mesh: Mesh, params: dict[str, Any]) -> dict[str, tuple[str, tuple[int, ...]]]:
    """Kind and shape of each stored array for ``mesh`` and ``params``: an entry that disagrees
    is corrupt (or from code that stored something else) and is recomputed."""
    n = mesh.n_vertices
    s, k = min(int(params["n_samples"]), n), int(params["n_eigs"])
    return {"vertices": ("f", (n, 3)), "factor": ("f", ()), "evals": ("f", (k,)),
            "evecs": ("f", (n, k)), "mass": ("f", (n,)), "kind": ("U", ()),
            "indices": ("i", (s,)), "distances": ("f", (s, n)), "radii": ("f", (s,))}


def _to_arrays(shape: ShapeData) -> dict[str, np.ndarray]:
    sp, fps = shape.spectrum, shape.samples
    return {"vertices": shape.scaled.vertices, "factor": np.array(shape.factor, dtype=np.float64),
            "evals": sp.evals, "evecs": sp.evecs, "mass": sp.mass, "kind": np.array(sp.kind),
            "indices": fps.indices, "distances": fps.distances, "radii": fps.radii}


def _lookup(mesh: Mesh, params: dict[str, Any], folder: Path
            ) -> tuple[ShapeData | None, str, float]:
    """``(the cached ShapeData or None, the key, seconds spent)``."""
    t0 = time.perf_counter()
    key = entry_key(mesh, params)
    try:
        expected = _expected(mesh, params)
    except (TypeError, ValueError):  # not integers: let the computation report it
        return None, key, time.perf_counter() - t0
    a = load_entry(folder, key, expected)
    if a is None:
        return None, key, time.perf_counter() - t0
    # the caller's mesh with the stored coordinates: its name and file ids are the caller's
    scaled = mesh.with_vertices(a["vertices"])
    spec = Spectrum(a["evals"], a["evecs"], a["mass"], str(a["kind"]))
    samples = FPSResult(a["indices"], a["distances"], a["radii"])
    t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    heat = HeatGeodesics(scaled)  # a factorisation cannot be stored: rebuilt from the arrays
    t = {"lbo": 0.0, "geodesics": time.perf_counter() - t0, "sampling": 0.0, "cache": t_load}
    return ShapeData(mesh, scaled, float(a["factor"]), spec, samples, heat, t), key, t_load


def _store(shape: ShapeData, folder: Path, key: str, t_lookup: float) -> ShapeData:
    t0 = time.perf_counter()
    store_entry(folder, key, _to_arrays(shape))
    shape.timings["cache"] = t_lookup + time.perf_counter() - t0
    return shape


def cached_spectrum(mesh: Mesh, k: int, *, kind: str = "robust", seed: int = 0,
                    cache: bool | str | os.PathLike | None = True) -> Spectrum:
    """:func:`~qapcorr.shapes.spectral.spectrum` of ``mesh``, through the stage cache.

    The dense map's ZoomOut needs ``dense_k`` (60) eigenpairs of both shapes, more than stages
    1--3 keep; matching one null shape against many (the robustness table, a scan against its
    template) would solve the same 60-eigenpair problem on it every time. The entry is keyed on
    ``mesh``'s arrays (pass the *scaled* mesh) and ``(k, kind, seed)``, checked and written like
    :func:`prepare_shape`'s; ``cache`` as there (False or None: compute, store nothing).
    """
    folder = resolve_cache(cache)
    if folder is None:
        return spectrum(mesh, k, kind=kind, seed=seed)
    key = entry_key(mesh, {"stage": "spectrum", "n_eigs": int(k), "laplacian": kind,
                           "seed": seed})
    n = mesh.n_vertices
    a = load_entry(folder, key, {"evals": ("f", (k,)), "evecs": ("f", (n, k)),
                                 "mass": ("f", (n,)), "kind": ("U", ())})
    if a is not None:
        return Spectrum(a["evals"], a["evecs"], a["mass"], str(a["kind"]))
    spec = spectrum(mesh, k, kind=kind, seed=seed)
    store_entry(folder, key, {"evals": spec.evals, "evecs": spec.evecs, "mass": spec.mass,
                              "kind": np.array(spec.kind)})
    return spec


# ---- two shapes, two processes

def prepare_shapes(mx: Mesh, my: Mesh, options_x: dict[str, Any], options_y: dict[str, Any],
                   *, workers: int | None = None,
                   cache: bool | str | os.PathLike | None = True) -> tuple[ShapeData, ShapeData]:
    """:func:`prepare_shape` for both shapes, in two processes when it pays.

    Stages 1--3 of the two shapes are independent and dominated by the heat solves of the FPS
    (2 x 1000 on the 28k-vertex TOSCA cats, which potpourri3d runs without releasing the GIL),
    so ``workers=2`` prepares Y in a joblib/loky worker process while X is prepared here. The
    results are the same as serial: the worker runs the same code on the same input in the same
    environment (its thread settings are this process's).

    The worker is loky's reusable executor, not :mod:`multiprocessing`: loky starts its
    workers without re-running the caller's ``__main__``, so a script that calls this (or
    :func:`qapcorr.match_shapes`) without an ``if __name__ == "__main__"`` guard still works;
    and it never forks a process that already runs BLAS threads.

    Parameters
    ----------
    mx, my : Mesh
    options_x, options_y : dict
        Keyword arguments of :func:`prepare_shape` (but ``cache``) for each shape.
    workers : int, optional
        1 (serial) or 2; None picks 2 when :func:`joblib.cpu_count` is at least 2, both shapes
        have ``n_vertices x n_samples >=`` :data:`PARALLEL_MIN_WORK` and this call does not run
        inside a joblib worker or parallel call (a sweep with ``--jobs 2`` already keeps the
        CPUs busy: the nesting rule of joblib). A daemonic process cannot have children: there
        it is always serial.
    cache : bool, str or path-like, optional
        As for :func:`prepare_shape`. Both shapes are looked up first: a shape found in the
        cache is not sent to a worker, and with one shape left it is prepared here.

    Returns
    -------
    (ShapeData, ShapeData)
        The per-stage timings of each are its own process's.

    Raises
    ------
    RuntimeError
        When preparing Y in the worker fails: one line naming the shape and the worker's error,
        which is chained as ``__cause__`` (with the worker's traceback).
    """
    check_workers(workers)
    folder = resolve_cache(cache)
    pairs = ((mx, _params(**options_x)), (my, _params(**options_y)))
    found: list[tuple[ShapeData | None, str, float]] = [
        _lookup(m, p, folder) if folder is not None else (None, "", 0.0) for m, p in pairs]
    px, py = pairs[0][1], pairs[1][1]
    if found[0][0] is None and found[1][0] is None and _two_processes(workers, mx, my, px, py):
        computed = _prepare_pair(mx, my, px, py)
    else:
        computed = tuple(hit if hit is not None else prepare_shape(m, **p, cache=False)
                         for (m, p), (hit, _, _) in zip(pairs, found, strict=True))
    out = [shape if hit is not None or folder is None else _store(shape, folder, key, t)
           for shape, (hit, key, t) in zip(computed, found, strict=True)]
    return out[0], out[1]


def _two_processes(workers: int | None, mx: Mesh, my: Mesh, px: dict[str, Any],
                   py: dict[str, Any]) -> bool:
    import multiprocessing

    if workers == 1 or not sys.executable:  # an embedded interpreter has no python to start
        return False
    if multiprocessing.current_process().daemon:  # may not have children
        return False
    if workers == 2:
        return True
    work = min(mx.n_vertices * int(px["n_samples"]), my.n_vertices * int(py["n_samples"]))
    return _auto_workers(work) == 2


def _auto_workers(work: int) -> int:
    """What ``workers=None`` means for two shapes of ``work`` vertex x sample products each.

    2 when :func:`joblib.cpu_count` is at least 2 and ``work >=`` :data:`PARALLEL_MIN_WORK`,
    unless this runs inside joblib parallelism: in a loky worker (loky's process depth is
    above 0) or under a ``joblib.Parallel`` call or a ``parallel_config`` whose active backend
    is nested (``nesting_level > 0``; joblib sets it in every worker, thread or process) or
    limits ``n_jobs`` to 1. Nested processes would only compete with their siblings for the
    same CPUs.

    Parameters
    ----------
    work : int
        ``min`` over the two shapes of ``n_vertices x n_samples``.

    Returns
    -------
    int
        1 or 2.
    """
    import joblib
    from joblib.externals.loky import process_executor
    from joblib.parallel import get_active_backend

    backend, n_jobs = get_active_backend()
    nested = ((getattr(backend, "nesting_level", 0) or 0) > 0
              or getattr(process_executor, "_CURRENT_DEPTH", 0) > 0 or n_jobs == 1)
    if nested or work < PARALLEL_MIN_WORK:
        return 1
    return 2 if joblib.cpu_count() >= 2 else 1


def _prepare_in_worker(mesh: Mesh, params: dict[str, Any]) -> ShapeData:
    """What the worker runs (module level: loky imports it by name). The heat solver is a
    factorisation that cannot be pickled; the parent rebuilds it."""
    return dataclasses.replace(prepare_shape(mesh, **params, cache=False), heat=None)


def _prepare_pair(mx: Mesh, my: Mesh, px: dict[str, Any], py: dict[str, Any]
                  ) -> tuple[ShapeData, ShapeData]:
    """X here, Y in the loky worker at the same time."""
    executor, future = _submit(_prepare_in_worker, my, py)
    try:
        sx = prepare_shape(mx, **px, cache=False)
        try:
            sy = future.result()
        except Exception as exc:
            lines = str(exc).strip().splitlines() or ["no message"]
            raise RuntimeError(f"preparing {my.name} in a child process failed: "
                               f"{type(exc).__name__}: {lines[0]}") from exc
    except BaseException:
        # X failed, or Ctrl-C: do not leave Y computing for nobody. A task not started yet is
        # just cancelled (killing then races loky's queue thread); a running one is killed.
        if not future.done() and not future.cancel():
            _discard(executor, kill=True)
        raise
    t0 = time.perf_counter()
    sy.heat = HeatGeodesics(sy.scaled)  # the worker's factorisation could not travel
    sy.timings["geodesics"] += time.perf_counter() - t0
    return sx, sy


# The worker pool of _prepare_pair: one loky process, this module's own, kept between calls (a
# notebook or a benchmark matching pair after pair skips the start-up) and stopped by loky after
# _WORKER_IDLE seconds idle. Not joblib.Parallel: it would start n_jobs=2 workers for the one
# task and cap their BLAS threads at cpu_count // n_jobs, unlike this process's -- a reduction
# split differently across threads can change the last bits, and the result must equal the
# serial one. Not loky's get_reusable_executor either: that singleton is joblib's too, and
# joblib.Parallel fails on an executor it did not create (it expects its memmapping one).
_pool: Any = None
_pool_lock = threading.Lock()


def _submit(fn, *args) -> tuple[Any, Any]:
    """``(executor, future)``; a pool left broken (a killed worker) or shut down is replaced."""
    global _pool
    from joblib.externals.loky import ProcessPoolExecutor

    for attempt in range(2):
        with _pool_lock:
            if _pool is None:
                _pool = ProcessPoolExecutor(max_workers=1, timeout=_WORKER_IDLE)
            executor = _pool
        try:
            return executor, executor.submit(fn, *args)
        except RuntimeError:  # BrokenProcessPool, ShutdownExecutorError
            _discard(executor, kill=True)
            if attempt:
                raise
    raise AssertionError("unreachable")  # pragma: no cover


def _discard(executor, *, kill: bool) -> None:
    global _pool
    with _pool_lock:
        if _pool is executor:
            _pool = None
    executor.shutdown(wait=False, kill_workers=kill)


def check_scale(scale) -> None:
    """Raise ``ValueError`` unless ``scale`` is one of :data:`SCALES`."""
    if scale not in SCALES:
        raise ValueError(f"scale must be one of {', '.join(map(repr, SCALES))}, got {scale!r}")


def check_workers(workers) -> None:
    """Raise unless ``workers`` is None, 1 or 2 (``TypeError`` for a non-integer)."""
    if workers is None:
        return
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer):
        raise TypeError(f"workers must be an integer, got {type(workers).__name__}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers > 2:
        raise ValueError(f"workers must be None, 1 or 2 (one process per shape), got {workers}")
