"""Every setting of the shape pipeline, its default and its validation, in one place.

:func:`qapcorr.match_shapes`, the ablation, the sweeps' ``mesh-pair`` kind and the CLI all read
:class:`MatchConfig`; nothing else states a default. Building one validates it, so a bad value
fails before any expensive stage.

>>> from qapcorr.correspondence.config import MatchConfig
>>> cfg = MatchConfig(lam=0.2)
>>> cfg.with_(n_y=60).n_y, cfg.lam
(60, 0.2)
>>> MatchConfig(n_x=0)
Traceback (most recent call last):
...
ValueError: n_x must be >= 1, got 0
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.checks import check_int, check_positive, check_time_limit
from ..core.problem import DEFAULT_LAM, VARIANTS
from ..registry import did_you_mean
from .switching import SWITCH_GAP

__all__ = ["MatchConfig", "SIGN_RANKS"]

#: How sign sequences are ranked (:func:`qapcorr.correspondence.signs.estimate_sign_sequences`).
SIGN_RANKS = ("consistency", "vote")
#: Seconds per IQP by default. The pruned MILP proves most pair problems in well under a
#: second; where the descriptors barely discriminate (few labels pruned) the proof can take
#: minutes while the incumbent found in the first seconds does not change (benchmarks/README.md,
#: dense.py), so a match returns in bounded time and says so: status ``time_limit``, with the
#: dual bound. ``time_limit=None`` (CLI ``--time-limit inf``) waits for the proof.
IQP_TIME_LIMIT = 10.0

#: Seconds per IQP of the extra hypotheses (``MatchConfig.hypothesis_time_limit``).
HYPOTHESIS_TIME_LIMIT = 2.0

#: Seconds for a whole verified match by default (``MatchConfig.time_budget``).
TIME_BUDGET = 60.0

#: Fields that do not change the result: left out of :meth:`MatchConfig.params`.
_RUN_ONLY = frozenset({"cache", "progress"})


@dataclass(frozen=True)
class MatchConfig:
    """Settings of :func:`qapcorr.match_shapes`, grouped by stage.

    Sampling and descriptors (stages 1--3)
        n_x, n_y : int
            Matching samples on X and Y (FPS). ``many-to-one``/``injective`` want
            ``n_y >= n_x``.
        k : int
            Non-constant eigenfunctions in the descriptor (paper: 5--10).
        descriptor : {"eig", "abs", "hks", "wks"}
            Pointwise descriptor; only ``"eig"`` depends on the sign sequences.
        metric : {"heat", "fmm", "exact", "commute", "diffusion"}
            Distances ``D_X``, ``D_Y`` between the samples.
        laplacian : {"robust", "cotan", "graph"}
            The Laplace--Beltrami discretisation (:data:`qapcorr.shapes.spectral.LAPLACIANS`).
        despike : bool
            Move spikes (isolated vertices far off the surface: scanner outliers, shot noise)
            to their neighbours' centroid before anything is computed
            (:func:`qapcorr.shapes.spikes.despike`); a mesh without spikes is left as it is.
        scale : {"area", "diameter", "mean-distance"}
            Scale normalisation; errors are reported in units of √area(X) whatever the choice.
        n_coarse : int
            ``N₁``, coarse samples for the sign estimation (paper: 1000).
        seed : int
            FPS starts (independent draws for X and Y), Lanczos start vectors, k-means.
        workers : {None, 1, 2}
            Processes for stages 1--3; None: 2 only on large meshes with two CPUs free.
        cache : bool
            Reuse stages 1--3 from the on-disk cache (:mod:`qapcorr.shapes.cache`).
    Sign sequences (stage 4)
        n_clusters : int
            ``J``, clusters of the sign estimation (paper: 50).
        sign_rank : {"consistency", "vote"}
            How the estimated sign sequences are ranked (:mod:`~qapcorr.correspondence.signs`).
        switch_gap : float
            Eigenfunctions whose eigenvalues are this close (relative) may switch order between
            the shapes; their orders are searched with the signs (0 disables;
            :mod:`qapcorr.correspondence.switching`).
        symmetries : int, optional
            Sign sequences (alignments) to keep; None chooses by support.
    The IQP (stage 5)
        lam : float
            λ of Eq. 11.
        constraints : {"many-to-one", "injective", "bijective"}
            How often a sample of Y may be matched (:mod:`qapcorr.core.constraints`).
        variant : {"combined", "linear", "quadratic"}
            The cost minimised: Eq. 11 as is, ``λ = 0`` or ``b = 0`` (the ablation's rows).
        solver : str
            Registered solver (:func:`qapcorr.list_solvers`); ``auto`` runs ``pruned-milp``
            on the pipeline's IQPs (:mod:`qapcorr.solvers.auto`, rule ``shape``).
        time_limit : float, optional
            Seconds per IQP (:data:`IQP_TIME_LIMIT` by default; None or ``inf``: until proven).
            A hit limit returns the incumbent with its dual bound (status ``time_limit``).
        solver_options : dict, optional
            Extra options for :func:`qapcorr.solve`.
    Refinement (stage 6, not in the paper)
        refine : bool
            Move each matched y to the nearby vertex of Y that lowers the same objective.
        refine_radius : float
            Search radius, in covering radii of the ``n_y`` samples of Y.
    Hypotheses and their verification (not in the paper)
        verify : bool
            Solve one IQP per map hypothesis (:mod:`~qapcorr.correspondence.hypotheses`: the
            sign stage's sequences, weak-sign flips, eigenfunction orders, a sign-free
            descriptor), extend each to a dense map and keep the most plausible
            orientation-preserving map as ``primary`` and the most plausible reversing one as
            ``symmetric`` (:mod:`~qapcorr.correspondence.verify`). False: the paper's
            pipeline, one IQP per kept sign sequence, labelled by orientation.
        hypothesis_time_limit : float
            Seconds per IQP of the hypotheses beyond the sign stage's own (at most
            ``time_limit``): their incumbent seeds a dense map, their proof is reported.
        time_budget : float, optional
            Seconds for the whole match (:mod:`~qapcorr.correspondence.budget`): when it runs
            short the IQPs get shorter limits and hypotheses are cut (reported), never the
            preparation or the sign stage. None: no budget.
    Dense map (stage 7, not in the paper)
        dense : bool
            Extend every alignment to a map from every vertex of X (``Alignment.dense``, file
            numbering; :mod:`~qapcorr.correspondence.dense`). With ``verify`` the kept
            alignments always have one (the verification computes them).
        dense_method : str
            How: ``"landmarks"``, ``"landmarks2"``, ``"zoomout"``, ``"landmarks2+zoomout"``,
            ``"oriented"``, ``"bijective"`` or ``"shells"`` (:data:`~qapcorr.correspondence.dense.
            DENSE_METHODS`; the default is the best on the shared pairs, benchmarks/README.md).
        dense_k : int
            Eigenfunctions ZoomOut ends with (computed in this stage).
        shells_k : int
            The last shell's basis size of ``"shells"`` (X's eigenfunctions; Y's shell uses 8
            more, smoothly weighted); the first is :data:`~qapcorr.correspondence.dense.
            SHELLS_K_MIN`.
        dense_landmarks : int
            Landmarks of the second round (``landmarks2``): the first coarse FPS samples of X.
    Display
        progress : bool, optional
            A progress bar on stderr; None: only on a terminal.
    """

    n_x: int = 20
    n_y: int = 40
    k: int = 6
    lam: float = DEFAULT_LAM
    descriptor: str = "eig"
    metric: str = "heat"
    solver: str = "auto"
    constraints: str = "many-to-one"
    variant: str = "combined"
    symmetries: int | None = None
    seed: int = 0
    time_limit: float | None = IQP_TIME_LIMIT
    solver_options: dict[str, Any] | None = None
    n_coarse: int = 1000
    n_clusters: int = 50
    laplacian: str = "robust"
    despike: bool = True
    scale: str = "area"
    sign_rank: str = "consistency"
    switch_gap: float = SWITCH_GAP
    refine: bool = True
    refine_radius: float = 1.0
    verify: bool = True
    hypothesis_time_limit: float = HYPOTHESIS_TIME_LIMIT
    time_budget: float | None = TIME_BUDGET
    dense: bool = False
    dense_method: str = "shells"
    dense_k: int = 60
    shells_k: int = 150
    dense_landmarks: int = 100
    workers: int | None = None
    cache: bool = True
    progress: bool | None = None

    def __post_init__(self):
        for name, lo in (("n_x", 1), ("n_y", 1), ("k", 1), ("n_coarse", 2), ("n_clusters", 1),
                         ("seed", 0), ("dense_landmarks", 1)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), lo))
        if self.symmetries is not None:
            object.__setattr__(self, "symmetries", check_int("symmetries", self.symmetries, 1))
        for name in ("refine", "cache", "dense", "despike", "verify"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")
        if self.progress is not None and not isinstance(self.progress, bool | np.bool_):
            raise TypeError(f"progress must be a bool or None, got {self.progress!r}")
        check_positive("refine_radius", self.refine_radius)
        object.__setattr__(self, "hypothesis_time_limit",
                           check_time_limit(self.hypothesis_time_limit,
                                            "hypothesis_time_limit"))
        object.__setattr__(self, "time_budget", check_time_limit(self.time_budget,
                                                                 "time_budget"))
        _number("lam", self.lam)
        _number("switch_gap", self.switch_gap)
        if not 0 <= self.switch_gap < 1:
            raise ValueError(f"switch_gap must be in [0, 1), got {self.switch_gap}")
        if self.lam < 0:
            raise ValueError(f"lam must be >= 0, got {self.lam}")
        if self.time_limit is not None:
            object.__setattr__(self, "time_limit", check_time_limit(self.time_limit))
        if self.solver_options is not None and not isinstance(self.solver_options, dict):
            raise TypeError("solver_options must be a dict, got "
                            f"{type(self.solver_options).__name__}")
        _choice("variant", self.variant, VARIANTS)
        _choice("sign_rank", self.sign_rank, SIGN_RANKS)
        self._check_dense()
        self._check_names()

    def _check_dense(self) -> None:
        from .dense import DENSE_METHODS, SHELLS_K_MIN, ZOOMOUT_K0  # light: numpy, scipy

        _choice("dense_method", self.dense_method, DENSE_METHODS)
        object.__setattr__(self, "dense_k", check_int("dense_k", self.dense_k, ZOOMOUT_K0 + 1))
        object.__setattr__(self, "shells_k", check_int("shells_k", self.shells_k,
                                                       SHELLS_K_MIN))

    def _check_names(self) -> None:
        # Function-level imports: the CLI builds its parser from the defaults above without
        # loading the mesh stack (trimesh, potpourri3d) that these registries live beside.
        from ..core.constraints import get_constraints
        from ..shapes.descriptors import get_descriptor
        from ..shapes.distances import get_metric
        from ..shapes.prepare import check_scale, check_workers
        from ..shapes.spectral import LAPLACIANS
        from ..solvers import get_solver

        check_workers(self.workers)
        get_descriptor(self.descriptor)
        get_metric(self.metric)
        LAPLACIANS.get(self.laplacian)
        check_scale(self.scale)
        get_solver(self.solver)
        get_constraints(self.constraints).check_shape(self.n_x, self.n_y)

    def with_(self, **overrides: Any) -> MatchConfig:
        """A copy with ``overrides`` (validated); unknown keys are a ``ValueError``."""
        known = [f.name for f in dataclasses.fields(self)]
        for key in overrides:
            if key not in known:
                raise ValueError(f"unknown match setting {key!r}{did_you_mean(key, known)} "
                                 f"(known: {', '.join(known)})")
        return dataclasses.replace(self, **overrides) if overrides else self

    def params(self) -> dict[str, Any]:
        """The settings that change the result, as a plain dict (``MatchResult.params``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in _RUN_ONLY}

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """``{field: default}`` -- what the CLI shows as its defaults."""
        return {f.name: f.default for f in dataclasses.fields(cls)}

    @classmethod
    def resolve(cls, config: MatchConfig | None = None, **overrides: Any) -> MatchConfig:
        """``config`` (default: the defaults) with ``overrides`` applied."""
        if config is not None and not isinstance(config, cls):
            raise TypeError(f"config must be a MatchConfig, got {type(config).__name__}")
        return (config or cls()).with_(**overrides)


def _number(name: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, int | float | np.number) or not np.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")


def _choice(name: str, v, choices) -> None:
    if v not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {v!r}")
