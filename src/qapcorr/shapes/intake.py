"""Mesh intake: repair what a scan or a remesher leaves behind, keeping the file's numbering.

:func:`repair` takes the arrays of a mesh file (already checked for shape, finite coordinates
and index range by :func:`~qapcorr.shapes.mesh.validate_mesh`) and returns the surface the
pipeline computes on plus two id maps and a :class:`MeshReport`. The steps, in order:

1. **Duplicate vertices** (exactly equal coordinates) are merged: faces are re-pointed to the
   lowest file id of each group (the *representative*). A seam of coincident vertices is
   invisible in 3-D but cuts the surface for the Laplacian and for geodesics.
2. **Degenerate faces** (repeating a vertex -- also those that only became so by the merge --
   or of zero area) are dropped: they have no cotangent weights.
3. **Duplicate faces** (the same three vertices, in any order or winding) are dropped, the first
   one kept: a doubled face counts its area twice and makes its edges look non-manifold.
4. **Connected components** (``keep="largest"``): only the component with the most faces is kept.
5. **Inconsistent winding** is made consistent per component (:func:`orient_faces`).
6. **Unreferenced vertices** (used by no remaining face) are left out.

Non-manifold edges (shared by more than two faces) are kept and counted: robust-laplacian's
intrinsic Laplacian, potpourri3d's cotan Laplacian and its heat-method solver accept them
(measured on wolf0 with a fin glued on an interior edge: finite, symmetric operators, the same
first eigenvalues, finite distances); only potpourri3d's fast marching (the ``fmm`` metric)
refuses them.

Id maps
-------
``vertex_map[i]`` (internal -> file) is the representative of internal vertex ``i``; kept
vertices stay in file order, so a clean mesh gets the identity and bit-identical arrays.
``original_to_internal[j]`` (file -> internal) is defined for *every* file id ``j``:

* a kept vertex: its internal id;
* a merged duplicate: the internal id of its representative;
* an unreferenced vertex, or a vertex of a dropped component (or a duplicate of one): the kept
  vertex nearest to it in space (Euclidean), so a ground-truth row naming it still lands on
  the surface, where the user put it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

__all__ = ["MeshReport", "Intake", "repair", "merge_duplicates", "degenerate_faces",
           "duplicate_faces", "face_components", "non_manifold_edges", "orient_faces",
           "nearest_map", "MIN_VERTICES"]

#: A repaired mesh needs at least this many vertices (a tetrahedron): fewer carry no spectrum.
MIN_VERTICES = 4

# A face is degenerate when its area is below this fraction of the mean squared edge length:
# exact zeros are what breaks cotangent weights, and near-zeros at 1e-12 relative are round-off.
_DEGENERATE_REL = 1e-12


@dataclass(frozen=True)
class MeshReport:
    """What intake did to a mesh (all counts; zeros and one component for a clean mesh).

    Attributes
    ----------
    merged_vertices : int
        File vertices folded into a lower-numbered vertex with exactly the same coordinates.
    unreferenced_vertices : int
        Vertices (representatives) used by no remaining face, left out.
    dropped_faces : int
        Degenerate faces (zero area or repeating a vertex, after the merge) plus duplicate faces.
    reoriented_faces : int
        Faces whose winding differs from the file's: reversed to agree with their component,
        or (``inverted``) left alone by that step when the whole surface was then reversed.
    inverted : bool
        The consistent winding faced inward (negative signed volume) and was reversed, so that
        normals point outward on every input: the orientation tests that tell a direct map
        from its mirror compare windings across the two shapes.
    components : int
        Connected components (with faces) of the repaired surface before any was dropped.
    vertices_outside_largest : int
        Vertices of the components that were dropped (``keep="largest"``).
    non_manifold_edges : int
        Edges shared by more than two faces (kept: the Laplacian and the heat method accept
        them).

    Notes
    -----
    ``n_original == n_kept + merged_vertices + unreferenced_vertices + vertices_outside_largest``.
    """

    merged_vertices: int = 0
    unreferenced_vertices: int = 0
    dropped_faces: int = 0
    reoriented_faces: int = 0
    inverted: bool = False
    components: int = 1
    vertices_outside_largest: int = 0
    non_manifold_edges: int = 0

    @property
    def repaired(self) -> bool:
        """True when intake changed anything (a clean mesh is taken as it is)."""
        return bool(self.merged_vertices or self.unreferenced_vertices or self.dropped_faces
                    or self.reoriented_faces or self.vertices_outside_largest)

    def to_dict(self) -> dict[str, int | bool]:
        """The counts (and ``repaired``), JSON-ready."""
        return {**dataclasses.asdict(self), "repaired": self.repaired}

    def summary(self) -> str:
        """One line naming every non-zero count (``"clean"`` when there is none)."""
        parts = []
        if self.merged_vertices:
            parts.append(f"merged {self.merged_vertices} duplicate vertices")
        if self.unreferenced_vertices:
            parts.append(f"ignored {self.unreferenced_vertices} unreferenced vertices")
        if self.dropped_faces:
            parts.append(f"dropped {self.dropped_faces} degenerate or duplicate faces")
        if self.inverted:
            parts.append("reversed the inward-facing winding")
        elif self.reoriented_faces:
            parts.append(f"reoriented {self.reoriented_faces} faces")
        if self.vertices_outside_largest:
            parts.append(f"kept the largest of {self.components} components (the other "
                         f"{self.vertices_outside_largest} vertices map to their nearest "
                         "kept vertex)")
        if self.non_manifold_edges:
            parts.append(f"{self.non_manifold_edges} non-manifold edges (kept)")
        return "; ".join(parts) or "clean"


@dataclass(frozen=True, eq=False)
class Intake:
    """Output of :func:`repair`: the surface to compute on and its id maps (module docstring)."""

    vertices: np.ndarray
    faces: np.ndarray
    vertex_map: np.ndarray
    original_to_internal: np.ndarray
    report: MeshReport


# ----------------------------------------------------------------------------- the steps
def merge_duplicates(vertices: np.ndarray) -> np.ndarray:
    """``rep[j]``: the lowest id with exactly the coordinates of vertex ``j`` (``j`` if unique)."""
    _, first, inv = np.unique(vertices, axis=0, return_index=True, return_inverse=True)
    return first[inv.ravel()].astype(np.int64)


def degenerate_faces(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the faces that repeat a vertex and of the (other) zero-area faces."""
    F = faces
    rep = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    v0, v1, v2 = (vertices[F[:, k]] for k in range(3))
    area2 = np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=1)
    e = vertices[F[:, [1, 2, 0]]] - vertices[F]
    scale = float(np.mean(np.einsum("mkd,mkd->mk", e, e))) if len(F) else 0.0
    zero = ~rep & (area2 <= _DEGENERATE_REL * max(scale, np.finfo(float).tiny))
    return rep, zero


