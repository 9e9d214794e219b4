"""Sweeps: instances × solver presets × λ × constraint sets × cost variants × seeds -> one table.

:func:`run_sweep` expands a grid (:func:`expand_grid`), runs every point (in this process, on
local cores through joblib, or on a cluster through joblib's dask backend) and returns a tidy
table: a list of dict rows, one per run, with the columns of :data:`COLUMNS`. It is

* **resumable** -- each finished run is appended to ``runs.jsonl`` in the output folder at once;
  a restarted sweep reads it and recomputes no finished run key;
* **deterministic** -- the same config gives the same rows, timings and memory apart (see
  :func:`comparable`), in any order of completion and on any backend: rows come back in grid
  order, and each solver gets the grid's seed. (A run stopped by its time limit returns what
  the solver had found by then, which depends on the machine's speed and load.)

>>> from qapcorr.studies.experiments import run_sweep
>>> grid = {"instances": [{"kind": "synthetic", "n_x": 4, "n_y": 6}], "presets": ["milp-quick"]}
>>> [(r["preset"], r["status"]) for r in run_sweep(grid, progress=False)]
[('milp-quick', 'optimal')]

Config file (TOML)
------------------
::

    # a sweep config (experiments/example_sweep.toml is a runnable one)
    name = "example"                      # optional: title of the report
    presets = ["milp-quick", "scip-miqp", "solvers/my-preset.toml"]  # names or .toml paths
    lams = [0.1, 0.3, 1.0]                # optional: default = each instance's own λ
    constraints = ["many-to-one"]         # optional: default = each instance's own set
    variants = ["combined", "linear", "quadratic"]  # optional: default ["combined"]
    seeds = [0]                           # optional: solver seeds, default [0]
    time_limit = 5                        # optional: seconds per run, replaces the presets'

    [[instances]]
    kind = "synthetic"                    # shape_like_instance(n_x, n_y, seed=...)
    n_x = 6
    n_y = 10
    seed = 1

    [[instances]]
    kind = "qaplib"
    path = "chr12a"                       # a bundled name, or a .dat path

    [[instances]]
    kind = "npz"                          # a problem written by QAPProblem.save
    path = "problems/p.npz"
    truth = "problems/p_truth.npy"        # optional: ground-truth assignment

    [[instances]]
    kind = "mesh-pair"                    # qapcorr.match_shapes(x, y, ...), primary alignment
    x = "meshes/wolf0.off"
    y = "meshes/wolf1.off"
    gt = "identity"                       # optional: or "X.vts,Y.vts" -> geodesic error
    n_x = 10
    n_y = 20
    match = { n_coarse = 200 }            # optional: more match_shapes keywords

Relative paths are taken from the config file's folder. Every instance may carry a ``name``
(default: the file stem or ``synthetic-NxM-sS``); names must be unique. The grid is the
product, in the order instances, presets, constraints, variants, λ, seeds (the ``run`` column).

Cost variants are applied with :meth:`~qapcorr.core.problem.QAPProblem.with_` after λ and the
constraint set: ``combined`` solves the problem as is, ``linear`` solves ``λ = 0`` (``Dis_l``
only), ``quadratic`` solves ``b = 0`` (``Dis_q`` only). The Result columns (``objective``,
``dis_l``, ``dis_q``) describe the problem the solver saw; ``Dis_l``, ``Dis_q`` and ``Dis``
score the assignment on the full combined cost at the row's λ, so ablations compare directly.

A ``mesh-pair`` run is one ``match_shapes`` call (the pipeline builds and solves its own
problem, so it is rerun for every grid point); the grid's seed seeds its sampling as well as
the solver, and only ``combined`` and ``linear`` (``λ = 0``) can be asked of it.

Ground truth: ``synthetic`` instances know the generating assignment (``accuracy`` = fraction
of x matched to their true y, ``error = 1 - accuracy``); ``npz`` instances with ``truth`` too;
``mesh-pair`` instances with ``gt`` report ``qapcorr.correspondence.evaluation``'s geodesic
error (``error = geodesic_error``). ``error_metric`` names the figure in ``error``.

Memory: ``memory="rss"`` (default) reads ``getrusage(RUSAGE_SELF).ru_maxrss`` in the worker
before and after the run: ``peak_rss_mib`` is the worker process's high-water mark after the run
(an upper bound: it includes the interpreter and earlier runs in that worker) and
``rss_delta_mib`` how far this run raised it (0 when it fitted below an earlier peak).
``memory="tracemalloc"`` adds ``traced_peak_mib``, the peak of Python and NumPy allocations
during the run alone (solver libraries' native memory is not traced; tracing slows Python code).

A failing run (a solver error, an instance too large for ``brute``...) becomes a row with
``status = "error"`` and the exception in ``message``; it counts as finished on resume unless
``retry_errors=True``. Mistakes in the config itself raise ``ValueError`` before anything runs.

On a cluster, workers must import the same qapcorr and see the instance files at the same
paths; presets are read once here and shipped with each run.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.constraints import get_constraints
from ..io.presets import Preset, load_preset
from ..registry import did_you_mean
from ._sweep.common import check_type
from ._sweep.instances import (
    INSTANCE_KINDS,
    VARIANTS,
    Instance,
    InstanceKind,
    RunOutput,
    apply_variant,
    cached_build,
    get_kind,
    register_instance_kind,
    truth_scorer,
)
from ._sweep.runner import (
    MEMORY_MODES,
    RunLog,
    RunSpec,
    dask_backend,
    execute_all,
    execute_run,
    prepare_out_dir,
    preset_dict,
    run_key,
)
from ._sweep.tables import (
    COLUMN_NAMES,
    COLUMNS,
    LOG_NAME,
    TABLE_STEM,
    VOLATILE_COLUMNS,
    comparable,
    have_pyarrow,
    read_jsonl,
    read_rows,
    to_dataframe,
    write_atomic,
    write_csv,
    write_json,
    write_parquet,
    write_tables,
)

__all__ = [
    "COLUMNS", "COLUMN_NAMES", "VOLATILE_COLUMNS", "VARIANTS", "MEMORY_MODES", "LOG_NAME",
    "TABLE_STEM", "CONFIG_NAME", "SweepConfig", "RunSpec", "RunOutput", "Instance",
    "InstanceKind", "INSTANCE_KINDS", "register_instance_kind", "truth_scorer", "load_config",
    "expand_grid", "run_key", "run_sweep", "execute_run", "apply_variant", "comparable",
    "read_rows", "write_csv", "write_json", "write_parquet", "write_tables", "to_dataframe",
]

#: The normalised config, written next to the results (the report reads it).
CONFIG_NAME = "config.json"

_TOP_KEYS = ("name", "description", "instances", "presets", "lams", "constraints", "variants",
             "seeds", "time_limit")


# ============================================================================ config
@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: the axes of the grid and where relative paths start.

    Build it with :func:`load_config` (TOML file) or :meth:`from_dict`; ``None`` on the λ and
    constraint axes means "the instance's own".
    """

    instances: tuple[dict, ...]
    presets: tuple[Preset, ...]
    lams: tuple[float | None, ...] = (None,)
    constraints: tuple[str | None, ...] = (None,)
    variants: tuple[str, ...] = ("combined",)
    seeds: tuple[int, ...] = (0,)
    time_limit: float | None = None
    name: str = ""
    description: str = ""
    base_dir: Path = field(default_factory=Path.cwd)
    #: Resolved (absolute-path) copies of ``instances``, in the same order.
    resolved: tuple[dict, ...] = ()
    #: Instance names, in the same order.
    names: tuple[str, ...] = ()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: str | os.PathLike | None = None,
                  source: str = "config") -> SweepConfig:
        """Validate a config mapping (the TOML file's content).

        Parameters
        ----------
        data : mapping
            Keys as in the module docstring.
        base_dir : path, optional
            Folder relative instance and preset paths start from (default: the working one).
        source : str
            Named in error messages.

        Raises
        ------
        ValueError, TypeError
            Naming the offending key and value.
        """
        if not isinstance(data, Mapping):
            raise TypeError(f"{source}: a sweep config must be a table, got {type(data).__name__}")
        base = Path.cwd() if base_dir is None else Path(base_dir)
        for key in data:
            if key not in _TOP_KEYS:
                raise ValueError(f"{source}: unknown key {key!r}{did_you_mean(key, _TOP_KEYS)} "
                                 f"(allowed: {', '.join(_TOP_KEYS)})")
        for key in ("instances", "presets"):
            if key not in data:
                raise ValueError(f"{source}: needs a non-empty list {key!r}")
        instances, resolved, names = _parse_instances(data["instances"], base, source)
        presets = _parse_presets(data["presets"], base, source)
        lams = tuple(_check_lam(v, f"{source}: lams[{i}]")
                     for i, v in enumerate(_list(data, "lams", source))) or (None,)
        cons = tuple(_check_constraints(v, f"{source}: constraints[{i}]")
                     for i, v in enumerate(_list(data, "constraints", source))) or (None,)
        variants = tuple(_check_variant(v, f"{source}: variants[{i}]")
                         for i, v in enumerate(_list(data, "variants", source))) or ("combined",)
        seeds = tuple(_check_int(v, f"{source}: seeds[{i}]")
                      for i, v in enumerate(_list(data, "seeds", source))) or (0,)
        for axis, values in (("lams", lams), ("constraints", cons), ("variants", variants),
                             ("seeds", seeds)):
            if len(set(values)) != len(values):
                raise ValueError(f"{source}: {axis} lists a value twice: {list(values)}")
        tl = data.get("time_limit")
        if tl is not None:
            check_type(tl, (int, float), f"{source}: time_limit")
            if not (math.isfinite(tl) and tl > 0):
                raise ValueError(f"{source}: time_limit must be > 0 seconds, got {tl}")
            tl = float(tl)
        cfg = cls(instances, presets, lams, cons, variants, seeds, tl,
                  _str(data.get("name", ""), f"{source}: name"),
                  _str(data.get("description", ""), f"{source}: description"), base,
                  resolved, names)
        cfg._check_grid(source)
        return cfg

    def _check_grid(self, source: str) -> None:
        """Refuse grid points that cannot run at all, before anything runs."""
        from ..solvers import get_solver

        infos = {}
        for p in self.presets:
            try:
                infos[p.name] = get_solver(p.solver)
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{source}: preset {p.name!r}: {exc}") from None
        for spec, res, name in zip(self.instances, self.resolved, self.names, strict=True):
            kind = INSTANCE_KINDS[spec["kind"]]
            bad = [v for v in self.variants if v not in kind.variants]
            if bad:
                raise ValueError(f"{source}: instance {name!r} ({kind.name}) cannot run the "
                                 f"{', '.join(bad)} variant (it supports: "
                                 f"{', '.join(sorted(kind.variants))})")
            if not kind.prebuild:
                for c in self.constraints:
                    if c is not None and "n_x" in spec and "n_y" in spec:
                        try:
                            get_constraints(c).check_shape(spec["n_x"], spec["n_y"])
                        except ValueError as exc:
                            raise ValueError(f"{source}: instance {name!r}: {exc}") from None
                continue
            try:
                problem = cached_build(kind, res).problem
            except (ValueError, TypeError, OSError) as exc:
                raise ValueError(f"{source}: instance {name!r}: {exc}") from exc
            form = problem.pairwise.form
            for c in self.constraints:
                cons = problem.constraints.name if c is None else c
                try:
                    get_constraints(cons).check_shape(problem.n_x, problem.n_y)
                except ValueError as exc:
                    raise ValueError(f"{source}: instance {name!r}: {exc}") from None
                for p in self.presets:
                    info = infos[p.name]
                    if cons not in info.constraints or form not in info.forms:
                        raise ValueError(
                            f"{source}: preset {p.name!r} (solver {info.name!r}) cannot solve "
                            f"instance {name!r} ({cons} constraints, {form} form)")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (written as ``config.json`` next to the results)."""
        return {
            "name": self.name, "description": self.description,
            "instances": [dict(s, name=n) for s, n in zip(self.instances, self.names,
                                                          strict=True)],
            "presets": [preset_dict(p) for p in self.presets],
            "lams": list(self.lams), "constraints": list(self.constraints),
            "variants": list(self.variants), "seeds": list(self.seeds),
            "time_limit": self.time_limit, "base_dir": str(self.base_dir),
        }


def load_config(path: str | os.PathLike) -> SweepConfig:
    """Read and validate a TOML sweep config (relative paths start at its folder)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such sweep config: {path}")
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, not a sweep config (.toml)")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file") from exc
    return SweepConfig.from_dict(data, path.resolve().parent, source=str(path))


