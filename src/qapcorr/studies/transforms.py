"""The SHREC'10 correspondence-benchmark transformations, synthesised on a null shape.

The paper's Table 2 (Sec. 6.2) scores the method on nine transformations of a null shape, each
at five strengths. The SHREC'10 files are not redistributed, so these functions make the same
kinds of transformation from any mesh. Every one is a pure function

    ``transform(mesh, strength, seed) -> (mesh', ground_truth)``

* ``mesh'`` went through the package's intake (:func:`~qapcorr.shapes.mesh.make_mesh`: merged
  duplicates, dropped degenerate faces, the largest component kept), so it is what the pipeline
  computes on;
* ``ground_truth`` is an ``(r, 2)`` int64 array of vertex-id pairs: column 0 the *file* ids of
  ``mesh`` (:func:`~qapcorr.shapes.mesh.to_original_ids`), column 1 the file ids of ``mesh'``
  (the rows of the arrays handed to the intake, so a vertex the intake merged or dropped lands
  where :func:`~qapcorr.shapes.mesh.from_original_ids` puts it);
* ``strength`` is 1..5 and ``seed`` a non-negative int; equal arguments give equal outputs.

Strengths are stated in units of the null shape: ``s = √area`` and ``h`` = its mean edge
length (:func:`mesh_units`); each function's docstring gives its parameter per strength, and
:data:`PARAMETERS` lists them all (the benchmark's table prints them). The definitions are
this package's, chosen to match the kinds of SHREC'10 (Bronstein et al. 2010), not its files.

Removals (holes, micro-holes) drop vertices and renumber the rest; the other transforms keep
the vertex numbering, so their ground truth is the identity (topology's welded vertices become
duplicates that the intake merges). Down-sampling's ground truth is the nearest original vertex
of each new one (quadric decimation moves the vertices it keeps).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from ..correspondence.orientation import vertex_normals
from ..shapes.mesh import Mesh, from_original_ids, make_mesh, to_original_ids
from ._interpolate import _arap_interpolate

__all__ = ["TRANSFORMS", "PARAMETERS", "STRENGTHS", "mesh_units", "isometry", "topology",
           "micro_holes", "holes", "global_scale", "local_scale", "gaussian_noise",
           "shot_noise", "down_sampling", "apply_transform"]

#: The strengths of every transformation.
STRENGTHS = (1, 2, 3, 4, 5)

#: Per-strength parameters (index ``strength - 1``); units in each function's docstring.
PARAMETERS: dict[str, tuple[float, ...]] = {
    "isometry": (0.2, 0.4, 0.6, 0.8, 1.0),  # t of the as-rigid-as-possible path to the pose
    "topology": (1.0, 2.0, 3.0, 4.0, 5.0),  # weld radius, mean edge lengths
    "micro-holes": (0.005, 0.01, 0.015, 0.02, 0.025),  # fraction of vertices cut out
    "holes": (0.025, 0.05, 0.075, 0.1, 0.125),  # disk radius, units of √area (3 disks)
    "global-scale": (2 ** 0.5, 2.0, 2 ** 1.5, 4.0, 2 ** 2.5),  # scale factor
    "local-scale": (1.2, 1.4, 1.6, 1.8, 2.0),  # scale factor at the region's centre
    "noise": (0.1, 0.2, 0.3, 0.4, 0.5),  # σ along the normals, mean edge lengths
    "shot-noise": (0.002, 0.004, 0.006, 0.008, 0.01),  # fraction of vertices displaced
    "sampling": (0.5, 0.35, 0.25, 0.15, 0.1),  # fraction of vertices kept
}
#: holes: number of disks; local scale: Gaussian fall-off width (√area); shot noise:
#: displacement (mean edge lengths); topology: minimal surface distance (√area) between the
#: two welded points.
N_HOLES = 3
LOCAL_SCALE_WIDTH = 0.15
SHOT_DISPLACEMENT = 10.0
TOPOLOGY_MIN_GEODESIC = 0.25
# Sources of the graph-geodesic search for the weld: enough to find the closest approach of
# two parts on the TOSCA shapes, few enough to stay under a second on the 28k-vertex cat.
_TOPOLOGY_SOURCES = 150


# ----------------------------------------------------------------------------- helpers
def mesh_units(mesh: Mesh) -> tuple[float, float]:
    """``(√area, mean edge length)`` of ``mesh``: the units of the strengths."""
    g = mesh.edge_graph()  # symmetric: every edge twice, which leaves the mean as it is
    return float(np.sqrt(mesh.area)), float(g.data.mean())


def _check(mesh, strength, seed) -> None:
    if not isinstance(mesh, Mesh):
        raise TypeError(f"mesh must be a qapcorr Mesh (load_mesh), got {type(mesh).__name__}")
    if isinstance(strength, bool) or not isinstance(strength, int | np.integer) \
            or strength not in STRENGTHS:
        raise ValueError(f"strength must be an int in 1..5, got {strength!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")


def _identity_gt(mesh: Mesh) -> np.ndarray:
    ids = to_original_ids(mesh, np.arange(mesh.n_vertices))
    return np.stack([ids, np.arange(mesh.n_vertices)], axis=1).astype(np.int64)


def _rebuild(mesh: Mesh, vertices: np.ndarray, tag: str) -> tuple[Mesh, np.ndarray]:
    """Same faces and numbering on new coordinates, through the intake; identity truth."""
    return (make_mesh(vertices, mesh.faces, f"{mesh.name}-{tag}"), _identity_gt(mesh))


def _graph_distance(mesh: Mesh, sources, limit: float = np.inf) -> np.ndarray:
    """Shortest paths along the edges from the set ``sources`` (min over them), up to limit."""
    return dijkstra(mesh.edge_graph(), directed=False, indices=np.atleast_1d(sources),
                    min_only=True, limit=limit)


def _remove(mesh: Mesh, drop: np.ndarray, tag: str) -> tuple[Mesh, np.ndarray]:
    """Delete the vertices in ``drop`` (bool) and their faces; renumber the rest in order."""
    keep = ~drop
    if keep.sum() < 4:
        raise ValueError(f"{tag} would leave {int(keep.sum())} vertices of {mesh.name}")
    new = np.full(mesh.n_vertices, -1, dtype=np.int64)
    new[keep] = np.arange(int(keep.sum()))
    faces = mesh.faces[keep[mesh.faces].all(axis=1)]
    gt = np.stack([to_original_ids(mesh, np.flatnonzero(keep)), new[keep]], axis=1)
    return make_mesh(mesh.vertices[keep], new[faces], f"{mesh.name}-{tag}"), gt.astype(np.int64)


def _separated(mesh: Mesh, rng: np.random.Generator, count: int, gap: float) -> np.ndarray:
    """Up to ``count`` random vertices pairwise farther than ``gap`` along the edges."""
    chosen: list[int] = []
    far = np.full(mesh.n_vertices, np.inf)
    for v in rng.permutation(mesh.n_vertices):
        if far[v] > gap:
            chosen.append(int(v))
            far = np.minimum(far, _graph_distance(mesh, v, limit=gap * 1.01))
            if len(chosen) == count:
                break
    return np.asarray(chosen, dtype=np.int64)


# ----------------------------------------------------------------------------- transforms
def isometry(mesh: Mesh, strength: int, seed: int = 0, *, pose: Mesh) -> tuple[Mesh, np.ndarray]:
    """Another pose of the same class: the as-rigid-as-possible path towards ``pose``.

    Strength ``k`` is the shape at ``t = 0.2 k`` of the as-rigid-as-possible interpolation
    from ``mesh`` (``t = 0``) to ``pose`` (``t = 1``; Alexa, Cohen-Or & Levin 2000; Xu et al.
    2005): every face's deformation gradient ``A = R S`` (polar) from ``mesh`` to ``pose`` is
    interpolated as ``R^t ((1 - t) I + t S)`` (a global best-fit rotation taken out and
    interpolated on its own), and the vertices fit those gradients in the area-weighted least
    squares sense, their mean on the straight line between the two poses' means. Limbs turn
    instead of cutting straight across, so the intermediate shapes stay about as isometric to
    ``mesh`` as ``pose`` is (a straight coordinate blend shortens a limb turning by ``θ`` by
    up to ``1 - cos(θ/2)`` half-way). ``k = 5`` is ``pose`` itself (its coordinates, exactly).
    TOSCA poses share the triangulation, so the truth is the identity.

    Parameters
    ----------
    pose : Mesh
        The class's other pose, with the same file numbering (``n_original``) as ``mesh``.
    """
    _check(mesh, strength, seed)
    if not isinstance(pose, Mesh):
        raise TypeError(f"pose must be a qapcorr Mesh, got {type(pose).__name__}")
    if pose.n_original != mesh.n_original:
        raise ValueError(f"pose {pose.name} has {pose.n_original} file vertices, {mesh.name} "
                         f"{mesh.n_original}: isometry needs one triangulation (same class)")
    t = PARAMETERS["isometry"][strength - 1]
    target = pose.vertices[from_original_ids(pose, to_original_ids(mesh, np.arange(
        mesh.n_vertices)))]
    V = target if t == 1.0 else _arap_interpolate(mesh.vertices, target, mesh.faces, t)
    return _rebuild(mesh, V, f"isometry{strength}")


def topology(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """Weld two parts that are close in space and far along the surface (a shortcut).

    The pair ``(a, b)``: among vertices at least ``0.25 √area`` apart along the edges, one of
    the 10 closest in space (the seed picks which; sources: 150 seeded vertices). Every vertex
    within ``r_k = k`` mean edge lengths of ``a`` (along the edges) moves onto its nearest
    vertex within ``r_k`` of ``b``; the intake merges the coincident vertices, so the surface
    is glued there. Truth: the identity (a welded vertex maps to its representative).
    """
    _check(mesh, strength, seed)
    sqrt_a, h = mesh_units(mesh)
    rng = np.random.default_rng(seed)
    src = rng.choice(mesh.n_vertices, min(_TOPOLOGY_SOURCES, mesh.n_vertices), replace=False)
    geo = dijkstra(mesh.edge_graph(), directed=False, indices=src)
    euc = np.linalg.norm(mesh.vertices[src][:, None] - mesh.vertices[None], axis=2)
    euc[~(geo >= TOPOLOGY_MIN_GEODESIC * sqrt_a)] = np.inf  # also unreachable (inf) vertices
    flat = np.argsort(euc, axis=None)[:10]
    if not np.isfinite(euc.flat[flat[0]]):
        raise ValueError(f"{mesh.name}: no two vertices {TOPOLOGY_MIN_GEODESIC} √area apart "
                         "along the surface to weld")
    i, b = np.unravel_index(flat[rng.integers(len(flat))], euc.shape)
    a = int(src[i])
    r = PARAMETERS["topology"][strength - 1] * h
    da, db = _graph_distance(mesh, a, limit=r), _graph_distance(mesh, int(b), limit=r)
    patch_a, patch_b = np.flatnonzero(da <= r), np.flatnonzero((db <= r) & ~(da <= r))
    V = mesh.vertices.copy()
    if patch_b.size:
        _, near = cKDTree(V[patch_b]).query(V[patch_a])
        V[patch_a] = V[patch_b[near]]  # exact copies: the intake merges them
    return _rebuild(mesh, V, f"topology{strength}")


def micro_holes(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """Many tiny holes: the one-rings of a fraction ``p_k = 0.005 k`` of the vertices removed.

    Each hole is one vertex and its incident faces (radius about one mean edge length), so
    about ``3 p_k`` of the area is cut out (7.5 % at ``k = 5``). The centres of strength ``k``
    include those of ``k - 1`` (same seed): the removed set grows with the strength.
    """
    _check(mesh, strength, seed)
    n = mesh.n_vertices
    count = max(1, int(round(PARAMETERS["micro-holes"][strength - 1] * n)))
    drop = np.zeros(n, dtype=bool)
    drop[np.random.default_rng(seed).permutation(n)[:count]] = True
    return _remove(mesh, drop, f"micro-holes{strength}")


def holes(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """A few large holes: 3 geodesic disks of radius ``r_k = 0.025 k √area`` removed.

    Disk = the vertices within ``r_k`` of a centre along the edges, with their faces. The
    centres are seeded and more than ``2 r_5`` apart, the same for every strength, so the disks
    are nested across strengths. A disk across a thin part (a leg) cuts it off; the intake
    keeps the largest component and maps the rest to their nearest kept vertex.
    """
    _check(mesh, strength, seed)
    sqrt_a, _ = mesh_units(mesh)
    r5 = PARAMETERS["holes"][-1] * sqrt_a
    centres = _separated(mesh, np.random.default_rng(seed), N_HOLES, 2 * r5)
    r = PARAMETERS["holes"][strength - 1] * sqrt_a
    return _remove(mesh, _graph_distance(mesh, centres, limit=r) <= r, f"holes{strength}")


def global_scale(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """Uniform scaling by ``2^(k/2)`` (1.41, 2, 2.83, 4, 5.66); identity truth."""
    _check(mesh, strength, seed)
    return _rebuild(mesh, mesh.vertices * PARAMETERS["global-scale"][strength - 1],
                    f"global-scale{strength}")


def local_scale(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """A region scaled about its centre with a smooth fall-off; identity truth.

    ``x' = c + (1 + (s_k - 1) w(x)) (x - c)`` with ``s_k = 1 + 0.2 k`` (1.2 .. 2),
    ``w = exp(-d² / (2 σ²))``, ``d`` the distance along the edges from the seeded centre ``c``
    and ``σ = 0.15 √area``: the region within about ``2σ`` grows, the rest stays.
    """
    _check(mesh, strength, seed)
    sqrt_a, _ = mesh_units(mesh)
    c = int(np.random.default_rng(seed).integers(mesh.n_vertices))
    d = _graph_distance(mesh, c)
    w = np.exp(-0.5 * (np.where(np.isfinite(d), d, np.inf) / (LOCAL_SCALE_WIDTH * sqrt_a)) ** 2)
    s = PARAMETERS["local-scale"][strength - 1]
    x = mesh.vertices - mesh.vertices[c]
    return _rebuild(mesh, mesh.vertices[c] + (1 + (s - 1) * w)[:, None] * x,
                    f"local-scale{strength}")


def gaussian_noise(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """Gaussian noise along the vertex normals, ``σ_k = 0.1 k h`` (``h`` mean edge length).

    One seeded standard-normal draw per vertex, scaled by ``σ_k``: the displacement of every
    vertex grows linearly with the strength. Identity truth.
    """
    _check(mesh, strength, seed)
    _, h = mesh_units(mesh)
    z = np.random.default_rng(seed).standard_normal(mesh.n_vertices)
    sigma = PARAMETERS["noise"][strength - 1] * h
    return _rebuild(mesh, mesh.vertices + (sigma * z)[:, None] * vertex_normals(mesh),
                    f"noise{strength}")


def shot_noise(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """A few vertices displaced far: a fraction ``q_k = 0.002 k`` of the vertices (at least
    one) moved ``10 h`` along their normal, outwards or inwards at random; identity truth.

    The displaced set of strength ``k`` contains that of ``k - 1`` (same seed).
    """
    _check(mesh, strength, seed)
    _, h = mesh_units(mesh)
    rng = np.random.default_rng(seed)
    order, sign = rng.permutation(mesh.n_vertices), rng.choice([-1.0, 1.0], mesh.n_vertices)
    count = max(1, int(round(PARAMETERS["shot-noise"][strength - 1] * mesh.n_vertices)))
    shots = order[:count]
    V = mesh.vertices.copy()
    V[shots] += (SHOT_DISPLACEMENT * h * sign[shots])[:, None] * vertex_normals(mesh)[shots]
    return _rebuild(mesh, V, f"shot-noise{strength}")


def down_sampling(mesh: Mesh, strength: int, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """Quadric-error decimation (fast-simplification) to a fraction ``f_k`` of the vertices.

    ``f_k`` = 0.5, 0.35, 0.25, 0.15, 0.1 (target ``1 - f_k`` of the faces removed). Truth:
    each new vertex with its nearest original vertex in space. Deterministic (the seed is
    unused; the decimation has no randomness).
    """
    _check(mesh, strength, seed)
    try:
        import fast_simplification
    except ImportError as exc:  # an optional dependency: say which extra brings it
        raise ImportError("down-sampling needs fast-simplification: pip install "
                          "'qapcorr[robustness]'") from exc
    f = PARAMETERS["sampling"][strength - 1]
    V, F = fast_simplification.simplify(mesh.vertices.astype(np.float64),
                                        mesh.faces.astype(np.int64), target_reduction=1 - f)
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    _, near = cKDTree(mesh.vertices).query(V)
    gt = np.stack([to_original_ids(mesh, near), np.arange(len(V))], axis=1).astype(np.int64)
    return make_mesh(V, F, f"{mesh.name}-sampling{strength}"), gt


#: name -> transform, in the paper's order. ``isometry`` needs ``pose=``
#: (:func:`apply_transform` passes it).
TRANSFORMS: dict[str, Callable[..., tuple[Mesh, np.ndarray]]] = {
    "isometry": isometry, "topology": topology, "micro-holes": micro_holes, "holes": holes,
    "global-scale": global_scale, "local-scale": local_scale, "noise": gaussian_noise,
    "shot-noise": shot_noise, "sampling": down_sampling,
}


def apply_transform(name: str, mesh: Mesh, strength: int, seed: int = 0, *,
                    pose: Mesh | None = None) -> tuple[Mesh, np.ndarray]:
    """``TRANSFORMS[name](mesh, strength, seed)`` (``pose`` for ``isometry``).

    Raises
    ------
    ValueError
        An unknown name, or ``isometry`` without a pose.
    """
    if name not in TRANSFORMS:
        raise ValueError(f"unknown transformation {name!r} (known: {', '.join(TRANSFORMS)})")
    if name == "isometry":
        if pose is None:
            raise ValueError("isometry needs another pose of the same class (pose=)")
        return isometry(mesh, strength, seed, pose=pose)
    return TRANSFORMS[name](mesh, strength, seed)
