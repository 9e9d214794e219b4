"""Determinism: the same inputs and ``seed`` give the same output, for every registered solver.

"The same output" is the assignment and the whole JSON of the result minus its timing fields
(``time_s`` and any ``*_s`` / ``*_seconds`` / ``*_time`` entry), compared across two runs in one
process and across two ``qapcorr solve --json`` subprocesses (which must also agree with the
in-process result). Solvers are taken from :func:`qapcorr.list_solvers`, so new ones (the
relaxations, randomised or not) are covered when they are registered; a solver with a
``restarts`` option is also run with random restarts on, where the seed matters most.
"""

from __future__ import annotations

import inspect
import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

import qapcorr

from ..conftest import random_problem

SOLVERS = qapcorr.list_solvers()
SEED = 7
TIMING = re.compile(r"(^time_s$|_s$|_seconds$|_time$)")


def instance_for(info):
    """A small instance the solver supports, big enough for its search to make choices."""
    if "metric" in info.forms and "many-to-one" in info.constraints:
        return random_problem("metric", "many-to-one", 4, 6, seed=11)
    form = "koopmans-beckmann" if "koopmans-beckmann" in info.forms else sorted(info.forms)[0]
    cons = sorted(info.constraints)[0]
    n_x, n_y = {"bijective": (5, 5), "injective": (4, 6)}.get(cons, (4, 6))
    return random_problem(form, cons, n_x, n_y, seed=11)


def configs(info) -> list[dict]:
    """Default options, plus random restarts when the solver has them."""
    params = inspect.signature(info.load()).parameters
    out = [{}]
    if "restarts" in params:
        out.append({"restarts": 3})
    return out


def without_timing(value):
    """``value`` with every timing entry removed, recursively."""
    if isinstance(value, dict):
        return {k: without_timing(v) for k, v in value.items() if not TIMING.search(str(k))}
    if isinstance(value, list):
        return [without_timing(v) for v in value]
    return value


def canonical(result) -> str:
    return json.dumps(without_timing(result.to_dict()), sort_keys=True)


def test_timing_filter_keeps_everything_else():
    d = {"time_s": 1.0, "options": {"time_limit": 5, "seed": 1}, "extra": {"lp_seconds": 2,
         "prune_s": 3, "nodes": 4}, "objective": 2.5}
    assert without_timing(d) == {"options": {"time_limit": 5, "seed": 1}, "extra": {"nodes": 4},
                                 "objective": 2.5}


CASES = [pytest.param(info, opts, id=f"{info.name}-{'-'.join(map(str, opts.items())) or 'default'}")
         for info in SOLVERS for opts in configs(info)]


_FIRST: dict = {}


def first_run(info, opts):
    """The first in-process result of a configuration (shared by both tests)."""
    key = (info.name, json.dumps(opts, sort_keys=True))
    if key not in _FIRST:
        _FIRST[key] = qapcorr.solve(instance_for(info), info.name, seed=SEED, **opts)
    return _FIRST[key]


@pytest.mark.parametrize("info,opts", CASES)
def test_same_seed_same_output_in_process(info, opts):
    first = first_run(info, opts)
    again = qapcorr.solve(instance_for(info), info.name, seed=SEED, **opts)
    assert first.assignment is not None
    assert again.assignment.tolist() == first.assignment.tolist()
    assert canonical(again) == canonical(first)


# ---- two CLI subprocesses per solver, four at a time
def _cli(path, name: str):
    return subprocess.run([sys.executable, "-m", "qapcorr", "solve", str(path), "--solver", name,
                           "--seed", str(SEED), "--json"],
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("determinism")
    paths = {info.name: instance_for(info).save(root / f"{info.name}.npz") for info in SOLVERS}
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {name: [pool.submit(_cli, path, name) for _ in range(2)]
                   for name, path in paths.items()}
        return {name: [f.result() for f in fs] for name, fs in futures.items()}


@pytest.mark.parametrize("info", SOLVERS, ids=[s.name for s in SOLVERS])
@pytest.mark.slow
def test_same_seed_same_output_across_cli_runs(info, cli_runs):
    procs = cli_runs[info.name]
    for proc in procs:
        assert proc.returncode == 0, proc.stderr
    first, second = (without_timing(json.loads(proc.stdout)) for proc in procs)
    assert first == second
    # ... and the same as the API gives in this process
    r = without_timing(first_run(info, {}).to_dict())
    assert {k: r[k] for k in first if k in r} == {k: v for k, v in first.items() if k in r}
    assert first["assignment"] == r["assignment"]
