"""One page (Markdown or HTML) summarising a sweep folder written by :func:`run_sweep`.

The page has the grid (from ``config.json``), a per-preset summary (runs, status counts,
median gap and time, median ground-truth error), the figures of :mod:`qapcorr.viz.figures` and the
full table of runs. Figures are PNG files in a folder next to the page (``report_figures/`` for
``report.md``), referenced by relative paths, so the page and its folder move together.

>>> import tempfile
>>> from qapcorr.studies.experiments import run_sweep
>>> from qapcorr.studies.report import write_report
>>> out = tempfile.mkdtemp()
>>> _ = run_sweep({"instances": [{"kind": "synthetic", "n_x": 4, "n_y": 6, "seed": 0}],
...                "presets": ["milp-quick", "pruned-milp"]}, out, progress=False)
>>> page = write_report(out)
>>> page.name, (page.parent / "report_figures").is_dir()
('report.md', True)
"""

from __future__ import annotations

import html
import json
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.result import STATUSES
from ..viz import figures
from ._sweep.tables import write_atomic
from .experiments import CONFIG_NAME, read_rows

__all__ = ["write_report", "summarize", "FORMATS", "TABLE_COLUMNS"]

#: Page formats, by ``--format`` name and file suffix.
FORMATS = {"md": ".md", "html": ".html"}

#: Columns of the full table on the page (every column is in ``results.csv``).
TABLE_COLUMNS = ("run", "instance", "preset", "variant", "lam", "constraints", "seed", "status",
                 "Dis_l", "Dis_q", "Dis", "objective", "bound", "gap", "time_s", "error",
                 "message")

_SUMMARY_COLUMNS = ("preset", "solver", "runs", "median gap", "median time (s)",
                    "max time (s)")


# ----------------------------------------------------------------------------- summary
def _median(values: Iterable) -> float | None:
    v = [float(x) for x in values if x is not None]
    return float(np.median(v)) if v else None


def summarize(rows: Sequence[Mapping]) -> tuple[list[str], list[dict[str, Any]]]:
    """Per-preset summary: runs, median gap and time, max time, median errors, status counts.

    Returns
    -------
    columns : list of str
        The summary's columns: then ``median <metric>`` for each ground-truth metric present
        (errors of different metrics are never pooled), and one count per status that occurs
        (``optimal``, ``time_limit``, ..., ``error``) in :data:`qapcorr.core.result.STATUSES` order.
    rows : list of dict
        One per preset, in the table's order.
    """
    present = {r.get("status") for r in rows}
    statuses = [s for s in (*STATUSES, "error") if s in present]
    metrics = list(dict.fromkeys(r["error_metric"] for r in rows if r.get("error_metric")))
    out = []
    for preset in dict.fromkeys(r["preset"] for r in rows):
        mine = [r for r in rows if r["preset"] == preset]
        ok = [r for r in mine if r.get("status") != "error"]
        row: dict[str, Any] = {
            "preset": preset,
            "solver": ", ".join(dict.fromkeys(str(r.get("solver")) for r in mine)),
            "runs": len(mine),
            "median gap": _median(r.get("gap") for r in ok),
            "median time (s)": _median(r.get("time_s") for r in ok),
            "max time (s)": max((r["time_s"] for r in ok if r.get("time_s") is not None),
                                default=None),
        }
        for m in metrics:
            row[f"median {m}"] = _median(r.get("error") for r in ok
                                         if r.get("error_metric") == m)
        for s in statuses:
            row[s] = sum(r.get("status") == s for r in mine)
        out.append(row)
    return [*_SUMMARY_COLUMNS, *(f"median {m}" for m in metrics), *statuses], out


# ----------------------------------------------------------------------------- cells
def _cell(column: str, v) -> str:
    if v is None:
        return "—"
    if column == "gap" or column == "median gap":
        return f"{100 * float(v):.3g}%"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "instance"


