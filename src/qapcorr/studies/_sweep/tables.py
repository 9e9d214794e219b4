"""The sweep table: its columns, and writers for CSV, JSON, Parquet and pandas.

A table is a list of dict rows with the keys :data:`COLUMN_NAMES` (pandas is not required).
Values are str, int, float or None; dict-valued Result fields (``assignment``, ``options``,
``extra``) are canonical JSON strings, so every format holds the same cells. Files are written
beside their target and renamed into place: a reader never sees half a table.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from .common import canonical

__all__ = ["COLUMNS", "COLUMN_NAMES", "VOLATILE_COLUMNS", "LOG_NAME", "TABLE_STEM",
           "comparable", "have_pyarrow", "read_rows", "read_jsonl", "json_safe", "write_atomic",
           "write_csv", "write_json", "write_parquet", "write_tables", "to_dataframe"]

#: The resumable log inside a sweep folder, one JSON row per line.
LOG_NAME = "runs.jsonl"
#: ``results.csv``, ``results.json``, ``results.parquet``.
TABLE_STEM = "results"

#: ``(name, type, description)`` of every column, in table order; type is str, int, float or
#: json (a JSON string).
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("key", "str", "stable run key: hash of the grid point and the preset's content"),
    ("run", "int", "position in the grid"),
    ("instance", "str", "instance name"),
    ("instance_kind", "str", "instance kind (qaplib, npz, synthetic, mesh-pair, ...)"),
    ("instance_spec", "json", "the instance's table from the config"),
    ("preset", "str", "solver preset name"),
    ("variant", "str", "cost variant: combined, linear or quadratic"),
    ("lam", "float", "λ of the row (the instance's own when the config gives none)"),
    ("constraints", "str", "constraint set"),
    ("seed", "int", "solver seed"),
    ("time_limit", "float", "seconds allowed (config's, else the preset's)"),
    ("solver", "str", "registered solver"),
    ("status", "str", "Result status, or 'error' when the run raised"),
    ("objective", "float", "Result: Dis of the problem the solver saw"),
    ("dis_l", "float", "Result: Dis_l of the problem the solver saw"),
    ("dis_q", "float", "Result: Dis_q of the problem the solver saw"),
    ("bound", "float", "Result: proven lower bound"),
    ("gap", "float", "Result: relative gap"),
    ("nodes", "int", "Result: branch-and-bound nodes"),
    ("time_s", "float", "Result: solver wall time"),
    ("n_x", "int", "Result: points of X"),
    ("n_y", "int", "Result: points of Y"),
    ("assignment", "json", "Result: 0-based assignment"),
    ("options", "json", "Result: options the solver ran with"),
    ("extra", "json", "Result: solver-specific facts"),
    ("Dis_l", "float", "linear cost of the assignment on the full problem"),
    ("Dis_q", "float", "quadratic cost of the assignment on the full problem"),
    ("Dis", "float", "Dis_l + λ·Dis_q on the full problem"),
    ("error", "float", "ground-truth error (lower is better; see error_metric)"),
    ("error_metric", "str", "what error measures: mismatch_rate or geodesic_error"),
    ("accuracy", "float", "fraction of x matched to their true y"),
    ("geodesic_error", "float", "mean geodesic error / sqrt(area(X)) (mesh pairs)"),
    ("wall_s", "float", "wall time of the whole run (build, solve, scoring)"),
    ("peak_rss_mib", "float", "worker's ru_maxrss after the run (MiB)"),
    ("rss_delta_mib", "float", "growth of the worker's ru_maxrss during the run (MiB)"),
    ("traced_peak_mib", "float", "tracemalloc peak during the run (MiB; memory='tracemalloc')"),
    ("worker", "str", "host:pid that ran it"),
    ("message", "str", "the exception of a failed run"),
)
COLUMN_NAMES = tuple(c[0] for c in COLUMNS)
#: Columns that differ between identical runs (timings, memory, placement).
VOLATILE_COLUMNS = frozenset({"time_s", "wall_s", "peak_rss_mib", "rss_delta_mib",
                              "traced_peak_mib", "worker"})


def read_jsonl(path: Path) -> list[dict]:
    """Rows of a ``runs.jsonl``; unreadable lines (an interrupted write) are skipped, warned."""
    if not path.exists():
        return []
    rows, bad = [], 0
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(row, dict):
            rows.append(row)
    if bad:
        warnings.warn(f"{path}: skipped {bad} unreadable line(s) (an interrupted write); "
                      "those runs are done again", stacklevel=3)
    return rows


def json_safe(row: dict) -> dict:
    """``row`` with non-finite floats as None (JSON has no NaN or infinity)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in row.items()}


