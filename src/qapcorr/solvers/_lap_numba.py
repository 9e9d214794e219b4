"""One LAP with its canonical dual, compiled with numba (the block LAPs of :mod:`._hg_numba`).

A shortest-augmenting-path LAP (Jonker--Volgenant, in the form of Crouse 2016, which scipy's
``linear_sum_assignment`` also uses), warm-started from a column and a row reduction, gives an
optimal dual; a Dijkstra pass on its reduced costs then turns it into the dual
:func:`~._hg.lap_duals` computes by Bellman--Ford -- the largest ``v <= 0`` among the optimal
duals, ``u`` by row minima -- which is unique, so the numpy and the compiled kernel agree
whatever assignment the LAPs pick among ties.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["lap_duals_numba"]


# --------------------------------------------------------------------------- one LAP
@njit(cache=True)
def _infeasible(u, v, col4row):
    """What :func:`_lap` returns without a finite assignment: ``inf``, a zero dual and the
    identity (as :func:`~._hg.lap_duals`)."""
    for x in range(u.size):
        u[x] = 0.0
        v[x] = 0.0
        col4row[x] = x
    return np.inf


@njit(cache=True)
def _lap(C, u, v, col4row, row4col, spc, path, remaining, SR, SC, dist):
    """Optimal LAP of the square ``C`` (``inf``: forbidden) with its canonical dual.

    Writes ``u``, ``v`` (``C - u[:, None] - v[None, :] >= 0``, equal on the assignment, ``v``
    the largest such dual with ``v <= 0``) and ``col4row``; returns the value ``Σ u + Σ v``,
    or ``inf`` (``u = v = 0``, ``col4row`` the identity) when no finite assignment exists.
    The other arguments are work arrays of length ``p``.
    """
    p = C.shape[0]
    if p == 0:
        return 0.0
    # Warm start: column then row reduction give a feasible dual, and each row takes a free
    # column where its reduced cost is 0; only the rows left need an augmenting path.
    for c in range(p):
        m = np.inf
        for r in range(p):
            if C[r, c] < m:
                m = C[r, c]
        v[c] = m if m < np.inf else 0.0
        row4col[c] = -1
    for r in range(p):
        m = np.inf
        arg = -1
        for c in range(p):
            t = C[r, c] - v[c]
            if t < m:
                m = t
                arg = c
        if m == np.inf:
            return _infeasible(u, v, col4row)
        u[r] = m
        col4row[r] = -1
        if row4col[arg] != -1:  # another column where the row is tight, if one is free
            for c in range(p):
                if row4col[c] == -1 and C[r, c] - v[c] == m:
                    arg = c
                    break
        if row4col[arg] == -1:
            col4row[r] = arg
            row4col[arg] = r
    for cur in range(p):
        if col4row[cur] != -1:
            continue
        nrem = p
        for it in range(p):
            remaining[it] = p - it - 1
            SR[it] = False
            SC[it] = False
            spc[it] = np.inf
        min_val = 0.0
        i = cur
        sink = -1
        while sink == -1:
            index = -1
            lowest = np.inf
            SR[i] = True
            ui = u[i]
            for it in range(nrem):
                j = remaining[it]
                r = min_val + C[i, j] - ui - v[j]
                if r < spc[j]:
                    path[j] = i
                    spc[j] = r
                if spc[j] < lowest or (spc[j] == lowest and row4col[j] == -1):
                    lowest = spc[j]
                    index = it
            min_val = lowest
            if min_val == np.inf:
                return _infeasible(u, v, col4row)
            j = remaining[index]
            if row4col[j] == -1:
                sink = j
            else:
                i = row4col[j]
            SC[j] = True
            nrem -= 1
            remaining[index] = remaining[nrem]
        u[cur] += min_val
        for x in range(p):
            if SR[x] and x != cur:
                u[x] += min_val - spc[col4row[x]]
        for x in range(p):
            if SC[x]:
                v[x] -= min_val - spc[x]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            nxt = col4row[i]
            col4row[i] = j
            j = nxt
            if i == cur:
                break
    # Canonical dual: v_c = the shortest distance to column c from a source with a 0 arc to
    # every column and arcs σ(r) -> c of weight C[r, c] - C[r, σ(r)] (what lap_duals' rounds
    # converge to). The reduced costs of the dual above make every arc >= 0 (potentials v,
    # the source's max v), so one dense Dijkstra pass finds it.
    top = v[0]
    for c in range(1, p):
        top = max(top, v[c])
    best = np.inf
    pick = 0
    for c in range(p):
        dist[c] = top - v[c]
        remaining[c] = c
        if dist[c] < best:
            best = dist[c]
            pick = c
    nrem = p
    while nrem > 0:
        # settle the closest column, relax the arcs out of it and find the next closest
        c = remaining[pick]
        d_c = dist[c]
        nrem -= 1
        remaining[pick] = remaining[nrem]
        r = row4col[c]
        ur = u[r]
        base = C[r, c] - ur - v[c]
        best = np.inf
        pick = 0
        for it in range(nrem):
            x = remaining[it]
            w = C[r, x] - ur - v[x] - base
            nd = d_c + (w if w > 0.0 else 0.0)
            if nd < dist[x]:
                dist[x] = nd
            if dist[x] < best:
                best = dist[x]
                pick = it
    for c in range(p):
        d = dist[c] - top + v[c]
        spc[c] = d if d < 0.0 else 0.0
    value = 0.0
    for c in range(p):
        v[c] = spc[c]
        value += v[c]
    for r in range(p):
        m = np.inf
        for c in range(p):
            t = C[r, c] - v[c]
            if t < m:
                m = t
        u[r] = m
        value += m
    return value


@njit(cache=True)
def _work(p):
    """The work arrays of :func:`_lap` for order ``p``."""
    f = np.empty((4, p))
    i = np.empty((4, p), dtype=np.int64)
    b = np.empty((2, p), dtype=np.bool_)
    return f, i, b


@njit(cache=True)
def _lap_w(C, f, iw, bw):
    """:func:`_lap` with its work arrays from :func:`_work` (``f[0]``: u, ``f[1]``: v,
    ``iw[0]``: the assignment)."""
    return _lap(C, f[0], f[1], iw[0], iw[1], f[2], iw[2], iw[3], bw[0], bw[1], f[3])


@njit(cache=True)
def _lap_batch(C, skip):
    """:func:`~._hg.lap_duals` of a batch ``C`` (nb, p, p) with ``skip`` (nb,)."""
    nb, p = C.shape[0], C.shape[1]
    value = np.full(nb, np.inf)
    u, v = np.zeros((nb, p)), np.zeros((nb, p))
    cols = np.empty((nb, p), dtype=np.int64)
    f, iw, bw = _work(p)
    for t in range(nb):
        for x in range(p):
            cols[t, x] = x
        if skip[t]:
            continue
        value[t] = _lap_w(C[t], f, iw, bw)
        if value[t] < np.inf:
            for x in range(p):
                u[t, x] = f[0, x]
                v[t, x] = f[1, x]
                cols[t, x] = iw[0, x]
    return value, u, v, cols


def lap_duals_numba(C: np.ndarray, skip: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~._hg.lap_duals` (same arguments, the same dual to round-off), compiled."""
    C = np.asarray(C, dtype=float)
    shape = C.shape
    p = shape[-1]
    Cf = np.ascontiguousarray(C.reshape(-1, p, p))
    s = (np.zeros(Cf.shape[0], bool) if skip is None
         else np.ascontiguousarray(np.asarray(skip, bool).reshape(-1)))
    value, u, v, cols = _lap_batch(Cf, s)
    return (value.reshape(shape[:-2]), u.reshape(shape[:-1]), v.reshape(shape[:-1]),
            cols.reshape(shape[:-1]))
