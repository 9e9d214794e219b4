"""Fuzzing the readers: only the documented exceptions ever escape, with the file named.

Targets: the QAPLIB ``.dat`` and ``.sln`` readers, the preset TOML loader and
:meth:`QAPProblem.load`, each fed random bytes and random mutations of a valid file
(truncation, byte flips, deleted or duplicated chunks or tokens, a number turned into text).
Each either returns something valid or raises ``ValueError`` / ``FileNotFoundError`` whose
message names the file -- never ``TypeError``, ``KeyError``, ``zlib.error``, ``RecursionError``...

``FUZZ_EXAMPLES`` (environment) raises the number of examples for a longer hunt.
"""

from __future__ import annotations

import io
import math
import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qapcorr import QAPProblem
from qapcorr.data import qaplib_path
from qapcorr.io.presets import load_preset
from qapcorr.io.qaplib import read_qaplib, read_sln

from ..conftest import random_problem

FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 300)), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
DOCUMENTED = (ValueError, FileNotFoundError)


# --------------------------------------------------------------------------- valid seeds
def _small_dat() -> bytes:
    rng = np.random.default_rng(0)
    A, B = rng.integers(0, 20, (2, 5, 5))
    rows = lambda M: "\n".join(" ".join(map(str, r)) for r in M)  # noqa: E731
    return f"5\n\n{rows(A)}\n\n{rows(B)}\n".encode()


VALID_TEXT = {
    "dat": _small_dat(),
    "chr12a.dat": qaplib_path("chr12a").read_bytes(),
    "sln": qaplib_path("chr12a").with_suffix(".sln").read_bytes(),
    "toml": b'solver = "milp"\ndescription = "RLT-1 MILP"\ntime_limit = 60\n'
            b'[options]\nbackend = "highs"\ngap = 0.01\n',
}


def _npz_bytes(compressed: bool, form: str) -> bytes:
    p = random_problem(form, "many-to-one", 3, 4, seed=1)
    buf = io.BytesIO()
    meta = {"form": p.pairwise.form, "loss": "l1", "constraints": p.constraints.name,
            "name": "fuzz"}
    arrays = {f"pw_{k}": v for k, v in p.pairwise.arrays().items()}
    save = np.savez_compressed if compressed else np.savez
    save(buf, b=p.b, lam=np.array(p.lam), scale_b=np.array(1.0), scale_q=np.array(1.0),
         meta=np.array(list(meta.items()), dtype=str), **arrays)
    return buf.getvalue()


VALID_NPZ = {f"{form}-{'z' if c else 'raw'}": _npz_bytes(c, form)
             for form in ("koopmans-beckmann", "metric", "lawler") for c in (True, False)}


def test_seeds_are_valid(tmp_path):
    """The unmutated files load: the fuzz starts from valid input."""
    for name, data in VALID_NPZ.items():
        (tmp_path / f"{name}.npz").write_bytes(data)
        assert QAPProblem.load(tmp_path / f"{name}.npz").shape == (3, 4)
    (tmp_path / "a.dat").write_bytes(VALID_TEXT["dat"])
    assert read_qaplib(tmp_path / "a.dat").shape == (5, 5)
    (tmp_path / "a.sln").write_bytes(VALID_TEXT["sln"])
    assert read_sln(tmp_path / "a.sln")[:2] == (12, 9552.0)
    (tmp_path / "a.toml").write_bytes(VALID_TEXT["toml"])
    assert load_preset(tmp_path / "a.toml").options == {"backend": "highs", "gap": 0.01}


# --------------------------------------------------------------------------- mutations
NUMBER = re.compile(rb"[-+]?[0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?")
WORDS = [b"nan", b"inf", b"-inf", b"1e999", b"0x1f", b"1_0", b"ten", b"\xd9\xa1", b"--3",
         b"3.", b".5e", b"\x00", b"[", b"=", b'"', b"1,5", b"", b"99999999999999999999"]


@st.composite
def text_mutation(draw, data: bytes) -> bytes:
    """``data`` after a few token-level or byte-level edits."""
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["truncate", "flip", "delete", "duplicate", "to_text",
                                     "insert"]))
        tokens = list(re.finditer(rb"\S+", data))
        if kind == "truncate":
            data = data[: draw(st.integers(0, len(data)))]
        elif kind == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1:]
        elif kind in ("delete", "duplicate") and tokens:
            t = tokens[draw(st.integers(0, len(tokens) - 1))]
            repl = b"" if kind == "delete" else t.group() + b" " + t.group()
            data = data[: t.start()] + repl + data[t.end():]
        elif kind == "to_text":
            numbers = list(NUMBER.finditer(data))
            if numbers:
                t = numbers[draw(st.integers(0, len(numbers) - 1))]
                word = draw(st.sampled_from(WORDS) | st.binary(min_size=1, max_size=4))
                data = data[: t.start()] + word + data[t.end():]
        elif kind == "insert":
            i = draw(st.integers(0, len(data)))
            data = data[:i] + draw(st.binary(max_size=8) | st.sampled_from(WORDS)) + data[i:]
    return data


