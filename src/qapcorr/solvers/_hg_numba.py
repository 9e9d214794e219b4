"""The Hahn--Grant dual ascent of :mod:`._hg`, compiled with numba.

:class:`NumbaHGState` is an :class:`~._hg.HGState` whose moves run as compiled loops over the
same arrays (``L``, the block layout ``Cb``, ``forbidden``), so both give one reformulation up
to round-off and a search walks the same tree with either. What differs is how a block's LAP
dual is found (:mod:`._lap_numba`: the same canonical dual as :func:`~._hg.lap_duals`, by
another road).

Every kernel is ``@njit(cache=True)``: compiled on first use, then loaded from numba's on-disk
cache (``__pycache__`` beside this file, else numba's user-wide cache folder).

:class:`NumbaKernel` adds the node loop's other steps, compiled: the orbits of a node's
stabiliser, the surviving children, the leaf test and a first look at an incumbent's value.

This module imports numba; :mod:`.bnb` imports it only when the compiled kernel is asked for.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._hg import HGState
from ._lap_numba import _lap_w, _work, lap_duals_numba

__all__ = ["NumbaHGState", "NumbaKernel", "lap_duals_numba"]


# --------------------------------------------------------------------------- the moves
@njit(cache=True)
def _leader(L, const):
    """Move 2 in place on ``L``: ``(const after it, the LAP's assignment)``."""
    k = L.shape[0]
    f, iw, bw = _work(k)
    value = _lap_w(L, f, iw, bw)
    cols = iw[0].copy()
    if value == np.inf:
        return np.inf, cols
    for a in range(k):
        for b in range(k):
            L[a, b] = (L[a, b] - f[1, b]) - f[0, a]
    return const + value, cols


@njit(cache=True)
def _sweep(L, Cb, forbidden, fresh):
    """Moves 3 (unless ``fresh``) and 1 in place on ``L`` and ``Cb`` (the leader follows)."""
    k = L.shape[0]
    p = k - 1
    if not fresh:
        for i in range(k):
            for j in range(k):
                q = L[i, j] / p
                for a in range(p):
                    for c in range(p):
                        Cb[i, j, a, c] += q
        # C[i, j, m, n] and C[m, n, i, j] both become their mean (each pair once: i < m)
        for i in range(k):
            for a in range(i, p):
                m = a + 1
                for j in range(k):
                    for c in range(p):
                        n = c + 1 if c >= j else c
                        jc = j - 1 if j > n else j
                        x = (Cb[i, j, a, c] + Cb[m, n, i, jc]) * 0.5
                        Cb[i, j, a, c] = x
                        Cb[m, n, i, jc] = x
        for i in range(k):
            for j in range(k):
                L[i, j] = np.inf if forbidden[i, j] else 0.0
    f, iw, bw = _work(p)
    for i in range(k):
        for j in range(k):
            if forbidden[i, j]:
                L[i, j] = L[i, j] + np.inf
                continue
            value = _lap_w(Cb[i, j], f, iw, bw)
            if value < np.inf:
                for a in range(p):
                    ua = f[0, a]
                    for c in range(p):
                        Cb[i, j, a, c] = (Cb[i, j, a, c] - f[1, c]) - ua
            L[i, j] = L[i, j] + value


@njit(cache=True)
def _child_bounds(L, Cb, forbidden, const):
    """``HGState.child_bounds()`` (the row/column-minimum form)."""
    k = L.shape[0]
    cb = np.empty((k, k))
    p = k - 1
    rowmin = np.empty(p)
    colmin = np.empty(p)
    for i in range(k):
        for j in range(k):
            base = const + L[i, j]
            if k < 2:
                cb[i, j] = base
                continue
            if forbidden[i, j]:
                cb[i, j] = np.inf
                continue
            for c in range(p):
                colmin[c] = np.inf
            for a in range(p):
                m = a + 1 if a >= i else a
                im = i - 1 if i > m else i
                rm = np.inf
                for c in range(p):
                    n = c + 1 if c >= j else c
                    jn = j - 1 if j > n else j
                    x = (Cb[i, j, a, c] + Cb[m, n, im, jn]) + L[m, n]
                    if x < rm:
                        rm = x
                    if x < colmin[c]:
                        colmin[c] = x
                rowmin[a] = rm
            sr = 0.0
            sc = 0.0
            for a in range(p):
                sr += rowmin[a]
                sc += colmin[a]
            cb[i, j] = base + max(sr, sc)
    return cb


@njit(cache=True)
def _forbid(L, Cb, forbidden, cb, cut):
    """``HGState.forbid`` in place; the number of pairs newly forbidden."""
    k = L.shape[0]
    p = k - 1
    F = (cb >= cut) & ~forbidden
    count = 0
    for i in range(k):
        for j in range(k):
            if F[i, j]:
                count += 1
    if count == 0:
        return 0
    for i in range(k):
        for j in range(k):
            if F[i, j]:
                forbidden[i, j] = True
            if forbidden[i, j]:
                L[i, j] = np.inf
    for i in range(k):
        for j in range(k):
            whole = F[i, j]
            for a in range(p):
                m = a + 1 if a >= i else a
                for c in range(p):
                    n = c + 1 if c >= j else c
                    if whole or F[m, n]:
                        Cb[i, j, a, c] = np.inf
    return count


@njit(cache=True)
def _child(L, Cb, forbidden, i, j):
    """``HGState.child(i, j)``'s arrays: ``(L, Cb, forbidden)`` of the child."""
    k = L.shape[0]
    q = k - 1
    r = np.empty(q, dtype=np.int64)
    for a in range(q):
        r[a] = a + 1 if a >= i else a
    c = np.empty(q, dtype=np.int64)
    for b in range(q):
        c[b] = b + 1 if b >= j else b
    Lc = np.empty((q, q))
    Fc = np.empty((q, q), dtype=np.bool_)
    for a in range(q):
        ra = r[a]
        ia = i - 1 if i > ra else i
        for b in range(q):
            cb_ = c[b]
            jb = j - 1 if j > cb_ else j
            x = L[ra, cb_]
            if k > 1:
                x = (x + Cb[i, j, a, b]) + Cb[ra, cb_, ia, jb]
            Lc[a, b] = x
            Fc[a, b] = forbidden[ra, cb_] or not np.isfinite(x)
    qq = q - 1 if q > 1 else 0
    Cc = np.zeros((q, q, qq, qq))
    if k > 2:
        for a in range(q):
            ra = r[a]
            for a2 in range(qq):
                idx = a2 + 1 if a2 >= a else a2
                row = r[idx] - (1 if idx > a else 0)
                for b in range(q):
                    cb_ = c[b]
                    for b2 in range(qq):
                        jdx = b2 + 1 if b2 >= b else b2
                        col = c[jdx] - (1 if jdx > b else 0)
                        Cc[a, b, a2, b2] = Cb[ra, cb_, row, col]
    return Lc, Cc, Fc


@njit(cache=True)
def _tighten(L, Cb, forbidden, const, bound, cut, node_sweeps, fix):
    """The node loop's sweeps (``HGState.tighten``): ``(const, bound, swept, fixed)``."""
    k = L.shape[0]
    swept = 0
    fixed = 0
    while bound < cut and swept < node_sweeps:
        if fix:
            cb = const + L
            fixed += _forbid(L, Cb, forbidden, cb, cut)
        if k >= 2:
            _sweep(L, Cb, forbidden, False)
        const, _ = _leader(L, const)
        new = const
        swept += 1
        gain = new - bound
        bound = new
        if gain * (node_sweeps - swept) < cut - bound:
            break
    return const, bound, swept, fixed


# --------------------------------------------------------------------------- the state
class NumbaHGState(HGState):
    """:class:`~._hg.HGState` with its moves compiled (same arrays, same results).

    The moves work in place on the state's own arrays, which no other state shares (a child
    gathers new ones).
    """

    __slots__ = ()

    def __init__(self, const: float, L: np.ndarray, Cb: np.ndarray, fresh: bool = False,
                 forbidden: np.ndarray | None = None):
        super().__init__(const, np.ascontiguousarray(L, dtype=float),
                         np.ascontiguousarray(Cb, dtype=float), fresh,
                         None if forbidden is None else np.ascontiguousarray(forbidden, bool))

    @classmethod
    def of(cls, state: HGState) -> NumbaHGState:
        """The same reformulation (its arrays shared, so ``state`` is not used again)."""
        new = cls(state.const, state.L, state.Cb, state.fresh, state.forbidden)
        new.sweeps = state.sweeps
        return new

    def leader(self) -> tuple[float, np.ndarray]:
        const, cols = _leader(self.L, self.const)
        self.const = float(const)
        return self.const, cols

    def child_bounds(self, exact: bool = False) -> np.ndarray:
        if exact:
            return super().child_bounds(exact=True)
        return _child_bounds(self.L, self.Cb, self.forbidden, self.const)

    def forbid(self, cut: float, child_bounds: np.ndarray | None = None) -> int:
        cb = self.const + self.L if child_bounds is None else child_bounds
        return int(_forbid(self.L, self.Cb, self.forbidden, cb, float(cut)))

    def sweep(self) -> float:
        if self.k >= 2:
            _sweep(self.L, self.Cb, self.forbidden, self.fresh)
            self.fresh = False
            self.sweeps += 1
        return self.leader()[0]

    def child(self, i: int, j: int) -> NumbaHGState:
        L, Cb, F = _child(self.L, self.Cb, self.forbidden, int(i), int(j))
        return NumbaHGState(self.const + float(self.L[i, j]), L, Cb, forbidden=F)

    def tighten(self, bound: float, cut: float, node_sweeps: int, fix: bool
                ) -> tuple[float, int, int]:
        const, bound, swept, fixed = _tighten(self.L, self.Cb, self.forbidden, self.const,
                                              float(bound), float(cut), int(node_sweeps),
                                              bool(fix))
        self.const = float(const)
        if self.k >= 2:
            self.sweeps += int(swept)
        return float(bound), int(swept), int(fixed)

    def branch_bounds(self, cut: float, fix: bool) -> tuple[np.ndarray, int]:
        cb = _child_bounds(self.L, self.Cb, self.forbidden, self.const)
        fixed = int(_forbid(self.L, self.Cb, self.forbidden, cb, float(cut))) if fix else 0
        return cb, fixed


# --------------------------------------------------------------------------- the node loop
@njit(cache=True)
def _find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True)
def _orbit_representatives(auts, fixed):
    """:func:`~._symmetry.orbit_representatives`: the orbits of the group the rows of
    ``auts`` fixing ``fixed`` generate are the components of ``j -- g(j)``; a union-find
    whose roots are the smallest members gives each one's representative."""
    n = auts.shape[1]
    parent = np.arange(n)
    for g in range(auts.shape[0]):
        ok = True
        for f in fixed:
            if auts[g, f] != f:
                ok = False
                break
        if not ok:
            continue
        for j in range(n):
            a = _find(parent, j)
            b = _find(parent, auts[g, j])
            if a < b:
                parent[b] = a
            elif b < a:
                parent[a] = b
    rep = np.empty(n, dtype=np.int64)
    for j in range(n):
        rep[j] = _find(parent, j)
    return rep


