"""``qapcorr robustness``: bad input (one line, exit 2) and one small run on the bundled wolf."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from qapcorr.cli import main
from qapcorr.commands.demo import demo_paths

WOLF0, WOLF1 = (str(p) for p in demo_paths())
SMALL = ["--n-x", "6", "--n-y", "12", "--n-coarse", "60", "--time-limit", "10"]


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
            if line.startswith("| default")}
    assert rows == {("default", "holes"), ("default", "global-scale"), ("default", "average")}
    assert out.err.count("default holes") == 2  # a progress line per cell


@pytest.mark.slow
def test_json_run_with_pose_and_dense(capsys):
    code = main(["robustness", WOLF0, "--pose", WOLF1, "--transforms", "isometry",
                 "--strengths", "5", "--json", *SMALL])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    (cell,) = out["cells"]
    assert cell["transform"] == "isometry" and cell["dense_error"] is not None
    assert out["tables"]["error"][0]["≤ 5"] == pytest.approx(cell["error"])