def _parse_instances(items, base: Path, source: str):
    if not isinstance(items, list) or not items:
        raise ValueError(f"{source}: 'instances' must be a non-empty list of tables "
                         "([[instances]] sections)")
    specs, resolved, names = [], [], []
    for i, item in enumerate(items):
        where = f"{source}: instances[{i}]"
        if not isinstance(item, Mapping):
            raise TypeError(f"{where}: must be a table, got {type(item).__name__}")
        if "kind" not in item:
            raise ValueError(f"{where}: needs a 'kind' (one of {', '.join(INSTANCE_KINDS)})")
        kind = get_kind(item["kind"], where)
        spec = dict(item)
        kind.validate(spec, where)
        resolved.append(kind.resolve(spec, base, where))
        specs.append(spec)
        names.append(spec.get("name") or kind.label(spec))
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{source}: several instances are named {dup[0]!r}; give them "
                         "distinct 'name' keys")
    return tuple(specs), tuple(resolved), tuple(names)


def _parse_presets(items, base: Path, source: str) -> tuple[Preset, ...]:
    if not isinstance(items, list) or not items:
        raise ValueError(f"{source}: 'presets' must be a non-empty list of preset names or "
                         ".toml paths")
    out = []
    for i, item in enumerate(items):
        item = _str(item, f"{source}: presets[{i}]")
        try:
            # A .toml path is taken from the config's folder; a bare name is searched for.
            out.append(load_preset(base / item if item.endswith(".toml") else item))
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"{source}: presets[{i}]: {exc}") from None
    names = [p.name for p in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{source}: preset {dup[0]!r} is listed twice")
    return tuple(out)


def _list(data: Mapping, key: str, source: str) -> list:
    value = data.get(key, [])
    if not isinstance(value, list):
        raise TypeError(f"{source}: {key} must be a list, got {type(value).__name__}")
    return value


def _str(value, where: str) -> str:
    check_type(value, (str,), where)
    return value


def _check_int(value, where: str) -> int:
    check_type(value, (int,), where)
    return int(value)


def _check_lam(value, where: str) -> float:
    check_type(value, (int, float), where)
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{where}: λ must be a finite number >= 0, got {value}")
    return float(value)


def _check_constraints(value, where: str) -> str:
    try:
        return get_constraints(_str(value, where)).name  # aliases to their canonical name
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _check_variant(value, where: str) -> str:
    value = _str(value, where)
    if value not in VARIANTS:
        raise ValueError(f"{where}: unknown cost variant {value!r}{did_you_mean(value, VARIANTS)} "
                         f"(known: {', '.join(VARIANTS)})")
    return value


# ============================================================================ grid
def expand_grid(config: SweepConfig) -> list[RunSpec]:
    """Every grid point in order: instances, presets, constraints, variants, λ, seeds."""
    runs = []
    for spec, res, name in zip(config.instances, config.resolved, config.names, strict=True):
        kind = INSTANCE_KINDS[spec["kind"]]
        for preset in config.presets:
            tl = config.time_limit if config.time_limit is not None else preset.time_limit
            for cons in config.constraints:
                for variant in config.variants:
                    for lam in config.lams:
                        for seed in config.seeds:
                            key = run_key(spec, preset, lam, cons, variant, seed, tl)
                            runs.append(RunSpec(key, len(runs), spec, res, name, kind, preset,
                                                lam, cons, variant, seed, tl))
    return runs


# ============================================================================ running
def run_sweep(config: SweepConfig | Mapping | str | os.PathLike,
              out_dir: str | os.PathLike | None = None, *, n_jobs: int | None = None,
              dask_address: str | None = None, client=None, progress: bool | None = None,
              on_row: Callable[[dict], None] | None = None, memory: str = "rss",
              retry_errors: bool = False, formats: Iterable[str] | None = None,
              ) -> list[dict[str, Any]]:
    """Run every grid point not yet finished in ``out_dir`` and return the whole table.

    Parameters
    ----------
    config : SweepConfig, mapping or path
        A validated config, a mapping as in the TOML file (paths from the working folder), or
        the path of a TOML file.
    out_dir : path, optional
        Folder for ``runs.jsonl`` (the resumable log), ``config.json`` and the tables
        (``results.csv``, ``results.json``, ``results.parquet`` when pyarrow is installed).
        Without it nothing is written and nothing can be resumed.
    n_jobs : int, optional
        Parallel runs through joblib (default 1, all in this process; -1 = every core, or every
        dask worker with ``dask_address``/``client``).
    dask_address : str, optional
        Scheduler address (``tcp://host:8786``): the same runs through joblib's dask backend.
    client : distributed.Client, optional
        An existing client instead of an address.
    progress : bool, optional
        tqdm progress bar on stderr; None shows it when stderr is a terminal.
    on_row : callable, optional
        ``on_row(row)`` after each new row is logged; an exception from it stops the sweep
        (finished runs stay logged). Ctrl-C stops it the same way, with ``KeyboardInterrupt``;
        the run it cut short is not logged.
    memory : {"rss", "tracemalloc", "none"}
        How peak memory is measured (see the module docstring).
    retry_errors : bool
        Rerun logged runs whose status is ``error``.
    formats : iterable of str, optional
        Tables to write (``csv``, ``json``, ``parquet``); default all available.

    Returns
    -------
    list of dict
        One row per grid point, in grid order, columns :data:`COLUMN_NAMES`.
    """
    cfg = _as_config(config)
    if memory not in MEMORY_MODES:
        raise ValueError(f"memory must be one of {', '.join(MEMORY_MODES)}, got {memory!r}")
    if n_jobs is None:
        n_jobs = -1 if (dask_address or client) else 1
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0 or n_jobs < -1:
        raise ValueError(f"n_jobs must be a positive integer or -1, got {n_jobs!r}")
    formats = _check_formats(formats)
    runs = expand_grid(cfg)
    out = prepare_out_dir(out_dir) if out_dir is not None else None
    done: dict[str, dict] = {}
    if out is not None:
        wanted = {r.key for r in runs}
        for row in read_jsonl(out / LOG_NAME):
            if row.get("key") in wanted and not (retry_errors and row.get("status") == "error"):
                done[row["key"]] = {c: row.get(c) for c in COLUMN_NAMES}
        write_atomic(out / CONFIG_NAME, json.dumps(cfg.to_dict(), indent=1, default=str))
    pending = [r for r in runs if r.key not in done]

    from tqdm import tqdm

    bar = tqdm(total=len(runs), initial=len(runs) - len(pending), unit="run",
               desc=cfg.name or "sweep", disable=None if progress is None else not progress,
               file=sys.stderr)
    log_path = None if out is None else out / LOG_NAME
    with bar, dask_backend(dask_address, client) as backend, RunLog(log_path) as log:
        for row in execute_all(pending, n_jobs, backend, memory):
            if row["status"] == "interrupted":
                # Ctrl-C reached a solver, which handed back its incumbent: that is not this
                # grid point's result. Leave it unlogged (it reruns on resume) and stop.
                raise KeyboardInterrupt
            log.append(row)
            done[row["key"]] = row
            bar.update()
            if on_row is not None:
                on_row(row)
    rows = [done[r.key] for r in runs]
    if out is not None:
        write_tables(rows, out, formats)
    return rows


def _check_formats(formats: Iterable[str] | None) -> list[str]:
    """The table formats to write, checked before any run (not after an hour of them)."""
    if formats is None:
        return ["csv", "json"] + (["parquet"] if have_pyarrow() else [])
    formats = [formats] if isinstance(formats, str) else list(formats)
    bad = [f for f in formats if f not in ("csv", "json", "parquet")]
    if bad:
        raise ValueError(f"unknown table format(s) {bad} (known: csv, json, parquet)")
    if "parquet" in formats and not have_pyarrow():
        raise ValueError("the parquet format needs pyarrow (pip install 'qapcorr[parquet]')")
    return formats


def _as_config(config) -> SweepConfig:
    if isinstance(config, SweepConfig):
        return config
    if isinstance(config, str | os.PathLike):
        return load_config(config)
    if isinstance(config, Mapping):
        return SweepConfig.from_dict(config)
    raise TypeError(f"config must be a SweepConfig, a mapping or a path, got "
                    f"{type(config).__name__}")