def comparable(rows: Iterable[Mapping]) -> list[dict]:
    """Rows without what legitimately differs between identical runs.

    Drops :data:`VOLATILE_COLUMNS` and, inside ``extra``, the keys ending in ``_s`` (seconds,
    by the project's naming: ``build_s``, ``incumbent_s``...).
    """
    out = []
    for row in rows:
        r = {k: v for k, v in row.items() if k not in VOLATILE_COLUMNS}
        if isinstance(r.get("extra"), str):
            extra = json.loads(r["extra"])
            r["extra"] = canonical({k: v for k, v in extra.items() if not k.endswith("_s")})
        out.append(r)
    return out


def read_rows(path: str | os.PathLike) -> list[dict]:
    """Rows from a sweep folder (its ``results.json``), a ``results.json`` or a ``runs.jsonl``."""
    p = Path(path)
    if p.is_dir():
        if (p / f"{TABLE_STEM}.json").exists():
            p = p / f"{TABLE_STEM}.json"
        elif (p / LOG_NAME).exists():
            p = p / LOG_NAME
        else:
            raise FileNotFoundError(f"{path}: no {TABLE_STEM}.json or {LOG_NAME} (not a sweep "
                                    "output folder)")
    if not p.exists():
        raise FileNotFoundError(f"no such results file: {p}")
    if p.suffix == ".jsonl":
        return read_jsonl(p)
    try:
        rows = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: not a JSON results table ({exc})") from exc
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ValueError(f"{p}: a results table is a JSON list of row objects")
    return rows


def write_atomic(path: Path, text: str) -> Path:
    # Write beside the target and rename: a reader never sees half a table.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _csv_cell(v) -> str:
    return "" if v is None else repr(v) if isinstance(v, float) else str(v)


def write_csv(rows: Sequence[Mapping], path: str | os.PathLike) -> Path:
    """The table as CSV (columns :data:`COLUMN_NAMES`, empty cell = missing)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMN_NAMES)
    for row in rows:
        w.writerow([_csv_cell(row.get(c)) for c in COLUMN_NAMES])
    return write_atomic(Path(path), buf.getvalue())


def write_json(rows: Sequence[Mapping], path: str | os.PathLike) -> Path:
    """The table as a JSON list of row objects."""
    rows = [json_safe({c: r.get(c) for c in COLUMN_NAMES}) for r in rows]
    return write_atomic(Path(path), json.dumps(rows, indent=1, allow_nan=False) + "\n")


def write_parquet(rows: Sequence[Mapping], path: str | os.PathLike) -> Path:
    """The table as Parquet (needs pyarrow: the ``parquet`` extra), typed by :data:`COLUMNS`."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise ImportError("write_parquet needs pyarrow (pip install 'qapcorr[parquet]')") from exc
    types = {"str": pa.string(), "json": pa.string(), "int": pa.int64(), "float": pa.float64()}
    schema = pa.schema([(name, types[kind]) for name, kind, _ in COLUMNS])
    data = [{c: (float(r[c]) if kind == "float" and r.get(c) is not None else r.get(c))
             for c, kind, _ in COLUMNS} for r in rows]
    table = pa.Table.from_pylist(data, schema=schema)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def have_pyarrow() -> bool:
    """True when pyarrow (the ``parquet`` extra) is importable."""
    import importlib.util

    return importlib.util.find_spec("pyarrow") is not None


def write_tables(rows: Sequence[Mapping], out_dir: str | os.PathLike,
                 formats: Iterable[str] | None = None) -> dict[str, Path]:
    """Write ``results.{csv,json,parquet}`` into ``out_dir``; returns ``format -> path``.

    ``formats=None`` writes CSV, JSON and, when pyarrow is importable, Parquet.
    """
    writers = {"csv": write_csv, "json": write_json, "parquet": write_parquet}
    if formats is None:
        formats = ["csv", "json"] + (["parquet"] if have_pyarrow() else [])
    formats = list(formats)
    bad = [f for f in formats if f not in writers]
    if bad:
        raise ValueError(f"unknown table format(s) {bad} (known: {', '.join(writers)})")
    out = Path(out_dir)
    return {f: writers[f](rows, out / f"{TABLE_STEM}.{f}") for f in formats}


def to_dataframe(rows: Sequence[Mapping]):
    """The table as a ``pandas.DataFrame`` (pandas is optional: ``ImportError`` without it)."""
    try:
        import pandas as pd
    except ImportError as exc:
        raise ImportError("to_dataframe needs pandas (pip install pandas)") from exc
    return pd.DataFrame([{c: r.get(c) for c in COLUMN_NAMES} for r in rows],
                        columns=list(COLUMN_NAMES))
