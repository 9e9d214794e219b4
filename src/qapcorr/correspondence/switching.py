"""Eigenfunction switching: nearly repeated eigenvalues may come in another order on Y.

The paper's "main limitation" (Sec. 6): when two eigenvalues are close, the eigenfunctions may
swap order between two poses, which no sign sequence represents -- the descriptors then compare
the wrong functions and every candidate sign sequence is about equally (in)consistent. Here the
eigenfunctions of Y inside each near-degenerate group (consecutive eigenvalues within
:data:`SWITCH_GAP`, relative, on either shape) may be permuted: the sign estimation
(:func:`~qapcorr.correspondence.signs.estimate_sign_sequences`) runs once per permutation, and a
permutation other than the identity is kept only when its best sign sequence is more consistent
(:func:`~qapcorr.correspondence.signs.coarse_distortion`, the criterion the sign rank uses) by
more than :data:`SWITCH_MARGIN`. The result is a *signed permutation* of Y's first ``k``
eigenfunctions: ``φ_Y[:, perm] * signs``.

Rotations inside a truly degenerate eigenspace (a sphere's) are not searched: only orders and
signs, which is what separates near-isometric poses of the shapes used here.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from .signs import SignEstimate, estimate_sign_sequences

__all__ = ["SWITCH_GAP", "SWITCH_MARGIN", "MAX_PERMUTATIONS", "degenerate_groups",
           "group_permutations", "estimate_with_switching", "apply_perm"]

#: Consecutive eigenvalues closer than this (relative, on either shape) form a group whose
#: eigenfunctions may switch order between the shapes.
SWITCH_GAP = 0.05

#: A permutation replaces the identity only when its best sequence's coarse distortion is lower
#: by more than this fraction: switching must be clearly better, never a coin toss.
SWITCH_MARGIN = 0.1

#: At most this many permutations are tried (the identity first).
MAX_PERMUTATIONS = 24


def degenerate_groups(evals_x, evals_y, k: int, rel_gap: float = SWITCH_GAP
                      ) -> list[tuple[int, ...]]:
    """Groups of near-degenerate eigenfunctions among the first ``k`` non-constant ones.

    Returns 0-based column indices into the ``k``-column block (eigenfunction ``i`` of the
    spectrum is column ``i - 1``); only groups of two or more.
    """
    close = np.zeros(max(k - 1, 0), dtype=bool)
    for ev in (np.asarray(evals_x, dtype=float), np.asarray(evals_y, dtype=float)):
        lam = ev[1:k + 1]
        gap = np.abs(np.diff(lam)) < rel_gap * np.abs(lam[1:])
        close[:gap.size] |= gap
    groups, cur = [], [0]
    for i in range(1, k):
        if close[i - 1]:
            cur.append(i)
        else:
            groups.append(cur)
            cur = [i]
    groups.append(cur)
    return [tuple(g) for g in groups if len(g) > 1]


def group_permutations(groups: list[tuple[int, ...]], k: int,
                       max_count: int = MAX_PERMUTATIONS) -> list[tuple[int, ...]]:
    """Column orders of the ``k`` eigenfunctions permuting within each group, identity first."""
    per_group = [list(itertools.permutations(g)) for g in groups]
    out = []
    for choice in itertools.product(*per_group):
        perm = list(range(k))
        for g, order in zip(groups, choice, strict=True):
            for dst, src in zip(g, order, strict=True):
                perm[dst] = src
        out.append(tuple(perm))
        if len(out) >= max_count:
            break
    return out


def apply_perm(evecs_block: np.ndarray, perm) -> np.ndarray:
    """Y's ``k`` eigenfunction columns in the order ``perm`` (no-op for None)."""
    return evecs_block if perm is None else evecs_block[:, list(perm)]


def estimate_with_switching(PX, PY, DX, DY, *, evals, rel_gap: float = SWITCH_GAP,
                            margin: float = SWITCH_MARGIN, **options) -> SignEstimate:
    """:func:`~qapcorr.correspondence.signs.estimate_sign_sequences` over Y's group orders.

    Parameters
    ----------
    PX, PY, DX, DY
        As for :func:`~qapcorr.correspondence.signs.estimate_sign_sequences`.
    evals : tuple of ndarray
        ``(evals_x, evals_y)``, constant first: they define the groups.
    rel_gap : float
        :data:`SWITCH_GAP`; 0 disables switching.
    margin : float
        :data:`SWITCH_MARGIN`.
    **options
        Further options of the sign estimation.

    Returns
    -------
    SignEstimate
        With ``perm`` (the kept order of Y's eigenfunctions; the identity when none beat it),
        ``perm_distortions`` (the best coarse distortion of every order tried) and
        ``perm_signs`` (each order's most consistent sign sequence).
    """
    PY = np.asarray(PY, dtype=np.float64)
    k = PY.shape[1]
    groups = degenerate_groups(*evals, k, rel_gap) if rel_gap > 0 else []
    perms = group_permutations(groups, k)
    identity = tuple(range(k))
    best, best_perm, scores, signs = None, identity, {}, {}
    for perm in perms or [identity]:
        est = estimate_sign_sequences(PX, PY[:, list(perm)], DX, DY, evals=evals, **options)
        scores[perm], signs[perm] = est.candidates[0].distortion, est.candidates[0].signs
        if best is None or scores[perm] < scores[best_perm] * (1 - margin):
            best, best_perm = est, perm
    return dataclasses.replace(best, perm=best_perm, perm_distortions=scores, perm_signs=signs)
