"""The RLT-1 (Adams--Johnson) linearisation of the IQP, shared by ``milp`` and ``lp``.

Variables: the binaries ``x[i, j]`` (index ``i * n_y + j``) and, for each unordered pair of
points ``i < m`` of X and each pair of labels ``(j, n)``, a continuous ``y[im, jn]`` standing for
the product ``x[i, j] * x[m, n]``. Each product appears once, with cost
``λ (C[i,j,m,n] + C[m,n,i,j])``; the diagonal ``C[i,j,i,j]`` joins the linear cost (``x² = x``)
and the terms ``i == m, j != n`` vanish because each x takes one label.

Rows (the local polytope of the pairwise graph):

* ``sum_n y[im, jn] = x[i, j]`` for each pair and each j  -- x_i's label, seen from the pair;
* ``sum_j y[im, jn] = x[m, n]`` for each pair and each n  -- x_m's label;
* bijective / injective (Adams--Johnson): ``y[im, jj]`` is dropped (two points cannot share a
  label) and ``sum_{m != i} y(ij, mn) = x[i, j]`` (``<=`` for injective) for each (i, j) and each
  column ``n != j`` -- column n is taken by exactly (at most) one other point.

With x binary these force ``y = x_i x_m`` exactly, so the MILP optimum is the IQP optimum; with
x relaxed to [0, 1] the LP value is a proven lower bound.

``allowed`` (a boolean ``n_x x n_y`` mask) removes labels proven not to occur in any optimum:
their x is fixed to 0 and every y that uses them is never created.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..core.problem import QAPProblem


@dataclass
class RLTModel:
    """A linear model ``min c·z  s.t.  row_lower <= A z <= row_upper,  0 <= z <= col_upper``.

    The first ``n_x * n_y`` columns are the x variables (integral in the MILP).
    """

    c: np.ndarray
    A: sp.csc_matrix
    row_lower: np.ndarray
    row_upper: np.ndarray
    col_upper: np.ndarray
    n_assign: int
    n_pairs: int
    #: For each y column: the points (i < m) and labels (j, n) of the product x_ij x_mn.
    y_index: np.ndarray | None = None

    def vector(self, assignment: np.ndarray, n_y: int) -> np.ndarray:
        """The model's column values for an assignment (x binary, y = products): a MIP start."""
        a = np.asarray(assignment)
        z = np.zeros(self.num_col)
        z[np.arange(a.size) * n_y + a] = 1.0
        if self.y_index is not None:
            i, m, j, n = self.y_index
            z[self.n_assign:] = ((a[i] == j) & (a[m] == n)).astype(float)
        return z

    @property
    def num_col(self) -> int:
        return self.c.size

    @property
    def num_row(self) -> int:
        return self.row_lower.size

    def assignment(self, z: np.ndarray, n_x: int, n_y: int) -> np.ndarray:
        """The assignment encoded by (near-)binary x values ``z[:n_x*n_y]``."""
        return np.argmax(np.asarray(z[: n_x * n_y]).reshape(n_x, n_y), axis=1)


