"""Triangle meshes: loading, validation, connected components and scale normalisation.

A :class:`Mesh` is a frozen bundle of arrays. Everything downstream (Laplacian, geodesics,
sampling) works on its ``vertices``/``faces`` and reports vertex ids *of this mesh*. The loader
takes meshes as they come (:mod:`qapcorr.shapes.intake`: duplicate vertices merged, degenerate
and duplicate faces dropped, winding made consistent, the largest component kept), and every id
a user sees stays in the numbering of the file: ``vertex_map[i]`` is the file id of vertex
``i`` (:func:`to_original_ids`) and ``original_to_internal[j]`` the vertex of this mesh that
file vertex ``j`` lands on (:func:`from_original_ids`), so ground truth written against the
file still applies. ``report`` (a :class:`~qapcorr.shapes.intake.MeshReport`) says what intake
did.

Scale
-----
Two normalisations are provided (:func:`normalize_scale`):

* ``"area"`` -- scale to unit surface area. Used internally by the whole pipeline before the
  Laplacian and geodesics are computed (it makes eigenvalues and M-orthonormal eigenfunctions
  comparable across shapes) and by the evaluation (errors are reported in units of
  √area(X), the usual convention, which is the same as on the unit-area mesh).
* ``"diameter"`` -- scale to unit maximal geodesic distance, the paper's handling. Available as
  ``match_shapes(..., scale="diameter")``; it changes the relative size of the two shapes only when
  their areas and diameters disagree (for TOSCA poses the area is the more stable of the two
  under articulation, which is why ``"area"`` is the default).
"""

from __future__ import annotations

import dataclasses
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .intake import MeshReport, nearest_map, repair

__all__ = [
    "Mesh",
    "MeshReport",
    "load_mesh",
    "make_mesh",
    "validate_mesh",
    "largest_component",
    "to_original_ids",
    "from_original_ids",
    "vertex_adjacency",
    "MESH_SUFFIXES",
]

#: File types :func:`load_mesh` reads (through trimesh).
MESH_SUFFIXES = (".off", ".obj", ".ply")

logger = logging.getLogger("qapcorr")


