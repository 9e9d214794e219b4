"""Damaged copies of a clean mesh, for benchmarking the mesh intake (:mod:`qapcorr.shapes.intake`).

:func:`damage` reads a mesh file and returns the OFF text of a damaged copy together with the
map from the clean file's vertex ids to the damaged file's. Every kind of damage is one that
intake repairs, so matching the damaged copy should score like the clean mesh.

Keeping a ground truth aligned
------------------------------
A ``.vts`` file (or the identity) names vertices *of the clean file*. Row ``k`` naming clean
vertex ``i`` names vertex ``old_to_new[i]`` of the damaged file, so re-number the X side of the
ground truth through the map and leave the other side alone::

    text, old_to_new = damage("wolf0.off", "all", seed=0)
    Path("wolf0-damaged.off").write_text(text)
    mx = load_mesh("wolf0-damaged.off")
    gt = GroundTruth.from_pairs(mx, my, old_to_new[ids_x], ids_y)   # ids_x: 0-based clean ids

(For the identity ground truth ``ids_x = ids_y = arange(n)``.) The damaged file's extra
vertices (coincident copies, a stray component, midpoints of zero-area faces) have no row:
they are not in the clean file. Without ``shuffle`` the clean vertices keep their ids
(``old_to_new`` is the identity) and the extra vertices come after them; with ``shuffle`` the
whole numbering is permuted and the map is what keeps the ground truth right.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["KINDS", "damage", "damage_arrays", "off_text"]

#: The kinds of damage; ``"all"`` applies the four before it in this order; ``"none"`` is the
#: control (a copy with, when shuffled, only its numbering changed).
KINDS = ("duplicates", "stray", "flipped", "zero-area", "all", "none")


def damage(mesh_path, kind: str, seed: int = 0, *, shuffle: bool = False
           ) -> tuple[str, np.ndarray]:
    """A damaged copy of a mesh file.

    Parameters
    ----------
    mesh_path : str or Path
        A clean mesh (.off/.obj/.ply), read with trimesh without reordering vertices.
    kind : {"duplicates", "stray", "flipped", "zero-area", "all"}
        ``duplicates``: ~1 % of the vertices get a coincident copy that carries about half of
        their faces. ``stray``: a small disconnected component (a few triangles of the surface,
        shrunk and moved beside it). ``flipped``: ~5 % of the faces reversed. ``zero-area``:
        ~0.5 % extra faces of zero area (an edge and its midpoint, a new vertex) and as many
        repeating a vertex. ``all``: all four.
    seed : int
        Seed of the random choices.
    shuffle : bool
        Permute the damaged file's vertex numbering too.

    Returns
    -------
    text : str
        The damaged mesh as an OFF file.
    old_to_new : ndarray of int64, shape (n,)
        ``old_to_new[i]`` is the damaged file's id of the clean file's vertex ``i``.
    """
    import trimesh

    tm = trimesh.load(Path(mesh_path), process=False, force="mesh")
    V, F, old_to_new = damage_arrays(np.asarray(tm.vertices, dtype=np.float64),
                                     np.asarray(tm.faces, dtype=np.int64), kind, seed,
                                     shuffle=shuffle)
    return off_text(V, F), old_to_new


def damage_arrays(V: np.ndarray, F: np.ndarray, kind: str, seed: int = 0, *,
                  shuffle: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`damage` on arrays: ``(vertices, faces, old_to_new)``."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    rng = np.random.default_rng(seed)
    n = len(V)
    steps = KINDS[:4] if kind == "all" else () if kind == "none" else (kind,)
    for k in steps:
        V, F = _STEPS[k](V, F, rng)
    old_to_new = np.arange(n, dtype=np.int64)
    if shuffle:
        perm = rng.permutation(len(V))  # new id of each vertex
        V2 = np.empty_like(V)
        V2[perm] = V
        V, F, old_to_new = V2, perm[F], perm[:n].astype(np.int64)
    return V, F, old_to_new


def _duplicates(V, F, rng):
    picked = rng.choice(len(V), size=max(1, len(V) // 100), replace=False)
    F = F.copy()
    copies = []
    for v in picked:
        rows, cols = np.nonzero(F == v)
        half = rng.permutation(rows.size)[: rows.size // 2]
        F[rows[half], cols[half]] = len(V) + len(copies)  # the copy, appended after the file
        copies.append(V[v])
    return np.vstack([V, np.asarray(copies).reshape(-1, 3)]), F


def _stray(V, F, rng):
    v = F[int(rng.integers(len(F))), 0]
    patch = F[np.any(F == v, axis=1)]  # the fan of one vertex: a few connected triangles
    ids, local = np.unique(patch, return_inverse=True)
    P = V[ids]
    extent = np.ptp(V, axis=0)
    P = (P - P.mean(axis=0)) * 0.5 + V.max(axis=0) + 0.1 * extent  # beside the surface
    return np.vstack([V, P]), np.vstack([F, local.reshape(-1, 3) + len(V)])


def _flipped(V, F, rng):
    F = F.copy()
    idx = rng.choice(len(F), size=max(1, len(F) // 20), replace=False)
    F[idx] = F[idx][:, ::-1]
    return V, F


def _zero_area(V, F, rng):
    k = max(1, len(F) // 200)
    idx = rng.choice(len(F), size=k, replace=False)
    a, b = F[idx, 0], F[idx, 1]
    mids = 0.5 * (V[a] + V[b])
    m = np.arange(len(V), len(V) + k)
    flat = np.stack([a, m, b], axis=1)  # the midpoint of an edge: zero area
    rep = np.stack([a, b, b], axis=1)   # a vertex twice
    return np.vstack([V, mids]), np.vstack([F, flat, rep])


_STEPS = {"duplicates": _duplicates, "stray": _stray, "flipped": _flipped,
          "zero-area": _zero_area}


def off_text(V: np.ndarray, F: np.ndarray) -> str:
    """An OFF file of the arrays (coordinates with 17 significant digits: read back exactly)."""
    lines = [f"OFF\n{len(V)} {len(F)} 0"]
    lines += [" ".join(f"{x:.17g}" for x in row) for row in V]
    lines += ["3 " + " ".join(str(int(i)) for i in row) for row in F]
    return "\n".join(lines) + "\n"
