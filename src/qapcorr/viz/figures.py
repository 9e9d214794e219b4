"""Figures of a sweep table (the rows of :func:`qapcorr.studies.experiments.run_sweep`).

One function per figure, each taking the rows and returning a matplotlib ``Figure``; give
``path`` (``.png`` or ``.svg``) to write it as well:

* :func:`solver_comparison` -- median relative gap and median time per preset (bars with the
  interquartile range);
* :func:`time_vs_size` -- median solver time against problem size ``n_x·n_y`` per preset;
* :func:`lambda_sweep` -- ``Dis_l``, ``Dis_q``, ``Dis`` and the ground-truth error against λ
  for one instance, one line per preset and cost variant;
* :func:`robustness_curves` -- error against transformation strength, one panel per
  transformation, one line per method (the rows of :mod:`qapcorr.studies.robustness`).

Figures are built on ``matplotlib.figure.Figure`` directly, not pyplot: no global state, no GUI
backend, nothing to close, safe in worker threads and the same in a notebook (where the
returned figure displays itself). Files are written beside their target and renamed into
place, so a failed write leaves no partial file.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["solver_comparison", "time_vs_size", "lambda_sweep", "robustness_curves",
           "save_figure", "FIGURE_SUFFIXES"]

#: File types the figure functions write, chosen by the path's suffix.
FIGURE_SUFFIXES = (".png", ".svg")

_VARIANT_STYLE = {"combined": "-", "linear": "--", "quadratic": ":"}
_DPI = 120


# ----------------------------------------------------------------------------- helpers
def _check_path(path) -> Path | None:
    if path is None:
        return None
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a file path, got {type(path).__name__}")
    p = Path(path)
    if p.suffix.lower() not in FIGURE_SUFFIXES:
        raise ValueError(f"{p}: figure files must end in {' or '.join(FIGURE_SUFFIXES)}, "
                         f"got {p.suffix or 'no suffix'!r}")
    return p


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write ``fig`` to ``path`` (PNG or SVG by suffix) atomically.

    Raises
    ------
    ValueError
        For a suffix other than ``.png``/``.svg``.
    OSError
        When the folder is missing or not writable, naming the path; no file is left behind.
    """
    p = _check_path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"cannot write figure {p}: folder {folder} does not exist")
    # A fresh name beside the target, opened with "x" so the umask sets its mode (mkstemp
    # would leave it private); renamed over the target only once complete.
    tmp = folder / f".{p.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        fh = open(tmp, "xb")  # noqa: SIM115 - closed below, before the rename
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write figure {p}: {exc.strerror}") from exc
    try:
        with fh:
            fig.savefig(fh, format=p.suffix[1:].lower(), dpi=_DPI)
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return p


def _finish(fig: Figure, path) -> Figure:
    if path is not None:
        save_figure(fig, path)
    return fig


def _ok(rows: Iterable[Mapping]) -> list[Mapping]:
    """Rows of runs that produced a result (``error`` rows carry no numbers)."""
    if isinstance(rows, Mapping | str) or not isinstance(rows, Iterable):
        raise TypeError("rows must be a list of sweep rows (dicts)")
    rows = list(rows)
    if not all(isinstance(r, Mapping) for r in rows):
        raise TypeError("rows must be a list of sweep rows (dicts)")
    return [r for r in rows if r.get("status") not in (None, "error")]


def _ordered(values: Iterable) -> list:
    """Distinct values in order of first appearance (the config's order)."""
    return list(dict.fromkeys(values))


def _num(values: Iterable) -> np.ndarray:
    return np.array([float(v) for v in values if v is not None], dtype=float)


def _colors(names: Sequence[str]) -> dict[str, str]:
    return {n: f"C{i % 10}" for i, n in enumerate(names)}