@dataclass(frozen=True, eq=False)
class Mesh:
    """A validated triangle mesh.

    Attributes
    ----------
    vertices : ndarray of float64, shape (n, 3)
    faces : ndarray of int64, shape (m, 3)
        Triangles with the winding the file had (made consistent where it was not).
    name : str
        A label (the file stem when loaded from a file).
    vertex_map : ndarray of int64, shape (n,)
        ``vertex_map[i]`` is the file's id of vertex ``i`` (the lowest id of a group of merged
        duplicates; the identity for a clean mesh).
    n_original : int
        Number of vertices in the file (or the array the mesh was made from).
    original_to_internal : ndarray of int64, shape (n_original,)
        The vertex of this mesh each file vertex lands on (the rule per repair is in
        :mod:`qapcorr.shapes.intake`); by default the inverse of ``vertex_map``, ``-1`` for file
        ids it does not name.
    report : MeshReport
        What intake did (all zeros when the mesh was built directly).
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""
    vertex_map: np.ndarray = field(default=None)  # type: ignore[assignment]
    n_original: int = -1
    original_to_internal: np.ndarray = field(default=None)  # type: ignore[assignment]
    report: MeshReport = field(default_factory=MeshReport)

    def __post_init__(self):
        if self.vertex_map is None:
            object.__setattr__(self, "vertex_map", np.arange(len(self.vertices), dtype=np.int64))
        if self.n_original < 0:
            object.__setattr__(self, "n_original", len(self.vertices))
        if self.original_to_internal is None:
            lut = np.full(self.n_original, -1, dtype=np.int64)
            lut[self.vertex_map] = np.arange(len(self.vertex_map))
            object.__setattr__(self, "original_to_internal", lut)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def face_areas(self) -> np.ndarray:
        """Area of each triangle."""
        return 0.5 * np.linalg.norm(_face_cross(self.vertices, self.faces), axis=1)

    @property
    def area(self) -> float:
        """Total surface area."""
        return float(self.face_areas.sum())

    @property
    def face_normals(self) -> np.ndarray:
        """Unit normals of the triangles (orientation given by the winding)."""
        c = _face_cross(self.vertices, self.faces)
        return c / np.linalg.norm(c, axis=1, keepdims=True)

    def boundary_edges(self) -> np.ndarray:
        """Edges used by exactly one face, shape (b, 2)."""
        e = np.sort(self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        uniq, counts = np.unique(e, axis=0, return_counts=True)
        return uniq[counts == 1]

    def edge_graph(self) -> sp.csr_matrix:
        """Symmetric sparse matrix of edge lengths (for graph geodesics and components)."""
        f = self.faces
        i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
        j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
        w = np.linalg.norm(self.vertices[i] - self.vertices[j], axis=1)
        g = sp.coo_matrix((w, (i, j)), shape=(self.n_vertices,) * 2).tocsr()
        g = g.maximum(g.T)  # each interior edge appears twice: keep one length, not the sum
        return g.tocsr()

    def scaled(self, factor: float) -> Mesh:
        """The same mesh with coordinates multiplied by ``factor``."""
        return self.with_vertices(self.vertices * float(factor))

    def with_vertices(self, vertices: np.ndarray) -> Mesh:
        """The same mesh (faces, id maps, report) on other coordinates, e.g. rescaled ones."""
        return dataclasses.replace(self, vertices=vertices)

    def __repr__(self) -> str:
        return (f"Mesh(name={self.name!r}, n_vertices={self.n_vertices}, "
                f"n_faces={self.n_faces})")


def vertex_adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """The symmetric 0/1 vertex adjacency of ``faces`` (float64 CSR, zero diagonal)."""
    f = np.asarray(faces, dtype=np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    a = sp.coo_matrix((np.ones(i.size), (i, j)), shape=(n_vertices,) * 2).tocsr()
    return ((a + a.T) > 0).astype(np.float64).tocsr()


def _face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    return np.cross(v1 - v0, v2 - v0)


# ----------------------------------------------------------------------------- validation
def validate_mesh(vertices, faces, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Check what no repair can fix and return ``(float64 (n,3), int64 (m,3))`` arrays.

    Duplicate vertices, degenerate or duplicate faces, inconsistent winding and extra
    components are not errors: :func:`make_mesh` repairs them (:mod:`qapcorr.shapes.intake`).

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
    faces : array_like, shape (m, 3)
    name : str
        Used in error messages (a file name, typically).

    Raises
    ------
    ValueError
        Non-finite or non-3-D coordinates, fewer than 3 vertices, no faces, faces that are not
        triangles or not integers, indices out of range; the message names the mesh, the
        problem and the first offending rows.
    """
    try:
        V = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: vertex coordinates are not numbers ({exc})") from exc
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"{name}: vertices must have shape (n, 3), got {V.shape}")
    if V.shape[0] < 3:
        raise ValueError(f"{name}: a mesh needs at least 3 vertices, got {V.shape[0]}")
    bad = np.flatnonzero(~np.isfinite(V).all(axis=1))
    if bad.size:
        raise ValueError(f"{name}: {bad.size} vertices have non-finite coordinates "
                         f"(NaN or inf), first at vertex {_first(bad)}")
    F = np.asarray(faces)
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"{name}: faces must be triangles, shape (m, 3); got {F.shape} "
                         "(polygonal faces are not supported)")
    if F.shape[0] == 0:
        raise ValueError(f"{name}: the mesh has no faces")
    if not np.issubdtype(F.dtype, np.integer):
        if not np.issubdtype(F.dtype, np.number) or not np.all(np.mod(F, 1) == 0):
            raise ValueError(f"{name}: face indices must be integers")
    F = F.astype(np.int64)
    out = np.flatnonzero(((F < 0) | (F >= V.shape[0])).any(axis=1))
    if out.size:
        raise ValueError(f"{name}: {out.size} faces have vertex indices outside 0..{V.shape[0] - 1}"
                         f", first face {_first(out)} = {F[out[0]].tolist()}")
    return V, F


def _first(idx: np.ndarray) -> int:
    return int(idx[0])


