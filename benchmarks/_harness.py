"""Shared benchmark plumbing: isolated runs (fresh process each, peak memory) and tables."""

from __future__ import annotations

import multiprocessing as mp
import platform
import resource
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"


def _child(fn: Callable, args: tuple, kwargs: dict):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    wall = time.perf_counter() - start
    return out, wall, _peak_mib()


def _child_main(conn, fn: Callable, args: tuple, kwargs: dict) -> None:
    """Run ``_child`` and send ``(True, result)`` or ``(False, exception)`` to the parent."""
    try:
        msg = (True, _child(fn, args, kwargs))
    except BaseException as exc:  # noqa: BLE001 - every failure goes back to the parent
        msg = (False, exc)
    try:
        conn.send(msg)
    except Exception as exc:  # noqa: BLE001 - an unpicklable result or exception
        conn.send((False, RuntimeError(f"{type(exc).__name__}: {exc} (sending {msg[1]!r:.200})")))
    conn.close()


def _peak_mib() -> float:
    """This process's own peak RSS (VmHWM): ``ru_maxrss`` survives exec, so a spawned child
    would report its parent's peak when that is larger."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_isolated(fn: Callable, *args, timeout: float | None = None, **kwargs):
    """Run ``fn(*args, **kwargs)`` in a fresh process: ``(result, wall_s, peak_rss_mib)``.

    A fresh process per run keeps one run's caches and memory out of the next one's figures.
    ``fn`` must be importable (a module-level function). Its exception is raised here; a child
    that outlives ``timeout`` seconds is killed (``TimeoutError``), one that dies without an
    answer (a crash in a C extension) is a ``RuntimeError`` with its exit code -- so one bad run
    never stops a benchmark, nor leaves a process behind.
    """
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child_main, args=(send, fn, args, kwargs))
    proc.start()
    send.close()
    try:
        if not recv.poll(timeout):
            raise TimeoutError(f"no answer within {timeout:g} s (killed)")
        try:
            ok, payload = recv.recv()
        except EOFError:
            proc.join()
            raise RuntimeError(f"the child process died (exit code {proc.exitcode})") from None
    except BaseException:
        if proc.is_alive():
            proc.kill()
        raise
    finally:
        proc.join(timeout=30)
        if proc.is_alive():
            proc.kill()
            proc.join()
        recv.close()
    if not ok:
        raise payload
    return payload


def header(title: str) -> str:
    """The producing command, machine and date, printed above every table."""
    cmd = " ".join(shlex.quote(a) for a in [Path(sys.executable).name, *sys.argv])
    return (f"# {title}\n\ncommand: `{cmd}`  \nmachine: {platform.machine()}, "
            f"{mp.cpu_count()} cores, Python {platform.python_version()}  \n"
            f"date: {time.strftime('%Y-%m-%d %H:%M')}\n")


def markdown_table(rows: list[dict], columns: list[str]) -> str:
    """Rows as a Markdown table (missing cells shown as —)."""

    def cell(v):
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def read_rows(path, key: str = "pair") -> dict:
    """The JSON-lines rows of an earlier run of the same command, by ``key`` (a cut run
    resumes from them); empty without a file."""
    import json
    from pathlib import Path

    if path is None or not Path(path).exists():
        return {}
    rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return {r[key]: r for r in rows}


def append_row(path, row: dict) -> None:
    """Append ``row`` to the JSON-lines file ``path`` (nothing without one)."""
    import json
    from pathlib import Path

    if path is not None:
        with Path(path).open("a") as f:
            f.write(json.dumps(row, default=float) + "\n")

