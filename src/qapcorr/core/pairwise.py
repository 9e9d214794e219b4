"""The three forms of the pairwise cost C[i, j, m, n] of an assignment problem.

``C[i, j, m, n]`` is the cost of matching x_i to y_j *and* x_m to y_n; flattened with the
row-major index ``i * n_y + j`` it is the matrix Q of the paper (Eq. 6, Eq. 10).

* :class:`DenseLawler` stores the full tensor (small problems, pygmtools affinities).
* :class:`KoopmansBeckmann` stores ``A`` (n_x x n_x) and ``B`` (n_y x n_y) with
  ``C[i, j, m, n] = A[i, m] * B[j, n]`` -- what QAPLIB and scipy use.
* :class:`MetricDistortion` stores two distance matrices with
  ``C[i, j, m, n] = |D_X[i, m] - D_Y[j, n]|`` (``loss="l1"``, the paper's Eq. 10) or its square
  (``loss="l2"``). It is never expanded unless asked: a 200 x 400 problem would need 51 GB.

Every form answers the same questions, so solvers never branch on the form:
``value(a)`` for an assignment, ``matvec(P)`` = (Q P) and ``rmatvec(P)`` = (Q^T P) for a fractional
matrix, ``pair_blocks(i, m)`` = ``C[i, :, m, :]`` for many index pairs at once (used to build MILP
models), ``max_abs()`` for normalisation, and ``dense()``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = [
    "PairwiseCost",
    "DenseLawler",
    "KoopmansBeckmann",
    "MetricDistortion",
    "pairwise_from_arrays",
]

#: Bytes a single temporary block may take inside blockwise products.
BLOCK_BYTES = 64 * 2**20


def _as_real_matrix(name: str, M, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``M`` as a finite float array, or raise a precise ``ValueError``/``TypeError``."""
    if np.iscomplexobj(M):
        raise TypeError(f"{name} must be real, got a complex array")
    try:
        arr = np.asarray(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(M).__name__}") from exc
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


