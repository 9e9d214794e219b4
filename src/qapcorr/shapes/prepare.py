"""Stages 1--3 of the pipeline for one shape: scale, Laplace--Beltrami eigenpairs, FPS.

:func:`prepare_shape` turns a :class:`~qapcorr.shapes.mesh.Mesh` into a :class:`ShapeData`
(everything the matching stages read); :func:`prepare_shapes` does it for a pair, in two
processes when the meshes are large enough for that to pay. :func:`qapcorr.match_shapes` calls
these; they are public so that a notebook or an experiment can run the stages alone.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .distances import HeatGeodesics, geodesic_diameter
from .mesh import Mesh, load_mesh, make_mesh
from .sampling import FPSResult, farthest_point_sampling
from .scale import normalize_scale
from .spectral import Spectrum, spectrum

__all__ = ["ShapeData", "as_mesh", "prepare_shape", "prepare_shapes", "SCALES",
           "PARALLEL_MIN_WORK"]

#: Scale normalisations of :func:`prepare_shape`. ``"mean-distance"`` equalises the mean
#: geodesic distance between the coarse FPS samples (about uniform in area): the metric term
#: compares distances, and a pose change that stretches the surface (TOSCA cat2 and michael2,
#: whose true-map distances are 5--7 % shorter at equal area) moves the area but not the mean
#: distance much. Yet on the shared benchmark it scores worse than area normalisation (README,
#: "What misses, and why"), so the default stays ``"area"``.
SCALES = ("area", "diameter", "mean-distance")

#: ``workers=None`` prepares the two shapes in parallel when both have at least this many
#: vertex x coarse-sample products (the heat solves of the FPS): below it the ~2 s start-up of
#: the child process costs more than it saves.
PARALLEL_MIN_WORK = 10_000_000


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
        (the FPS bookkeeping around the solves).
    """

    mesh: Mesh
    scaled: Mesh
    factor: float
    spectrum: Spectrum
    samples: FPSResult
    heat: HeatGeodesics
    timings: dict[str, float] = field(default_factory=dict)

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
                  scale: str = "area", seed: int = 0, start: int | None = None) -> ShapeData:
    """Scale, eigenpairs and FPS of one shape (stages 1--3).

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
    """
    check_scale(scale)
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


def prepare_shapes(mx: Mesh, my: Mesh, options_x: dict[str, Any], options_y: dict[str, Any],
                   *, workers: int | None = None) -> tuple[ShapeData, ShapeData]:
    """:func:`prepare_shape` for both shapes, in two processes when it pays.

    Stages 1--3 of the two shapes are independent and dominated by the heat solves of the FPS
    (2 x 1000 on the 28k-vertex TOSCA cats, which potpourri3d runs without releasing the GIL),
    so ``workers=2`` prepares Y in a child process while X is prepared here. The results are
    the same as serial: the child runs the same code on the same input.

    Parameters
    ----------
    mx, my : Mesh
    options_x, options_y : dict
        Keyword arguments of :func:`prepare_shape` for each shape.
    workers : int, optional
        1 (serial) or 2; None picks 2 when at least two CPUs are available and both shapes have
        ``n_vertices x n_samples >=`` :data:`PARALLEL_MIN_WORK`.

    Returns
    -------
    (ShapeData, ShapeData)
        The per-stage timings of each are its own process's.
    """
    check_workers(workers)
    if workers is None:
        work = min(mx.n_vertices * options_x["n_samples"], my.n_vertices * options_y["n_samples"])
        workers = 2 if (os.cpu_count() or 1) >= 2 and work >= PARALLEL_MIN_WORK else 1
    if workers == 1 or not sys.executable:  # an embedded interpreter has no python to start
        return prepare_shape(mx, **options_x), prepare_shape(my, **options_y)
    with tempfile.TemporaryDirectory(prefix="qapcorr-") as tmp:
        src, dst = os.path.join(tmp, "in.pkl"), os.path.join(tmp, "out.pkl")
        with open(src, "wb") as fh:
            pickle.dump((my, options_y), fh, protocol=pickle.HIGHEST_PROTOCOL)
        # the child imports this very package, installed or not
        pkg_root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (pkg_root, os.environ.get("PYTHONPATH")) if p))
        child = subprocess.Popen([sys.executable, "-m", "qapcorr.shapes._prepare_worker", src, dst],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        try:
            sx = prepare_shape(mx, **options_x)
        except BaseException:
            child.kill()
            child.wait()
            raise
        _, err = child.communicate()
        if child.returncode != 0:
            tail = err.decode(errors="replace").strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(f"preparing {my.name} in a child process failed: {tail[0]}")
        with open(dst, "rb") as fh:
            sy = pickle.load(fh)
    t0 = time.perf_counter()
    sy.heat = HeatGeodesics(sy.scaled)  # the child's factorisation could not travel
    sy.timings["geodesics"] += time.perf_counter() - t0
    return sx, sy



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
