"""Shared fixtures: the ../shared data folder (optional) and random instance builders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from qapcorr import QAPProblem

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
QAPLIB = SHARED / "qaplib"
MESHES = SHARED / "meshes"


#: Backends whose every case is slow (cvxpy builds and convexifies the dense Q; SCIP's MIQP
#: start-up): their parametrisations of the solver-wide suites go to the slow tier.
SLOW_BACKENDS = ("cvxpy", "scip")


def pytest_collection_modifyitems(config, items):
    """The slow tier: notebooks, and every case of a slow backend in the solver suites.

    Other slow tests carry ``@pytest.mark.slow`` themselves; ``python -m pytest -q`` runs
    everything, ``-m "not slow"`` is the contributors' fast tier (README, "Tests").
    """
    slow = pytest.mark.slow
    for item in items:
        if item.nodeid.endswith(".ipynb") or ".ipynb::" in item.nodeid:
            item.add_marker(slow)
        elif item.nodeid.startswith("tests/solvers/") and any(
                f"_{b}::" in item.nodeid or f"[{b}" in item.nodeid or f"-{b}]" in item.nodeid
                or f"-{b}-" in item.nodeid for b in SLOW_BACKENDS):
            item.add_marker(slow)


def require(path: Path) -> Path:
    """Skip the calling test, with the reason, when a shared data folder is absent."""
    if not path.exists():
        pytest.skip(f"shared data not available at {path} (a user's clone has no ../shared)")
    return path


@pytest.fixture
def qaplib_dir() -> Path:
    return require(QAPLIB)


@pytest.fixture
def meshes_dir() -> Path:
    return require(MESHES)


def _dist(Z: np.ndarray) -> np.ndarray:
    return np.linalg.norm(Z[:, None] - Z[None], axis=2)


def random_problem(form: str, constraints: str, n_x: int, n_y: int, seed: int,
                   lam: float = 0.5) -> QAPProblem:
    """A random instance of the given pairwise form and constraint set."""
    rng = np.random.default_rng(seed)
    b = rng.random((n_x, n_y))
    if form == "lawler":
        return QAPProblem.from_lawler(rng.random((n_x, n_y, n_x, n_y)), b, lam=lam,
                                      constraints=constraints, name=f"lawler-{seed}")
    if form == "koopmans-beckmann":
        A = rng.integers(0, 10, (n_x, n_x)).astype(float)
        B = rng.integers(0, 10, (n_y, n_y)).astype(float)
        return QAPProblem.from_koopmans_beckmann(A, B, b, lam=lam, constraints=constraints,
                                                 name=f"kb-{seed}")
    if form == "metric":
        X, Y = rng.random((n_x, 3)), rng.random((n_y, 3))
        return QAPProblem.from_metric(_dist(X), _dist(Y), b, lam=lam, constraints=constraints,
                                      name=f"metric-{seed}")
    raise ValueError(form)


#: (constraint set, n_x, n_y) of the conformance suite.
SIZES = [("bijective", 6, 6), ("many-to-one", 4, 6), ("injective", 4, 6)]
FORMS = ["lawler", "koopmans-beckmann", "metric"]


def default_sigint() -> None:
    """``preexec_fn`` for subprocesses that must react to Ctrl-C.

    A shell without job control starts background commands with SIGINT *ignored*, the ignore is
    inherited, and a Python started that way never installs its KeyboardInterrupt handler: a
    Ctrl-C test run from such a job would see its child ignore the signal.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
