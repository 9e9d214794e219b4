"""Instance kinds: how a config table (``kind = "..."``) becomes a problem and a run.

A kind validates its table, resolves its paths against the config's folder, and either builds
a :class:`~qapcorr.core.problem.QAPProblem` (with an optional ground-truth scorer) or, when its
pipeline solves the problem itself (``mesh-pair``), overrides :meth:`InstanceKind.run`. New
kinds plug in with :func:`register_instance_kind`; on a dask cluster the module defining a
custom kind must be importable by the workers.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ...core.problem import VARIANTS, QAPProblem, apply_variant
from ...core.result import Result
from ...io.presets import Preset
from ...registry import Registry, did_you_mean
from .common import canonical, check_type


class RunParams(Protocol):
    """What a kind's :meth:`InstanceKind.run` reads of a grid point.

    :class:`~qapcorr.studies._sweep.runner.RunSpec` has these fields; the kinds depend on this
    protocol rather than on the runner, which depends on the kinds.
    """

    preset: Preset
    lam: float | None
    constraints: str | None
    variant: str
    seed: int
    time_limit: float | None

__all__ = ["VARIANTS", "Instance", "RunOutput", "InstanceKind", "INSTANCE_KINDS",
           "register_instance_kind", "get_kind", "apply_variant", "truth_scorer",
           "cached_build", "existing_path"]



@dataclass(frozen=True, eq=False)
class Instance:
    """A built problem and, when ground truth exists, a scorer of assignments.

    Attributes
    ----------
    problem : QAPProblem
    scorer : callable, optional
        ``scorer(assignment) -> dict`` with any of ``error``, ``error_metric``, ``accuracy``,
        ``geodesic_error``.
    """

    problem: QAPProblem
    scorer: Callable[[np.ndarray], dict[str, Any]] | None = None


@dataclass
class RunOutput:
    """What one run of an instance kind produced (before it becomes a row)."""

    result: Result
    full: tuple[float, float, float] | None  # (Dis_l, Dis_q, Dis) on the full problem
    lam: float
    constraints: str
    scores: dict[str, Any] = field(default_factory=dict)


def truth_scorer(truth) -> Callable[[np.ndarray], dict[str, Any]]:
    """A scorer counting the x matched to their ground-truth y."""
    truth = np.asarray(truth, dtype=np.int64)

    def score(assignment: np.ndarray) -> dict[str, Any]:
        acc = float(np.mean(np.asarray(assignment) == truth))
        return {"accuracy": acc, "error": 1.0 - acc, "error_metric": "mismatch_rate"}

    return score


class InstanceKind:
    """One way of naming an instance in a config (a table with ``kind = NAME``).

    Subclasses set ``name``, ``fields`` (key -> accepted types), ``required`` and ``path_keys``
    (keys holding paths, resolved against the config's folder), and implement :meth:`build`.
    Kinds whose pipeline runs the solver itself (``mesh-pair``) override :meth:`run` instead.
    """

    name: str = ""
    fields: Mapping[str, tuple[type, ...]] = {}
    required: tuple[str, ...] = ()
    path_keys: tuple[str, ...] = ()
    variants: frozenset[str] = frozenset(VARIANTS)
    #: True when :meth:`build` is cheap and safe in the parent (used to check the grid early).
    prebuild: bool = True

    # ---------------------------------------------------------------- config side
    def validate(self, spec: dict, where: str) -> None:
        """Check keys and types; ``ValueError``/``TypeError`` naming ``where`` otherwise."""
        allowed = {"kind", "name", *self.fields}
        for key in spec:
            if key not in allowed:
                raise ValueError(f"{where}: unknown key {key!r} for kind {self.name!r}"
                                 f"{did_you_mean(key, allowed)} "
                                 f"(allowed: {', '.join(sorted(allowed))})")
        for key in self.required:
            if key not in spec:
                raise ValueError(f"{where}: kind {self.name!r} needs the key {key!r}")
        for key, types in self.fields.items():
            if key in spec:
                check_type(spec[key], types, f"{where}: {key}")
        if "name" in spec:
            check_type(spec["name"], (str,), f"{where}: name")

    def resolve(self, spec: dict, base_dir: Path, where: str) -> dict:
        """A copy of ``spec`` with its paths made absolute (checked to exist)."""
        out = dict(spec)
        for key in self.path_keys:
            if key in out:
                out[key] = str(existing_path(base_dir, out[key], f"{where}: {key}"))
        return out

    def label(self, spec: dict) -> str:
        """Default instance name."""
        return Path(spec[self.path_keys[0]]).stem if self.path_keys else self.name

    # ---------------------------------------------------------------- worker side
    def build(self, spec: dict) -> Instance:
        """The problem (and scorer) of a resolved spec."""
        raise NotImplementedError(f"instance kind {self.name!r} builds no problem")

    def run(self, spec: dict, run: RunParams) -> RunOutput:
        """Build (cached per process), set λ and constraints, apply the variant, solve, score."""
        from ...solvers import solve

        inst = cached_build(self, spec)
        full = _at_grid_point(inst.problem, run.lam, run.constraints)
        problem = apply_variant(full, run.variant)
        res = solve(problem, run.preset.solver, time_limit=run.time_limit, seed=run.seed,
                    **run.preset.options)
        scored, scores = None, {}
        if res.assignment is not None:
            scored = full.evaluate(res.assignment)
            if inst.scorer is not None:
                scores = inst.scorer(res.assignment)
        return RunOutput(res, scored, full.lam, full.constraints.name, scores)


def _at_grid_point(problem: QAPProblem, lam: float | None, constraints: str | None):
    changes: dict[str, Any] = {}
    if lam is not None:
        changes["lam"] = lam
    if constraints is not None:
        changes["constraints"] = constraints
    return problem.with_(**changes) if changes else problem


class QaplibKind(InstanceKind):
    """``kind = "qaplib"``: a QAPLIB ``.dat`` file, or the name of a bundled instance."""

    name = "qaplib"
    fields = {"path": (str,)}
    required = ("path",)
    path_keys = ("path",)

    def resolve(self, spec, base_dir, where):
        p = spec["path"]
        if not Path(p).suffix and not (base_dir / p).exists():
            from ...data import qaplib_path

            return {**spec, "path": str(qaplib_path(p))}  # ValueError lists the bundled ones
        return super().resolve(spec, base_dir, where)

    def build(self, spec):
        from ...io.qaplib import read_qaplib

        return Instance(read_qaplib(spec["path"]))


class NpzKind(InstanceKind):
    """``kind = "npz"``: a problem saved by :meth:`QAPProblem.save`, optional ``truth`` (.npy)."""

    name = "npz"
    fields = {"path": (str,), "truth": (str,)}
    required = ("path",)
    path_keys = ("path", "truth")

    def build(self, spec):
        problem = QAPProblem.load(spec["path"])
        if "truth" not in spec:
            return Instance(problem)
        try:
            truth = np.load(spec["truth"], allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{spec['truth']}: not a .npy array ({exc})") from exc
        if truth.shape != (problem.n_x,) or not np.issubdtype(truth.dtype, np.integer):
            raise ValueError(f"{spec['truth']}: ground truth must be {problem.n_x} integers, got "
                             f"shape {truth.shape} of {truth.dtype}")
        return Instance(problem, truth_scorer(truth))


class SyntheticKind(InstanceKind):
    """``kind = "synthetic"``: :func:`qapcorr.core.synthetic.shape_like_instance` and its truth."""

    name = "synthetic"
    fields = {"n_x": (int,), "n_y": (int,), "seed": (int,), "lam": (int, float),
              "deform": (int, float), "descriptor_noise": (int, float), "k": (int,),
              "constraints": (str,), "loss": (str,), "linear": (bool,)}
    required = ("n_x", "n_y")

    def validate(self, spec, where):
        super().validate(spec, where)
        if not 1 <= spec["n_x"] <= spec["n_y"]:
            raise ValueError(f"{where}: need 1 <= n_x <= n_y, got n_x={spec['n_x']}, "
                             f"n_y={spec['n_y']}")

    def label(self, spec):
        return f"synthetic-{spec['n_x']}x{spec['n_y']}-s{spec.get('seed', 0)}"

    def build(self, spec):
        from ...core.synthetic import shape_like_instance

        kw = {k: v for k, v in spec.items() if k not in ("kind", "name", "n_x", "n_y")}
        problem, truth = shape_like_instance(spec["n_x"], spec["n_y"], **kw)
        return Instance(problem, truth_scorer(truth))


class MeshPairKind(InstanceKind):
    """``kind = "mesh-pair"``: two meshes through :func:`qapcorr.match_shapes`.

    The pipeline builds and solves its own problems (through the pair's
    :class:`~qapcorr.correspondence.pair.PairProblems`), so one run is one ``match_shapes`` call
    with the grid's λ, constraint set, cost variant, solver preset, time limit and seed (which
    also seeds the sampling), keeping the primary alignment. ``match`` holds further
    :class:`~qapcorr.correspondence.config.MatchConfig` settings. ``gt`` gives the geodesic
    error. The row's ``Dis_l``, ``Dis_q``, ``Dis`` are the combined problem's, whatever the
    variant minimised.
    """

    name = "mesh-pair"
    fields = {"x": (str,), "y": (str,), "gt": (str,), "n_x": (int,), "n_y": (int,),
              "match": (dict,)}
    required = ("x", "y")
    path_keys = ("x", "y")
    prebuild = False
    #: Settings the grid sets (not allowed in ``match``).
    _GRID_KEYS = frozenset({"lam", "solver", "constraints", "variant", "seed", "time_limit",
                            "solver_options", "n_x", "n_y"})

    def validate(self, spec, where):
        super().validate(spec, where)
        allowed = set(_match_config(where).defaults()) - self._GRID_KEYS
        bad = sorted(set(spec.get("match", {})) - allowed)
        if bad:
            raise ValueError(f"{where}: match has keys match_shapes does not take or the grid "
                             f"sets: {bad} (allowed: {', '.join(sorted(allowed))})")

    def resolve(self, spec, base_dir, where):
        out = super().resolve(spec, base_dir, where)
        gt = out.get("gt")
        if gt is not None and gt != "identity":
            parts = [p.strip() for p in gt.split(",")]
            if len(parts) != 2 or not all(parts):
                raise ValueError(f"{where}: gt must be 'identity' or 'X.vts,Y.vts', got {gt!r}")
            out["gt"] = ",".join(str(existing_path(base_dir, p, f"{where}: gt")) for p in parts)
        return out

    def label(self, spec):
        return f"{Path(spec['x']).stem}-{Path(spec['y']).stem}"

    def run(self, spec, run):
        from ...correspondence.pipeline import match_shapes

        config_cls = _match_config(f"instance {spec.get('name', self.label(spec))!r}")
        kw = {"symmetries": 1, "progress": False, **spec.get("match", {})}
        for key in ("n_x", "n_y"):
            if key in spec:
                kw[key] = spec[key]
        cfg = config_cls(**kw).with_(
            constraints=run.constraints or config_cls.constraints, variant=run.variant,
            solver=run.preset.solver, solver_options=dict(run.preset.options),
            time_limit=run.time_limit, seed=run.seed,
            **({} if run.lam is None else {"lam": run.lam}))
        mr = match_shapes(spec["x"], spec["y"], cfg)
        primary = mr.primary
        scores: dict[str, Any] = {}
        if "gt" in spec:
            from ...correspondence.evaluation import evaluate_match

            evaluate_match(mr, spec["gt"])
            ge = float(primary.scores["geodesic_error"])
            scores = {"geodesic_error": ge, "error": ge, "error_metric": "geodesic_error"}
        combined = mr.pair.problem(primary.signs, cfg.descriptor, cfg.lam,
                                   constraints=cfg.constraints)
        full = combined.evaluate(primary.assignment)
        return RunOutput(primary.result, full, float(cfg.lam), cfg.constraints, scores)


def _match_config(where: str):
    """:class:`~qapcorr.correspondence.config.MatchConfig`, or a ``ValueError`` saying why the
    shape pipeline is unavailable."""
    try:
        from ...correspondence.config import MatchConfig
        from ...correspondence.pipeline import match_shapes  # noqa: F401  (the mesh stack)
    except ImportError as exc:
        raise ValueError(f"{where}: kind 'mesh-pair' needs the shape pipeline "
                         f"(qapcorr.match_shapes), which cannot be imported here ({exc})") from exc
    return MatchConfig


#: Instance kinds by name; add one with :func:`register_instance_kind`.
INSTANCE_KINDS: Registry[InstanceKind] = Registry("instance kind")


_BUILD_CACHE: OrderedDict[tuple[str, str], Instance] = OrderedDict()
_BUILD_CACHE_SIZE = 8


def cached_build(kind: InstanceKind, spec: dict) -> Instance:
    # One worker runs many grid points of one instance: build it once per process. Keyed by
    # name and content, since each task arrives with its own unpickled copy of the kind.
    key = (kind.name, canonical(spec))
    if key in _BUILD_CACHE:
        _BUILD_CACHE.move_to_end(key)
        return _BUILD_CACHE[key]
    inst = kind.build(spec)
    _BUILD_CACHE[key] = inst
    while len(_BUILD_CACHE) > _BUILD_CACHE_SIZE:
        _BUILD_CACHE.popitem(last=False)
    return inst


def register_instance_kind(kind: InstanceKind) -> InstanceKind:
    """Make ``kind = kind.name`` usable in configs (a later kind with the same name wins)."""
    if not isinstance(kind, InstanceKind) or not kind.name:
        raise TypeError("register_instance_kind needs an InstanceKind instance with a name")
    INSTANCE_KINDS.register(kind.name, kind)
    _BUILD_CACHE.clear()  # a replaced kind may build differently under the same name
    return kind


for _kind in (QaplibKind(), NpzKind(), SyntheticKind(), MeshPairKind()):
    register_instance_kind(_kind)
del _kind


def get_kind(name, where: str) -> InstanceKind:
    """The registered kind called ``name``; ``ValueError`` naming the closest one otherwise."""
    if not isinstance(name, str):
        raise TypeError(f"{where}: kind must be a string, got {type(name).__name__}")
    try:
        return INSTANCE_KINDS.get(name)
    except ValueError as exc:  # the registry's message, prefixed with the config location
        raise ValueError(f"{where}: {exc}") from None


def existing_path(base: Path, value: str, where: str) -> Path:
    """``value`` (absolute, or relative to ``base``), resolved; ``FileNotFoundError`` if absent."""
    p = Path(value).expanduser()
    p = p if p.is_absolute() else base / p
    if not p.exists():
        raise FileNotFoundError(f"{where}: no such file: {p}")
    return p.resolve()