def build_rlt(problem: QAPProblem, allowed: np.ndarray | None = None) -> RLTModel:
    """Build the RLT-1 model of ``problem`` (see the module docstring)."""
    n_x, n_y = problem.shape
    lam = problem.lam
    rule = problem.constraints.column_rule
    N = n_x * n_y
    allowed = np.ones((n_x, n_y), bool) if allowed is None else np.asarray(allowed, bool)
    if allowed.shape != (n_x, n_y):
        raise ValueError(f"allowed must have shape {(n_x, n_y)}, got {allowed.shape}")

    # ---- x columns: linear cost plus the diagonal of C.
    diag_blocks = problem.pairwise.pair_blocks(np.arange(n_x), np.arange(n_x))
    c_x = problem.b + lam * np.diagonal(diag_blocks, axis1=1, axis2=2)
    pi, pm = np.triu_indices(n_x, k=1)
    n_pairs = pi.size

    yc, yp, yj, yn = _pair_columns(problem, allowed, pi, pm)
    n_y_cols = yc.size
    ycol = N + np.arange(n_y_cols)
    yi, ym = pi[yp], pm[yp]

    rows, cols, vals = [], [], []
    lower, upper = [], []
    n_rows = 0

    def add_block(row_keys: np.ndarray, y_cols: np.ndarray, x_of_row, sense: str):
        """Rows ``sum y - x = 0`` (or ``<= 0``) keyed by ``row_keys`` (one key per y entry)."""
        nonlocal n_rows
        keys, inv = np.unique(row_keys, return_inverse=True)
        rows.append(n_rows + inv)
        cols.append(y_cols)
        vals.append(np.ones(y_cols.size))
        rows.append(n_rows + np.arange(keys.size))
        cols.append(x_of_row(keys))
        vals.append(-np.ones(keys.size))
        lower.append(np.zeros(keys.size) if sense == "eq" else np.full(keys.size, -np.inf))
        upper.append(np.zeros(keys.size))
        n_rows += keys.size

    # sum_n y[im, jn] = x[i, j]  (key: pair, j)
    add_block(yp * n_y + yj, ycol, lambda k: pi[k // n_y] * n_y + k % n_y, "eq")
    # sum_j y[im, jn] = x[m, n]  (key: pair, n)
    add_block(yp * n_y + yn, ycol, lambda k: pm[k // n_y] * n_y + k % n_y, "eq")
    if rule is not None:
        sense = "eq" if rule == "eq" else "le"
        # y[im, jn] is y(ij, mn) in row (i, j, n) and y(mn, ij) in row (m, n, j).
        keys = np.concatenate([(yi * n_y + yj) * n_y + yn, (ym * n_y + yn) * n_y + yj])
        add_block(keys, np.concatenate([ycol, ycol]), lambda k: k // n_y, sense)

    # the constraint set's own rows on x
    lin = problem.constraints.linear_rows(n_x, n_y)
    for M, rhs, is_eq in ((lin.A_eq, lin.b_eq, True), (lin.A_ub, lin.b_ub, False)):
        if M.shape[0] == 0:
            continue
        M = M.tocoo()
        rows.append(n_rows + M.row)
        cols.append(M.col)
        vals.append(M.data)
        lower.append(rhs.copy() if is_eq else np.full(rhs.size, -np.inf))
        upper.append(rhs.copy())
        n_rows += M.shape[0]

    A = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n_rows, N + n_y_cols),
    )
    col_upper = np.ones(N + n_y_cols)
    col_upper[:N] = allowed.ravel().astype(float)
    return RLTModel(
        c=np.concatenate([c_x.ravel(), yc]), A=A, row_lower=np.concatenate(lower),
        row_upper=np.concatenate(upper), col_upper=col_upper, n_assign=N, n_pairs=n_pairs,
        y_index=np.stack([yi, ym, yj, yn]).astype(np.int32),
    )


def _pair_columns(problem: QAPProblem, allowed: np.ndarray, pi: np.ndarray, pm: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The y columns: cost, pair index, j and n of every kept ``y[im, jn]``.

    One block of pairs at a time, so the memory of the cost tensor stays bounded (32 MiB).
    """
    n_y = problem.n_y
    lam, rule = problem.lam, problem.constraints.column_rule
    costs, cp_, cj, cn = [], [], [], []
    jj, nn = np.meshgrid(np.arange(n_y), np.arange(n_y), indexing="ij")
    step = max(1, (32 * 2**20) // (8 * n_y * n_y))
    for s in range(0, pi.size, step):
        sl = slice(s, min(pi.size, s + step))
        blk = problem.pairwise.pair_blocks(pi[sl], pm[sl])
        blk = blk + problem.pairwise.pair_blocks(pm[sl], pi[sl]).transpose(0, 2, 1)
        keep = allowed[pi[sl]][:, :, None] & allowed[pm[sl]][:, None, :]
        if rule is not None:
            keep &= (jj != nn)[None]
        p_loc, j_loc, n_loc = np.nonzero(keep)
        costs.append(lam * blk[p_loc, j_loc, n_loc])
        cp_.append(p_loc + s)
        cj.append(j_loc)
        cn.append(n_loc)
    yc = np.concatenate(costs) if costs else np.zeros(0)
    yp, yj, yn = (np.concatenate(v).astype(np.int64) if v else np.zeros(0, np.int64)
                  for v in (cp_, cj, cn))
    return yc, yp, yj, yn
