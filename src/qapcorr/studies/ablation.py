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
:func:`qapcorr.match_shapes` -- :func:`primary_problems` runs the same stage functions with the
same :class:`~qapcorr.correspondence.config.MatchConfig` -- and every problem comes from the
pair's :class:`~qapcorr.correspondence.pair.PairProblems`, the object the pipeline builds its
own IQPs from.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.problem import QAPProblem
from ..correspondence.config import MatchConfig
from ..correspondence.evaluation import (
    GroundTruth,
    pair_errors,
    parse_ground_truth,
    sampling_floor,
)
from ..correspondence.pair import PairProblems
from ..correspondence.pipeline import check_sample_counts, prepare_pair, sign_stage
from ..correspondence.sequences import SignChoice
from ..progress import Stages
from ..shapes.prepare import ShapeData, as_mesh
from .ablation_table import VARIANT_LABELS, VARIANTS, AblationResult, AblationRow

__all__ = [
    "DEFAULT_SOLVERS",
    "AblationSetup",
    "primary_problems",
    "run_ablation",
    "lambda_sweep_rows",
]

#: One exact solver and the three relaxations.
DEFAULT_SOLVERS: tuple[str, ...] = ("pruned-milp", "frank-wolfe", "spectral", "lp")

#: Order in which the variants are solved (the warm starts need the easy ones first).
_SOLVE_ORDER: tuple[str, ...] = ("Dis_l", "abs", "Dis", "Dis_q")

#: How rows are measured (see "Frames" in the module docstring).
FRAMES: tuple[str, ...] = ("best", "primary")

#: Variants whose objective depends on the sign sequence (minimised in every frame).
_SIGNED: frozenset[str] = frozenset({"Dis", "Dis_l"})


