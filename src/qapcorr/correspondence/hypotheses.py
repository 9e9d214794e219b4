"""Map hypotheses: every plausible IQP of a pair, beyond the paper's two sign sequences.

An ``optimal`` IQP is optimal for the descriptor it was given, and a wrong eigenfunction sign
makes a wrong descriptor: between two people the coarse vote (Eq. 27--29) decides a weak sign
by a few clusters, and the paper's pipeline has no way back. :func:`generate` lists the
alternatives, each of which gets one IQP; :mod:`~qapcorr.correspondence.verify` then extends
every one to a dense map and keeps the most plausible (without ground truth):

``"signs"``
    The sequences the sign stage keeps (:func:`~qapcorr.correspondence.sequences.
    choose_sequences`: the paper's primary and symmetric, plus any within its tolerance), and
    the next most consistent ones up to :data:`MIN_SIGN_HYPOTHESES`.
``"flip"``
    The best sequence with one sign flipped, for every eigenfunction whose sign is weakly
    determined: flipping it raises the coarse distortion by less than :data:`FLIP_MARGIN`
    (relative). Each sign's margin is reported (:func:`sign_margins`).
``"order"``
    Another order of Y's eigenfunctions inside a near-degenerate group
    (:mod:`~qapcorr.correspondence.switching`) whose best sequence is within
    :data:`ORDER_TOLERANCE` of the kept order's coarse distortion.
``"sign-free"``
    The wave kernel signature (Aubry et al. 2011; :func:`~qapcorr.shapes.descriptors.
    wave_kernel_signature`) as the descriptor, with the same geodesic term: no sign or order
    to get wrong.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .sequences import SignChoice
from .signs import SignEstimate, coarse_distortions

__all__ = ["Hypothesis", "generate", "sign_margins", "SOURCES", "MIN_SIGN_HYPOTHESES",
           "FLIP_MARGIN", "ORDER_TOLERANCE", "SIGN_FREE_DESCRIPTOR"]

#: Where a hypothesis comes from (see the module docstring).
SOURCES = ("signs", "flip", "order", "sign-free")

#: Sign sequences tried at least (the most consistent ones), whatever the sign stage keeps.
MIN_SIGN_HYPOTHESES = 3

#: A sign whose flip raises the best sequence's coarse distortion by less than this (relative)
#: is weak: the flipped sequence is a hypothesis of its own.
FLIP_MARGIN = 0.25

#: Another eigenfunction order is a hypothesis when its best coarse distortion is within this
#: (relative) of the kept order's.
ORDER_TOLERANCE = 0.1

#: The sign-free route's descriptor (:mod:`qapcorr.shapes.descriptors`).
SIGN_FREE_DESCRIPTOR = "wks"


@dataclass(frozen=True)
class Hypothesis:
    """One IQP of the pair: a descriptor, and for ``"eig"`` a sign sequence and an order.

    Attributes
    ----------
    source : str
        One of :data:`SOURCES`.
    descriptor : str
        ``"eig"`` (signed) or a sign-free descriptor.
    signs : tuple of int or None
        Applied to Y's eigenfunctions (None when sign-free).
    perm : tuple of int or None
        Order of Y's first ``k`` eigenfunctions (None: as computed).
    coarse_distortion : float
        The sequence's coarse distortion (:func:`~qapcorr.correspondence.signs.
        coarse_distortion`; ``nan`` when sign-free).
    support : int
        Clusters that voted for the sequence.
    orientation : float
        Spectral orientation score of the sequence (0 when sign-free).
    detail : str
        What makes it a hypothesis, e.g. ``"flip of eigenfunction 4 (margin 0.08)"``.
    """

    source: str
    descriptor: str
    signs: tuple[int, ...] | None
    perm: tuple[int, ...] | None = None
    coarse_distortion: float = float("nan")
    support: int = 0
    orientation: float = 0.0
    detail: str = ""

    def to_dict(self) -> dict:
        return {"source": self.source, "descriptor": self.descriptor,
                "signs": None if self.signs is None else list(self.signs),
                "perm": None if self.perm is None else list(self.perm),
                "coarse_distortion": self.coarse_distortion, "support": self.support,
                "detail": self.detail}


def sign_margins(estimate: SignEstimate, PX, PY, DX, DY) -> list[float]:
    """How firmly each sign of the best sequence is determined.

    ``margin[i] = D(best with sign i flipped) / D(best) - 1``, ``D`` the coarse distortion
    (:func:`~qapcorr.correspondence.signs.coarse_distortions`, on the order the estimate
    kept): near 0 the coarse samples cannot tell the two signs apart.

    Parameters
    ----------
    estimate : SignEstimate
    PX, PY : ndarray, shape (N₁, k)
        The eigenfunctions at the coarse samples (Y's in ``estimate.perm`` order).
    DX, DY : ndarray
        Distances between the coarse samples.
    """
    best = estimate.candidates[0]
    flips = []
    for i in range(len(best.signs)):
        f = list(best.signs)
        f[i] = -f[i]
        flips.append(tuple(f))
    known = {c.signs: c.distortion for c in estimate.candidates}
    missing = [f for f in flips if f not in known]
    if missing:
        known.update(zip(missing, coarse_distortions(PX, PY, DX, DY, missing), strict=True))
    base = best.distortion if best.distortion > 0 else np.finfo(float).tiny
    return [float(known[f] / base - 1.0) for f in flips]


def generate(estimate: SignEstimate | None, choices: list[SignChoice], margins: list[float],
             *, descriptor: str, sign_free: bool = True) -> list[Hypothesis]:
    """The pair's hypotheses: the sign stage's own, the sign-free route, then the next
    sequences, the flips and the orders (the order in which a short budget cuts them last).

    Parameters
    ----------
    estimate : SignEstimate or None
        The sign stage's estimate (None for a sign-free ``descriptor``: one hypothesis).
    choices : list of SignChoice
        The sequences the sign stage keeps (:func:`~qapcorr.correspondence.sequences.
        choose_sequences`), in its order.
    margins : list of float
        :func:`sign_margins` of the best sequence.
    descriptor : str
        The configured descriptor.
    sign_free : bool
        Add the sign-free route (when ``descriptor`` is signed).

    Returns
    -------
    list of Hypothesis
        No two with the same descriptor, signs and order.
    """
    if estimate is None:
        return [Hypothesis("signs", descriptor, None, detail="sign-free descriptor")]
    perm = None if estimate.perm == tuple(range(len(estimate.perm or ()))) else estimate.perm
    out: dict[tuple, Hypothesis] = {}

    def add(h: Hypothesis) -> None:
        out.setdefault((h.descriptor, h.signs, h.perm), h)

    dist = {c.signs: c for c in estimate.candidates}
    for c in choices:
        q = dist.get(c.signs)
        add(Hypothesis("signs", descriptor, c.signs, c.perm,
                       q.distortion if q else float("nan"), c.support, c.orientation,
                       f"kept by the sign stage ({c.kind})"))
    if sign_free:  # second: the route with no sign to get wrong, before any budget cut
        add(Hypothesis("sign-free", SIGN_FREE_DESCRIPTOR, None,
                       detail=f"{SIGN_FREE_DESCRIPTOR} descriptor, same geodesic term"))
    for q in estimate.candidates:
        if sum(h.source == "signs" for h in out.values()) >= MIN_SIGN_HYPOTHESES:
            break
        add(Hypothesis("signs", descriptor, q.signs, perm, q.distortion, q.support,
                       detail="next most consistent sequence"))
    best = estimate.candidates[0]
    for i, m in enumerate(margins):
        if m < FLIP_MARGIN:
            f = list(best.signs)
            f[i] = -f[i]
            q = dist.get(tuple(f))
            add(Hypothesis("flip", descriptor, tuple(f), perm,
                           q.distortion if q else best.distortion * (1 + m),
                           q.support if q else 0,
                           detail=f"flip of eigenfunction {i + 1} (margin {m:.3f})"))
    kept = estimate.perm_distortions.get(estimate.perm)
    for p, d in sorted(estimate.perm_distortions.items(), key=lambda kv: kv[1]):
        if p == estimate.perm or kept is None or d > kept * (1 + ORDER_TOLERANCE):
            continue
        identity = p == tuple(range(len(p)))
        add(Hypothesis("order", descriptor, estimate.perm_signs[p], None if identity else p, d,
                       detail=f"eigenfunction order {list(p)} (coarse distortion {d:.4f}, "
                              f"kept order {kept:.4f})"))
    return list(out.values())