@njit(cache=True)
def _survivors(cb, cut, classes, key):
    """``bnb._survivors``: ``(keep mask, counts per row)``."""
    rows, cols = cb.shape
    keep = cb < cut
    seen = np.zeros(cols, dtype=np.bool_)
    members = np.empty(cols, dtype=np.int64)
    for c0 in range(cols):
        if seen[c0]:
            continue
        m = 0
        for c in range(c0, cols):
            if classes[c] == classes[c0]:
                seen[c] = True
                members[m] = c
                m += 1
        if m < 2:
            continue
        for r in range(rows):
            alive = True
            pick = members[0]
            for t in range(m):
                c = members[t]
                alive = alive and keep[r, c]
                if key[r, c] < key[r, pick]:
                    pick = c
                keep[r, c] = False
            if alive:
                keep[r, pick] = True
    count = np.zeros(rows, dtype=np.int64)
    for r in range(rows):
        for c in range(cols):
            if keep[r, c]:
                count[r] += 1
    return keep, count


@njit(cache=True)
def _interacts(flow, dist, free_i, free_j):
    """Whether two free points have flow between them and two free labels a distance."""
    k = free_i.size
    found = False
    for a in range(k):
        for b in range(k):
            if flow[free_i[a], free_i[b]]:
                found = True
                break
        if found:
            break
    if not found:
        return False
    for a in range(k):
        for b in range(k):
            if dist[free_j[a], free_j[b]]:
                return True
    return False