def duplicate_faces(faces: np.ndarray) -> np.ndarray:
    """Mask of the faces whose vertex set already occurred in an earlier face."""
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    dup = np.ones(len(faces), dtype=bool)
    dup[first] = False
    return dup


def face_components(faces: np.ndarray, n_vertices: int) -> tuple[int, np.ndarray]:
    """Connected components of the faces (through shared vertices): count and a label per face."""
    f = faces
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    g = sp.coo_matrix((np.ones(i.size), (i, j)), shape=(n_vertices,) * 2)
    _, labels = connected_components(g, directed=False)
    # isolated (unreferenced) vertices form components of their own: renumber the faced ones
    faced, per_face = np.unique(labels[f[:, 0]], return_inverse=True)
    return int(faced.size), per_face.ravel().astype(np.int64)


def non_manifold_edges(faces: np.ndarray) -> np.ndarray:
    """Edges ``(a, b)``, ``a < b``, shared by more than two faces, shape (k, 2)."""
    e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return uniq[counts > 2]


def orient_faces(faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Consistent winding per component; returns ``(faces, number reversed)``.

    Two faces on a manifold edge agree when they traverse it in opposite directions. A
    breadth-first search over such edge-adjacent faces gives each face its parity relative to
    the component's first face; the smaller class is reversed (ties: the first face's class
    stays), so a few flipped faces are flipped back whatever face the search starts from. A
    reversed face ``(a, b, c)`` becomes ``(a, c, b)``. Faces are not reordered; a consistent
    mesh is returned unchanged (the same array). On a non-orientable component some edges stay
    inconsistent.

    Why not ``trimesh.repair.fix_winding``: it keeps the orientation of an arbitrary start face
    (5 % flipped faces can come back as 95 % reversed), links faces across non-manifold edges
    too, and walks the face pairs in Python through networkx. ``trimesh.graph`` gives the
    adjacency but not the parity, which is the part that matters here.
    """
    m = len(faces)
    he = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)  # half-edges; face of half-edge h: h // 3
    _, inv, counts = np.unique(np.sort(he, axis=1), axis=0, return_inverse=True,
                               return_counts=True)
    inv = inv.ravel()
    two = np.flatnonzero(counts[inv] == 2)  # only manifold edges link faces
    pairs = two[np.argsort(inv[two], kind="stable")].reshape(-1, 2)
    disagree = he[pairs[:, 0], 0] == he[pairs[:, 1], 0]  # same direction twice
    if not disagree.any():
        return faces, 0
    fa, fb = pairs[:, 0] // 3, pairs[:, 1] // 3
    n_comp, comp = connected_components(
        sp.coo_matrix((np.ones(fa.size), (fa, fb)), shape=(m, m)), directed=False)
    # a virtual root m linked to the first face of every component: one search covers all
    roots = np.unique(comp, return_index=True)[1]
    w = np.concatenate([disagree + 1.0, np.ones(roots.size)])  # 1 agree, 2 disagree
    a, b = np.concatenate([fa, roots]), np.concatenate([fb, np.full(roots.size, m)])
    g = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([a, b]), np.concatenate([b, a]))),
                      shape=(m + 1, m + 1)).tocsr()
    _, pred = breadth_first_order(g, m, directed=False, return_predecessors=True)
    pred[m] = m
    parent = np.where(pred[:m] >= 0, pred[:m], m)
    flip = np.zeros(m + 1, dtype=bool)
    flip[:m] = np.asarray(g[np.arange(m), parent]).ravel() == 2
    # parity to the root = XOR of the flips along the tree path (pointer jumping)
    up = np.append(parent, m)
    for _ in range(int(np.ceil(np.log2(m + 1))) + 1):
        flip = flip ^ flip[up]
        up = up[up]
    parity = flip[:m]
    odd = np.bincount(comp, weights=parity, minlength=n_comp)
    size = np.bincount(comp, minlength=n_comp)
    reverse = parity ^ (odd > size - odd)[comp]
    out = faces.copy()
    out[reverse] = out[reverse][:, [0, 2, 1]]
    return out, int(reverse.sum())


#: The winding is reversed only when the signed volume is clearly negative: at most this
#: fraction of the unsigned one (a flat or very open surface, near 0, is left as it is).
INWARD_RATIO = -0.05


def inward(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """True when the (consistently wound) surface faces inward: negative signed volume.

    The volume is taken about the centroid and compared with its unsigned counterpart, so an
    open surface with small holes (the TOSCA cat) is judged too, and a flat one never is.
    """
    V = vertices - vertices[np.unique(faces)].mean(axis=0)
    det = np.einsum("ij,ij->i", V[faces[:, 0]], np.cross(V[faces[:, 1]], V[faces[:, 2]]))
    total = np.abs(det).sum()
    return bool(total > 0 and det.sum() < INWARD_RATIO * total)


def nearest_map(vertices: np.ndarray, kept: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Internal id (index into ``kept``) of the kept vertex nearest to each query vertex."""
    from scipy.spatial import cKDTree

    if queries.size == 0:
        return np.empty(0, dtype=np.int64)
    return cKDTree(vertices[kept]).query(vertices[queries])[1].astype(np.int64)


