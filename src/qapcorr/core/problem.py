"""The correspondence IQP: ``min_P  bᵀP + λ·PᵀQP`` over a constraint set (Eq. 6 -- Eq. 11).

:class:`QAPProblem` owns all the arithmetic: the objective pieces of an assignment, the gradient
of the continuous relaxation, and the dense Q on request. Solvers never recompute an objective
their own way: :func:`qapcorr.solve` takes the reported objective from the problem.
"""

from __future__ import annotations

import math
import struct
import tokenize
import zipfile
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .constraints import ConstraintSet, get_constraints
from .pairwise import (
    DenseLawler,
    KoopmansBeckmann,
    MetricDistortion,
    PairwiseCost,
    _as_real_matrix,
    pairwise_from_arrays,
)

__all__ = ["QAPProblem", "DEFAULT_MAX_MEMORY", "DEFAULT_LAM", "VARIANTS", "apply_variant"]

#: Default memory budget (bytes) for building a dense Q.
DEFAULT_MAX_MEMORY = 2 * 2**30

#: Default λ of Eq. 11 (the paper uses 0.1--0.5): the one place this default is written.
DEFAULT_LAM = 0.3

#: Cost variants of a problem (the ablation's and the sweeps' rows): ``combined`` as is,
#: ``linear`` with λ = 0, ``quadratic`` with b = 0.
VARIANTS = ("combined", "linear", "quadratic")