@njit(cache=True)
def _kb_value(A, B, b, lam, a):
    """``Σ_i b[i, a_i] + λ Σ_{i,m} A[i,m] B[a_i, a_m]`` (the problem's objective up to
    round-off)."""
    n = a.size
    lin = 0.0
    quad = 0.0
    for i in range(n):
        lin += b[i, a[i]]
        ai = a[i]
        for m in range(n):
            quad += A[i, m] * B[ai, a[m]]
    return lin + lam * quad


class NumbaKernel:
    """The compiled kernel of ``bnb``'s Hahn--Grant search (see :class:`._hg.NumpyKernel`)."""

    name = "numba"
    state = NumbaHGState

    @staticmethod
    def orbits(auts: np.ndarray, fixed: np.ndarray) -> np.ndarray:
        return _orbit_representatives(auts, np.ascontiguousarray(fixed, dtype=np.int64))

    @staticmethod
    def survivors(cb, cut, classes, key):
        return _survivors(np.ascontiguousarray(cb), float(cut),
                          np.ascontiguousarray(classes, dtype=np.int64),
                          np.ascontiguousarray(key))

    @staticmethod
    def interacts(flow, dist, free_i, free_j) -> bool:
        return bool(_interacts(flow, dist, free_i, free_j))

    @staticmethod
    def value(A, B, b, lam, a) -> float:
        return float(_kb_value(A, B, b, float(lam), a))
