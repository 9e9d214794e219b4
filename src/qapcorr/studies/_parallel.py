"""Calls of one function in this process or through joblib, results as they finish.

One home for the pattern the sweep runner and the robustness table share: a list of
independent calls (module-level ``fn`` so loky and dask workers import it by name), serial when
``n_jobs == 1`` and no backend is configured, otherwise ``joblib.Parallel`` in completion order
so each result can be logged (and cached) the moment its call ends.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator
from typing import Any

__all__ = ["unordered", "check_jobs"]


def check_jobs(n_jobs) -> None:
    """``ValueError`` unless ``n_jobs`` is a positive int or -1 (joblib's "every core")."""
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0 or n_jobs < -1:
        raise ValueError(f"n_jobs must be a positive int or -1 (all cores), got {n_jobs!r}")


def unordered(fn: Callable[..., Any], calls: Iterable[tuple], n_jobs: int = 1,
              backend: dict | None = None) -> Iterator[Any]:
    """``fn(*args)`` for each ``args`` of ``calls``, yielded as each finishes.

    Parameters
    ----------
    fn : callable
        Module level (workers import it by name).
    calls : iterable of tuple
        Positional arguments of each call.
    n_jobs : int
        Worker processes (joblib's loky by default); 1 without ``backend`` runs here, in order.
    backend : dict, optional
        Keyword arguments of :func:`joblib.parallel_config` (e.g. joblib's dask backend).

    Yields
    ------
    object
        ``fn``'s results, in order of completion.
        Closing the generator (or an exception in a call) cancels the calls still queued.
    """
    if backend is None and n_jobs == 1:
        for args in calls:
            yield fn(*args)
        return
    import joblib

    config = joblib.parallel_config(**backend) if backend else contextlib.nullcontext()
    with config:
        gen = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            joblib.delayed(fn)(*args) for args in calls)
        with contextlib.closing(gen):
            yield from gen