# ----------------------------------------------------------------------------- setup
@dataclass(eq=False)
class AblationSetup:
    """The primary alignment's problems and what is needed to score assignments.

    Attributes
    ----------
    pair : PairProblems
        The pair's problems (every problem below is one of them).
    x, y : ShapeData
        The prepared shapes.
    choices : list of SignChoice
        The sign sequences the pipeline would solve, ``primary`` first.
    config : MatchConfig
        The settings (what :func:`qapcorr.match_shapes` would run with).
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

    pair: PairProblems
    x: ShapeData
    y: ShapeData
    choices: list[SignChoice]
    config: MatchConfig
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
        return parse_ground_truth(gt, self.x.mesh, self.y.mesh)

    def geodesic_error(self, assignment, gt: GroundTruth) -> float:
        """Mean Eq. 30 error of ``assignment`` (index into the Y samples), in units of √area."""
        a = np.asarray(assignment, dtype=np.int64)
        e = pair_errors(self.rows, self.y_samples[a], gt)
        return float(np.nanmean(e)) / self.unit

    def sampling_floor(self, gt: GroundTruth) -> float:
        """Lowest error any assignment to these samples can reach (units of √area)."""
        return sampling_floor(self.rows, self.y_samples, gt) / self.unit


def primary_problems(X, Y, config: MatchConfig | None = None, **overrides: Any
                     ) -> AblationSetup:
    """The IQPs of the primary (and symmetric) alignment of :func:`qapcorr.match_shapes`.

    Stages 1--4 of the pipeline (:func:`~qapcorr.correspondence.pipeline.prepare_pair`,
    :func:`~qapcorr.correspondence.sequences.choose_sequences`), then the problems from the
    pair's :class:`~qapcorr.correspondence.pair.PairProblems` -- the same problems the pipeline
    solves with the same settings. No IQP is solved here.

    Parameters
    ----------
    X, Y : str, Path or mesh
        As for :func:`qapcorr.match_shapes`.
    config : MatchConfig, optional
        The settings; ``descriptor`` must stay ``"eig"`` (the ablation compares it with ``|φ|``).
    **overrides
        Settings over ``config`` (``n_x``, ``n_y``, ``k``, ``lam``, ``seed``, ``metric``,
        ``constraints``, ``n_coarse``, ``laplacian``, ``scale``...).

    Returns
    -------
    AblationSetup
    """
    for key in ("descriptor", "solver"):
        if key in overrides:
            raise ValueError(f"primary_problems: {key!r} is fixed by the ablation")
    cfg = MatchConfig.resolve(config, **overrides)
    if cfg.descriptor != "eig":
        raise ValueError("primary_problems: the ablation needs descriptor='eig'")
    st = Stages("ablation", progress=cfg.progress)
    with st.stage("load"):
        mx, my = as_mesh(X, "X"), as_mesh(Y, "Y")
    check_sample_counts(mx, my, cfg)
    with st.stage("prepare", label="stages 1-3 (LBO, geodesics, FPS)"):
        sx, sy = prepare_pair(mx, my, cfg)
    with st.stage("signs", label="sign sequences"):
        _, choices = sign_stage(sx, sy, cfg, signed=True)
        pair = PairProblems.from_shapes(sx, sy, n_x=cfg.n_x, n_y=cfg.n_y, k=cfg.k,
                                        metric=cfg.metric)
    st.close()
    sym = next((c for c in choices if c.kind == "symmetric"), None)
    problems = {}
    for name, desc, c in (("eig", "eig", choices[0]), ("abs", "abs", choices[0]),
                          ("sym", "eig", sym)):
        if c is None:
            continue
        problems[name] = pair.problem(c.signs if desc == "eig" else None, desc, cfg.lam,
                                      constraints=cfg.constraints, name=f"{pair.name}:{name}",
                                      perm=c.perm)
    rows = np.asarray(sx.samples.distances[:cfg.n_x], dtype=np.float64)
    return AblationSetup(pair, sx, sy, choices, cfg, tuple(choices[0].signs), problems["eig"],
                         problems["abs"], rows, pair.samples_y, sx.sqrt_area,
                         None if sym is None else tuple(sym.signs), problems.get("sym"))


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
                 solvers: Sequence[str] = DEFAULT_SOLVERS, time_limit: float | None = None,
                 setup: AblationSetup | None = None,
                 solver_options: dict[str, dict[str, Any]] | None = None,
                 config: MatchConfig | None = None, **overrides: Any) -> AblationResult:
    """Table 3: minimise Dis_l, Dis_q, Dis and Dis(``|φ|``) with each solver; measure on Dis.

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
    time_limit : float, optional
        Seconds per IQP.
    setup : AblationSetup, optional
        A prepared :func:`primary_problems` result (reused instead of running the pipeline).
    solver_options : dict, optional
        ``{solver: {option: value}}`` passed on to :func:`qapcorr.solve`.
    config : MatchConfig, optional
        Pipeline settings for :func:`primary_problems` (``n_x``, ``n_y``, ``k``, ``lam``,
        ``seed``, ``constraints``...); the default is :func:`qapcorr.match_shapes`'.
    **overrides
        Settings over ``config``.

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
        setup = primary_problems(X, Y, config, **overrides)
    lam = setup.lam
    g = setup.ground_truth(gt)
    gs = setup.ground_truth(sym_gt)
    # a mirrored map scored against the direct ground truth would read as a failure
    gts = {"primary": g, "symmetric": gs}
    rows: list[AblationRow] = []
    for name, exact in checked:
        opts = (solver_options or {}).get(name, {})
        by_variant = _solve_variants(setup, name, exact, VARIANTS, lam, time_limit,
                                     setup.config.seed, gts,
                                     opts, frames)
        rows.extend(by_variant[v] for v in VARIANTS)
    cfg = setup.config
    params = dict(x=setup.x.mesh.name, y=setup.y.mesh.name, n_x=setup.problem.n_x,
                  n_y=setup.problem.n_y, k=cfg.k, lam=lam, seed=cfg.seed,
                  constraints=setup.problem.constraints.name,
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
