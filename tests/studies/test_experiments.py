"""Sweeps, figures and reports, with real solvers (brute force and the HiGHS MILP).

The grid is small enough that every run proves optimality well inside its time limit, so the
tables of different backends must agree exactly (timings, memory and worker ids apart).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from qapcorr.core.synthetic import shape_like_instance
from qapcorr.studies.experiments import (
    COLUMN_NAMES,
    LOG_NAME,
    SweepConfig,
    comparable,
    expand_grid,
    load_config,
    read_rows,
    run_sweep,
    to_dataframe,
)
from qapcorr.studies.report import write_report
from qapcorr.viz import figures

from ..conftest import MESHES, default_sigint, require

PRESETS = ["brute", "milp-highs"]
LAMS = [0.2, 1.0]
VARIANTS = ["combined", "linear", "quadratic"]


def write_qaplib(path: Path, n: int, seed: int) -> Path:
    """A small QAPLIB .dat file (n, then A, then B)."""
    rng = np.random.default_rng(seed)
    A, B = rng.integers(0, 9, (n, n)), rng.integers(0, 9, (n, n))
    rows = [" ".join(map(str, r)) for r in (*A, *B)]
    path.write_text(f"{n}\n\n" + "\n".join(rows[:n]) + "\n\n" + "\n".join(rows[n:]) + "\n")
    return path


@pytest.fixture(scope="module")
def grid_dir(tmp_path_factory) -> Path:
    """Instance files of the test grid: a QAPLIB file and a saved problem with its truth."""
    d = tmp_path_factory.mktemp("grid")
    write_qaplib(d / "tiny5.dat", 5, seed=3)
    problem, truth = shape_like_instance(4, 5, seed=7, descriptor_noise=0.5)
    problem.save(d / "saved.npz")
    np.save(d / "saved_truth.npy", truth)
    return d


def grid_data() -> dict:
    return {
        "name": "test grid",
        "presets": PRESETS,
        "lams": LAMS,
        "variants": VARIANTS,
        "instances": [
            {"kind": "synthetic", "n_x": 4, "n_y": 6, "seed": 0, "descriptor_noise": 0.6},
            {"kind": "synthetic", "n_x": 5, "n_y": 6, "seed": 1, "descriptor_noise": 0.6},
            {"kind": "qaplib", "path": "tiny5.dat"},
            {"kind": "npz", "path": "saved.npz", "truth": "saved_truth.npy", "name": "saved"},
        ],
    }


@pytest.fixture(scope="module")
def config(grid_dir) -> SweepConfig:
    return SweepConfig.from_dict(grid_data(), base_dir=grid_dir)


@pytest.fixture(scope="module")
def local(config, tmp_path_factory) -> tuple[list[dict], Path]:
    """The reference table: every run in this process, written to a folder."""
    out = tmp_path_factory.mktemp("local")
    return run_sweep(config, out, progress=False), out


# ----------------------------------------------------------------------------- grid
def test_grid_expansion_order_and_keys(config, grid_dir, tmp_path):
    runs = expand_grid(config)
    assert len(runs) == 4 * len(PRESETS) * len(LAMS) * len(VARIANTS)
    # instances outermost, then presets, constraints, variants, λ (seeds innermost)
    first = [(r.instance_name, r.preset.name, r.variant, r.lam) for r in runs[:4]]
    assert first == [("synthetic-4x6-s0", "brute", "combined", 0.2),
                     ("synthetic-4x6-s0", "brute", "combined", 1.0),
                     ("synthetic-4x6-s0", "brute", "linear", 0.2),
                     ("synthetic-4x6-s0", "brute", "linear", 1.0)]
    assert [r.run for r in runs] == list(range(len(runs)))
    keys = [r.key for r in runs]
    assert len(set(keys)) == len(keys) and all(len(k) == 16 for k in keys)
    # Stable: the same config elsewhere (relative paths) gives the same keys.
    for f in grid_dir.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    moved = SweepConfig.from_dict(grid_data(), base_dir=tmp_path)
    assert [r.key for r in expand_grid(moved)] == keys
    # A preset's content is part of the key: another time limit makes new runs.
    data = {**grid_data(), "time_limit": 30}
    changed = expand_grid(SweepConfig.from_dict(data, base_dir=grid_dir))
    assert not set(keys) & {r.key for r in changed}


def test_config_file_relative_paths_and_defaults(grid_dir, tmp_path):
    cfg_path = grid_dir / "sweep.toml"
    cfg_path.write_text('presets = ["brute"]\n[[instances]]\nkind = "qaplib"\n'
                        'path = "tiny5.dat"\n[[instances]]\nkind = "qaplib"\npath = "chr12a"\n')
    cfg = load_config(cfg_path)
    assert cfg.names == ("tiny5", "chr12a")  # a bare name is a bundled instance
    assert cfg.lams == (None,) and cfg.variants == ("combined",) and cfg.seeds == (0,)
    assert Path(cfg.resolved[0]["path"]) == (grid_dir / "tiny5.dat").resolve()


@pytest.mark.parametrize("change,exc,needle", [
    ({"lamz": [1]}, ValueError, "did you mean 'lams'"),
    ({"instances": []}, ValueError, "non-empty list"),
    ({"presets": ["milp-hihgs"]}, ValueError, "did you mean 'milp-highs'"),
    ({"lams": [-1]}, ValueError, "λ must be a finite number >= 0"),
    ({"lams": [0.5, 0.5]}, ValueError, "lists a value twice"),
    ({"variants": ["quadratik"]}, ValueError, "did you mean 'quadratic'"),
    ({"constraints": ["bijective"]}, ValueError, "bijective constraints need n_x == n_y"),
    ({"time_limit": 0}, ValueError, "time_limit must be > 0"),
    ({"seeds": [1.5]}, TypeError, "seeds[0] must be int"),
    ({"instances": [{"kind": "synthetc", "n_x": 3, "n_y": 4}]}, ValueError,
     "did you mean 'synthetic'"),
    ({"instances": [{"kind": "synthetic", "nx": 3, "n_y": 4}]}, ValueError,
     "did you mean 'n_x'"),
    ({"instances": [{"kind": "synthetic", "n_x": "3", "n_y": 4}]}, TypeError,
     "n_x must be int"),
    ({"instances": [{"kind": "qaplib", "path": "missing.dat"}]}, FileNotFoundError,
     "no such file"),
    ({"instances": [{"kind": "synthetic", "n_x": 3, "n_y": 4},
                    {"kind": "synthetic", "n_x": 3, "n_y": 4}]}, ValueError,
     "several instances are named"),
])
def test_bad_config_is_refused_precisely(grid_dir, change, exc, needle):
    with pytest.raises(exc) as info:
        SweepConfig.from_dict({**grid_data(), **change}, base_dir=grid_dir)
    assert needle in str(info.value)


def test_mesh_pair_takes_every_variant_and_says_when_the_pipeline_is_missing(grid_dir,
                                                                             monkeypatch):
    data = {**grid_data(), "instances": [{"kind": "mesh-pair", "x": "tiny5.dat",
                                          "y": "tiny5.dat"}]}
    cfg = SweepConfig.from_dict(data, base_dir=grid_dir)  # quadratic included: b = 0
    assert "quadratic" in cfg.variants
    with pytest.raises(ValueError, match="match has keys"):
        SweepConfig.from_dict({**data, "instances": [{**data["instances"][0],
                                                      "match": {"lam": 0.2}}]},
                              base_dir=grid_dir)
    # Without the shape pipeline the error says what is missing (None in sys.modules makes
    # the import fail, as it does in an installation without qapcorr.correspondence.pipeline).
    monkeypatch.setitem(sys.modules, "qapcorr.correspondence.pipeline", None)
    with pytest.raises(ValueError, match="needs the shape pipeline"):
        SweepConfig.from_dict({**data, "variants": ["combined"]}, base_dir=grid_dir)


# ----------------------------------------------------------------------------- rows
def test_row_schema_and_values(local):
    rows, _ = local
    assert len(rows) == 48
    for r in rows:
        assert tuple(r) == COLUMN_NAMES
        assert r["status"] == "optimal", r["message"]
        a = json.loads(r["assignment"])
        assert len(a) == r["n_x"]
        lam = r["lam"]
        assert r["Dis"] == pytest.approx(r["Dis_l"] + lam * r["Dis_q"])
        if r["variant"] == "combined":
            assert r["objective"] == pytest.approx(r["Dis"])
        elif r["variant"] == "linear":  # λ = 0: the solver saw Dis_l only
            assert r["objective"] == pytest.approx(r["Dis_l"])
        else:  # b = 0: the solver saw λ·Dis_q only
            assert r["dis_l"] == 0 and r["objective"] == pytest.approx(lam * r["Dis_q"])
        assert r["wall_s"] >= r["time_s"] > 0 and r["peak_rss_mib"] > 0
        assert json.loads(r["options"])["seed"] == 0
    # Exact solvers agree on every grid point.
    by_point = {}
    for r in rows:
        by_point.setdefault((r["instance"], r["variant"], r["lam"]), []).append(r["objective"])
    for objs in by_point.values():
        assert objs[0] == pytest.approx(objs[1], rel=1e-9, abs=1e-9)
    # Ground truth where it exists; QAPLIB has none.
    _, truth = shape_like_instance(4, 6, seed=0, descriptor_noise=0.6)
    for r in rows:
        if r["instance_kind"] == "qaplib":
            assert r["error"] is None and r["accuracy"] is None
        else:
            assert r["error_metric"] == "mismatch_rate"
            assert r["error"] == pytest.approx(1 - r["accuracy"])
        if r["instance"] == "synthetic-4x6-s0":
            assert r["accuracy"] == np.mean(np.array(json.loads(r["assignment"])) == truth)
    assert {r["constraints"] for r in rows if r["instance_kind"] == "qaplib"} == {"bijective"}


def test_failed_runs_become_error_rows(tmp_path):
    # brute refuses 12^8 assignments: a run-time failure, recorded and retried on request
    data = {"presets": ["brute"], "instances": [{"kind": "synthetic", "n_x": 8, "n_y": 12}]}
    rows = run_sweep(data, tmp_path, progress=False)
    assert [r["status"] for r in rows] == ["error"]
    assert "brute force would enumerate" in rows[0]["message"]
    assert rows[0]["objective"] is None and rows[0]["solver"] == "brute"
    seen = []
    run_sweep(data, tmp_path, progress=False, on_row=seen.append)
    assert seen == []  # an error is a finished run...
    run_sweep(data, tmp_path, progress=False, on_row=seen.append, retry_errors=True)
    assert len(seen) == 1  # ...unless asked to retry


def test_tracemalloc_memory_mode():
    data = {"presets": ["brute"], "instances": [{"kind": "synthetic", "n_x": 4, "n_y": 5}]}
    (row,) = run_sweep(data, progress=False, memory="tracemalloc")
    assert row["traced_peak_mib"] > 0
    with pytest.raises(ValueError, match="memory must be one of"):
        run_sweep(data, progress=False, memory="psutil")


def test_shared_qaplib_instance(qaplib_dir, tmp_path):
    data = {"presets": ["milp-quick"], "time_limit": 1,
            "instances": [{"kind": "qaplib", "path": str(qaplib_dir / "had12.dat")}]}
    (row,) = run_sweep(data, tmp_path, progress=False)
    assert row["instance"] == "had12" and (row["n_x"], row["n_y"]) == (12, 12)
    assert row["status"] in ("optimal", "time_limit") and row["time_s"] < 5


@pytest.mark.slow
def test_mesh_pair_runs_the_pipeline(tmp_path):
    tosca = require(MESHES / "tosca")
    pytest.importorskip("qapcorr.correspondence.pipeline",
                        reason="shape pipeline (qapcorr.correspondence.pipeline) not installed")
    data = {"presets": ["milp-highs"], "lams": [0.3],
            "variants": ["combined", "linear", "quadratic"],
            "instances": [{"kind": "mesh-pair", "x": str(tosca / "wolf0.off"),
                           "y": str(tosca / "wolf1.off"), "gt": "identity", "n_x": 6,
                           "n_y": 10, "match": {"n_coarse": 60, "n_clusters": 10}}]}
    rows = run_sweep(data, progress=False)
    for r in rows:
        assert r["status"] == "optimal", r["message"]
        assert r["error_metric"] == "geodesic_error" and r["error"] == r["geodesic_error"] >= 0
        assert (r["n_x"], r["n_y"]) == (6, 10) and r["instance"] == "wolf0-wolf1"
    by = {r["variant"]: r for r in rows}
    assert by["linear"]["objective"] == pytest.approx(by["linear"]["dis_l"])  # λ = 0
    # quadratic: b = 0, the same problem object with the linear term dropped; its minimiser
    # has the lowest Dis_q of the three (all proven optimal on the same samples)
    assert by["quadratic"]["objective"] == pytest.approx(0.3 * by["quadratic"]["dis_q"])
    assert by["quadratic"]["dis_q"] <= min(r["dis_q"] for r in rows) + 1e-9


# ----------------------------------------------------------------------------- backends
@pytest.mark.slow
def test_joblib_and_dask_give_the_local_table(grid_dir, config, local):
    rows, _ = local
    par = run_sweep(config, n_jobs=2, progress=False)
    assert comparable(par) == comparable(rows)
    distributed = pytest.importorskip("distributed")
    small = SweepConfig.from_dict({**grid_data(), "lams": [0.2], "variants": ["combined"]},
                                  base_dir=grid_dir)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            on_dask = run_sweep(config, client=client, progress=False)
        by_address = run_sweep(small, dask_address=cluster.scheduler_address, progress=False)
    assert comparable(on_dask) == comparable(rows)
    # the runs really left this process
    assert all(int(r["worker"].rsplit(":", 1)[1]) != os.getpid() for r in on_dask)
    # A scheduler address works the same; keys do not depend on the grid's shape.
    expected = {r["key"]: r for r in rows}
    assert comparable(by_address) == comparable([{**expected[r["key"]], "run": r["run"]}
                                                 for r in by_address])


# ----------------------------------------------------------------------------- resume
class Stop(Exception):
    pass


def test_resume_after_interruption(config, local, tmp_path):
    rows, _ = local
    k = 7
    seen = []

    def stop_after_k(row):
        seen.append(row["key"])
        if len(seen) == k:
            raise Stop

    with pytest.raises(Stop):
        run_sweep(config, tmp_path, progress=False, on_row=stop_after_k)
    log = tmp_path / LOG_NAME
    assert len(log.read_text().splitlines()) == k
    assert not (tmp_path / "results.csv").exists()  # tables only once the grid is complete
    # A kill in the middle of a write leaves half a line: it is skipped and its run redone.
    with log.open("a") as fh:
        fh.write('{"key": "' + rows[-1]["key"] + '", "sta')
    resumed = []
    with pytest.warns(UserWarning, match="skipped 1 unreadable line"):
        final = run_sweep(config, tmp_path, progress=False, on_row=resumed.append)
    assert len(resumed) == len(rows) - k
    assert not set(seen) & {r["key"] for r in resumed}  # finished keys were not recomputed
    assert comparable(final) == comparable(rows)
    assert len(log.read_text().splitlines()) == len(rows)  # the broken line is gone
    again = []
    run_sweep(config, tmp_path, progress=False, on_row=again.append)  # (and so no warning)
    assert again == []


# ----------------------------------------------------------------------------- tables
def test_tables_are_written(local):
    rows, out = local
    with (out / "results.csv").open() as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == COLUMN_NAMES
        csv_rows = list(reader)
    assert [r["key"] for r in csv_rows] == [r["key"] for r in rows]
    assert float(csv_rows[0]["Dis"]) == rows[0]["Dis"]  # full precision
    assert csv_rows[0]["geodesic_error"] == ""  # missing is an empty cell
    assert read_rows(out) == rows == read_rows(out / "results.json")
    assert json.loads((out / "config.json").read_text())["name"] == "test grid"
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == len(rows) and tuple(table.column_names) == COLUMN_NAMES
    assert table.column("Dis").to_pylist() == [r["Dis"] for r in rows]


def test_to_dataframe(local):
    pd = pytest.importorskip("pandas")
    df = to_dataframe(local[0])
    assert isinstance(df, pd.DataFrame) and tuple(df.columns) == COLUMN_NAMES


# ----------------------------------------------------------------------------- figures
@pytest.mark.parametrize("suffix", [".png", ".svg"])
@pytest.mark.slow
def test_figures_write_files(local, tmp_path, suffix):
    rows, _ = local
    for draw in (figures.solver_comparison, figures.time_vs_size, figures.lambda_sweep):
        path = tmp_path / f"{draw.__name__}{suffix}"
        fig = draw(rows, path)
        assert path.stat().st_size > 1000 and fig.axes
    head = (tmp_path / f"solver_comparison{suffix}").read_bytes()[:5]
    assert head == (b"\x89PNG\r" if suffix == ".png" else b"<?xml")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files


def test_figure_errors(local, tmp_path):
    rows, _ = local
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OSError, match="cannot write figure"):
        figures.solver_comparison(rows, blocker / "fig.png")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        figures.time_vs_size(rows, tmp_path / "missing" / "fig.png")
    with pytest.raises(ValueError, match="must end in .png or .svg"):
        figures.solver_comparison(rows, tmp_path / "fig.pdf")
    one_lam = [r for r in rows if r["lam"] == LAMS[0]]
    with pytest.raises(ValueError, match="single λ"):
        figures.lambda_sweep(one_lam, instance="saved")
    with pytest.raises(ValueError, match="no results for instance 'nope'"):
        figures.lambda_sweep(rows, instance="nope")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing partial left


# ----------------------------------------------------------------------------- report
@pytest.mark.parametrize("fmt", ["md", "html"])
@pytest.mark.slow
def test_report_references_existing_figures(local, tmp_path, fmt):
    rows, out = local
    page = write_report(out, fmt=fmt, out=tmp_path / f"page.{fmt}")
    text = page.read_text()
    refs = (re_findall(r"!\[[^]]*\]\(([^)]+)\)", text) if fmt == "md"
            else re_findall(r'<img src="([^"]+)"', text))
    assert len(refs) == 2 + 4  # solvers, time vs size, one λ sweep per instance
    for ref in refs:
        assert not Path(ref).is_absolute() and (page.parent / ref).stat().st_size > 1000
    for preset in PRESETS:
        assert preset in text
    assert "median mismatch_rate" in text
    if fmt == "md":  # the full table has every run
        assert all(f"| {r['run']} | {r['instance']} | {r['preset']} |" in text for r in rows)
    else:
        assert text.startswith("<!DOCTYPE html>") and text.count("<tr>") > len(rows)


def re_findall(pattern: str, text: str) -> list[str]:
    import re

    return re.findall(pattern, text)


def test_report_errors(local, tmp_path):
    _, out = local
    with pytest.raises(FileNotFoundError, match="no such results folder"):
        write_report(tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="not a sweep output folder"):
        write_report(tmp_path)
    with pytest.raises(ValueError, match="a .md file name with --format html"):
        write_report(out, fmt="html", out=tmp_path / "r.md")


# ----------------------------------------------------------------------------- CLI
def run_cli(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "qapcorr", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)


CLI_CONFIG = """
name = "cli"
presets = ["brute", "milp-highs"]
lams = [0.2, 1.0]
[[instances]]
kind = "synthetic"
n_x = 4
n_y = 5
[[instances]]
kind = "qaplib"
path = "tiny5.dat"
"""


@pytest.mark.slow
def test_cli_sweep_and_report(grid_dir, tmp_path):
    cfg = grid_dir / "cli.toml"
    cfg.write_text(CLI_CONFIG)
    out = tmp_path / "sweep"
    r = run_cli("sweep", str(cfg), "--out", str(out), "--jobs", "2", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "8 runs (8 new, 0 reused" in r.stdout and "8 optimal" in r.stdout
    assert {"runs.jsonl", "results.csv", "results.json", "config.json"} <= \
        {p.name for p in out.iterdir()}
    again = run_cli("sweep", str(cfg), "--out", str(out), "--no-progress")
    assert again.returncode == 0 and "(0 new, 8 reused" in again.stdout
    rep = run_cli("report", str(out), "--format", "html")
    assert rep.returncode == 0, rep.stderr
    page = Path(rep.stdout.strip())
    assert page == out / "report.html" and (out / "report_figures" / "solvers.png").exists()


@pytest.mark.parametrize("body,needle", [
    ("presets = ['brute']\n", "needs a non-empty list 'instances'"),
    ("presets = ['brute'\n", "not valid TOML"),
    ("presets = ['brute']\nlams = [-2]\n[[instances]]\nkind = 'synthetic'\nn_x = 2\nn_y = 3\n",
     "λ must be a finite number >= 0"),
])
@pytest.mark.slow
def test_cli_bad_config_is_one_line(tmp_path, body, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(body)
    out = tmp_path / "out"
    r = run_cli("sweep", str(cfg), "--out", str(out), "--no-progress")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr
    assert not out.exists()  # nothing is created for a config that cannot run


@pytest.mark.slow
def test_cli_unwritable_out_leaves_nothing(grid_dir, local, tmp_path):
    cfg = grid_dir / "cli.toml"
    cfg.write_text(CLI_CONFIG)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    # Under a regular file, a folder cannot be made even by root (tests may run as root,
    # where permission bits do not stop writes).
    r = run_cli("sweep", str(cfg), "--out", str(blocker / "a" / "b"), "--no-progress")
    assert r.returncode == 2 and "cannot write results" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    assert blocker.read_text() == "x"
    missing = run_cli("sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"))
    assert missing.returncode == 2 and "no such sweep config" in missing.stderr
    before = sorted(p.name for p in local[1].iterdir())
    rep = run_cli("report", str(local[1]), "--out", str(blocker / "r.md"))
    assert rep.returncode == 2 and "cannot write" in rep.stderr
    assert len(rep.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in local[1].iterdir()) == before


@pytest.mark.slow
def test_cli_ctrl_c_stops_and_resumes(tmp_path):
    # Runs that each take their full 2 s time limit (chr12a cannot be closed that fast).
    cfg = tmp_path / "slow.toml"
    cfg.write_text('presets = ["milp-quick"]\ntime_limit = 2\nlams = [0.1, 0.3, 1.0]\n'
                   '[[instances]]\nkind = "qaplib"\npath = "chr12a"\n')
    out = tmp_path / "out"
    log = out / LOG_NAME
    proc = subprocess.Popen([sys.executable, "-m", "qapcorr", "sweep", str(cfg), "--out",
                             str(out), "--no-progress"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    deadline = time.monotonic() + 120
    while not (log.exists() and log.read_text().count("\n") >= 1):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)  # during the second run
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "run the same command again to resume" in err and "Traceback" not in err
    logged = [json.loads(line) for line in log.read_text().splitlines()]
    assert 1 <= len(logged) < 3 and "interrupted" not in {r["status"] for r in logged}
    r = run_cli("sweep", str(cfg), "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert f"({3 - len(logged)} new, {len(logged)} reused" in r.stdout
