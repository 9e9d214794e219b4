"""The Hahn--Grant dual ascent on the RLT-1 dual of a Koopmans--Beckmann QAP (bijective).

A node's problem -- ``k`` free points over ``k`` free labels, the rest fixed -- is held as a
*reformulation* ``(const, L, C)``: for every completion (a permutation ``a`` of the free labels)

    cost(a) = const + Σ_i L[i, a_i] + Σ_{i≠m} C[i, a_i, m, a_m].                       (*)

Start: ``L[i, j] = b[i, j] + λ A[i,i] B[j,j]`` (+ the exact interactions with the fixed points),
``C[i, j, m, n] = λ A[i, m] B[j, n]``, ``const`` = the fixed part. Three moves keep (*) exact for
every permutation, so they are reparametrisations, never approximations:

1. *Block LAPs.* For each (i, j) take the ``(k-1) x (k-1)`` block ``C[i, j, m, n]``
   (``m ≠ i, n ≠ j``) and an optimal LAP dual ``(u, v)`` of it: ``C[i,j,m,n] -= u_m + v_n`` and
   ``L[i, j] += Σ u + Σ v`` (= the block's LAP value). Exact because when ``a_i = j`` the other
   points take each remaining label once: ``Σ_{m≠i} (u_m + v_{a_m}) = Σ u + Σ v``.
2. *Leader LAP.* With an optimal dual ``(u, v)`` of ``L``: ``L -= u_i + v_j``,
   ``const += Σ u + Σ v`` (= the LAP value of ``L``).
3. *Redistribution.* ``L[i, j]`` is spread over the ``k-1`` rows of block (i, j) (each row m
   gets ``L[i, j] / (k-1)``, exact by the same argument), and the complementary entries
   ``C[i, j, m, n]`` and ``C[m, n, i, j]`` -- the same product ``x_ij x_mn`` -- are both
   replaced by their mean.

After 1 and 2 every ``L`` and ``C`` entry is ``≥ 0`` (dual feasibility; up to round-off), so by
(*) ``const`` is a lower bound on every completion -- and ``const`` never decreases, because 3
keeps every entry ``≥ 0``. The first sweep from the initial reformulation gives exactly the
Gilmore--Lawler bound (the block LAP of a rank-one block is the minimal scalar product); later
sweeps climb towards the RLT-1 LP value (Hahn & Grant 1998). A child (point i on label j)
inherits the parent's reformulation: ``const + L[i, j]``, the row-i/column-j couplings
``C[i, j, ·, ·] + C[·, ·, i, j]`` join the child's ``L`` (this is (*) with ``a_i = j``), so a
child's first bound is ``≥`` its parent's and no work is repeated ("bound reuse").
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.optimize import linear_sum_assignment

from ._symmetry import orbit_representatives

__all__ = ["HGState", "lap_duals", "NumpyKernel", "order_key"]


def lap_duals(C: np.ndarray, skip: np.ndarray | None = None, max_rounds: int = 64
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Optimal LAPs of a batch ``C`` (..., p, p): ``(value, u, v, cols)``.

    ``C - u[..., :, None] - v[..., None, :] >= 0`` with equality on the optimal assignment
    ``cols`` (row r takes column ``cols[..., r]``), so ``value = Σ u + Σ v``. The assignment
    comes from scipy; the dual from it by Bellman--Ford on the columns (potentials ``v`` are
    shortest distances with arc weight ``C[r, c] - C[r, σ(r)]`` from ``σ(r)`` to ``c``; no
    negative cycle exists because σ is optimal), then ``u`` by row minima, so the dual is
    feasible even when ``max_rounds`` stops the rounds early (``value`` is then below the
    optimum, still a bound). ``inf`` entries are forbidden; a problem
    without a finite assignment, or marked in ``skip`` (shape ``C.shape[:-2]``), gets value
    ``inf`` and a zero dual.
    """
    shape = C.shape
    p = shape[-1]
    Cf = C.reshape(-1, p, p)
    nb = Cf.shape[0]
    ok = np.ones(nb, bool) if skip is None else ~np.asarray(skip, bool).reshape(-1)
    sig = np.tile(np.arange(p), (nb, 1))
    fin = np.isfinite(Cf)
    ok &= fin.any(axis=2).all(axis=1) & fin.any(axis=1).all(axis=1)  # no all-inf row/column
    t = np.flatnonzero(ok)
    try:
        sig[t] = [linear_sum_assignment(M)[1] for M in Cf[t]]
    except ValueError:  # some problem has no finite assignment: one at a time
        for s in t:
            try:
                sig[s] = linear_sum_assignment(Cf[s])[1]
            except ValueError:
                ok[s] = False
        t = np.flatnonzero(ok)
    value = np.full(nb, np.inf)
    u, v = np.zeros((nb, p)), np.zeros((nb, p))
    if t.size:
        Co, so = (Cf, sig) if t.size == nb else (Cf[t], sig[t])
        bi = np.arange(t.size)[:, None]
        csig = Co[bi, np.arange(p)[None, :], so]
        Wt = (Co - csig[:, :, None]).transpose(0, 2, 1).copy()  # Wt[., col, row]
        vo = np.minimum(0.0, Wt.min(axis=2))
        # Round-off can leave a tiny negative cycle (scipy's σ optimal only up to it): then
        # every round lowers some v by ~1e-17 and exact equality never comes, so a block
        # whose potentials move by less than `tol` is done (u below keeps the dual feasible).
        tol = 1e-12 * (1.0 + max(np.abs(csig).max(), -vo.min()))
        act, Wa, sa = np.arange(t.size), Wt, so
        for _ in range(max_rounds):
            va = vo[act]
            nv = np.minimum(va, (va[bi[:act.size], sa][:, None, :] + Wa).min(axis=2))
            moved = (va - nv).max(axis=1) > tol
            vo[act] = nv
            if not moved.any():
                break
            if not moved.all():  # only the blocks still moving go on
                act, Wa, sa = act[moved], Wa[moved], sa[moved]
        # u by row minima: feasible whether or not the rounds converged (then optimal)
        uo = (Co - vo[:, None, :]).min(axis=2)
        u[t], v[t] = uo, vo
        value[t] = uo.sum(axis=1) + vo.sum(axis=1)
    return (value.reshape(shape[:-2]), u.reshape(shape[:-1]), v.reshape(shape[:-1]),
            sig.reshape(shape[:-1]))


