"""Benchmark instances from specs, cached as ``.npz`` so every fresh process reloads them fast.

Specs:

* ``qaplib:NAME`` -- a QAPLIB file from ../shared (chr12a is also bundled);
* ``synthetic:NXxNY[:quadratic]`` -- :func:`qapcorr.core.synthetic.shape_like_instance`;
* ``tosca:A-B:NXxNY[:quadratic|:abs]`` -- the paper's problem on TOSCA meshes A -> B (e.g.
  ``wolf0-wolf1``): FPS samples (seed 0), heat-method geodesics, K = 6 eigenfunction
  descriptors with the ground-truth signs (identity correspondence: the sign of each
  eigenfunction pair's M-inner product), L1 distortion, both max-normalised, λ = 0.3,
  many-to-one. ``quadratic`` sets b = 0 (the ablation's "Dis_q only"); ``abs`` uses |φ|.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
CACHE = Path("/tmp/qapcorr-bench-cache")


def _tosca(pair: str, n_x: int, n_y: int, variant: str):
    from qapcorr.correspondence.pair import PairProblems
    from qapcorr.shapes.distances import heat_geodesics
    from qapcorr.shapes.mesh import load_mesh
    from qapcorr.shapes.sampling import fps
    from qapcorr.shapes.scale import normalize_scale
    from qapcorr.shapes.spectral import spectrum

    a, b = pair.split("-")
    X = normalize_scale(load_mesh(SHARED / "meshes" / "tosca" / f"{a}.off"), "area")[0]
    Y = normalize_scale(load_mesh(SHARED / "meshes" / "tosca" / f"{b}.off"), "area")[0]
    sx, sy = spectrum(X, 7), spectrum(Y, 7)
    # identity ground truth: the sign that aligns each eigenfunction pair (applied to Y's, as
    # the pipeline does: |s·a - b| = |a - s·b| for s = ±1)
    signs = np.sign((sx.evecs[:, 1:] * sy.evecs[:, 1:] * sx.mass[:, None]).sum(axis=0))
    ix, iy = fps(X, n_x, seed=0).indices, fps(Y, n_y, seed=0).indices
    DX, DY = heat_geodesics(X, ix, ix), heat_geodesics(Y, iy, iy)
    DX, DY = 0.5 * (DX + DX.T), 0.5 * (DY + DY.T)  # the heat method is not exactly symmetric
    # the pair's problems, as the pipeline builds them (same object, same Eq. 9-11)
    problems = PairProblems(DX, DY, sx, sy, ix, iy, k=6, name=f"{pair}-{n_x}x{n_y}")
    return problems.problem(signs, "abs" if variant == "abs" else "eig", lam=0.3,
                            variant="quadratic" if variant == "quadratic" else "combined",
                            name=f"{pair}-{n_x}x{n_y}-{variant}")


def build(spec: str):
    """The problem of a spec (see the module docstring), from the cache when possible."""
    import qapcorr
    from qapcorr.core.synthetic import shape_like_instance
    from qapcorr.data import qaplib_path

    kind, _, rest = spec.partition(":")
    if kind == "qaplib":
        path = SHARED / "qaplib" / f"{rest}.dat"
        return qapcorr.read_qaplib(path if path.exists() else qaplib_path(rest))
    parts = rest.split(":")
    variant = parts[-1] if parts[-1] in ("quadratic", "abs") else "combined"
    if kind == "synthetic":
        n_x, n_y = map(int, parts[0].split("x"))
        return shape_like_instance(n_x, n_y, seed=0, linear=variant != "quadratic")[0]
    if kind == "tosca":
        n_x, n_y = map(int, parts[1].split("x"))
        CACHE.mkdir(parents=True, exist_ok=True)
        f = CACHE / (hashlib.sha1(spec.encode()).hexdigest()[:16] + ".npz")
        if f.exists():
            return qapcorr.QAPProblem.load(f)
        p = _tosca(parts[0], n_x, n_y, variant)
        p.save(f)
        return p
    raise ValueError(f"unknown instance spec {spec!r}")