# ----------------------------------------------------------------------------- the whole intake
def repair(vertices: np.ndarray, faces: np.ndarray, label: str = "mesh", *,
           keep: str = "largest") -> Intake:
    """Repair a checked mesh (module docstring): merge, drop, keep a component, orient.

    Parameters
    ----------
    vertices : ndarray of float64, shape (n, 3)
    faces : ndarray of int64, shape (m, 3)
        As :func:`~qapcorr.shapes.mesh.validate_mesh` returns them.
    label : str
        What error messages call the mesh.
    keep : {"largest", "all", "error"}
        Several connected components: keep the largest, keep all, or raise.

    Raises
    ------
    ValueError
        Nothing is left to compute on: every face degenerate, fewer than
        :data:`MIN_VERTICES` vertices, or several components with ``keep="error"``.
    """
    n = len(vertices)
    rep = merge_duplicates(vertices)
    merged = int(np.count_nonzero(rep != np.arange(n)))
    F = rep[faces] if merged else faces  # a clean mesh keeps its very array
    F, dropped = _drop_faces(vertices, F, label)
    n_comp, comp = face_components(F, n)
    outside = np.zeros(n, dtype=bool)
    if n_comp > 1 and keep == "error":
        raise ValueError(f"{label}: the mesh has {n_comp} connected components")
    if n_comp > 1 and keep == "largest":
        big = int(np.argmax(np.bincount(comp, minlength=n_comp)))  # the most faces
        outside[F[comp != big].ravel()] = True
        F = F[comp == big]
    F, reoriented = orient_faces(F)
    inverted = inward(vertices, F)
    if inverted:  # every face now differs from the input but those orient_faces reversed
        F, reoriented = F[:, [0, 2, 1]], len(F) - reoriented
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    outside &= ~used
    kept = np.flatnonzero(used)
    if kept.size < MIN_VERTICES:
        raise ValueError(f"{label}: a mesh needs at least {MIN_VERTICES} vertices, "
                         f"{kept.size} are left after repair")
    new_id = np.full(n, -1, dtype=np.int64)
    new_id[kept] = np.arange(kept.size)
    if kept.size < n:
        F = new_id[F]
        lost = np.flatnonzero(new_id[rep] < 0)
        new_id[lost] = nearest_map(vertices, kept, lost)
    o2i = new_id[rep] if merged else new_id
    report = MeshReport(
        merged_vertices=merged,
        unreferenced_vertices=int(np.count_nonzero((rep == np.arange(n)) & ~used & ~outside)),
        dropped_faces=dropped, reoriented_faces=reoriented, inverted=inverted,
        components=n_comp,
        vertices_outside_largest=int(np.count_nonzero(outside)),
        non_manifold_edges=len(non_manifold_edges(F)))
    V = vertices if kept.size == n else vertices[kept]
    return Intake(V, F, kept.astype(np.int64), o2i, report)


def _drop_faces(vertices: np.ndarray, faces: np.ndarray, label: str) -> tuple[np.ndarray, int]:
    """Faces without the degenerate and the duplicate ones, and how many went."""
    rep, zero = degenerate_faces(vertices, faces)
    bad = rep | zero
    if bad.all():
        first = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{label}: no faces left: all {bad.size} are degenerate "
                         f"({int(zero.sum())} zero-area, {int(rep.sum())} repeat a vertex), "
                         f"first face {first} = {faces[first].tolist()}")
    F = faces[~bad] if bad.any() else faces
    dup = duplicate_faces(F)
    if dup.any():
        F = F[~dup]
    return F, int(bad.sum() + dup.sum())