# ----------------------------------------------------------------------------- figures
def solver_comparison(rows: Iterable[Mapping], path: str | os.PathLike | None = None, *,
                      title: str | None = None) -> Figure:
    """Median relative gap (%) and median solver time per preset, with interquartile bars.

    Presets that prove no bound (heuristics) have no gap bar and are marked "no bound".

    Parameters
    ----------
    rows : list of dict
        Sweep rows; ``error`` rows are ignored.
    path : path, optional
        Also write the figure here (``.png`` or ``.svg``).
    title : str, optional

    Raises
    ------
    ValueError
        When no row has a result.
    """
    p = _check_path(path)
    ok = _ok(rows)
    if not ok:
        raise ValueError("solver comparison: no run produced a result")
    presets = _ordered(r["preset"] for r in ok)
    colors = _colors(presets)
    fig = Figure(figsize=(max(6.0, 1.6 * len(presets) + 3), 3.8), layout="constrained")
    ax_gap, ax_time = fig.subplots(1, 2)
    x = np.arange(len(presets))
    for ax, column, scale, label in ((ax_gap, "gap", 100.0, "relative gap (%)"),
                                     (ax_time, "time_s", 1.0, "solver time (s)")):
        for i, name in enumerate(presets):
            v = _num(r.get(column) for r in ok if r["preset"] == name) * scale
            if v.size == 0:
                ax.text(i, 0, "no bound", rotation=90, ha="center", va="bottom", fontsize=8,
                        color="0.4")
                continue
            q25, med, q75 = np.percentile(v, [25, 50, 75])
            ax.bar(i, med, color=colors[name], width=0.7)
            ax.errorbar(i, med, yerr=[[med - q25], [q75 - med]], color="k", capsize=3, lw=1)
        ax.set_xticks(x, presets, rotation=30, ha="right")
        ax.set_ylabel(f"median {label}")
        ax.set_xlim(-0.6, len(presets) - 0.4)
    # How many runs closed the gap says more than a median of mostly zeros.
    counts = [f"{name}\n{sum(r['status'] == 'optimal' for r in ok if r['preset'] == name)}/"
              f"{sum(r['preset'] == name for r in ok)} optimal" for name in presets]
    ax_gap.set_xticks(x, counts, rotation=30, ha="right")
    gaps = _num(r.get("gap") for r in ok)
    ax_gap.set_ylim(0, 1.0 if gaps.size == 0 or gaps.max() == 0 else None)
    times = _num(r.get("time_s") for r in ok)
    if times.size and times.min() > 0 and times.max() / times.min() > 100:
        ax_time.set_yscale("log")  # fast heuristics next to exact solvers at their limits
    ax_gap.set_title("gap (median, IQR)")
    ax_time.set_title("time (median, IQR)")
    fig.suptitle(title or f"Solver comparison ({len(ok)} runs)")
    return _finish(fig, p)


def time_vs_size(rows: Iterable[Mapping], path: str | os.PathLike | None = None, *,
                 title: str | None = None) -> Figure:
    """Median solver time against ``n_x·n_y`` (binary variables), one line per preset.

    Filled markers: every run at that size proved optimality; hollow: some did not (time
    limit, heuristic, ...), so the time is a limit or a heuristic's, not a time to optimality.

    Raises
    ------
    ValueError
        When no row has a result.
    """
    p = _check_path(path)
    ok = [r for r in _ok(rows) if r.get("n_x") and r.get("n_y") and r.get("time_s") is not None]
    if not ok:
        raise ValueError("time vs size: no run produced a result")
    presets = _ordered(r["preset"] for r in ok)
    colors = _colors(presets)
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.subplots()
    for name in presets:
        mine = [r for r in ok if r["preset"] == name]
        sizes = sorted({r["n_x"] * r["n_y"] for r in mine})
        med, proven = [], []
        for s in sizes:
            at = [r for r in mine if r["n_x"] * r["n_y"] == s]
            med.append(float(np.median([r["time_s"] for r in at])))
            proven.append(all(r["status"] == "optimal" for r in at))
        ax.plot(sizes, med, "-", color=colors[name], label=name, lw=1.2)
        for s, m, pr in zip(sizes, med, proven, strict=True):
            ax.plot([s], [m], "o", color=colors[name], mfc=colors[name] if pr else "white")
    sizes_all = {r["n_x"] * r["n_y"] for r in ok}
    if len(sizes_all) > 1 and min(sizes_all) > 0 and max(sizes_all) / min(sizes_all) >= 4:
        ax.set_xscale("log")
    t = _num(r["time_s"] for r in ok)
    if t.min() > 0 and t.max() / t.min() > 50:
        ax.set_yscale("log")
    ax.set_xlabel("problem size n_x·n_y")
    ax.set_ylabel("median solver time (s)")
    ax.legend(fontsize=8, title="hollow: not all optimal", title_fontsize=7)
    ax.set_title(title or "Time vs size")
    return _finish(fig, p)