@functools.lru_cache(maxsize=64)
def _others(k: int) -> np.ndarray:
    """``others[i]``: the indices ``0..k-1`` without ``i``, shape (k, k-1)."""
    full = np.tile(np.arange(k), (k, 1))
    return full[~np.eye(k, dtype=bool)].reshape(k, k - 1)


@functools.lru_cache(maxsize=64)
def _layout(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Index maps of the block layout ``Cb[i, j, a, c] = C[i, j, others[i][a], others[j][c]]``.

    ``comp``: the flat block-layout index of each entry's complement ``C[m, n, i, j]``;
    ``lidx``: the flat index into ``L`` (k x k) of its pair ``(m, n)``. Both (k, k, k-1, k-1).
    """
    o = _others(k)
    i = np.arange(k)[:, None, None, None]
    j = np.arange(k)[None, :, None, None]
    m = o[:, None, :, None]
    n = o[None, :, None, :]
    # i's position among others[m] is i - (i > m)
    comp = ((m * k + n) * (k - 1) + (i - (i > m))) * (k - 1) + (j - (j > n))
    return comp, m * k + n


def _child_index(k: int, i: int, j: int) -> np.ndarray:
    """Flat parent block-layout indices of the child's block layout (point i on label j)."""
    o = _others(k)
    r, c = o[i], o[j]  # the child's points and labels, increasing
    oc = _others(k - 1)
    # child row a, its other a2 -> parent point r[oc[a, a2]], placed among others[r[a]]
    rows = r[oc] - (oc > np.arange(k - 1)[:, None])
    cols = c[oc] - (oc > np.arange(k - 1)[:, None])
    return (((r[:, None, None, None] * k + c[None, :, None, None]) * (k - 1)
             + rows[:, None, :, None]) * (k - 1) + cols[None, :, None, :])


class HGState:
    """A reformulation ``(const, L, C)`` of a node's problem (see the module docstring).

    The couplings are held in *block layout*, ``Cb[i, j, a, c] = C[i, j, others[i][a],
    others[j][c]]`` (shape (k, k, k-1, k-1)): the entries with ``m = i`` or ``n = j`` never
    meet a permutation and are dropped, so the block LAPs read ``Cb`` as it is and a sweep
    makes no k⁴ gather or scatter. :attr:`C` gives the full tensor (zeros there).
    """

    __slots__ = ("const", "L", "Cb", "sweeps", "fresh", "forbidden")

    def __init__(self, const: float, L: np.ndarray, Cb: np.ndarray, fresh: bool = False,
                 forbidden: np.ndarray | None = None):
        self.const, self.L, self.Cb = float(const), L, Cb
        self.sweeps = 0
        #: True for a reformulation straight from the data: its first sweep skips move 3, so
        #: that it gives the Gilmore--Lawler bound exactly.
        self.fresh = fresh
        #: (point, label) pairs no completion below the cut uses (see :meth:`forbid`)
        self.forbidden = np.zeros(L.shape, bool) if forbidden is None else forbidden

    @classmethod
    def initial(cls, A, B, b, lam, fixed_i, fixed_j, free_i, free_j) -> HGState:
        """The node's reformulation from the data (no reduction yet)."""
        const = 0.0
        if fixed_i.size:
            const = float(b[fixed_i, fixed_j].sum()
                          + lam * (A[np.ix_(fixed_i, fixed_i)]
                                   * B[np.ix_(fixed_j, fixed_j)]).sum())
        L = b[np.ix_(free_i, free_j)] + lam * np.outer(A[free_i, free_i], B[free_j, free_j])
        if fixed_i.size:
            L = L + lam * (A[np.ix_(free_i, fixed_i)] @ B[np.ix_(free_j, fixed_j)].T
                           + A[np.ix_(fixed_i, free_i)].T @ B[np.ix_(fixed_j, free_j)])
        k = free_i.size
        Af = lam * A[np.ix_(free_i, free_i)]
        Bf = B[np.ix_(free_j, free_j)]
        if k > 1:
            o, rows = _others(k), np.arange(k)[:, None]
            Cb = Af[rows, o][:, None, :, None] * Bf[rows, o][None, :, None, :]
        else:
            Cb = np.zeros((k, k, 0, 0))
        return cls(const, np.array(L, dtype=float), Cb, fresh=True)

    @property
    def k(self) -> int:
        return self.L.shape[0]

    @property
    def C(self) -> np.ndarray:
        """The couplings as the full (k, k, k, k) tensor (zeros where ``m = i`` or ``n = j``)."""
        k = self.k
        C = np.zeros((k, k, k, k))
        if k > 1:
            o = _others(k)
            C[np.arange(k)[:, None, None, None], np.arange(k)[None, :, None, None],
              o[:, None, :, None], o[None, :, None, :]] = self.Cb
        return C

    def _complement(self) -> np.ndarray:
        """``C[m, n, i, j]`` for each block-layout entry ``(i, j, m, n)``."""
        return self.Cb.reshape(-1)[_layout(self.k)[0]]

    def value(self, perm: np.ndarray) -> float:
        """The right-hand side of (*) for a completion (local indices): equals its cost."""
        k = self.k
        r = np.arange(k)
        quad = self.C[r[:, None], perm[:, None], r[None, :], perm[None, :]]
        return self.const + float(self.L[r, perm].sum() + (quad.sum() - np.trace(quad)))

    def leader(self) -> tuple[float, np.ndarray]:
        """Move 2 alone: reduce ``L`` by its LAP; the bound and the LAP's assignment.

        Afterwards ``const + L[i, j]`` bounds every completion with ``a_i = j`` (``L ≥ 0``
        is reduced and the couplings ``C ≥ 0``). ``inf`` when no pair is left to assign.
        """
        value, u, v, cols = lap_duals(self.L[None])
        if not np.isfinite(value[0]):
            self.const = np.inf
            return self.const, cols[0]
        self.const += float(value[0])
        self.L = (self.L - v[0][None, :]) - u[0][:, None]
        return self.const, cols[0]

    def child_bounds(self, exact: bool = False) -> np.ndarray:
        """``cb[i, j]``: a bound on every completion with point i on label j.

        The child's reformulation has ``const + L[i, j]`` and the leader costs
        ``L'[m, n] = L[m, n] + C[i, j, m, n] + C[m, n, i, j]`` (``m ≠ i``, ``n ≠ j``), all
        ``≥ 0``: its LAP (``exact``) or the larger of the sums of its row and of its column
        minima bounds the rest. ``inf`` for a forbidden pair.
        """
        k = self.k
        cb = self.const + self.L
        if k < 2:
            return cb
        blk = self.Cb + self._complement()
        blk += self.L.reshape(-1)[_layout(k)[1]]
        if exact:
            extra = lap_duals(blk, self.forbidden)[0]
        else:
            extra = np.maximum(blk.min(axis=3).sum(axis=2), blk.min(axis=2).sum(axis=2))
        return np.where(self.forbidden, np.inf, cb + extra)

    def forbid(self, cut: float, child_bounds: np.ndarray | None = None) -> int:
        """Forbid the pairs whose child bound (default ``const + L[i, j]``) is ``>= cut``; how
        many are newly forbidden.

        No completion below ``cut`` puts i on j, so among those completions the moves stay
        exact with ``L[i, j]`` and every coupling of ``x_ij`` set to ``inf``: later LAPs avoid
        them and bound higher. A bound computed so is a bound on the completions below
        ``cut`` -- all a search needs, since ``cut`` only falls.
        """
        cb = self.const + self.L if child_bounds is None else child_bounds
        F = (cb >= cut) & ~self.forbidden
        count = int(F.sum())
        if count:
            self.forbidden = self.forbidden | F
            self.L = np.where(self.forbidden, np.inf, self.L)
            Cb = self.Cb.copy()
            Cb[F] = np.inf  # the couplings C[i, j, ., .] of a forbidden (i, j) ...
            if self.k > 1:  # ... and C[., ., i, j]
                Cb[F.reshape(-1)[_layout(self.k)[1]]] = np.inf
            self.Cb = Cb
        return count

    def sweep(self) -> float:
        """Moves 3 (unless fresh), 1 and 2; the bound after them (non-decreasing)."""
        k = self.k
        if k < 2:
            return self.leader()[0]
        if self.fresh:
            blk = self.Cb.copy()
            self.fresh = False
        else:
            blk = self.Cb + (self.L / (k - 1))[:, :, None, None]
            blk += blk.reshape(-1)[_layout(k)[0]]
            blk *= 0.5
            self.L = np.where(self.forbidden, np.inf, 0.0)
        value, u, v, _ = lap_duals(blk, self.forbidden)
        blk -= v[..., None, :]
        blk -= u[..., :, None]
        self.L = self.L + value
        self.Cb = blk
        self.sweeps += 1
        return self.leader()[0]

    def tighten(self, bound: float, cut: float, node_sweeps: int, fix: bool
                ) -> tuple[float, int, int]:
        """A node's sweeps after its leader: ``(bound, sweeps, pairs forbidden)``.

        Sweeps while the bound is below ``cut``, at most ``node_sweeps``, and stops early
        when the last sweep's gain, repeated for the sweeps left, would not reach ``cut``;
        with ``fix`` each sweep is preceded by :meth:`forbid` at ``cut``.
        """
        swept = fixed = 0
        while bound < cut and swept < node_sweeps:
            if fix:
                fixed += self.forbid(cut)
            new = self.sweep()
            swept += 1
            gain, bound = new - bound, new
            if gain * (node_sweeps - swept) < cut - bound:
                break  # the remaining sweeps, at this rate, would not prune the node
        return bound, swept, fixed

    def branch_bounds(self, cut: float, fix: bool) -> tuple[np.ndarray, int]:
        """:meth:`child_bounds` for branching and, with ``fix``, :meth:`forbid` on them:
        ``(child bounds, pairs forbidden)``."""
        cb = self.child_bounds()
        return cb, (self.forbid(cut, cb) if fix else 0)

    def child(self, i: int, j: int) -> HGState:
        """The reformulation of the child with free point ``i`` on free label ``j``."""
        k = self.k
        o = _others(k)
        r, c = o[i], o[j]
        L = self.L[np.ix_(r, c)]
        if k > 1:  # + C[i, j, m, n] + C[m, n, i, j]: i sits at i - (i > m) among others[m]
            back = (((r[:, None] * k + c[None, :]) * (k - 1) + (i - (i > r))[:, None]) * (k - 1)
                    + (j - (j > c))[None, :])
            L = L + self.Cb[i, j] + self.Cb.reshape(-1)[back]
        Cb = (self.Cb.reshape(-1)[_child_index(k, i, j)] if k > 2
              else np.zeros((k - 1, k - 1, 0, 0)))
        return HGState(self.const + float(self.L[i, j]), L, Cb,
                       forbidden=self.forbidden[np.ix_(r, c)] | ~np.isfinite(L))


# --------------------------------------------------------------------------- kernels
def order_key(cb: np.ndarray, scale: float) -> np.ndarray:
    """Child bounds rounded to 1e-9 of ``scale`` for ordering: bounds equal in exact
    arithmetic then tie in both kernels (whose round-off differs), and the tie goes to the
    lower index, so the numpy and the compiled kernel walk one tree."""
    return np.round(cb / scale, 9)


def _survivors(cb: np.ndarray, cut: float, classes: np.ndarray,
               key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of child bounds ``cb``: the children to explore (one per class of columns, its
    member of least ``key``; none for a class with a member ``>= cut``) as a boolean mask,
    and their counts."""
    keep = cb < cut
    if classes.size and np.unique(classes).size < classes.size:
        for c in np.unique(classes):
            members = np.flatnonzero(classes == c)
            if members.size > 1:
                sub = key[:, members]
                alive = keep[:, members].all(axis=1)
                pick = members[np.argmin(sub, axis=1)]
                keep[:, members] = False
                keep[np.flatnonzero(alive), pick[alive]] = True
    return keep, keep.sum(axis=1)


class NumpyKernel:
    """The steps of the Hahn--Grant search that a kernel provides, in numpy.

    ``state``: the reformulation class; ``orbits``: :func:`._symmetry.orbit_representatives`;
    ``survivors``: :func:`_survivors`; ``interacts``: whether a node's free points interact;
    ``value``: a fast objective to skip the exact one for assignments that cannot improve
    the incumbent, or None. The compiled kernel (:class:`._hg_numba.NumbaKernel`) has the same
    members and the same results to round-off.
    """

    name = "numpy"
    state = HGState
    orbits = staticmethod(orbit_representatives)
    survivors = staticmethod(_survivors)
    value = None

    @staticmethod
    def interacts(flow, dist, free_i, free_j) -> bool:
        return bool(flow[np.ix_(free_i, free_i)].any() and dist[np.ix_(free_j, free_j)].any())