class PairwiseCost(ABC):
    """Abstract pairwise cost ``C[i, j, m, n]`` over ``n_x`` points of X and ``n_y`` of Y."""

    #: Short name used in files, registries and messages.
    form: str = ""

    @property
    @abstractmethod
    def shape(self) -> tuple[int, int]:
        """``(n_x, n_y)``."""

    @property
    def symmetric(self) -> bool:
        """True when ``C[i, j, m, n] == C[m, n, i, j]`` (then Q is a symmetric matrix)."""
        return False

    @abstractmethod
    def value(self, assignment: np.ndarray) -> float:
        """Sum over all ordered pairs ``(i, m)`` of ``C[i, a_i, m, a_m]`` (= PᵀQP for binary P)."""

    @abstractmethod
    def matvec(self, P: np.ndarray) -> np.ndarray:
        """``(Q P)[i, j] = sum_{m, n} C[i, j, m, n] P[m, n]``, without forming Q."""

    def rmatvec(self, P: np.ndarray) -> np.ndarray:
        """``(Qᵀ P)[i, j] = sum_{m, n} C[m, n, i, j] P[m, n]``."""
        if self.symmetric:
            return self.matvec(P)
        raise NotImplementedError  # pragma: no cover - every non-symmetric form overrides it

    @abstractmethod
    def pair_blocks(self, i: np.ndarray, m: np.ndarray) -> np.ndarray:
        """``C[i[k], :, m[k], :]`` for each k, as an array of shape ``(len(i), n_y, n_y)``."""

    @abstractmethod
    def max_abs(self) -> float:
        """``max |C|`` over the whole tensor, computed without expanding it."""

    @abstractmethod
    def scaled(self, factor: float) -> PairwiseCost:
        """The same cost multiplied by ``factor``."""

    @abstractmethod
    def permuted(self, perm_x: np.ndarray, perm_y: np.ndarray) -> PairwiseCost:
        """The cost after relabelling: new point ``i`` of X is old ``perm_x[i]`` (same for Y)."""

    @abstractmethod
    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays that define the form (for ``.npz`` files)."""

    def dense(self) -> np.ndarray:
        """The full tensor ``C`` of shape ``(n_x, n_y, n_x, n_y)``."""
        n_x, n_y = self.shape
        ii, mm = np.meshgrid(np.arange(n_x), np.arange(n_x), indexing="ij")
        blocks = self.pair_blocks(ii.ravel(), mm.ravel()).reshape(n_x, n_x, n_y, n_y)
        return blocks.transpose(0, 2, 1, 3).copy()

    def dense_nbytes(self) -> int:
        """Bytes the dense tensor would take as float64."""
        n_x, n_y = self.shape
        return 8 * (n_x * n_y) ** 2


class DenseLawler(PairwiseCost):
    """An explicit tensor ``C[i, j, m, n]`` (Lawler's general QAP)."""

    form = "lawler"

    def __init__(self, C):
        C = np.asarray(C, dtype=float) if not isinstance(C, np.ndarray) else C.astype(float)
        if C.ndim == 2:
            raise ValueError(
                "a dense Lawler cost needs the 4-d tensor C[i, j, m, n]; for a flattened Q of "
                "shape (n_x*n_y, n_x*n_y) use QAPProblem.from_dense_q(Q, n_x, n_y)"
            )
        if C.ndim != 4 or C.shape[0] != C.shape[2] or C.shape[1] != C.shape[3]:
            raise ValueError(f"C must have shape (n_x, n_y, n_x, n_y), got {C.shape}")
        self.C = _as_real_matrix("C", C)

    @property
    def shape(self) -> tuple[int, int]:
        return self.C.shape[0], self.C.shape[1]

    @property
    def symmetric(self) -> bool:
        return bool(np.allclose(self.C, self.C.transpose(2, 3, 0, 1)))

    def value(self, assignment):
        a = np.asarray(assignment)
        idx = np.arange(a.size)
        return float(self.C[idx[:, None], a[:, None], idx[None, :], a[None, :]].sum())

    def matvec(self, P):
        return np.tensordot(self.C, P, axes=([2, 3], [0, 1]))

    def rmatvec(self, P):
        return np.tensordot(P, self.C, axes=([0, 1], [0, 1]))

    def pair_blocks(self, i, m):
        return self.C[np.asarray(i), :, np.asarray(m), :]

    def max_abs(self):
        return float(np.abs(self.C).max(initial=0.0))

    def scaled(self, factor):
        return DenseLawler(self.C * factor)

    def permuted(self, perm_x, perm_y):
        return DenseLawler(self.C[np.ix_(perm_x, perm_y, perm_x, perm_y)])

    def arrays(self):
        return {"C": self.C}

    def dense(self):
        return self.C.copy()


class KoopmansBeckmann(PairwiseCost):
    """``C[i, j, m, n] = A[i, m] * B[j, n]`` (flow x distance; QAPLIB's ``trace(A P B Pᵀ)``)."""

    form = "koopmans-beckmann"

    def __init__(self, A, B):
        A = _as_real_matrix("A", A)
        B = _as_real_matrix("B", B)
        for name, M in (("A", A), ("B", B)):
            if M.ndim != 2 or M.shape[0] != M.shape[1]:
                raise ValueError(f"{name} must be a square matrix, got shape {M.shape}")
        self.A, self.B = A, B

    @property
    def shape(self):
        return self.A.shape[0], self.B.shape[0]

    @property
    def symmetric(self):
        # C[m,n,i,j] = A[m,i] B[n,j]: symmetric as a tensor iff A and B are both symmetric
        # (or both antisymmetric, which no user means).
        return bool(np.allclose(self.A, self.A.T) and np.allclose(self.B, self.B.T))

    def value(self, assignment):
        a = np.asarray(assignment)
        return float((self.A * self.B[np.ix_(a, a)]).sum())

    def matvec(self, P):
        return self.A @ P @ self.B.T

    def rmatvec(self, P):
        return self.A.T @ P @ self.B

    def pair_blocks(self, i, m):
        return self.A[np.asarray(i), np.asarray(m)][:, None, None] * self.B[None, :, :]

    def max_abs(self):
        ext_a = np.array([self.A.min(initial=0.0), self.A.max(initial=0.0)])
        ext_b = np.array([self.B.min(initial=0.0), self.B.max(initial=0.0)])
        return float(np.abs(np.outer(ext_a, ext_b)).max())

    def scaled(self, factor):
        return KoopmansBeckmann(self.A * factor, self.B)

    def permuted(self, perm_x, perm_y):
        return KoopmansBeckmann(self.A[np.ix_(perm_x, perm_x)], self.B[np.ix_(perm_y, perm_y)])

    def arrays(self):
        return {"A": self.A, "B": self.B}


class MetricDistortion(PairwiseCost):
    """``C[i, j, m, n] = scale * |D_X[i, m] - D_Y[j, n]|`` (``l1``) or its square (``l2``).

    Parameters
    ----------
    DX, DY : array_like
        Symmetric distance matrices between the sampled points of X and of Y.
    loss : {"l1", "l2"}
        ``l1`` is the paper's Eq. 10; ``l2`` is the Gromov--Wasserstein square loss.
    scale : float
        A constant factor (normalisation keeps the distances themselves untouched).
    """

    form = "metric"

    def __init__(self, DX, DY, loss: str = "l1", scale: float = 1.0):
        DX = _as_real_matrix("D_X", DX)
        DY = _as_real_matrix("D_Y", DY)
        for name, M in (("D_X", DX), ("D_Y", DY)):
            if M.ndim != 2 or M.shape[0] != M.shape[1]:
                raise ValueError(f"{name} must be a square distance matrix, got shape {M.shape}")
            if not np.allclose(M, M.T, rtol=1e-6, atol=1e-9 * max(1.0, float(np.abs(M).max()))):
                raise ValueError(f"{name} must be symmetric")
        if loss not in ("l1", "l2"):
            raise ValueError(f"loss must be 'l1' or 'l2', got {loss!r}")
        if not np.isfinite(scale):
            raise ValueError(f"scale must be finite, got {scale}")
        # Symmetrise exactly (inputs pass the check up to round-off, e.g. heat-method
        # distances), so that C[i,j,m,n] == C[m,n,i,j] holds bit for bit.
        DX, DY = 0.5 * (DX + DX.T), 0.5 * (DY + DY.T)
        self.DX, self.DY, self.loss, self.scale = DX, DY, loss, float(scale)

    @property
    def shape(self):
        return self.DX.shape[0], self.DY.shape[0]

    @property
    def symmetric(self):
        return True

    def _loss(self, diff: np.ndarray) -> np.ndarray:
        return np.abs(diff) if self.loss == "l1" else diff * diff

    def value(self, assignment):
        a = np.asarray(assignment)
        return self.scale * float(self._loss(self.DX - self.DY[np.ix_(a, a)]).sum())

    def matvec(self, P):
        P = np.asarray(P, dtype=float)
        if self.loss == "l2":
            # (a - b)^2 = a^2 - 2ab + b^2 factorises: three matrix products, no tensor.
            r, c = P.sum(axis=1), P.sum(axis=0)
            out = (self.DX**2 @ r)[:, None] - 2.0 * self.DX @ P @ self.DY.T
            out += (self.DY**2 @ c)[None, :]
            return self.scale * out
        return self.scale * _l1_matvec(self.DX, self.DY, P)

    def pair_blocks(self, i, m):
        d = self.DX[np.asarray(i), np.asarray(m)]
        return self.scale * self._loss(d[:, None, None] - self.DY[None, :, :])

    def max_abs(self):
        spread = max(
            self.DX.max(initial=0.0) - self.DY.min(initial=0.0),
            self.DY.max(initial=0.0) - self.DX.min(initial=0.0),
            0.0,
        )
        return abs(self.scale) * (spread if self.loss == "l1" else spread**2)

    def scaled(self, factor):
        return MetricDistortion(self.DX, self.DY, self.loss, self.scale * factor)

    def permuted(self, perm_x, perm_y):
        return MetricDistortion(
            self.DX[np.ix_(perm_x, perm_x)], self.DY[np.ix_(perm_y, perm_y)], self.loss, self.scale
        )

    def arrays(self):
        return {"DX": self.DX, "DY": self.DY, "scale": np.array(self.scale)}


def _l1_matvec(DX: np.ndarray, DY: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``out[i, j] = sum_{m, n} |DX[i, m] - DY[j, n]| P[m, n]`` without the 4-d tensor.

    Two exact paths, chosen by the number of nonzeros of P:

    * **sparse P** (a vertex, a Frank--Wolfe direction, a unit vector: at most
      ``4 n_x`` nonzeros): the direct sum over the nonzeros,
      ``out = sum_{(m, n)} P[m, n] |DX[:, m] - DY[:, n]ᵀ|``, O(nnz n_x n_y) in broadcast blocks.
      A vertex costs O(n_x² n_y), with no sorting.
    * **dense P**: write ``|d| = 2 relu(d) - d``. The linear part sums to
      ``(DX r)_i - (DY c)_j`` (r, c the row and column sums of P), and
      ``R[i, j] = sum_m sum_{n : DY[j, n] < DX[i, m]} P[m, n] (DX[i, m] - DY[j, n])`` is read
      from prefix sums: sort row j of DY, take prefix sums W_j[m, k] of ``P[m, order]`` and
      S_j[m, k] of ``P[m, order] * DY[j, order]``, then ``R[i, j] = sum_m DX[i, m] W_j[m, k] -
      S_j[m, k]`` with ``k = #{n : DY[j, n] < DX[i, m]}``. The ranks k of all n_x² queries
      against row j come from one merge (the queries are sorted once, shared by every j, and
      only the n_y values of row j are located among them), which is what makes this path
      O(n_x n_y (n_x + n_y) + n_y² log n_x) with small constants. Work runs in blocks of j.
    """
    # The direct sum costs ~3 flops per (nonzero, i, j); the sorted path ~25 per (i, m, j):
    # below a few nonzeros per row of P the direct sum wins.
    sparse_per_row = 4
    cache_bytes = 2 * 2**20
    n_x, n_y = P.shape
    nz = np.flatnonzero(P)
    if nz.size <= sparse_per_row * n_x:
        m_nz, n_nz = np.divmod(nz, n_y)
        w = P.ravel()[nz]
        out = np.zeros((n_x, n_y))
        # cache-sized chunks: a fresh 64 MiB temporary costs more in page faults than the maths
        chunk = max(1, min(BLOCK_BYTES, cache_bytes) // (8 * n_x * n_y))
        for s in range(0, nz.size, chunk):
            sl = slice(s, s + chunk)
            # diff[i, k, j] = DX[i, m_k] - DY[j, n_k]
            diff = DX[:, m_nz[sl], None] - DY[:, n_nz[sl]].T[None, :, :]
            np.abs(diff, out=diff)
            out += np.matmul(w[sl], diff)
        return out

    order = np.argsort(DY, axis=1)
    sorted_dy = np.take_along_axis(DY, order, axis=1)  # (n_y, n_y), row j sorted
    # The queries t = DX[i, m], sorted once: flat index q = i * n_x + m.
    q_order = np.argsort(DX, axis=None)
    t_sorted = DX.ravel()[q_order]
    q_i, q_m = np.divmod(q_order, n_x)
    n_q = t_sorted.size
    r, c = P.sum(axis=1), P.sum(axis=0)
    R = np.empty((n_x, n_y))
    # per j: prefix arrays (n_x, n_y + 1) twice plus the gather temporaries (n_q) a few times
    per_j = 8 * (3 * n_x * (n_y + 1) + 6 * n_q)
    block = max(1, min(n_y, min(BLOCK_BYTES, cache_bytes) // max(per_j, 1)))
    stride = n_x * (n_y + 1)
    for j0 in range(0, n_y, block):
        js = np.arange(j0, min(n_y, j0 + block))
        nb = js.size
        w = P[:, order[js]].transpose(1, 0, 2)  # (nb, n_x, n_y): P[m, order[j, l]]
        sd = sorted_dy[js]  # (nb, n_y)
        cw = np.zeros((nb, n_x, n_y + 1))
        np.cumsum(w, axis=2, out=cw[:, :, 1:])
        cs = np.zeros_like(cw)
        np.cumsum(w * sd[:, None, :], axis=2, out=cs[:, :, 1:])
        # k(t) = #{l : sd[l] < t} for the sorted queries: locate each sd[l] among the queries
        # (pos = #{q : t_q <= sd[l]}); then k at query q is #{l : pos_l <= q}.
        pos = np.searchsorted(t_sorted, sd.ravel(), side="right").reshape(nb, n_y)
        keys = (np.arange(nb)[:, None] * (n_q + 1) + pos).ravel()
        counts = np.bincount(keys, minlength=nb * (n_q + 1)).reshape(nb, n_q + 1)
        k = np.cumsum(counts[:, :n_q], axis=1)  # (nb, n_q)
        flat = k + (q_m * (n_y + 1))[None, :]
        flat += (np.arange(nb) * stride)[:, None]
        vals = t_sorted[None, :] * cw.ravel().take(flat)
        vals -= cs.ravel().take(flat)
        # sum over m for each i: group the sorted queries by their row i
        grp = (q_i[None, :] + (np.arange(nb) * n_x)[:, None]).ravel()
        R[:, js] = np.bincount(grp, weights=vals.ravel(), minlength=nb * n_x).reshape(nb, n_x).T
    return 2.0 * R - (DX @ r)[:, None] + (DY @ c)[None, :]


def pairwise_from_arrays(form: str, arrays: dict[str, np.ndarray], loss: str = "l1"):
    """Rebuild a pairwise cost saved by :meth:`PairwiseCost.arrays` (inverse of ``arrays``)."""
    if form == DenseLawler.form:
        return DenseLawler(arrays["C"])
    if form == KoopmansBeckmann.form:
        return KoopmansBeckmann(arrays["A"], arrays["B"])
    if form == MetricDistortion.form:
        return MetricDistortion(arrays["DX"], arrays["DY"], loss, float(arrays["scale"]))
    raise ValueError(f"unknown pairwise form {form!r}")
