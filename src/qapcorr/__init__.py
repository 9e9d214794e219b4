"""qapcorr: shape correspondence as an integer quadratic program.

The pipeline, as data flows: shapes -> costs -> problem -> solvers -> results.

>>> import qapcorr
>>> from qapcorr.data import qaplib_path
>>> p = qapcorr.read_qaplib(qaplib_path("chr12a"))   # a bundled QAPLIB instance
>>> r = qapcorr.solve(p, time_limit=60)              # solver="auto": picked from the problem
>>> r.solver, r.status, r.objective
('auto->tabu+bnb', 'optimal', 9552.0)
"""

from ._version import __version__ as __version__
from .core.constraints import Bijective, ConstraintSet, Injective, ManyToOne, get_constraints
from .core.pairwise import DenseLawler, KoopmansBeckmann, MetricDistortion, PairwiseCost
from .core.problem import QAPProblem
from .core.result import Result
from .io.presets import list_presets, load_preset
from .io.qaplib import read_qaplib, read_sln
from .solvers import list_solvers, solve

__all__ = [
    "QAPProblem",
    "Result",
    "solve",
    "list_solvers",
    "list_presets",
    "load_preset",
    "read_qaplib",
    "read_sln",
    "ConstraintSet",
    "Bijective",
    "ManyToOne",
    "Injective",
    "get_constraints",
    "PairwiseCost",
    "DenseLawler",
    "KoopmansBeckmann",
    "MetricDistortion",
    "match_shapes",
    "match_partial",
    "MatchConfig",
]


def __getattr__(name):
    # The shape pipeline pulls in trimesh, potpourri3d and scikit-learn: import it on demand.
    if name in ("match_shapes", "match_partial", "MatchConfig"):
        from . import correspondence

        return getattr(correspondence, name)
    raise AttributeError(f"module 'qapcorr' has no attribute {name!r}")
