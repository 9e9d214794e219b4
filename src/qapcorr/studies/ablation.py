"""Cost ablation of the correspondence IQP (the paper's Table 3).

For one shape pair, with the pipeline's *primary* sign sequence and the same matching samples,
four problems are minimised:

* ``Dis_l`` -- the linear (descriptor) term alone, ``λ = 0``;
* ``Dis_q`` -- the geodesic distortion alone, ``b = 0``;
* ``Dis`` -- the combined objective ``Dis_l + λ·Dis_q`` (the paper's method);
* ``|φ|`` -- the combined objective with sign-free ``|φ|`` descriptors.

Every minimiser is then *measured* on a reference problem -- the combined ``eig``-descriptor
problem at the given λ -- so that the rows compare: ``Dis_l``, ``Dis_q`` and ``Dis`` of a row are
always a reference problem's.

Frames
------
Two of the four objectives cannot tell a map from its mirror image: ``Dis_q`` has no
descriptor, and ``|φ|`` is sign-free. Their minimiser lands on the direct or on the mirrored
map by a small margin (on the TOSCA cats it is the mirrored one), and measuring a mirrored map
with the *primary* sign sequence charges it for a choice its objective cannot make. With
``frames="best"`` (the default) there are two reference problems, one per alignment of the
pipeline -- primary signs and symmetric signs -- and each row is measured in the frame that
fits it (lower reference ``Dis``); the signed variants (``Dis``, ``Dis_l``) are minimised in both
frames and the better optimum kept. The row's ``frame`` says which, the error is taken against
the ground truth of that frame (``sym_gt`` for the mirrored one; no error without it), and the
primary frame's measures stay in ``primary_measures``. ``frames="primary"`` measures everything
with the primary signs (the symmetric alignment is then not used at all).

With an exact solver that proves every variant optimal, the Dis-minimiser has the lowest
``Dis``, the Dis_l-minimiser the lowest ``Dis_l`` and the Dis_q-minimiser the lowest ``Dis_q`` by
construction, in either mode (the warm starts below keep the Dis_q ordering even when that
hardest solve is stopped by its time limit); running the same table with a relaxation shows
what the relaxation costs.

Exact solvers are warm-started: each variant gets, as its incumbent, the best (for that
variant's own objective) of the minimisers already found, so a solve stopped by a time limit
still returns an assignment at least as good as the others for its own objective.

The pipeline stages (load, spectra, sampling, sign sequences) are those of
:func:`qapcorr.correspondence.pipeline.match_shapes`; :func:`primary_problems` runs it with a cheap heuristic
(its assignments are discarded) and rebuilds the IQPs of the primary alignment from its data.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.problem import QAPProblem
from ..correspondence.evaluation import GroundTruth, pair_errors, parse_ground_truth, sampling_floor
from ..correspondence.pipeline import MatchResult, _restricted, build_problem, match_shapes
from ..shapes.descriptors import get_descriptor
from ..shapes.distances import SPECTRAL_METRICS, get_metric

__all__ = [
    "VARIANTS",
    "VARIANT_LABELS",
    "DEFAULT_SOLVERS",
    "AblationSetup",
    "AblationRow",
    "AblationResult",
    "primary_problems",
    "run_ablation",
    "lambda_sweep_rows",
]

#: The minimised objectives, in table order.
VARIANTS: tuple[str, ...] = ("Dis", "Dis_l", "Dis_q", "abs")

#: Row labels of the Markdown table.
VARIANT_LABELS: dict[str, str] = {
    "Dis": "Dis (eig)",
    "Dis_l": "Dis_l only (λ=0)",
    "Dis_q": "Dis_q only (b=0)",
    "abs": "Dis with |φ|",
}

#: One exact solver and the three relaxations.
DEFAULT_SOLVERS: tuple[str, ...] = ("pruned-milp", "frank-wolfe", "spectral", "lp")

#: Order in which the variants are solved (the warm starts need the easy ones first).
_SOLVE_ORDER: tuple[str, ...] = ("Dis_l", "abs", "Dis", "Dis_q")

#: How rows are measured (see "Frames" in the module docstring).
FRAMES: tuple[str, ...] = ("best", "primary")

#: Variants whose objective depends on the sign sequence (minimised in every frame).
_SIGNED: frozenset[str] = frozenset({"Dis", "Dis_l"})

#: Cheap solver used to run the pipeline's preprocessing in :func:`primary_problems`.
_PREP_SOLVER = "local-search"


# ----------------------------------------------------------------------------- setup
@dataclass(eq=False)
class AblationSetup:
    """The primary alignment's problems and what is needed to score assignments.

    Attributes
    ----------
    match : MatchResult
        The pipeline run the problems come from (its assignments are a heuristic's).
    signs : tuple of int
        The primary sign sequence applied to Y's eigenfunctions.
    problem : QAPProblem
        The reference problem: ``eig`` descriptors with ``signs``, ``|D_X - D_Y|``, at ``lam``.
    problem_abs : QAPProblem
        The same with ``|φ|`` descriptors (same Q, same λ).
    rows : ndarray, shape (n_x, n_vertices_x)
        Geodesic distances on (scaled) X from each X sample to every vertex.
    y_samples : ndarray of int64, shape (n_y,)
        The Y matching samples (ids of the Y mesh).
    unit : float
        ``√area`` of scaled X (errors are divided by it).
    signs_sym : tuple of int or None
        The symmetric alignment's sign sequence (None when the pipeline found none).
    problem_sym : QAPProblem or None
        The reference problem with ``signs_sym``.
    """

    match: MatchResult
    signs: tuple[int, ...]
    problem: QAPProblem
    problem_abs: QAPProblem
    rows: np.ndarray
    y_samples: np.ndarray
    unit: float
    signs_sym: tuple[int, ...] | None = None
    problem_sym: QAPProblem | None = None

    def references(self, frames: str = "best") -> dict[str, QAPProblem]:
        """``{frame: reference problem}``: ``primary``, and ``symmetric`` with ``"best"``."""
        if frames not in FRAMES:
            raise ValueError(f"frames must be one of {', '.join(FRAMES)}, got {frames!r}")
        refs = {"primary": self.problem}
        if frames == "best" and self.problem_sym is not None:
            refs["symmetric"] = self.problem_sym
        return refs

    @property
    def lam(self) -> float:
        """λ of the reference problem."""
        return self.problem.lam

    def variant(self, name: str, lam: float | None = None, frame: str = "primary"
                ) -> QAPProblem:
        """The problem that variant ``name`` minimises (at ``lam``, default the setup's λ).

        ``frame`` picks the sign sequence of the signed variants (``Dis``, ``Dis_l``).

        Raises
        ------
        ValueError
            For an unknown variant or frame.
        """
        lam = self.lam if lam is None else float(lam)
        refs = self.references("best")
        if frame not in refs:
            raise ValueError(f"no {frame!r} frame here (have: {', '.join(refs)})")
        ref = refs[frame]
        if name == "Dis":
            return ref.with_(lam=lam)
        if name == "Dis_l":
            return ref.with_(lam=0.0)
        if name == "Dis_q":
            return self.problem.with_(b=np.zeros_like(self.problem.b), lam=1.0)
        if name == "abs":
            return self.problem_abs.with_(lam=lam)
        raise ValueError(f"unknown ablation variant {name!r} (known: {', '.join(VARIANTS)})")

    def ground_truth(self, gt: GroundTruth | str | None) -> GroundTruth | None:
        """``gt`` as a :class:`GroundTruth` between the two meshes (strings as for the CLI)."""
        if gt is None or isinstance(gt, GroundTruth):
            return gt
        return parse_ground_truth(gt, self.match.x.mesh, self.match.y.mesh)

    def geodesic_error(self, assignment, gt: GroundTruth) -> float:
        """Mean Eq. 30 error of ``assignment`` (index into the Y samples), in units of √area."""
        a = np.asarray(assignment, dtype=np.int64)
        e = pair_errors(self.rows, self.y_samples[a], gt)
        return float(np.nanmean(e)) / self.unit

    def sampling_floor(self, gt: GroundTruth) -> float:
        """Lowest error any assignment to these samples can reach (units of √area)."""
        return sampling_floor(self.rows, self.y_samples, gt) / self.unit


def primary_problems(X, Y, *, n_x: int = 20, n_y: int = 40, k: int = 6, lam: float = 0.3,
                     seed: int = 0, metric: str = "heat", constraints: str = "many-to-one",
                     **match_options: Any) -> AblationSetup:
    """The IQPs of the primary alignment of :func:`~qapcorr.correspondence.pipeline.match_shapes`.

    Parameters
    ----------
    X, Y : str, Path or mesh
        As for :func:`~qapcorr.correspondence.pipeline.match_shapes`.
    n_x, n_y, k, lam, seed, metric, constraints
        As for :func:`~qapcorr.correspondence.pipeline.match_shapes`.
    **match_options
        Further keyword arguments of :func:`~qapcorr.correspondence.pipeline.match_shapes` (``n_coarse``,
        ``laplacian``, ``scale``...); ``descriptor`` and ``solver`` are fixed here.

    Returns
    -------
    AblationSetup
    """
    for key in ("descriptor", "solver"):
        if key in match_options:
            raise ValueError(f"primary_problems: {key!r} is fixed by the ablation")
    res = match_shapes(X, Y, n_x=n_x, n_y=n_y, k=k, lam=lam, seed=seed, metric=metric,
                       constraints=constraints, descriptor="eig", solver=_PREP_SOLVER,
                       **{"refine": False, **match_options})  # its pairs are discarded
    sx, sy = res.x, res.y
    ix, iy = sx.samples.indices[:n_x], sy.samples.indices[:n_y]
    n_eigs = k + 1
    if metric in SPECTRAL_METRICS:
        from ..correspondence.pipeline import SPECTRAL_METRIC_EIGS

        n_eigs = max(n_eigs, SPECTRAL_METRIC_EIGS)
    metric_fn = get_metric(metric)
    DX = metric_fn(sx.scaled, _restricted(sx.spectrum, n_eigs), ix,
                   heat_rows=sx.samples.distances[:n_x])
    DY = metric_fn(sy.scaled, _restricted(sy.spectrum, n_eigs), iy,
                   heat_rows=sy.samples.distances[:n_y])
    signs = res.primary.signs
    sym = res.symmetric
    problems = {}
    for name, s in (("eig", signs), ("abs", None), ("sym", None if sym is None else sym.signs)):
        if name == "sym" and s is None:
            continue
        desc = get_descriptor("eig" if name == "sym" else name)
        m = desc.n_eigs(k)
        FX = desc(sx.spectrum.evals[:m], sx.spectrum.evecs[ix, :m], k, None)
        FY = desc(sy.spectrum.evals[:m], sy.spectrum.evecs[iy, :m], k, s)
        problems[name] = build_problem(DX, DY, FX, FY, lam=lam, constraints=constraints,
                                       name=f"{sx.mesh.name}-{sy.mesh.name}:{name}")
    rows = np.asarray(sx.samples.distances[:n_x], dtype=np.float64)
    return AblationSetup(res, tuple(signs), problems["eig"], problems["abs"], rows,
                         np.asarray(iy, dtype=np.int64), sx.sqrt_area,
                         None if sym is None else tuple(sym.signs), problems.get("sym"))


# ----------------------------------------------------------------------------- table
@dataclass(eq=False)
class AblationRow:
    """One minimiser, measured on the reference problem.

    Attributes
    ----------
    solver : str
    exact : bool
        Whether the solver is exact (proves optimality given time).
    variant : str
        One of :data:`VARIANTS`.
    dis_l, dis_q, dis : float
        The reference problem's pieces for the minimiser.
    error : float or None
        Mean geodesic error (√area units) when a ground truth was given.
    time_s : float
        Solver wall time.
    status : str
        Solver status on the variant's own problem.
    gap : float or None
        Relative gap on the variant's own problem (exact solvers).
    assignment : ndarray of int64
    frame : str
        ``"primary"`` or ``"symmetric"``: the reference problem the measures come from.
    primary_measures : tuple of float
        ``(Dis_l, Dis_q, Dis)`` on the primary reference problem.
    """

    solver: str
    exact: bool
    variant: str
    dis_l: float
    dis_q: float
    dis: float
    error: float | None
    time_s: float
    status: str
    gap: float | None
    assignment: np.ndarray
    frame: str = "primary"
    primary_measures: tuple[float, float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record."""
        return {
            "solver": self.solver, "exact": self.exact, "variant": self.variant,
            "label": VARIANT_LABELS[self.variant], "Dis_l": self.dis_l, "Dis_q": self.dis_q,
            "Dis": self.dis, "error": self.error, "time_s": self.time_s,
            "status": self.status, "gap": _finite(self.gap),
            "assignment": self.assignment.tolist(), "frame": self.frame,
            "primary_measures": None if self.primary_measures is None else
            list(self.primary_measures),
        }


@dataclass(eq=False)
class AblationResult:
    """Output of :func:`run_ablation`.

    Attributes
    ----------
    rows : list of AblationRow
        Solver by solver, variants in :data:`VARIANTS` order.
    params : dict
        The run's parameters (shapes, sizes, λ, signs...).
    sampling_floor : float or None
        Lowest reachable error for these samples (√area units), with ground truth.
    """

    rows: list[AblationRow]
    params: dict[str, Any] = field(default_factory=dict)
    sampling_floor: float | None = None

    def row(self, solver: str, variant: str) -> AblationRow:
        """The row of ``solver`` and ``variant`` (KeyError when absent)."""
        for r in self.rows:
            if r.solver == solver and r.variant == variant:
                return r
        raise KeyError((solver, variant))

    def for_solver(self, solver: str) -> dict[str, AblationRow]:
        """``{variant: row}`` of one solver."""
        return {r.variant: r for r in self.rows if r.solver == solver}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"params", "sampling_floor", "rows"}``."""
        return {"params": self.params, "sampling_floor": self.sampling_floor,
                "rows": [r.to_dict() for r in self.rows]}

    def to_markdown(self, digits: int = 4) -> str:
        """The table: one line per solver and minimiser; ``Dis_*`` of the reference problem."""
        p = self.params
        best = p.get("frames") == "best" and p.get("signs_sym")
        frames = (f"primary signs {_sign_str(p.get('signs'))}, symmetric "
                  f"{_sign_str(p.get('signs_sym'))}; each row measured in the frame that fits "
                  "it" if best else f"primary signs {_sign_str(p.get('signs'))}")
        head = (f"Ablation {p.get('x', 'X')} → {p.get('y', 'Y')}: {p.get('n_x')}×{p.get('n_y')} "
                f"samples, k={p.get('k')}, λ={p.get('lam')}, {frames}; Dis_l, Dis_q, Dis "
                "measured on the combined eig problem (Dis = Dis_l + λ·Dis_q)")
        lines = [head, ""]
        lines.append("| solver | minimiser | frame | Dis_l | Dis_q | Dis | error (√area) "
                     "| time (s) | status |")
        lines.append("|---|---|---|---:|---:|---:|---:|---:|---|")
        for r in self.rows:
            err = "–" if r.error is None else f"{r.error:.{digits}f}"
            if r.error is None and r.frame == "symmetric" and p.get("gt"):
                err = "– (no mirrored GT)"
            status = r.status if r.gap is None or r.status == "optimal" or not math.isfinite(
                r.gap) else f"{r.status} (gap {100 * r.gap:.1f}%)"
            label = VARIANT_LABELS[r.variant].replace("|", "\\|")  # a pipe would end the cell
            lines.append(f"| {r.solver} | {label} | {r.frame} | "
                         f"{r.dis_l:.{digits}f} | "
                         f"{r.dis_q:.{digits}f} | {r.dis:.{digits}f} | {err} | "
                         f"{r.time_s:.2f} | {status} |")
        if self.sampling_floor is not None:
            lines.append("")
            lines.append(f"Sampling floor (best available y sample for each x): "
                         f"{self.sampling_floor:.{digits}f}·√area")
        return "\n".join(lines)


def _sign_str(signs) -> str:
    if not signs:
        return "-"
    return "".join("+" if s > 0 else "-" for s in signs)


def _finite(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _check_solvers(solvers: Sequence[str]) -> list[tuple[str, bool]]:
    from ..solvers import get_solver

    if isinstance(solvers, str):
        solvers = [solvers]
    names = list(solvers)
    if not names:
        raise ValueError("ablation: give at least one solver")
    out = []
    for name in names:
        info = get_solver(name)
        out.append((info.name, bool(info.exact)))
    return out


def _solve_variants(setup: AblationSetup, solver: str, exact: bool, variants: Sequence[str],
                    lam: float, time_limit: float | None, seed: int,
                    gts: dict[str, GroundTruth | None], options: dict[str, Any],
                    frames: str = "best") -> dict[str, AblationRow]:
    """Minimise each variant with ``solver``; measure on the reference problem(s) at ``lam``.

    ``gts`` maps each frame to the ground truth its error is measured against.
    """
    from ..solvers import solve

    refs = {f: p.with_(lam=lam) for f, p in setup.references(frames).items()}
    found: list[np.ndarray] = []
    out: dict[str, AblationRow] = {}
    order = [v for v in _SOLVE_ORDER if v in variants]
    for v in order:
        # signed variants: one minimisation per frame, the lower optimum kept (its frame is
        # then the one it was minimised in); sign-free ones: one minimisation, measured in
        # the frame whose reference problem it fits best
        tries = list(refs) if v in _SIGNED else [None]
        best = None
        for frame in tries:
            prob = setup.variant(v, lam, frame or "primary")
            opts = dict(options)
            if exact and found and "incumbent" not in opts:
                opts["incumbent"] = min(found, key=prob.objective)
            t0 = time.perf_counter()
            res = solve(prob, solver, time_limit=time_limit, seed=seed, **opts)
            wall = time.perf_counter() - t0
            if res.assignment is None:
                raise RuntimeError(f"solver {solver!r} found no feasible assignment for "
                                   f"{VARIANT_LABELS[v]} (status {res.status})")
            a = np.asarray(res.assignment, dtype=np.int64)
            found.append(a)
            own = prob.objective(a)
            if best is None or own < best[0]:
                best = (own, frame, a, res, wall)
            else:
                best = (*best[:4], best[4] + wall)
        _, frame, a, res, wall = best
        if frame is None:
            frame = min(refs, key=lambda f, a=a: refs[f].objective(a))
        dl, dq, d = refs[frame].evaluate(a)
        g = gts.get(frame)
        err = None if g is None else setup.geodesic_error(a, g)
        out[v] = AblationRow(solver, exact, v, dl, dq, d, err, wall, res.status,
                             None if res.gap is None else float(res.gap), a, frame,
                             tuple(refs["primary"].evaluate(a)))
    return out


def run_ablation(X=None, Y=None, gt: GroundTruth | str | None = None, *,
                 sym_gt: GroundTruth | str | None = None, frames: str = "best",
                 solvers: Sequence[str] = DEFAULT_SOLVERS, n_x: int = 20, n_y: int = 40,
                 k: int = 6, lam: float = 0.3, seed: int = 0, time_limit: float | None = None,
                 constraints: str = "many-to-one", setup: AblationSetup | None = None,
                 solver_options: dict[str, dict[str, Any]] | None = None,
                 **match_options: Any) -> AblationResult:
    """Table 3: minimise Dis_l, Dis_q, Dis and Dis(|φ|) with each solver; measure on Dis.

    Parameters
    ----------
    X, Y : str, Path or mesh, optional
        The shapes (not needed when ``setup`` is given).
    gt : GroundTruth or str, optional
        Ground truth (``"identity"`` or ``"X.vts,Y.vts"``) for the geodesic error column.
    sym_gt : GroundTruth or str, optional
        Mirrored ground truth (``"X.vts,Y.sym.vts"``): the error of rows measured in the
        symmetric frame. Without it those rows have no error (``None``).
    frames : {"best", "primary"}
        Measure each row in the frame that fits it, or all in the primary frame (see the
        module docstring).
    solvers : sequence of str
        Registered solvers; exact ones are warm-started (see the module docstring).
    n_x, n_y, k, lam, seed, constraints
        As for :func:`~qapcorr.correspondence.pipeline.match_shapes`.
    time_limit : float, optional
        Seconds per IQP.
    setup : AblationSetup, optional
        A prepared :func:`primary_problems` result (reused instead of running the pipeline).
    solver_options : dict, optional
        ``{solver: {option: value}}`` passed on to :func:`qapcorr.solve`.
    **match_options
        Further :func:`primary_problems` options.

    Returns
    -------
    AblationResult
    """
    checked = _check_solvers(solvers)
    if frames not in FRAMES:
        raise ValueError(f"frames must be one of {', '.join(FRAMES)}, got {frames!r}")
    if time_limit is not None and not (float(time_limit) > 0):
        raise ValueError(f"time limit must be > 0 seconds, got {time_limit}")
    if setup is None:
        if X is None or Y is None:
            raise ValueError("run_ablation needs the two shapes or a prepared setup")
        setup = primary_problems(X, Y, n_x=n_x, n_y=n_y, k=k, lam=lam, seed=seed,
                                 constraints=constraints, **match_options)
    lam = setup.lam
    g = setup.ground_truth(gt)
    gs = setup.ground_truth(sym_gt)
    # a mirrored map scored against the direct ground truth would read as a failure
    gts = {"primary": g, "symmetric": gs}
    rows: list[AblationRow] = []
    for name, exact in checked:
        opts = (solver_options or {}).get(name, {})
        by_variant = _solve_variants(setup, name, exact, VARIANTS, lam, time_limit, seed, gts,
                                     opts, frames)
        rows.extend(by_variant[v] for v in VARIANTS)
    mp = setup.match.params
    params = dict(x=mp["x"], y=mp["y"], n_x=setup.problem.n_x, n_y=setup.problem.n_y,
                  k=mp["k"], lam=lam, seed=mp["seed"], constraints=setup.problem.constraints.name,
                  signs=list(setup.signs),
                  signs_sym=None if setup.signs_sym is None else list(setup.signs_sym),
                  frames=frames, solvers=[s for s, _ in checked], time_limit=time_limit,
                  gt=None if g is None else (g.name or "given"),
                  sym_gt=None if gs is None else (gs.name or "given"))
    floor = None if g is None else setup.sampling_floor(g)
    return AblationResult(rows, params, floor)


def lambda_sweep_rows(setup: AblationSetup, lams: Sequence[float], *,
                      solver: str = "pruned-milp", gt: GroundTruth | str | None = None,
                      time_limit: float | None = None, seed: int = 0,
                      options: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Minimise ``Dis`` at each λ; rows in the format of :func:`qapcorr.viz.figures.lambda_sweep`.

    Each row has ``instance``, ``preset`` (the solver), ``variant`` (``"combined"``), ``lam``,
    ``Dis_l``, ``Dis_q``, ``Dis`` (``Dis_l + λ·Dis_q`` at the row's own λ), ``status``,
    ``time_s`` and, with ground truth, ``error`` and ``error_metric``.
    """
    from ..solvers import solve

    _check_solvers([solver])
    g = setup.ground_truth(gt)
    out = []
    for lam in lams:
        prob = setup.problem.with_(lam=float(lam))
        t0 = time.perf_counter()
        res = solve(prob, solver, time_limit=time_limit, seed=seed, **(options or {}))
        wall = time.perf_counter() - t0
        if res.assignment is None:
            raise RuntimeError(f"solver {solver!r} found no feasible assignment at λ={lam}")
        a = np.asarray(res.assignment, dtype=np.int64)
        dl, dq, d = prob.evaluate(a)
        row = {"instance": setup.problem.name.rsplit(":", 1)[0], "preset": solver,
               "variant": "combined", "lam": float(lam), "Dis_l": dl, "Dis_q": dq, "Dis": d,
               "status": res.status, "time_s": wall}
        if g is not None:
            row["error"] = setup.geodesic_error(a, g)
            row["error_metric"] = "geodesic, √area"
        out.append(row)
    return out