@st.composite
def binary_mutation(draw, data: bytes) -> bytes:
    """``data`` after a few byte-level edits (flips, chunk deletion or duplication...)."""
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["truncate", "flip", "delete", "duplicate", "insert"]))
        i = draw(st.integers(0, max(0, len(data) - 1)))
        if kind == "truncate":
            data = data[:i]
        elif kind == "flip" and data:
            data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1:]
        elif kind == "delete":
            data = data[:i] + data[i + draw(st.integers(1, 64)):]
        elif kind == "duplicate":
            data = data[:i] + data[i: i + draw(st.integers(1, 64))] * 2 + data[i + 64:]
        else:
            data = data[:i] + draw(st.binary(min_size=1, max_size=16)) + data[i:]
    return data


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _attempt(func, path, data: bytes):
    """Write ``data`` to ``path`` and call ``func(path)``; only documented errors may escape."""
    path.write_bytes(data)
    try:
        return func(path)
    except DOCUMENTED as exc:
        assert str(path) in str(exc), f"message does not name the file: {exc}"
        return None


def _check_problem(p) -> None:
    if p is not None:
        assert isinstance(p, QAPProblem) and p.n_x >= 1 and p.n_y >= 1
        assert np.all(np.isfinite(p.b)) and math.isfinite(p.lam) and p.lam >= 0


# --------------------------------------------------------------------------- QAPLIB readers
@FUZZ
@given(data=st.binary(max_size=512))
def test_dat_reader_random_bytes(folder, data):
    _check_problem(_attempt(read_qaplib, folder / "random.dat", data))


@FUZZ
@given(data=st.sampled_from(["dat", "chr12a.dat"]).flatmap(
    lambda k: text_mutation(VALID_TEXT[k])))
def test_dat_reader_mutations(folder, data):
    p = _attempt(read_qaplib, folder / "mutated.dat", data)
    _check_problem(p)
    if p is not None:  # what was read is what the file says
        toks = data.split()
        assert p.n_x == int(toks[0]) and len(toks) == 1 + 2 * p.n_x**2


@FUZZ
@given(data=st.binary(max_size=256) | text_mutation(VALID_TEXT["sln"]))
def test_sln_reader(folder, data):
    out = _attempt(read_sln, folder / "fuzz.sln", data)
    if out is not None:
        n, value, perm = out
        assert n >= 1 and math.isfinite(value) and sorted(perm.tolist()) == list(range(n))


# --------------------------------------------------------------------------- presets
@FUZZ
@given(data=st.binary(max_size=256) | text_mutation(VALID_TEXT["toml"])
       | st.sampled_from([b"a = " + b"[" * 2000 + b"]" * 2000, b"solver = " + b"{x=" * 600]))
def test_preset_loader(folder, data):
    preset = _attempt(load_preset, folder / "fuzz.toml", data)
    if preset is not None:
        assert isinstance(preset.solver, str) and preset.solver
        assert preset.time_limit is None or (math.isfinite(preset.time_limit)
                                             and preset.time_limit > 0)
        assert isinstance(preset.options, dict) and isinstance(preset.description, str)


# --------------------------------------------------------------------------- .npz problems
@FUZZ
@given(data=st.binary(max_size=1024) | st.binary(max_size=512).map(lambda b: b"PK\x03\x04" + b))
def test_problem_load_random_bytes(folder, data):
    _check_problem(_attempt(QAPProblem.load, folder / "random.npz", data))


@FUZZ
@given(data=st.sampled_from(sorted(VALID_NPZ)).flatmap(lambda k: binary_mutation(VALID_NPZ[k])))
def test_problem_load_mutations(folder, data):
    _check_problem(_attempt(QAPProblem.load, folder / "mutated.npz", data))


@FUZZ
@given(member=st.sampled_from(["b", "lam", "meta", "scale_b", "pw_A", "pw_DX", "pw_C"]),
       value=st.sampled_from([np.array(np.nan), np.array([]), np.array("x"), np.zeros((2, 3, 4)),
                              np.array([[1.0, 2.0]]), np.array(True), np.array([["form"]]),
                              np.array(-1.0), np.full((3, 4), np.inf), np.array(1e308)]),
       key=st.sampled_from(sorted(VALID_NPZ)))
def test_problem_load_replaced_members(folder, member, value, key):
    """Well-formed archives whose arrays have the wrong type, shape or value."""
    with np.load(io.BytesIO(VALID_NPZ[key])) as z:
        arrays = {k: z[k] for k in z.files}
    arrays[f"{member}"] = value
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _check_problem(_attempt(QAPProblem.load, folder / "replaced.npz", buf.getvalue()))
