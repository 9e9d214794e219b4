"""QAPLIB: the reader reproduces every .sln value; milp proves chr12a."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import qapcorr
from qapcorr.io.qaplib import read_qaplib, read_sln

from ..conftest import QAPLIB

#: .sln files that store the inverse permutation (their values are right).
INVERTED = {"kra30a", "tho30"}


def _names():
    if not (QAPLIB / "optima.csv").exists():
        return []
    with open(QAPLIB / "optima.csv", newline="") as fh:
        return [row["name"] for row in csv.DictReader(fh)]


def _optima():
    with open(QAPLIB / "optima.csv", newline="") as fh:
        return {row["name"]: float(row["optimum"]) for row in csv.DictReader(fh)}


def test_all_35_instances_listed(qaplib_dir):
    assert len(_names()) == 35


@pytest.mark.parametrize("name", _names() or ["<no shared data>"])
def test_reader_reproduces_sln_value(qaplib_dir, name):
    p = read_qaplib(qaplib_dir / f"{name}.dat")
    n, value, perm = read_sln(qaplib_dir / f"{name}.sln")
    assert p.n_x == n
    if name in INVERTED:
        perm = np.argsort(perm)
    assert p.objective(perm) == value
    assert value == _optima()[name]
    assert p.constraints.name == "bijective" and p.lam == 1.0 and not p.b.any()


@pytest.mark.slow
def test_milp_proves_chr12a(qaplib_dir):
    p = read_qaplib(qaplib_dir / "chr12a.dat")
    r = qapcorr.solve(p, "milp", time_limit=300)
    assert r.status == "optimal"
    assert r.objective == 9552
    assert r.bound == pytest.approx(9552, rel=1e-6)


def test_bundled_demo_instance_is_chr12a(qaplib_dir):
    from qapcorr.data import qaplib_path

    bundled = read_qaplib(qaplib_path("chr12a"))
    shared = read_qaplib(qaplib_dir / "chr12a.dat")
    assert np.array_equal(bundled.pairwise.A, shared.pairwise.A)
    assert np.array_equal(bundled.pairwise.B, shared.pairwise.B)


@pytest.mark.parametrize("content,match", [
    ("", "empty file"),
    ("x\n1 2", "size n"),
    ("2\n1 2 3 4\n5 6 7", "needs 8 matrix entries"),
    ("2\n1 2 3 4\n5 6 7 a", "non-numeric"),
    ("0\n", "n must be >= 1"),
])
def test_malformed_dat(tmp_path, content, match):
    f = tmp_path / "bad.dat"
    f.write_text(content)
    with pytest.raises(ValueError, match=match):
        read_qaplib(f)


@pytest.mark.parametrize("content,match", [
    ("3 10\n1 2", "needs 3 permutation entries"),
    ("3 10\n1 1 2", "not a permutation"),
    ("3 ten\n1 2 3", "must be a number"),
])
def test_malformed_sln(tmp_path, content, match):
    f = tmp_path / "bad.sln"
    f.write_text(content)
    with pytest.raises(ValueError, match=match):
        read_sln(f)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_qaplib(tmp_path / "nope.dat")