# ----------------------------------------------------------------------------- rendering
def _md_table(columns: Sequence[str], rows: Sequence[Mapping]) -> str:
    def esc(s: str) -> str:
        return s.replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(esc(_cell(c, r.get(c))) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def _html_table(columns: Sequence[str], rows: Sequence[Mapping]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "\n".join("<tr>" + "".join(f"<td>{html.escape(_cell(c, r.get(c)))}</td>"
                                      for c in columns) + "</tr>" for r in rows)
    return f"<table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table>"


_CSS = ("body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;font-size:0.85em;margin:1em 0}"
        "th,td{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        "th{background:#f3f3f3}td:nth-child(-n+3){text-align:left}"
        "img{max-width:100%;display:block;margin:1em 0}code{background:#f3f3f3}")


def _md_block(b: tuple) -> str:
    kind = b[0]
    if kind == "h":
        return "#" * b[1] + " " + b[2]
    if kind == "p":
        return b[1]
    if kind == "table":
        return _md_table(b[1], b[2])
    if kind == "img":
        return f"![{b[2]}]({b[1]})"
    return f"```\n{b[1]}\n```"  # code


def _html_block(b: tuple) -> str:
    kind = b[0]
    if kind == "h":
        return f"<h{b[1]}>{html.escape(b[2])}</h{b[1]}>"
    if kind == "p":
        return f"<p>{html.escape(b[1])}</p>"
    if kind == "table":
        return _html_table(b[1], b[2])
    if kind == "img":
        return f'<img src="{html.escape(b[1])}" alt="{html.escape(b[2])}">'
    return f"<pre><code>{html.escape(b[1])}</code></pre>"  # code


def _render(blocks: list[tuple], fmt: str, title: str) -> str:
    """Blocks ``("h", level, text)``, ``("p", text)``, ``("table", columns, rows)``,
    ``("img", relative path, alt)`` and ``("code", text)`` as one Markdown or HTML page."""
    if fmt == "md":
        return "\n\n".join(_md_block(b) for b in blocks) + "\n"
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
            + "\n".join(_html_block(b) for b in blocks) + "\n</body>\n</html>\n")


# ----------------------------------------------------------------------------- the page
def _resolve_out(results_dir: Path, fmt: str | None, out) -> tuple[Path, str]:
    if fmt is not None and fmt not in FORMATS:
        raise ValueError(f"unknown report format {fmt!r} (known: {', '.join(FORMATS)})")
    if out is None:
        fmt = fmt or "md"
        return results_dir / f"report{FORMATS[fmt]}", fmt
    out = Path(out)
    by_suffix = {v: k for k, v in FORMATS.items()}.get(out.suffix.lower())
    if fmt is None:
        if by_suffix is None:
            raise ValueError(f"{out}: give --format, or a .md or .html file name")
        fmt = by_suffix
    elif by_suffix is not None and by_suffix != fmt:
        raise ValueError(f"{out}: a {out.suffix} file name with --format {fmt}")
    return out, fmt


def _check_writable(folder: Path, what: Path) -> None:
    if not folder.is_dir():
        raise FileNotFoundError(f"cannot write {what}: folder {folder} does not exist")
    probe = folder / f".write-test-{os.getpid()}"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OSError(f"cannot write {what}: {exc.strerror or exc}") from exc


def _grid_blocks(config: Mapping | None, rows: Sequence[Mapping]) -> list[tuple]:
    if not config:
        return [("p", f"{len(rows)} runs (no {CONFIG_NAME} found: grid not shown).")]
    presets = ", ".join(f"{p['name']} ({p['solver']})" for p in config.get("presets", []))
    names = ", ".join(i.get("name", "?") for i in config.get("instances", []))

    def axis(key: str, default: str) -> str:
        vals = config.get(key) or [None]
        return ", ".join(default if v is None else str(v) for v in vals)

    lines = [f"instances: {names}", f"presets: {presets}",
             f"λ: {axis('lams', 'instance default')}",
             f"constraints: {axis('constraints', 'instance default')}",
             f"variants: {axis('variants', 'combined')}", f"seeds: {axis('seeds', '0')}",
             f"time limit: {config.get('time_limit') or 'per preset'}",
             f"runs: {len(rows)}"]
    return [("code", "\n".join(lines))]


def write_report(results_dir: str | os.PathLike, *, fmt: str | None = None,
                 out: str | os.PathLike | None = None) -> Path:
    """Render a sweep folder's table and figures into one Markdown or HTML page.

    Parameters
    ----------
    results_dir : path
        A folder written by :func:`qapcorr.studies.experiments.run_sweep` (``results.json``, or at
        least ``runs.jsonl``; ``config.json`` adds the grid).
    fmt : {"md", "html"}, optional
        Default: from ``out``'s suffix, else ``md``.
    out : path, optional
        The page; default ``RESULTS_DIR/report.md`` (or ``.html``). Its folder must exist.

    Returns
    -------
    Path
        The page written. Figures are in ``<page stem>_figures/`` beside it.

    Raises
    ------
    FileNotFoundError
        When ``results_dir`` holds no sweep table, or the page's folder does not exist.
    ValueError
        For an unknown format, or a format that contradicts ``out``'s suffix.
    OSError
        When the page's folder is not writable (checked before anything is drawn).
    """
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise FileNotFoundError(f"no such results folder: {results_dir}")
    out, fmt = _resolve_out(results_dir, fmt, out)
    rows = read_rows(results_dir)
    if not rows:
        raise ValueError(f"{results_dir}: the sweep table has no rows")
    _check_writable(out.parent if str(out.parent) else Path("."), out)
    config = None
    if (results_dir / CONFIG_NAME).exists():
        try:
            config = json.loads((results_dir / CONFIG_NAME).read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            config = None  # the grid block says it is missing; the table still renders

    fig_dir = out.parent / f"{out.stem}_figures"
    fig_dir.mkdir(exist_ok=True)
    title = f"Sweep report: {(config or {}).get('name') or results_dir.name}"
    blocks: list[tuple] = [("h", 1, title)]
    if config and config.get("description"):
        blocks.append(("p", config["description"]))
    blocks += [("h", 2, "Grid")] + _grid_blocks(config, rows)

    columns, summary = summarize(rows)
    blocks += [("h", 2, "Summary per preset"),
               ("p", "Median gap and time over the runs that produced a result; status counts "
                     "over all runs ('error' = the run raised, see the message column)."),
               ("table", columns, summary)]

    blocks.append(("h", 2, "Figures"))
    drawings = [("Solver comparison", "solvers.png", figures.solver_comparison, {}),
                ("Time vs size", "time_vs_size.png", figures.time_vs_size, {})]
    for name in dict.fromkeys(r["instance"] for r in rows):
        drawings.append((f"λ sweep: {name}", f"lambda_{_slug(name)}.png", figures.lambda_sweep,
                         {"instance": name}))
    for caption, fname, draw, kw in drawings:
        try:
            draw(rows, fig_dir / fname, **kw)
        except ValueError as exc:  # too little data for this figure: say so, draw the rest
            blocks.append(("p", f"{caption}: not drawn ({exc})."))
            continue
        blocks += [("h", 3, caption), ("img", f"{fig_dir.name}/{fname}", caption)]

    present = [c for c in TABLE_COLUMNS if c != "message" or any(r.get(c) for r in rows)]
    blocks += [("h", 2, "All runs"),
               ("p", f"{len(rows)} runs; every column (assignments, bounds, memory, keys) is in "
                     "results.csv / results.json."),
               ("table", present, rows)]
    return write_atomic(out, _render(blocks, fmt, title))