# ----------------------------------------------------------------------------- construction
def make_mesh(vertices, faces, name: str = "mesh", *, keep: str = "largest",
              label: str | None = None) -> Mesh:
    """Check, repair and build a :class:`Mesh` (file numbering kept in its id maps).

    Parameters
    ----------
    vertices, faces : array_like
        See :func:`validate_mesh`.
    name : str
        Label used in messages and results.
    keep : {"largest", "all", "error"}
        What to do with several connected components: compute on the largest (the default;
        the other components' vertices map to their nearest vertex of it), keep everything, or
        raise ``ValueError``.
    label : str, optional
        What messages call the mesh (default ``name``; the loader passes the file name).

    Notes
    -----
    A repaired mesh is reported by one warning on the ``"qapcorr"`` logger (the CLI prints it
    as one line on stderr); a clean mesh gives the arrays as they were, bit for bit, and no
    message. The repairs and the id-map rules are in :mod:`qapcorr.shapes.intake`.
    """
    label = name if label is None else label
    if keep not in ("largest", "all", "error"):
        raise ValueError(f"keep must be 'largest', 'all' or 'error', got {keep!r}")
    V, F = validate_mesh(vertices, faces, label)
    fixed = repair(V, F, label, keep=keep)
    if fixed.report.repaired or fixed.report.non_manifold_edges:
        logger.warning("%s: %s", label, fixed.report.summary())
    return Mesh(fixed.vertices, fixed.faces, name, fixed.vertex_map, len(V),
                fixed.original_to_internal, fixed.report)


def largest_component(mesh: Mesh, keep_mask: np.ndarray | None = None) -> Mesh:
    """The submesh on ``keep_mask`` (default: the largest connected component).

    Faces with any vertex outside the mask are removed and vertices renumbered in their
    original order; ``vertex_map`` composes with the input's, and file ids that landed on a
    removed vertex now land on the kept vertex nearest to it.
    """
    if keep_mask is None:
        n_comp, labels = _components(mesh)
        sizes = np.bincount(labels[mesh.faces[:, 0]], minlength=n_comp)
        keep_mask = labels == int(np.argmax(sizes))
        keep_mask &= np.isin(np.arange(mesh.n_vertices), mesh.faces.ravel())
    keep_mask = np.asarray(keep_mask, dtype=bool)
    kept = np.flatnonzero(keep_mask)
    new_id = np.full(mesh.n_vertices, -1, dtype=np.int64)
    new_id[kept] = np.arange(kept.size)
    faces = new_id[mesh.faces]
    faces = faces[(faces >= 0).all(axis=1)]
    lost = np.flatnonzero(~keep_mask)
    new_id[lost] = nearest_map(mesh.vertices, kept, lost)
    o2i = mesh.original_to_internal
    o2i = np.where(o2i >= 0, new_id[np.maximum(o2i, 0)], -1)
    return Mesh(mesh.vertices[keep_mask], faces, mesh.name, mesh.vertex_map[keep_mask],
                mesh.n_original, o2i, mesh.report)


def _components(mesh: Mesh) -> tuple[int, np.ndarray]:
    g = mesh.edge_graph()
    n, labels = connected_components(g, directed=False)
    # Isolated vertices count as components of their own; only faced components matter here.
    faced = np.unique(labels[mesh.faces.ravel()])
    return int(faced.size), _relabel(labels, faced)


def _relabel(labels: np.ndarray, faced: np.ndarray) -> np.ndarray:
    lut = np.full(labels.max() + 1, len(faced), dtype=np.int64)
    lut[faced] = np.arange(len(faced))
    return lut[labels]


def to_original_ids(mesh: Mesh, ids) -> np.ndarray:
    """Vertex ids of ``mesh`` -> ids in the file it was loaded from (one per vertex: the
    lowest file id of a group of merged duplicates)."""
    return mesh.vertex_map[np.asarray(ids, dtype=np.int64)]


def from_original_ids(mesh: Mesh, ids) -> np.ndarray:
    """File ids -> ids of ``mesh`` (``mesh.original_to_internal``).

    Every file id of a loaded mesh lands on a vertex: a merged duplicate on its representative,
    an unreferenced vertex or one of a dropped component on the nearest kept vertex. ``-1``
    only for a :class:`Mesh` built directly with a ``vertex_map`` that leaves ids out.
    """
    ids = np.asarray(ids, dtype=np.int64)
    bad = (ids < 0) | (ids >= mesh.n_original)
    if bad.any():
        raise ValueError(f"{mesh.name}: vertex id {int(ids[bad][0])} outside "
                         f"0..{mesh.n_original - 1}")
    return mesh.original_to_internal[ids]


