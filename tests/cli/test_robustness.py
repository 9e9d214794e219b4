"""``qapcorr robustness``: bad input (one line, exit 2) and one small run on the bundled wolf."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from qapcorr.cli import main
from qapcorr.commands.demo import demo_paths

WOLF0, WOLF1 = (str(p) for p in demo_paths())
# the paper's method: these test the study's machinery, which is the same for every method
SMALL = ["--n-x", "6", "--n-y", "12", "--n-coarse", "60", "--time-limit", "10", "--methods",
         "paper"]


@pytest.mark.parametrize("args, needle", [
    (["missing.off"], "no such mesh file: missing.off"),
    ([WOLF0, "--pose", "missing.off"], "no such mesh file: missing.off"),
    ([WOLF0, "--transforms", "twirl"], "unknown transformation 'twirl'"),
    ([WOLF0, "--transforms", "holes,,noise"], "--transforms must be a comma-separated list"),
    ([WOLF0, "--strengths", "0"], "strength must be in 1..5, got 0"),
    ([WOLF0, "--strengths", "one"], "--strengths must be integers in 1..5, got 'one'"),
    ([WOLF0, "--methods", "gmds"], "unknown method 'gmds'"),
    ([WOLF0, "--transforms", "isometry"], "isometry needs --pose"),
    ([WOLF0, "--n-x", "0"], "n_x must be >= 1, got 0"),
    ([WOLF0, "--jobs", "0"], "n_jobs must be a positive int or -1 (all cores), got 0"),
])
def test_bad_input_one_line_exit_2(args, needle, capsys):
    code = main(["robustness", *args])
    err = capsys.readouterr()
    assert code == 2
    lines = err.err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err.err
    assert "Traceback" not in err.err and err.out == ""


def test_bad_input_subprocess():
    r = subprocess.run([sys.executable, "-m", "qapcorr", "robustness", WOLF0, "--strengths",
                        "6"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "strength must be in 1..5, got 6" in lines[0], r.stderr


def test_small_run_prints_the_table(capsys):
    code = main(["robustness", WOLF0, "--transforms", "holes,global-scale", "--strengths",
                 "1,2", "--no-dense", *SMALL])
    out = capsys.readouterr()
    assert code == 0, out.err
    lines = out.out.splitlines()
    assert "| method | transformation | 1 | ≤ 2 | ≤ 3 | ≤ 4 | ≤ 5 |" in lines
    rows = {tuple(c.strip() for c in line.split("|")[1:3]) for line in lines
            if line.startswith("| paper")}
    assert rows == {("paper", "holes"), ("paper", "global-scale"), ("paper", "average")}
    assert out.err.count("paper holes") == 2  # a progress line per cell


@pytest.mark.slow
def test_json_run_with_pose_and_dense(capsys):
    code = main(["robustness", WOLF0, "--pose", WOLF1, "--transforms", "isometry",
                 "--strengths", "5", "--json", *SMALL])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    (cell,) = out["cells"]
    assert cell["transform"] == "isometry" and cell["dense_error"] is not None
    assert out["tables"]["error"][0]["≤ 5"] == pytest.approx(cell["error"])


# --------------------------------------------------------------------------- dask, the log
SMALL_CONFIG = dict(n_x=6, n_y=12, n_coarse=60, time_limit=10.0, progress=False)


@pytest.fixture(scope="module")
def cluster():
    """Two one-thread worker processes, as the sweep's dask test (joblib runs a one-worker
    cluster's calls in this process, not through the scheduler)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


def _same_cells(a: list[dict], b: list[dict]) -> None:
    assert [(c["key"], c["transform"], c["strength"], c["method"], c["status"]) for c in a] == \
        [(c["key"], c["transform"], c["strength"], c["method"], c["status"]) for c in b]
    assert [c["error"] for c in a] == pytest.approx([c["error"] for c in b], rel=1e-9)


@pytest.mark.slow
def test_cells_run_on_dask_and_resume_from_the_log(cluster, tmp_path):
    import distributed

    from qapcorr.correspondence.config import MatchConfig
    from qapcorr.shapes.mesh import load_mesh
    from qapcorr.studies.robustness import run_cells

    null = load_mesh(WOLF0)
    kw = dict(config=MatchConfig(**SMALL_CONFIG), dense=False)
    here = run_cells(null, ["holes", "global-scale"], [1], ["paper"], **kw)
    log = tmp_path / "runs" / "cells.jsonl"  # its folder is created
    with distributed.Client(cluster) as client:
        with distributed.get_task_stream(client) as stream:
            on_dask = run_cells(null, ["holes", "global-scale"], [1], ["paper"],
                                client=client, log=log, **kw)
    # the cells ran in the workers, through the scheduler (the stream is read on exit)
    assert len(stream.data) >= 2
    _same_cells(on_dask, here)
    assert len(log.read_text().splitlines()) == 2
    # Resume: a larger grid runs only its new cells; the logged ones come back as they were.
    new = []
    grown = run_cells(null, ["holes", "global-scale"], [1], ["paper", "wide-switch"],
                      log=log, on_cell=new.append, **kw)
    assert sorted((c["method"], c["transform"]) for c in new) == [
        ("wide-switch", "global-scale"), ("wide-switch", "holes")]
    _same_cells(grown[:2], on_dask)
    assert len(log.read_text().splitlines()) == 4
    # Another setting is another cell: nothing of the log is reused for it.
    other = run_cells(null, ["holes"], [1], ["paper"], log=log, on_cell=new.append,
                      config=MatchConfig(**{**SMALL_CONFIG, "lam": 0.2}), dense=False)
    assert other[0]["key"] not in {c["key"] for c in grown} and len(new) == 3


@pytest.mark.slow
def test_cli_dask_address_and_log(cluster, tmp_path, capsys):
    log = tmp_path / "cells.jsonl"
    args = ["robustness", WOLF0, "--transforms", "holes,global-scale", "--strengths", "1",
            "--no-dense", "--log", str(log), "--json", *SMALL]
    assert main([*args, "--dask", cluster.scheduler_address]) == 0
    first = capsys.readouterr()
    cells = json.loads(first.out)["cells"]
    assert len(cells) == 2 and first.err.count("paper ") == 2  # a progress line per cell
    # the same command again: the cells come from the log, nothing runs
    assert main(args) == 0
    again = capsys.readouterr()
    assert json.loads(again.out)["cells"] == cells and "paper " not in again.err


@pytest.mark.parametrize("args, needle", [
    (["--jobs", "2", "--dask", "tcp://127.0.0.1:8786"], "give --jobs or --dask, not both"),
    (["--log", "."], "is a folder, not a JSON-lines file"),
])
def test_bad_dask_and_log_options(args, needle, capsys):
    code = main(["robustness", WOLF0, "--transforms", "holes", "--strengths", "1", *args])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
