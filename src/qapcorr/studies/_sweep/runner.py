"""Running grid points: one :class:`RunSpec` -> one row, in whichever process runs it.

:func:`execute_run` is what a worker calls (it is module level so joblib's loky workers and
dask workers import it by name); :func:`execute_all` feeds it to this process, to joblib or to
joblib's dask backend and yields rows as runs finish; :class:`RunLog` appends them to the
resumable ``runs.jsonl``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import socket
import sys
import time
import tracemalloc
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...io.presets import Preset
from .._parallel import unordered
from .common import canonical
from .instances import InstanceKind, RunOutput
from .tables import COLUMN_NAMES, json_safe, write_atomic

__all__ = ["RunSpec", "run_key", "execute_run", "execute_all", "dask_backend", "RunLog",
           "prepare_out_dir", "preset_dict", "MEMORY_MODES", "KEY_VERSION"]

#: How peak memory is measured (see :mod:`qapcorr.studies.experiments`).
MEMORY_MODES = ("rss", "tracemalloc", "none")
#: Bumped when the meaning of a key changes, so old logs are not mistaken for new runs.
KEY_VERSION = 1


def preset_dict(p: Preset) -> dict[str, Any]:
    """What of a preset defines its runs (not its file's location)."""
    return {"name": p.name, "solver": p.solver, "time_limit": p.time_limit,
            "options": dict(p.options)}


@dataclass(frozen=True)
class RunSpec:
    """One grid point: everything a worker needs, in plain picklable data.

    ``instance`` is the spec as the config wrote it (it goes into the key and the table);
    ``resolved`` has absolute paths (what the worker opens).
    """

    key: str
    run: int
    instance: dict
    resolved: dict
    instance_name: str
    kind: InstanceKind
    preset: Preset
    lam: float | None
    constraints: str | None
    variant: str
    seed: int
    time_limit: float | None


def run_key(instance: Mapping, preset: Preset, lam, constraints, variant, seed,
            time_limit) -> str:
    """The stable key of a grid point: 16 hex digits of a SHA-256 of its canonical JSON.

    The preset enters by content (solver, options, time limit) as well as by name, so editing
    a preset file makes its runs new ones; paths enter as written in the config, so moving a
    checkout keeps its keys.
    """
    payload = {"v": KEY_VERSION, "instance": dict(instance), "preset": preset_dict(preset),
               "lam": lam, "constraints": constraints, "variant": variant, "seed": seed,
               "time_limit": time_limit}
    return hashlib.sha256(canonical(payload).encode()).hexdigest()[:16]


def _maxrss_mib() -> float | None:
    try:
        import resource
    except ImportError:  # not on Windows
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024  # bytes vs KiB


def execute_run(run: RunSpec, memory: str = "rss") -> dict[str, Any]:
    """Run one grid point and return its row (the function each worker calls).

    An exception inside the run is caught and becomes a row with ``status = "error"``: one
    failing solver should not cost the other runs of a long sweep.
    """
    if memory not in MEMORY_MODES:
        raise ValueError(f"memory must be one of {', '.join(MEMORY_MODES)}, got {memory!r}")
    rss0 = _maxrss_mib() if memory != "none" else None
    trace = memory == "tracemalloc" and not tracemalloc.is_tracing()
    if trace:
        tracemalloc.start()
    start = time.perf_counter()
    out, message = None, None
    try:
        out = run.kind.run(run.resolved, run)
    except Exception as exc:  # noqa: BLE001 - recorded in the row, see the docstring
        message = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    wall = time.perf_counter() - start
    traced = None
    if trace:
        traced = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    rss1 = _maxrss_mib() if memory != "none" else None
    row = _row(run, out, message)
    row.update(wall_s=wall, peak_rss_mib=rss1, traced_peak_mib=traced,
               rss_delta_mib=None if rss0 is None or rss1 is None else rss1 - rss0,
               worker=f"{socket.gethostname()}:{os.getpid()}")
    return row


def _row(run: RunSpec, out: RunOutput | None, message: str | None) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMN_NAMES)
    row.update(key=run.key, run=run.run, instance=run.instance_name,
               instance_kind=run.kind.name, instance_spec=canonical(run.instance),
               preset=run.preset.name, variant=run.variant, lam=run.lam,
               constraints=run.constraints, seed=run.seed, time_limit=run.time_limit,
               solver=run.preset.solver, message=message)
    if out is None:
        row["status"] = "error"
        return row
    res = out.result.to_dict()  # JSON-ready: arrays to lists, inf to None
    for name in ("solver", "status", "objective", "dis_l", "dis_q", "bound", "gap", "nodes",
                 "time_s", "n_x", "n_y"):
        row[name] = res[name]
    for name in ("assignment", "options", "extra"):
        row[name] = canonical(res[name])
    row.update(lam=out.lam, constraints=out.constraints)
    if out.full is not None:
        row["Dis_l"], row["Dis_q"], row["Dis"] = (float(v) for v in out.full)
    for name in ("error", "error_metric", "accuracy", "geodesic_error"):
        row[name] = out.scores.get(name)
    return row


