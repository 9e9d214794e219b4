"""Stage 4 of the pipeline: which sign sequences get an IQP, in which order, with which label.

:func:`choose_sequences` estimates the sign sequences from the coarse samples
(:func:`~qapcorr.correspondence.signs.estimate_sign_sequences`, Sec. 5.3), scores each one's
orientation (:mod:`qapcorr.correspondence.orientation`), adds the mirrored partner the automatic
rule may have dropped, puts the orientation-preserving one first and labels them ``primary``,
``symmetric`` and ``alternative``. Labels depend on the orientation scores only, so they are
known before any IQP is solved.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..progress import logger
from ..shapes.distances import symmetrized
from ..shapes.prepare import ShapeData
from .orientation import orientation_score, orientation_tensor
from .signs import SignEstimate
from .switching import SWITCH_GAP, apply_perm, estimate_with_switching

__all__ = ["SignChoice", "choose_sequences", "ORIENTATION_MIN", "MIRROR_TOLERANCE"]

#: Orientation scores below this magnitude are treated as uninformative.
ORIENTATION_MIN = 0.2

#: How much less consistent (relative coarse distortion) a mirrored sequence may be and still be
#: added as the symmetric alignment (see :func:`_mirror_partner`).
MIRROR_TOLERANCE = 0.3


@dataclass(frozen=True)
class SignChoice:
    """One sign sequence that gets an IQP.

    Attributes
    ----------
    signs : tuple of int or None
        Applied to Y's eigenfunctions (None for sign-free descriptors).
    support : int
        Clusters that voted for it (0 when the descriptor needs no signs).
    orientation : float
        Orientation score (+1 preserving, -1 reversing; 0 when not computed).
    kind : str
        ``"primary"``, ``"symmetric"`` or ``"alternative"``.
    perm : tuple of int or None
        Order of Y's eigenfunctions the signs apply to (:mod:`.switching`); None: as computed.
    """

    signs: tuple[int, ...] | None
    support: int
    orientation: float
    kind: str = "alternative"
    perm: tuple[int, ...] | None = None


def choose_sequences(sx: ShapeData, sy: ShapeData, *, k: int, signed: bool,
                     n_clusters: int = 50, symmetries: int | None = None, seed: int = 0,
                     sign_rank: str = "consistency", switch_gap: float = SWITCH_GAP
                     ) -> tuple[SignEstimate | None, list[SignChoice]]:
    """The sign sequences to solve, ordered and labelled.

    Parameters
    ----------
    sx, sy : ShapeData
        Prepared shapes; all their coarse samples are used.
    k : int
        Eigenfunctions whose signs are estimated.
    signed : bool
        Whether the descriptor depends on the signs; if not, one unsigned choice is returned.
    n_clusters, seed, sign_rank
        As for :func:`~qapcorr.correspondence.signs.estimate_sign_sequences`.
    symmetries : int, optional
        Keep this many; None keeps what the estimate supports (plus the mirrored partner).
    switch_gap : float
        Near-degenerate groups whose eigenfunctions may switch order (:mod:`.switching`);
        0 disables it.

    Returns
    -------
    estimate : SignEstimate or None
    choices : list of SignChoice
        ``primary`` first.
    """
    if not signed:
        return None, [SignChoice(None, 0, 0.0, "primary")]
    cx, cy = sx.samples.indices, sy.samples.indices
    estimate = estimate_with_switching(
        sx.spectrum.evecs[cx, 1:k + 1], sy.spectrum.evecs[cy, 1:k + 1],
        symmetrized(sx.samples.distances[:, cx]), symmetrized(sy.samples.distances[:, cy]),
        # With a fixed number of alignments ask for one more candidate than a single one: the
        # orientation test decides which of a direct/mirrored pair comes first.
        n_clusters=n_clusters, n_sequences=None if symmetries is None else max(symmetries, 2),
        seed=seed, rank=sign_rank, evals=(sx.spectrum.evals, sy.spectrum.evals),
        rel_gap=switch_gap)
    perm = None if estimate.perm == tuple(range(k)) else estimate.perm
    if perm is not None:
        logger.info("%s/%s: Y's eigenfunctions reordered %s (coarse distortion %s)",
                    sx.mesh.name, sy.mesh.name, perm,
                    {p: round(d, 4) for p, d in estimate.perm_distortions.items()})
    if estimate.near_degenerate:
        warnings.warn(
            f"{sx.mesh.name}/{sy.mesh.name}: eigenfunctions {estimate.near_degenerate} have "
            "nearly repeated eigenvalues: their order was searched, but they may also rotate "
            "into each other, which no order or sign represents; consider another k",
            stacklevel=3)
    TX = orientation_tensor(sx.scaled, sx.spectrum.evecs[:, 1:k + 1])
    TY = orientation_tensor(sy.scaled, apply_perm(sy.spectrum.evecs[:, 1:k + 1], perm))
    seqs = [(q.signs, q.support, orientation_score(TX, TY, q.signs))
            for q in estimate.sequences]
    if symmetries is None:
        seqs += _mirror_partner(seqs, estimate, TX, TY)
    seqs = _order(seqs)
    if symmetries is not None:
        seqs = seqs[:symmetries]
    kinds = _labels([o for _, _, o in seqs])
    return estimate, [SignChoice(s, sup, o, kind, perm)
                      for (s, sup, o), kind in zip(seqs, kinds, strict=True)]


def _mirror_partner(seqs, estimate: SignEstimate, TX, TY) -> list:
    """The mirrored sequence when the automatic rule kept only same-orientation sequences.

    A pose pair that is less symmetric than the shapes (tosca_r5k cat1--cat2) makes the mirrored
    sequence's coarse map 10--20 % less consistent than the direct one's, outside the tolerance of
    :func:`~qapcorr.correspondence.signs.estimate_sign_sequences`. When the orientation test is
    informative, the most consistent candidate of opposite orientation within
    :data:`MIRROR_TOLERANCE` of the best distortion is added.
    """
    o0 = seqs[0][2]
    if abs(o0) < ORIENTATION_MIN or any(s[2] * o0 <= -ORIENTATION_MIN ** 2 for s in seqs):
        return []
    best = estimate.candidates[0].distortion
    have = {s[0] for s in seqs}
    for c in estimate.candidates:
        if c.distortion > best * (1 + MIRROR_TOLERANCE):
            break
        if c.signs in have:
            continue
        o = orientation_score(TX, TY, c.signs)
        if o * np.sign(o0) <= -ORIENTATION_MIN:
            return [(c.signs, c.support, o)]
    return []


def _order(seqs):
    """The sequence of highest orientation score first, the others in their given order.

    The score is ≈ +1 for the orientation-preserving sequence and ≈ -1 for its mirror; when
    both are weak (below :data:`ORIENTATION_MIN`, as on tosca_r5k michael1--michael2) the larger
    one is still the better guess -- the consistency order carries no orientation information.
    """
    if len(seqs) < 2:
        return seqs
    best = max(range(len(seqs)), key=lambda i: seqs[i][2])
    return [seqs[best]] + [s for i, s in enumerate(seqs) if i != best]


def _labels(orientations: list[float]) -> list[str]:
    """``primary`` for the first; ``symmetric`` for the first orientation-reversing one (or,
    when no score is informative, the next one); the rest ``alternative``."""
    if not orientations:
        return []
    kinds = ["primary"] + ["alternative"] * (len(orientations) - 1)
    if len(orientations) == 1:
        return kinds
    rev = [i for i in range(1, len(orientations)) if orientations[i] <= -ORIENTATION_MIN]
    if orientations[0] >= ORIENTATION_MIN and rev:
        kinds[rev[0]] = "symmetric"
    elif max(abs(o) for o in orientations) < ORIENTATION_MIN:
        kinds[1] = "symmetric"
    return kinds