def lambda_sweep(rows: Iterable[Mapping], path: str | os.PathLike | None = None, *,
                 instance: str | None = None, title: str | None = None) -> Figure:
    """``Dis_l``, ``Dis_q``, ``Dis`` and the ground-truth error against λ for one instance.

    One line per preset (colour) and cost variant (line style: combined solid, linear dashed,
    quadratic dotted), at the median over seeds. ``Dis_*`` are scored on the full combined
    cost, so the variants compare directly. The error panel appears when the instance has
    ground truth.

    Parameters
    ----------
    instance : str, optional
        Instance name; default the one with the most λ values (first in the table on ties).

    Raises
    ------
    ValueError
        For an unknown instance, or one with fewer than two λ values.
    """
    p = _check_path(path)
    ok = [r for r in _ok(rows) if r.get("lam") is not None and r.get("Dis") is not None]
    names = _ordered(r["instance"] for r in ok)
    if not names:
        raise ValueError("λ sweep: no run produced a result")
    n_lams = {n: len({r["lam"] for r in ok if r["instance"] == n}) for n in names}
    if instance is None:
        instance = max(names, key=lambda n: n_lams[n])  # max keeps the first of equals
    elif instance not in n_lams:
        raise ValueError(f"λ sweep: no results for instance {instance!r} "
                         f"(instances: {', '.join(names)})")
    if n_lams[instance] < 2:
        raise ValueError(f"λ sweep: instance {instance!r} was run at a single λ; "
                         "a curve needs at least two")
    mine = [r for r in ok if r["instance"] == instance]
    has_error = any(r.get("error") is not None for r in mine)
    panels = [("Dis_l", "Dis_l"), ("Dis_q", "Dis_q"), ("Dis", "Dis = Dis_l + λ·Dis_q")]
    if has_error:
        metric = next(r["error_metric"] for r in mine if r.get("error") is not None)
        panels.append(("error", f"error ({metric})"))
    presets = _ordered(r["preset"] for r in mine)
    variants = _ordered(r["variant"] for r in mine)
    colors = _colors(presets)
    fig = Figure(figsize=(3.2 * len(panels), 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (column, label) in zip(axes, panels, strict=True):
        for name in presets:
            for variant in variants:
                pts = [r for r in mine if r["preset"] == name and r["variant"] == variant]
                lams = sorted({r["lam"] for r in pts})
                if not lams:
                    continue
                ys = []
                for lam in lams:
                    v = _num(r.get(column) for r in pts if r["lam"] == lam)
                    ys.append(float(np.median(v)) if v.size else np.nan)
                ax.plot(lams, ys, _VARIANT_STYLE.get(variant, "-."), marker="o", ms=3,
                        color=colors[name], label=f"{name} · {variant}")
        ax.set_xlabel("λ")
        ax.set_title(label, fontsize=9)
        lo, hi = min(r["lam"] for r in mine), max(r["lam"] for r in mine)
        if lo > 0 and hi / lo >= 20:  # λ grids are usually geometric
            ax.set_xscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle(title or f"λ sweep: {instance}")
    return _finish(fig, p)


def robustness_curves(rows: Iterable[Mapping], path: str | os.PathLike | None = None, *,
                      value: str = "error", title: str | None = None) -> Figure:
    """Error against strength (1..5), one panel per transformation, one line per method.

    Parameters
    ----------
    rows : list of dict
        Cells with ``transform``, ``strength``, ``method`` and ``value`` (the mean over the
        rows of equal keys, e.g. several classes, is drawn).
    value : str
        The column drawn (``"error"``: Eq. 30, or ``"dense_error"``).
    """
    p = _check_path(path)
    if isinstance(rows, Mapping | str) or not isinstance(rows, Iterable):
        raise TypeError("rows must be a list of robustness cells (dicts)")
    ok = [r for r in rows if isinstance(r, Mapping) and r.get(value) is not None]
    if not ok:
        raise ValueError(f"robustness figure: no cell has a {value!r}")
    transforms, methods = _ordered(r["transform"] for r in ok), _ordered(r["method"] for r in ok)
    colors = _colors(methods)
    ncol = min(3, len(transforms))
    nrow = -(-len(transforms) // ncol)
    fig = Figure(figsize=(3.2 * ncol, 2.6 * nrow), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax, name in zip(axes, transforms, strict=False):
        for m in methods:
            pts = [r for r in ok if r["transform"] == name and r["method"] == m]
            ks = sorted({int(r["strength"]) for r in pts})
            ys = [float(np.mean(_num(r[value] for r in pts if r["strength"] == k))) for k in ks]
            ax.plot(ks, ys, marker="o", ms=3, color=colors[m], label=m)
        ax.axhline(0.05, color="0.6", lw=0.8, ls=":")  # the target: 0.05 √area
        ax.set_title(name, fontsize=9)
        ax.set_xticks(range(1, 6))
        ax.set_xlabel("strength")
        ax.set_ylabel(f"{value} (√area)", fontsize=8)
    for ax in axes[len(transforms):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.suptitle(title or f"robustness: {value} against strength")
    return _finish(fig, p)
