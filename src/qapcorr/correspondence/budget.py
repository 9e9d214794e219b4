"""The time budget of one match: when it runs short, fewer hypotheses run, not longer ones.

``MatchConfig.time_budget`` seconds cover the whole :func:`~qapcorr.match_shapes` call. Stages
1--4 (preparation, the sign stage) always run. Of what is left then, the hypotheses' IQPs may
use :data:`IQP_SHARE`: each IQP gets an even share of what remains of that allowance (capped by
its own limit, ``time_limit`` or ``hypothesis_time_limit``), so an IQP that proves quickly
leaves its time to the next; when less than :data:`MIN_IQP` seconds remain, the remaining
hypotheses are cut. The verification then extends the hypotheses in order while the budget
lasts, keeping time to finish the finalists; the sign stage's own hypotheses are always
extended. What was cut, and where, is reported (``MatchResult.to_dict()["budget"]``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["Budget", "IQP_SHARE", "MIN_IQP"]

#: Share of the time left after the sign stage that the IQPs may use together.
IQP_SHARE = 0.25

#: An IQP is not started with less than this many seconds.
MIN_IQP = 0.2


@dataclass(eq=False)
class Budget:
    """Seconds left of a match's budget (None: no budget, nothing is ever cut).

    Parameters
    ----------
    seconds : float or None
        The whole match's budget.
    started : float
        ``time.perf_counter()`` when the match started.
    """

    seconds: float | None
    started: float
    iqp_allowance: float | None = None
    iqp_spent: float = 0.0
    cut: list[dict] = field(default_factory=list)

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def left(self) -> float | None:
        """Seconds left (None without a budget)."""
        return None if self.seconds is None else self.seconds - self.elapsed()

    def open_iqps(self) -> None:
        """Fix the IQPs' allowance: :data:`IQP_SHARE` of what is left now."""
        left = self.left()
        self.iqp_allowance = None if left is None else max(IQP_SHARE * left, 0.0)

    def iqp_limit(self, cap: float | None, remaining: int) -> float | None | bool:
        """The limit of the next IQP, or False when it is cut.

        ``cap``: its own limit (None: none); ``remaining``: IQPs still to run, this one
        included.
        """
        if self.iqp_allowance is None:
            return cap
        share = (self.iqp_allowance - self.iqp_spent) / max(remaining, 1)
        if share < MIN_IQP:
            return False
        return share if cap is None else min(cap, share)

    def spend_iqp(self, seconds: float) -> None:
        self.iqp_spent += float(seconds)

    def can_extend(self, per_candidate: float, pending: int, reserve: int) -> bool:
        """Whether ``pending`` more candidates of about ``per_candidate`` seconds each fit,
        with ``reserve`` such steps kept (the finalists' conversion on every vertex)."""
        left = self.left()
        return left is None or left >= per_candidate * (pending + reserve)

    def to_dict(self) -> dict:
        return {"seconds": self.seconds, "iqp_allowance": self.iqp_allowance,
                "iqp_spent": self.iqp_spent, "cut": self.cut,
                "over": self.seconds is not None and self.elapsed() > self.seconds}