def execute_all(pending: Sequence[RunSpec], n_jobs: int, backend: dict | None,
                 memory: str) -> Iterator[dict[str, Any]]:
    """Rows in order of completion: in this process, through joblib, or joblib on dask."""
    yield from unordered(execute_run, ((run, memory) for run in pending), n_jobs, backend)


@contextlib.contextmanager
def dask_backend(dask_address: str | None, client) -> Iterator[dict | None]:
    """joblib's dask backend settings for a given client or scheduler address (or None)."""
    if dask_address is None and client is None:
        yield None
        return
    if dask_address is not None and client is not None:
        raise ValueError("give dask_address or client, not both")
    try:
        from distributed import Client
    except ImportError as exc:
        raise ValueError("running on dask needs the 'cluster' extra "
                         "(pip install 'qapcorr[cluster]')") from exc
    if client is not None:
        yield {"backend": "dask", "client": client}
        return
    if not isinstance(dask_address, str) or not dask_address:
        raise TypeError(f"dask_address must be a scheduler address, got {dask_address!r}")
    try:
        own = Client(dask_address, set_as_default=False, timeout=30)
    except (OSError, TimeoutError) as exc:
        raise OSError(f"cannot reach the dask scheduler at {dask_address} ({exc})") from exc
    try:
        yield {"backend": "dask", "client": own}
    finally:
        own.close()


def prepare_out_dir(out_dir) -> Path:
    """Create ``out_dir`` and prove it writable, or raise leaving nothing behind."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} exists and is not a folder")
    top = out  # the highest folder this call creates, removed again if the probe fails
    while not top.parent.exists():
        top = top.parent
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        if created and top.exists():
            shutil.rmtree(top, ignore_errors=True)
        raise OSError(f"cannot write results to {out}: {exc.strerror or exc}") from exc
    return out


class RunLog:
    """An append-only JSON-lines log (a sweep's ``runs.jsonl``): one JSON row per line, flushed
    as each run ends; ``path`` None logs nothing."""

    def __init__(self, path: Path | None):
        self.path = path
        self.fh = None

    def __enter__(self) -> RunLog:
        if self.path is not None:
            if self.path.exists():
                self._drop_broken_lines()
            self.fh = self.path.open("a", encoding="utf-8")
        return self

    def _drop_broken_lines(self) -> None:
        # A run killed mid-write leaves half a line (no newline): rewrite the log without it,
        # so the next row starts a line of its own and later readers see a clean log. Its run
        # was not counted as finished (read_jsonl skipped it) and is done again.
        text = self.path.read_text(encoding="utf-8")
        lines = [ln for ln in text.splitlines() if ln.strip()]
        good = [ln for ln in lines if _parses(ln)]
        if len(good) != len(lines) or (text and not text.endswith("\n")):
            write_atomic(self.path, "".join(ln + "\n" for ln in good))

    def append(self, row: dict) -> None:
        if self.fh is not None:
            self.fh.write(json.dumps(json_safe(row), allow_nan=False) + "\n")
            self.fh.flush()

    def __exit__(self, *exc) -> None:
        if self.fh is not None:
            self.fh.close()


def _parses(line: str) -> bool:
    try:
        return isinstance(json.loads(line), dict)
    except json.JSONDecodeError:
        return False
