"""Logging and progress for the long-running stages (``match``, ``demo``, ``ablation``).

Everything logs to ``logging.getLogger("qapcorr")`` (the library adds no handler: the CLI
configures it with ``-v`` / ``-q``, a script with :func:`logging.basicConfig`). A
:class:`Stages` times the stages of one run, logs each at INFO, keeps the seconds in
:attr:`Stages.timings` (what ``MatchResult.timings`` reports) and, when asked, advances a tqdm
bar on stderr so that JSON on stdout stays clean.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["logger", "Stages", "progress_default"]

logger = logging.getLogger("qapcorr")


def progress_default() -> bool:
    """The automatic choice: a bar only when both stdout and stderr are terminals.

    stdout matters as well as stderr (where the bar is drawn): output piped or redirected
    (``qapcorr match ... > out.json``) is a job for a machine, which wants no bar.
    """
    return bool(getattr(sys.stdout, "isatty", lambda: False)()
                and getattr(sys.stderr, "isatty", lambda: False)())


class Stages:
    """Times, logs and (optionally) shows the stages of one run.

    Parameters
    ----------
    name : str
        What runs (the bar's label, the log lines' prefix).
    total : int, optional
        Number of :meth:`stage` calls expected (the bar's length).
    progress : bool, optional
        Show a tqdm bar; None decides by :func:`progress_default`.

    Examples
    --------
    >>> st = Stages("demo", total=2, progress=False)
    >>> with st.stage("load"):
    ...     pass
    >>> sorted(st.timings)
    ['load']
    """

    def __init__(self, name: str, *, total: int | None = None, progress: bool | None = None):
        self.name = name
        self.timings: dict[str, Any] = {}
        self._t0 = time.perf_counter()
        show = progress_default() if progress is None else bool(progress)
        self._bar = None
        if show:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, desc=name, unit="stage", leave=False, file=sys.stderr)

    @contextmanager
    def stage(self, key: str, *, append: bool = False, label: str | None = None
              ) -> Iterator[None]:
        """Time the block under ``key``.

        ``append=True`` keeps a list (one entry per call: the IQPs, one per alignment);
        otherwise repeated calls add up.
        """
        text = label or key
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=True)
        logger.debug("%s: %s ...", self.name, text)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            if append:
                self.timings.setdefault(key, []).append(dt)
            else:
                self.timings[key] = self.timings.get(key, 0.0) + dt
            logger.info("%s: %s %.2f s", self.name, text, dt)
            if self._bar is not None:
                self._bar.update(1)

    @property
    def started(self) -> float:
        """``time.perf_counter()`` when the run started."""
        return self._t0

    def add(self, key: str, seconds: float) -> None:
        """Record time measured elsewhere (e.g. in a worker process)."""
        self.timings[key] = self.timings.get(key, 0.0) + float(seconds)

    def close(self) -> dict[str, Any]:
        """Stop the bar, add ``total`` and return the timings."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        self.timings["total"] = time.perf_counter() - self._t0
        logger.info("%s: total %.2f s", self.name, self.timings["total"])
        return self.timings
