"""Dual bounds of the RLT-1 (local polytope) LP by min-sum diffusion, without building the LP.

The many-to-one IQP is MAP inference in a pairwise model on the complete graph of X's points:

    Dis(a) = Σ_i θ_i(a_i) + Σ_{i<m} θ_im(a_i, a_m),
    θ_i(j) = b_ij + λ C[i,j,i,j],    θ_im(j, n) = λ (C[i,j,m,n] + C[m,n,i,j]).

(For bijective / injective sets, ``θ_im(j, j)`` is set to a prohibitive cost.) Any
*reparametrisation* -- moving cost ``δ(j)`` from an edge's row j to the node, or back -- leaves
every ``Dis(a)`` unchanged, and for every reparametrised model

    Dis(a) ≥ Σ_i min θ_i + Σ_e min θ_e.

Min-sum diffusion (Schlesinger; Werner 2007, "A linear programming approach to max-sum
problem") visits the nodes in turn and equalises, for each label j of node i, the node cost and
the row minima of its incident edges. The bound never decreases and approaches the LP's
(RLT-1) value at its fixed points. The arithmetic is per node, vectorised over the incident
edges: one sweep costs ``O(n_x² n_y²)`` and the pair tensor takes ``n_x²/2 · n_y²`` floats
(50x100: 100 MB), which is ~8x smaller than the RLT LP itself.

Per-label bounds for pruning come from the same reparametrisation: with ``a_i = j`` fixed,

    Dis(a) ≥ θ_i(j) + Σ_{e∋i} min_n θ_e(j, n) + Σ_{m≠i} min θ_m + Σ_{e∌i} min θ_e.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.problem import QAPProblem

__all__ = ["MinSumDiffusion"]


class MinSumDiffusion:
    """Reparametrised pairwise model of ``problem`` and its min-sum diffusion.

    Parameters
    ----------
    problem : QAPProblem
    allowed : ndarray of bool, optional
        Labels allowed to occur; others get a prohibitive node cost.
    """

    def __init__(self, problem: QAPProblem, allowed: np.ndarray | None = None):
        n_x, n_y = problem.shape
        self.n_x, self.n_y = n_x, n_y
        lam = problem.lam
        diag = problem.pairwise.pair_blocks(np.arange(n_x), np.arange(n_x))
        self.node = problem.b + lam * np.diagonal(diag, axis1=1, axis2=2)
        self.pi, self.pm = np.triu_indices(n_x, k=1)
        blocks = problem.pairwise.pair_blocks(self.pi, self.pm)
        blocks = blocks + problem.pairwise.pair_blocks(self.pm, self.pi).transpose(0, 2, 1)
        self.edge = lam * blocks
        scale = max(1.0, float(np.abs(self.edge).max(initial=0.0)),
                    float(np.abs(self.node).max(initial=0.0)))
        # Finite "infinity": keeps the arithmetic free of inf - inf while no feasible
        # assignment can ever pay it (it exceeds any feasible total by far).
        self.big = 1e6 * scale * max(1, n_x) ** 2
        if problem.constraints.column_rule is not None:
            self.edge[:, np.arange(n_y), np.arange(n_y)] = self.big
        if allowed is not None:
            self.restrict(allowed)
        # incident edges of each node, as a row end (i = pi) and as a column end (i = pm)
        self._rows = [np.flatnonzero(self.pi == i) for i in range(n_x)]
        self._cols = [np.flatnonzero(self.pm == i) for i in range(n_x)]
        self.sweeps = 0

    def restrict(self, allowed: np.ndarray) -> None:
        """Forbid the labels not in ``allowed`` (a proven pruning stays a valid model)."""
        allowed = np.asarray(allowed, bool)
        self.node = np.where(allowed, self.node, np.maximum(self.node, self.big))

    def bound(self) -> float:
        """``Σ_i min θ_i + Σ_e min θ_e``: a lower bound on every feasible ``Dis``."""
        return float(self.node.min(axis=1).sum() + self.edge.min(axis=(1, 2)).sum())

    def sweep(self) -> None:
        """One pass of diffusion over all nodes (Gauss--Seidel order)."""
        for i in range(self.n_x):
            r, c = self._rows[i], self._cols[i]
            er, ec = self.edge[r], self.edge[c]
            mu_r = er.min(axis=2)  # (deg_r, n_y): row minima, i's label on axis 1
            mu_c = ec.min(axis=1)  # (deg_c, n_y)
            avg = (self.node[i] + mu_r.sum(axis=0) + mu_c.sum(axis=0)) / (1 + r.size + c.size)
            er -= (mu_r - avg)[:, :, None]
            ec -= (mu_c - avg)[:, None, :]
            self.edge[r], self.edge[c] = er, ec
            self.node[i] = avg
        self.sweeps += 1

    def run(self, max_sweeps: int = 200, *, time_limit: float | None = None,
            rtol: float = 1e-6, target: float | None = None) -> float:
        """Sweep until the bound stalls, ``target`` is reached, or time runs out; the bound."""
        start = time.perf_counter()
        last = self.bound()
        for _ in range(max_sweeps):
            self.sweep()
            b = self.bound()
            if target is not None and b >= target:
                return b
            if b - last <= rtol * max(1.0, abs(b)):
                return b
            last = b
            if time_limit is not None and time.perf_counter() - start > time_limit:
                break
        return last

    def label_bounds(self) -> np.ndarray:
        """``LB[i, j]``: lower bound on ``Dis`` of any feasible assignment with ``a_i = j``."""
        node_min = self.node.min(axis=1)
        edge_min = self.edge.min(axis=(1, 2))
        total = node_min.sum() + edge_min.sum()
        LB = np.empty((self.n_x, self.n_y))
        for i in range(self.n_x):
            r, c = self._rows[i], self._cols[i]
            inc = self.edge[r].min(axis=2).sum(axis=0) + self.edge[c].min(axis=1).sum(axis=0)
            rest = total - node_min[i] - edge_min[r].sum() - edge_min[c].sum()
            LB[i] = self.node[i] + inc + rest
        return LB
