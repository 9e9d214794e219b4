"""Argument checks shared by the solvers and the pipeline's configuration (one message each)."""

from __future__ import annotations

import numpy as np

__all__ = ["check_int", "check_positive", "check_time_limit"]


def check_int(name: str, v, low: int) -> int:
    """``int(v)``; ``TypeError`` unless ``v`` is an integer, ``ValueError`` below ``low``."""
    if isinstance(v, bool) or not isinstance(v, int | np.integer):
        raise TypeError(f"{name} must be an integer, got {v!r}")
    if v < low:
        raise ValueError(f"{name} must be >= {low}, got {v}")
    return int(v)


def check_positive(name: str, v) -> None:
    """``ValueError`` unless ``v`` is a finite number > 0 (bools are not numbers here)."""
    if isinstance(v, bool) or not isinstance(v, int | float | np.number) or not np.isfinite(v) \
            or v <= 0:
        raise ValueError(f"{name} must be a positive number, got {v!r}")


def check_time_limit(time_limit, name: str = "time_limit") -> float | None:
    """Seconds as a float; None or ``inf`` (no limit) give None; ``TypeError``/``ValueError``
    (naming ``name``) for anything else."""
    if time_limit is None:
        return None
    if isinstance(time_limit, bool) or not isinstance(time_limit, int | float | np.number):
        raise TypeError(f"{name} must be a number of seconds, got {time_limit!r}")
    if not time_limit > 0:  # NaN too
        raise ValueError(f"{name} must be > 0 seconds, got {time_limit!r}")
    return None if np.isinf(time_limit) else float(time_limit)