# ----------------------------------------------------------------------------- files
def load_mesh(path, *, keep: str = "largest") -> Mesh:
    """Read a triangle mesh (.off, .obj, .ply) with trimesh, without reordering vertices.

    Parameters
    ----------
    path : str or Path
    keep : {"largest", "all", "error"}
        Connected-component policy, see :func:`make_mesh`.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ValueError
        The file cannot be parsed, has polygonal faces, or fails :func:`validate_mesh`; the
        message starts with the file name.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such mesh file: {path}")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"{path.name}: unsupported mesh format {suffix!r} "
                         f"(expected one of {', '.join(MESH_SUFFIXES)})")
    if suffix == ".off":
        _check_off(path)
    declared = _declared_face_count(path, suffix)
    try:
        # process=False: trimesh must neither merge nor reorder vertices (ground truth is by id).
        tm = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed files
        raise ValueError(f"{path.name}: could not read the mesh ({type(exc).__name__}: {exc})"
                         ) from exc
    V = getattr(tm, "vertices", None)
    F = getattr(tm, "faces", None)
    if V is None or F is None or len(V) == 0:
        raise ValueError(f"{path.name}: the file contains no triangle mesh")
    if declared is not None and len(F) > declared:
        # trimesh silently fan-triangulates polygons; the face count gives it away.
        raise ValueError(f"{path.name}: the file has polygonal (non-triangle) faces: "
                         f"{declared} faces declared, {len(F)} triangles after splitting")
    return make_mesh(np.asarray(V), np.asarray(F), path.stem, keep=keep, label=path.name)


def _check_off(path: Path) -> None:
    """Check an OFF file's header and counts before trimesh reads it leniently.

    trimesh reads what it can: a header that declares more vertices than the file holds loads
    silently with the faces' lines taken for coordinates. Here the keyword, the counts line
    and the number of data lines are checked, so such files fail with a precise message.
    """
    try:
        with path.open("r", errors="replace") as fh:
            lines = [ln.split("#", 1)[0].strip() for ln in fh]
    except OSError as exc:
        raise ValueError(f"{path.name}: cannot be read ({exc.strerror})") from exc
    lines = [ln for ln in lines if ln]
    if not lines:
        raise ValueError(f"{path.name}: empty file")
    words = lines[0].split()
    if not words[0].upper().endswith("OFF"):
        raise ValueError(f"{path.name}: bad OFF header {words[0][:20]!r} (expected 'OFF')")
    counts, body = (words[1:], lines[1:]) if len(words) > 1 else (
        lines[1].split() if len(lines) > 1 else [], lines[2:])
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        raise ValueError(f"{path.name}: bad OFF counts line {' '.join(counts)[:40]!r} "
                         "(expected: vertices faces edges)") from None
    if nv < 0 or nf < 0 or len(body) < nv + nf:
        raise ValueError(f"{path.name}: the header declares {nv} vertices and {nf} faces, "
                         f"but the file has {len(body)} data lines")


def _declared_face_count(path: Path, suffix: str) -> int | None:
    """Number of faces the file itself declares (None when it cannot be told cheaply)."""
    try:
        if suffix == ".obj":
            with path.open("r", errors="replace") as fh:
                return sum(1 for line in fh if line.startswith("f ") or line.startswith("f\t"))
        if suffix == ".ply":
            with path.open("rb") as fh:
                head = fh.read(4096).decode("latin-1")
            m = re.search(r"element\s+face\s+(\d+)", head)
            return int(m.group(1)) if m else None
        with path.open("r", errors="replace") as fh:
            tokens: list[str] = []
            for line in fh:
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                words = line.split()
                if not tokens and words and words[0].upper().endswith("OFF"):
                    words = words[1:]  # the header keyword: OFF, COFF, NOFF, ...
                tokens += words
                if len(tokens) >= 2:
                    return int(tokens[1])
    except (OSError, ValueError):
        return None  # let trimesh produce the parse error with its own detail
    return None