@dataclass(frozen=True, eq=False)
class QAPProblem:
    """An assignment problem ``Dis(P) = bᵀP + λ·PᵀQP`` with ``Q[ij, mn] = C[i, j, m, n]``.

    Parameters
    ----------
    b : ndarray, shape (n_x, n_y)
        Linear cost (Eq. 9: descriptor distances).
    pairwise : PairwiseCost
        The pairwise cost in one of three forms (see :mod:`qapcorr.core.pairwise`).
    lam : float
        Weight λ ≥ 0 of the quadratic term (Eq. 11).
    constraints : str or ConstraintSet
        ``"bijective"``, ``"many-to-one"`` or ``"injective"``.
    name : str
        A label carried into results and tables.
    scale_b, scale_q : float
        The factors by which ``b`` and ``C`` were divided when normalised (1 when not).

    Notes
    -----
    ``Dis_q`` sums over all *ordered* pairs (i, m), diagonal included, as ``PᵀQP`` does (Eq. 6);
    for binary P the terms with ``i == m, j != n`` vanish.
    """

    b: np.ndarray
    pairwise: PairwiseCost
    lam: float = 1.0
    constraints: ConstraintSet = field(default="many-to-one")  # type: ignore[assignment]
    name: str = ""
    scale_b: float = 1.0
    scale_q: float = 1.0

    def __post_init__(self):
        if not isinstance(self.pairwise, PairwiseCost):
            raise TypeError(
                f"pairwise must be a PairwiseCost, got {type(self.pairwise).__name__}"
            )
        n_x, n_y = self.pairwise.shape
        if n_x < 1 or n_y < 1:
            raise ValueError(f"a problem needs at least one point on each side, got "
                             f"n_x={n_x}, n_y={n_y}")
        object.__setattr__(self, "b", _as_real_matrix("b", self.b, (n_x, n_y)))
        if isinstance(self.lam, bool) or not isinstance(self.lam, int | float | np.number):
            raise TypeError(f"lam must be a real number, got {type(self.lam).__name__}")
        if not math.isfinite(float(self.lam)) or float(self.lam) < 0:
            raise ValueError(f"lam must be a finite number >= 0, got {self.lam}")
        object.__setattr__(self, "lam", float(self.lam))
        cons = get_constraints(self.constraints)
        cons.check_shape(n_x, n_y)
        object.__setattr__(self, "constraints", cons)
        for key in ("scale_b", "scale_q"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float | np.number):
                raise TypeError(f"{key} must be a real number, got {type(v).__name__}")
            if not math.isfinite(float(v)) or float(v) <= 0:
                raise ValueError(f"{key} must be a finite number > 0, got {v}")
            object.__setattr__(self, key, float(v))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_lawler(cls, C, b=None, *, lam=1.0, constraints="bijective", normalize=False,
                    name=""):
        """From a dense tensor ``C[i, j, m, n]``."""
        return cls._make(DenseLawler(C), b, lam, constraints, normalize, name)

    @classmethod
    def from_dense_q(cls, Q, n_x: int, n_y: int, b=None, *, lam=1.0,
                     constraints="bijective", normalize=False, name=""):
        """From a flattened ``Q`` of shape ``(n_x*n_y, n_x*n_y)``, row-major index ``i*n_y+j``."""
        Q = _as_real_matrix("Q", Q)
        if Q.shape != (n_x * n_y, n_x * n_y):
            raise ValueError(f"Q must have shape {(n_x * n_y,) * 2}, got {Q.shape}")
        return cls.from_lawler(Q.reshape(n_x, n_y, n_x, n_y), b, lam=lam,
                               constraints=constraints, normalize=normalize, name=name)

    @classmethod
    def from_koopmans_beckmann(cls, A, B, b=None, *, lam=1.0, constraints="bijective",
                               normalize=False, name=""):
        """From flow ``A`` (n_x x n_x) and distance ``B`` (n_y x n_y): ``C = A[i,m] B[j,n]``."""
        return cls._make(KoopmansBeckmann(A, B), b, lam, constraints, normalize, name)

    @classmethod
    def from_metric(cls, DX, DY, b=None, *, lam=DEFAULT_LAM, loss="l1", constraints="many-to-one",
                    normalize=True, name=""):
        """The paper's problem: ``C = |D_X[i,m] - D_Y[j,n]|`` and descriptor costs ``b``.

        With ``normalize=True`` (the default, as in the paper) ``b`` and ``C`` are each divided
        by their maximum.
        """
        return cls._make(MetricDistortion(DX, DY, loss), b, lam, constraints, normalize, name)

    @classmethod
    def from_scipy(cls, A, B, *, maximize=False, name=""):
        """The problem ``scipy.optimize.quadratic_assignment(A, B)`` solves.

        scipy minimises ``sum_ij A[i, j] B[p_i, p_j]`` over permutations p, which is
        Koopmans--Beckmann with the same A and B; ``maximize=True`` negates B.
        """
        B = -np.asarray(B, dtype=float) if maximize else B
        return cls.from_koopmans_beckmann(A, B, lam=1.0, constraints="bijective", name=name)

    @classmethod
    def from_pygmtools(cls, K, n1: int, n2: int, *, constraints="bijective", name=""):
        """From a pygmtools affinity matrix ``K`` (maximised, column-major vectorisation).

        pygmtools maximises ``vec(X)ᵀ K vec(X)`` with ``vec`` stacking columns, so entry
        ``(i, j)`` of X has index ``j * n1 + i``; unary affinities sit on K's diagonal. The
        problem here minimises ``-vec(X)ᵀ K vec(X)`` with the row-major index ``i * n2 + j``:
        its objective is the negated pygmtools score.
        """
        K = _as_real_matrix("K", K)
        if K.shape != (n1 * n2, n1 * n2):
            raise ValueError(f"K must have shape {(n1 * n2,) * 2}, got {K.shape}")
        # K[(j*n1 + i), (n*n1 + m)] -> C[i, j, m, n]
        C = -K.reshape(n2, n1, n2, n1).transpose(1, 0, 3, 2)
        return cls.from_lawler(C, None, lam=1.0, constraints=constraints, name=name)

    @classmethod
    def _make(cls, pairwise, b, lam, constraints, normalize, name):
        n_x, n_y = pairwise.shape
        b = np.zeros((n_x, n_y)) if b is None else b
        prob = cls(b=b, pairwise=pairwise, lam=lam, constraints=constraints, name=name)
        return prob.normalized() if normalize else prob

    # ------------------------------------------------------------------ basic facts
    @property
    def n_x(self) -> int:
        return self.pairwise.shape[0]

    @property
    def n_y(self) -> int:
        return self.pairwise.shape[1]

    @property
    def shape(self) -> tuple[int, int]:
        return self.pairwise.shape

    def __repr__(self) -> str:
        return (
            f"QAPProblem(n_x={self.n_x}, n_y={self.n_y}, form={self.pairwise.form!r}, "
            f"lam={self.lam}, constraints={self.constraints.name!r}, name={self.name!r})"
        )

    def normalized(self) -> QAPProblem:
        """``b / max|b|`` and ``C / max|C|`` (the paper's "normalized by their maximal values")."""
        mb = float(np.abs(self.b).max(initial=0.0))
        mq = self.pairwise.max_abs()
        b = self.b / mb if mb > 0 else self.b
        pw = self.pairwise.scaled(1.0 / mq) if mq > 0 else self.pairwise
        return replace(self, b=b, pairwise=pw, scale_b=self.scale_b * (mb or 1.0),
                       scale_q=self.scale_q * (mq or 1.0))

    def with_(self, **changes) -> QAPProblem:
        """A copy with some fields changed (``lam``, ``constraints``, ``b``, ``name``...)."""
        return replace(self, **changes)

    def permuted(self, perm_x, perm_y) -> QAPProblem:
        """The same problem with the points relabelled: new i is old ``perm_x[i]``."""
        px, py = np.asarray(perm_x), np.asarray(perm_y)
        return replace(self, b=self.b[np.ix_(px, py)], pairwise=self.pairwise.permuted(px, py))

    # ------------------------------------------------------------------ evaluation
    def check_assignment(self, assignment) -> np.ndarray:
        """Return ``assignment`` as an int array, or raise ``ValueError`` if it is infeasible."""
        a = np.asarray(assignment)
        if a.shape != (self.n_x,):
            raise ValueError(f"assignment must have length n_x={self.n_x}, got shape {a.shape}")
        if not np.issubdtype(a.dtype, np.integer):
            if not np.all(np.equal(np.mod(a, 1), 0)):
                raise ValueError("assignment must contain integer indices")
            a = a.astype(np.int64)
        if not self.constraints.is_feasible(a, self.n_y):
            raise ValueError(
                f"assignment is not feasible for the {self.constraints.name} constraints"
            )
        return a.astype(np.int64)

    def dis_l(self, assignment) -> float:
        """Linear part ``bᵀP = sum_i b[i, a_i]``."""
        a = np.asarray(assignment)
        return float(self.b[np.arange(self.n_x), a].sum())

    def dis_q(self, assignment) -> float:
        """Quadratic part ``PᵀQP`` (all ordered pairs)."""
        return self.pairwise.value(np.asarray(assignment))

    def evaluate(self, assignment) -> tuple[float, float, float]:
        """``(Dis_l, Dis_q, Dis)`` with ``Dis = Dis_l + λ·Dis_q``."""
        dl, dq = self.dis_l(assignment), self.dis_q(assignment)
        return dl, dq, dl + self.lam * dq

    def objective(self, assignment) -> float:
        """``Dis = bᵀP + λ·PᵀQP`` of an assignment."""
        return self.evaluate(assignment)[2]

    def assignment_matrix(self, assignment) -> np.ndarray:
        """The 0/1 matrix P of an assignment vector."""
        P = np.zeros((self.n_x, self.n_y))
        P[np.arange(self.n_x), np.asarray(assignment)] = 1.0
        return P

    def quadratic_product(self, P) -> np.ndarray:
        """``Q P`` reshaped to (n_x, n_y), without forming Q."""
        return self.pairwise.matvec(np.asarray(P, dtype=float))

    def fractional_objective(self, P, QP=None) -> float:
        """``bᵀP + λ PᵀQP`` for a fractional P (pass ``QP`` to reuse a product)."""
        P = np.asarray(P, dtype=float)
        QP = self.quadratic_product(P) if QP is None else QP
        return float((self.b * P).sum() + self.lam * (P * QP).sum())

    def gradient(self, P) -> np.ndarray:
        """``b + λ (Q + Qᵀ) P`` (= ``b + 2λ QP`` for symmetric Q), without forming Q."""
        P = np.asarray(P, dtype=float)
        QP = self.pairwise.matvec(P)
        QtP = QP if self.pairwise.symmetric else self.pairwise.rmatvec(P)
        return self.b + self.lam * (QP + QtP)

    def check_dense_q(self, max_memory: int | None = DEFAULT_MAX_MEMORY) -> None:
        """Refuse (``ValueError``) when the dense ``Q`` would exceed ``max_memory`` bytes.

        Solvers that need the dense Q call it first, before any other large allocation.
        """
        need = self.pairwise.dense_nbytes()
        if max_memory is not None and need > max_memory:
            raise ValueError(
                f"dense Q for {self.n_x}x{self.n_y} needs {need / 2**20:.1f} MiB, above the "
                f"memory budget of {max_memory / 2**20:.1f} MiB (raise max_memory or use a "
                "solver that works without the dense Q)"
            )

    def dense_q(self, max_memory: int | None = DEFAULT_MAX_MEMORY) -> np.ndarray:
        """The dense ``Q`` (shape ``(n_x*n_y, n_x*n_y)``), refused above ``max_memory`` bytes."""
        self.check_dense_q(max_memory)
        N = self.n_x * self.n_y
        return self.pairwise.dense().reshape(N, N)

    # ------------------------------------------------------------------ files
    def save(self, path) -> Path:
        """Write the problem to an ``.npz`` file (reload with :meth:`load`)."""
        path = Path(path)
        meta = {
            "form": self.pairwise.form,
            "loss": getattr(self.pairwise, "loss", "l1"),
            "constraints": self.constraints.name,
            "name": self.name,
        }
        arrays = {f"pw_{k}": v for k, v in self.pairwise.arrays().items()}
        np.savez_compressed(
            path, b=self.b, lam=np.array(self.lam), scale_b=np.array(self.scale_b),
            scale_q=np.array(self.scale_q), meta=np.array(list(meta.items()), dtype=str),
            **arrays,
        )
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path) -> QAPProblem:
        """Read a problem written by :meth:`save`.

        Raises
        ------
        FileNotFoundError
            ``path`` does not exist.
        ValueError
            ``path`` is a directory, unreadable, not an ``.npz`` archive, a corrupted one, or
            one whose keys, shapes or values do not make a valid problem.
        """
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no such problem file: {path}")
        if path.is_dir():
            raise ValueError(f"{path}: is a directory, not a qapcorr problem file")
        try:
            z = np.load(path, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ValueError("a single .npy array, not an .npz archive")
            with z:
                missing = [k for k in ("b", "lam", "meta", "scale_b", "scale_q")
                           if k not in z.files]
                if missing:
                    raise ValueError(f"missing {', '.join(missing)}")
                meta = _meta(z["meta"])
                arrays = {k[3:]: z[k] for k in z.files if k.startswith("pw_")}
                pw = pairwise_from_arrays(meta.get("form", "?"), arrays, meta.get("loss", "l1"))
                return cls(b=z["b"], pairwise=pw, lam=_scalar(z, "lam"),
                           constraints=meta.get("constraints", "?"), name=meta.get("name", ""),
                           scale_b=_scalar(z, "scale_b"), scale_q=_scalar(z, "scale_q"))
        except MemoryError:
            raise ValueError(f"{path}: not a qapcorr problem file (an array too large for "
                             "memory: corrupted header?)") from None
        except (OSError, KeyError, EOFError, ValueError, TypeError, IndexError, OverflowError,
                NotImplementedError, SyntaxError, tokenize.TokenError, struct.error,
                zipfile.BadZipFile, zlib.error) as exc:
            # What numpy and zipfile raise on corrupted archives and .npy headers.
            msg = " ".join(str(exc).split())[:300] or type(exc).__name__
            raise ValueError(f"{path}: not a qapcorr problem file ({msg})") from exc


def _meta(arr: np.ndarray) -> dict[str, str]:
    """The ``meta`` table of a saved problem: a ``(k, 2)`` array of strings."""
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.dtype.kind != "U":
        raise ValueError(f"meta must be a (k, 2) string table, got {arr.dtype} {arr.shape}")
    return {str(k): str(v) for k, v in arr.tolist()}


def _scalar(z, key: str) -> float:
    """The number stored under ``key`` (a 0-d numeric array)."""
    arr = z[key]
    if arr.shape != () or arr.dtype.kind not in "iuf":
        raise ValueError(f"{key} must be a single number, got {arr.dtype} {arr.shape}")
    return float(arr)


def apply_variant(problem: QAPProblem, variant: str) -> QAPProblem:
    """The problem a cost variant solves: as is, ``λ = 0`` (linear) or ``b = 0`` (quadratic).

    Raises
    ------
    ValueError
        For a name not in :data:`VARIANTS`.
    """
    if variant == "combined":
        return problem
    if variant == "linear":
        return problem.with_(lam=0.0)
    if variant == "quadratic":
        return problem.with_(b=np.zeros_like(problem.b))
    raise ValueError(f"unknown cost variant {variant!r} (known: {', '.join(VARIANTS)})")
