"""Bad input gets a clear answer: a precise exception in the API, one line and exit 2 in the CLI.

Every case is one :class:`Case` in :data:`CASES`: how to make the bad input in a fresh folder,
how the API meets it (``api``, which must raise ``exc`` with a message matching ``match``) and
how the command line meets it (``cli``, which must exit 2 with exactly one line on stderr that
matches, no traceback, nothing on stdout, and no file left behind -- every ``solve`` case also
passes ``--out`` to check that nothing is written on failure).

A new kind of input (the mesh loader's malformed OFF files, NaN coordinates, degenerate faces...)
is one more ``Case`` appended to :data:`CASES`; both tests pick it up unchanged.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import qapcorr
from qapcorr import QAPProblem
from qapcorr.data import qaplib_path
from qapcorr.io.presets import load_preset
from qapcorr.io.qaplib import check_solution, read_qaplib, read_sln

CHR12A = qaplib_path("chr12a")
CHR12A_SLN = CHR12A.with_suffix(".sln")


@dataclass
class Case:
    """One bad input.

    Attributes
    ----------
    id : str
        Test id.
    match : str
        Regular expression the message must contain (API exception text and CLI stderr line).
    exc : type
        The exception the API raises.
    setup : callable, optional
        ``setup(folder)`` writes the files the case needs into ``folder``.
    api : callable, optional
        ``api(folder)`` meets the input through the Python API (must raise).
    cli : callable, optional
        ``cli(folder)`` returns the ``qapcorr`` arguments that meet it on the command line.
    cli_match : str, optional
        The CLI's wording when it differs from the API's (argparse errors).
    skip : callable, optional
        Returns a reason to skip (e.g. a read-only folder when running as root), or None.
    """

    id: str
    match: str
    exc: type = ValueError
    setup: Callable[[Path], None] | None = None
    api: Callable[[Path], object] | None = None
    cli: Callable[[Path], list[str]] | None = None
    cli_match: str | None = None
    skip: Callable[[Path], str | None] | None = None


# --------------------------------------------------------------------------- fixtures-on-disk
def _text(name: str, content: str) -> Callable[[Path], None]:
    return lambda d: (d / name).write_text(content)


def _bytes(name: str, content: bytes) -> Callable[[Path], None]:
    return lambda d: (d / name).write_bytes(content)


def _small_problem(constraints="many-to-one", n_x=3, n_y=4, form="koopmans-beckmann"):
    rng = np.random.default_rng(0)
    b = rng.random((n_x, n_y))
    if form == "metric":
        X, Y = rng.random((n_x, 2)), rng.random((n_y, 2))
        DX = np.linalg.norm(X[:, None] - X[None], axis=2)
        DY = np.linalg.norm(Y[:, None] - Y[None], axis=2)
        return QAPProblem.from_metric(DX, DY, b, constraints=constraints)
    return QAPProblem.from_koopmans_beckmann(rng.random((n_x, n_x)), rng.random((n_y, n_y)), b,
                                             lam=0.5, constraints=constraints)


def _npz(name: str, problem=None, **changes) -> Callable[[Path], None]:
    """An ``.npz`` like ``QAPProblem.save`` writes, with some arrays replaced (None: removed)."""

    def setup(d: Path):
        p = (problem or _small_problem()).save(d / "good.npz")
        with np.load(p) as z:
            arrays = {k: z[k] for k in z.files}
        p.unlink()
        for k, v in changes.items():
            if v is None:
                arrays.pop(k, None)
            else:
                arrays[k] = np.asarray(v)
        np.savez(d / name, **arrays)

    return setup


def _meta(constraints: str, form: str = "koopmans-beckmann") -> np.ndarray:
    return np.array([["form", form], ["loss", "l1"], ["constraints", constraints],
                     ["name", "x"]])


def _zip_without_keys(d: Path):
    with zipfile.ZipFile(d / "nokeys.npz", "w") as zf:
        zf.writestr("readme.txt", "not arrays")


def _truncated_npz(d: Path):
    p = _small_problem().save(d / "t.npz")
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _npy_as_npz(d: Path):
    with open(d / "array.npz", "wb") as fh:
        np.save(fh, np.eye(3))


def _truncated_dat(d: Path):
    text = CHR12A.read_text()
    (d / "trunc.dat").write_text(text[: len(text) // 2])


def _dir(name: str) -> Callable[[Path], None]:
    return lambda d: (d / name).mkdir()


def _sln_value_changed(d: Path):
    n, value, perm = read_sln(CHR12A_SLN)
    (d / "wrong.sln").write_text(f"{n} {value + 100:g}\n" + " ".join(map(str, perm + 1)))


def _readonly_dir(d: Path):
    (d / "ro").mkdir()
    (d / "ro").chmod(0o555)


def _root_skip(d: Path) -> str | None:
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        return "running as root: a chmod 555 folder is still writable (see the /sys case)"
    return None


def _sys_skip(d: Path) -> str | None:
    if not Path("/sys").is_dir():
        return "no /sys (not Linux)"
    try:
        fd, probe = tempfile.mkstemp(dir="/sys")
    except OSError:
        return None
    os.close(fd)
    os.unlink(probe)
    return "/sys is writable here"


def _solve(path, *extra) -> Callable[[Path], list[str]]:
    """``qapcorr solve PATH ... --out FOLDER/out.json`` (PATH relative to the case folder)."""

    def args(d: Path) -> list[str]:
        p = path if isinstance(path, Path) else d / path
        return ["solve", str(p), *extra, "--out", str(d / "out.json")]

    return args


def _preset_file(content: str) -> Callable[[Path], None]:
    return _text("p.toml", content)


def _solve_with(**kw) -> Callable[[Path], object]:
    return lambda d: qapcorr.solve(_small_problem(), **kw)


SOLVE_SMALL = _npz("small.npz")  # a valid problem file, for cases about solver arguments

# --------------------------------------------------------------------------- the battery

# ----------------------------------------------------------------------------- meshes
_TET_V = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
_TET_F = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"
_GOOD_Y = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data" / "wolf1.off"


def _match_shapes(*args, **kwargs):
    from qapcorr.correspondence.pipeline import match_shapes

    return match_shapes(*args, **kwargs)


def _mesh_api(name: str) -> Callable[[Path], object]:
    from qapcorr.shapes.mesh import load_mesh

    return lambda d: load_mesh(d / name)


def _match(name: str, *extra: str) -> Callable[[Path], list[str]]:
    """``qapcorr match BAD GOOD``: the bad mesh is read first."""
    return lambda d: ["match", str(d / name), str(_GOOD_Y), *extra]


def _mesh_case(cid: str, match: str, body: str) -> Case:
    fname = f"{cid}.off"
    return Case(cid, match, setup=_text(fname, body), api=_mesh_api(fname), cli=_match(fname))


MESH_CASES = [
    _mesh_case("off-bad-header", "bad OFF header 'OFX'", "OFX\n4 4 0\n" + _TET_V + _TET_F),
    _mesh_case("off-counts-mismatch", "declares 5 vertices and 4 faces",
               "OFF\n5 4 0\n" + _TET_V + _TET_F),
    _mesh_case("off-bad-counts-line", "bad OFF counts line", "OFF\nfour 4 0\n" + _TET_V + _TET_F),
    _mesh_case("off-non-numeric", "could not convert string to float",
               "OFF\n4 4 0\n0 0 0\n1 a 0\n0 1 0\n0 0 1\n" + _TET_F),
    _mesh_case("off-index-out-of-range", "outside the range",
               "OFF\n4 4 0\n" + _TET_V + "3 0 2 1\n3 0 1 3\n3 0 3 9\n3 1 2 3\n"),
    _mesh_case("off-polygon", "polygonal",
               "OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n3 0 1 2\n"),
    _mesh_case("off-nan-coordinates", "non-finite coordinates",
               "OFF\n4 4 0\n0 0 0\nnan 0 0\n0 1 0\n0 0 1\n" + _TET_F),
    _mesh_case("off-inf-coordinates", "non-finite coordinates",
               "OFF\n4 4 0\n0 0 0\ninf 0 0\n0 1 0\n0 0 1\n" + _TET_F),
    # Duplicate vertices, zero-area faces, faces repeating a vertex and non-manifold edges are
    # repaired (or kept) on load now: tests/shapes/test_intake.py, REPAIRED_CASES. What is
    # left cannot be repaired:
    _mesh_case("off-every-face-degenerate", "no faces left: all 4 are degenerate",
               "OFF\n4 4 0\n" + _TET_V + "3 0 0 1\n3 1 2 2\n3 3 3 3\n3 0 1 0\n"),
    _mesh_case("off-every-face-zero-area", "no faces left: all 2 are degenerate \\(2 zero-area",
               "OFF\n4 2 0\n0 0 0\n1 0 0\n2 0 0\n3 0 0\n3 0 1 2\n3 1 2 3\n"),
    _mesh_case("off-single-triangle", "at least 4 vertices, 3 are left",
               "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
    _mesh_case("off-collapses-to-a-triangle", "at least 4 vertices, 3 are left",
               "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0 0 0\n3 0 1 2\n3 3 1 2\n"),
    _mesh_case("off-empty", "empty file", ""),
    Case("mesh-n-x-exceeds-vertices", "n_x=100000 exceeds the 4344 vertices",
         api=lambda d: _match_shapes(_GOOD_Y, _GOOD_Y, n_x=100_000, n_y=100_000),
         cli=lambda d: ["match", str(_GOOD_Y), str(_GOOD_Y), "--n-x", "100000", "--n-y",
                        "100000"]),
    Case("mesh-missing", "no such mesh file", FileNotFoundError,
         api=_mesh_api("missing.off"), cli=_match("missing.off")),
    Case("match-switch-gap-out-of-range", r"switch_gap must be in \[0, 1\), got 1.5",
         api=lambda d: _match_shapes(_GOOD_Y, _GOOD_Y, switch_gap=1.5),
         cli=lambda d: ["match", str(_GOOD_Y), str(_GOOD_Y), "--switch-gap", "1.5"]),
]

CASES: list[Case] = [
    # ---- QAPLIB .dat
    Case("dat-missing", "no such file", FileNotFoundError,
         api=lambda d: read_qaplib(d / "missing.dat"), cli=_solve("missing.dat")),
    Case("dat-empty", "empty file", setup=_text("e.dat", ""),
         api=lambda d: read_qaplib(d / "e.dat"), cli=_solve("e.dat")),
    Case("dat-whitespace-only", "empty file", setup=_text("w.dat", " \n\t\n"),
         api=lambda d: read_qaplib(d / "w.dat"), cli=_solve("w.dat")),
    Case("dat-directory", "is a directory", setup=_dir("folder.dat"),
         api=lambda d: read_qaplib(d / "folder.dat"), cli=_solve("folder.dat")),
    Case("problem-directory-no-suffix", "is a directory", setup=_dir("folder"),
         cli=_solve("folder")),
    Case("dat-binary-garbage", "not a text file",
         setup=_bytes("g.dat", bytes(np.random.default_rng(1).integers(0, 256, 400,
                                                                        dtype=np.uint8))),
         api=lambda d: read_qaplib(d / "g.dat"), cli=_solve("g.dat")),
    Case("dat-nul-bytes", "not a text file", setup=_bytes("z.dat", b"2\n1 2 3 4\x00 5 6 7 8"),
         api=lambda d: read_qaplib(d / "z.dat"), cli=_solve("z.dat")),
    Case("dat-truncated", "n=12 needs 288 matrix entries", setup=_truncated_dat,
         api=lambda d: read_qaplib(d / "trunc.dat"), cli=_solve("trunc.dat")),
    Case("dat-too-few-numbers", "n=2 needs 8 matrix entries.*found 7",
         setup=_text("few.dat", "2\n1 2 3 4\n5 6 7\n"),
         api=lambda d: read_qaplib(d / "few.dat"), cli=_solve("few.dat")),
    Case("dat-too-many-numbers", "n=2 needs 8 matrix entries.*found 9",
         setup=_text("many.dat", "2\n1 2 3 4\n5 6 7 8 9\n"),
         api=lambda d: read_qaplib(d / "many.dat"), cli=_solve("many.dat")),
    Case("dat-wrong-n", "n=3 needs 18 matrix entries",
         setup=_text("n.dat", "3\n1 2 3 4\n5 6 7 8\n"),
         api=lambda d: read_qaplib(d / "n.dat"), cli=_solve("n.dat")),
    Case("dat-text-entry", "non-numeric matrix entry 'seven'",
         setup=_text("t.dat", "2\n1 2 3 4\n5 6 seven 8\n"),
         api=lambda d: read_qaplib(d / "t.dat"), cli=_solve("t.dat")),
    Case("dat-text-n", "size n .* must be an integer, got 'two'",
         setup=_text("tn.dat", "two\n1 2 3 4\n5 6 7 8\n"),
         api=lambda d: read_qaplib(d / "tn.dat"), cli=_solve("tn.dat")),
    Case("dat-negative-n", "n must be >= 1, got -2",
         setup=_text("neg.dat", "-2\n1 2 3 4\n5 6 7 8\n"),
         api=lambda d: read_qaplib(d / "neg.dat"), cli=_solve("neg.dat")),
    Case("dat-zero-n", "n must be >= 1, got 0", setup=_text("zero.dat", "0\n"),
         api=lambda d: read_qaplib(d / "zero.dat"), cli=_solve("zero.dat")),
    Case("dat-float-n", "must be an integer, got '2.0'",
         setup=_text("fn.dat", "2.0\n1 2 3 4\n5 6 7 8\n"),
         api=lambda d: read_qaplib(d / "fn.dat"), cli=_solve("fn.dat")),
    Case("dat-nan-entry", "non-numeric matrix entry 'nan'",
         setup=_text("nan.dat", "2\n1 2 3 4\n5 nan 7 8\n"),
         api=lambda d: read_qaplib(d / "nan.dat"), cli=_solve("nan.dat")),
    Case("dat-overflow-entry", "must be finite",
         setup=_text("inf.dat", "2\n1 2 3 4\n5 1e999 7 8\n"),
         api=lambda d: read_qaplib(d / "inf.dat"), cli=_solve("inf.dat")),
    Case("dat-underscore-number", "non-numeric matrix entry '1_0'",
         setup=_text("u.dat", "2\n1 2 3 4\n5 1_0 7 8\n"),
         api=lambda d: read_qaplib(d / "u.dat"), cli=_solve("u.dat")),
    Case("problem-unknown-suffix", "unknown problem file type '.txt'",
         setup=_text("p.txt", "2\n1 2 3 4\n5 6 7 8\n"), cli=_solve("p.txt")),
    Case("problem-unknown-bundled-name", "no such file or bundled instance", FileNotFoundError,
         cli=lambda d: ["solve", "chr99z"]),
    # ---- QAPLIB .sln, alone and against its .dat
    Case("sln-missing", "no such file", FileNotFoundError,
         api=lambda d: check_solution(read_qaplib(CHR12A), d / "none.sln"),
         cli=_solve(CHR12A, "--check-sln", "none.sln")),
    Case("sln-size-mismatch", "a solution for n=3, but the problem has n_x=12",
         setup=_text("three.sln", "3 10\n1 2 3\n"),
         api=lambda d: check_solution(read_qaplib(CHR12A), d / "three.sln"),
         cli=lambda d: _solve(CHR12A, "--check-sln", str(d / "three.sln"))(d)),
    Case("sln-value-mismatch", r"claims value 9652 but its permutation has objective 9552",
         setup=_sln_value_changed,
         api=lambda d: check_solution(read_qaplib(CHR12A), d / "wrong.sln", strict=True),
         cli=lambda d: _solve(CHR12A, "--check-sln", str(d / "wrong.sln"))(d)),
    Case("sln-not-a-permutation", "not a permutation of 1..3",
         setup=_text("dup.sln", "3 10\n1 1 2\n"),
         api=lambda d: read_sln(d / "dup.sln"),
         cli=lambda d: _solve(CHR12A, "--check-sln", str(d / "dup.sln"))(d)),
    Case("sln-text-value", "objective value must be a number",
         setup=_text("tv.sln", "3 ten\n1 2 3\n"), api=lambda d: read_sln(d / "tv.sln")),
    # ---- .npz problem files
    Case("npz-missing", "no such", FileNotFoundError,
         api=lambda d: QAPProblem.load(d / "none.npz"), cli=_solve("none.npz")),
    Case("npz-not-a-zip", "not a qapcorr problem file", setup=_text("text.npz", "hello\n"),
         api=lambda d: QAPProblem.load(d / "text.npz"), cli=_solve("text.npz")),
    Case("npz-binary-garbage", "not a qapcorr problem file",
         setup=_bytes("g.npz", b"PK\x03\x04" + bytes(range(200))),
         api=lambda d: QAPProblem.load(d / "g.npz"), cli=_solve("g.npz")),
    Case("npz-zip-without-keys", "missing b, lam, meta", setup=_zip_without_keys,
         api=lambda d: QAPProblem.load(d / "nokeys.npz"), cli=_solve("nokeys.npz")),
    Case("npz-npy-inside", "single .npy array", setup=_npy_as_npz,
         api=lambda d: QAPProblem.load(d / "array.npz"), cli=_solve("array.npz")),
    Case("npz-truncated", "not a qapcorr problem file", setup=_truncated_npz,
         api=lambda d: QAPProblem.load(d / "t.npz"), cli=_solve("t.npz")),
    Case("npz-directory", "is a directory", setup=_dir("folder.npz"),
         api=lambda d: QAPProblem.load(d / "folder.npz"), cli=_solve("folder.npz")),
    Case("npz-b-wrong-shape", r"b must have shape \(3, 4\), got \(4, 3\)",
         setup=_npz("b.npz", b=np.zeros((4, 3))),
         api=lambda d: QAPProblem.load(d / "b.npz"), cli=_solve("b.npz")),
    Case("npz-b-nan", "b contains NaN or infinite", setup=_npz("bn.npz", b=np.full((3, 4), np.nan)),
         api=lambda d: QAPProblem.load(d / "bn.npz"), cli=_solve("bn.npz")),
    Case("npz-b-text", "b must be a numeric array",
         setup=_npz("bt.npz", b=np.full((3, 4), "x")),
         api=lambda d: QAPProblem.load(d / "bt.npz"), cli=_solve("bt.npz")),
    Case("npz-lam-negative", "lam must be a finite number >= 0, got -1",
         setup=_npz("ln.npz", lam=-1.0),
         api=lambda d: QAPProblem.load(d / "ln.npz"), cli=_solve("ln.npz")),
    Case("npz-lam-nan", "lam must be a finite number >= 0, got nan",
         setup=_npz("lnan.npz", lam=np.nan),
         api=lambda d: QAPProblem.load(d / "lnan.npz"), cli=_solve("lnan.npz")),
    Case("npz-lam-not-scalar", "lam must be a single number",
         setup=_npz("lv.npz", lam=[1.0, 2.0]),
         api=lambda d: QAPProblem.load(d / "lv.npz"), cli=_solve("lv.npz")),
    Case("npz-scale-nan", "scale_b must be a finite number > 0",
         setup=_npz("sn.npz", scale_b=np.nan),
         api=lambda d: QAPProblem.load(d / "sn.npz"), cli=_solve("sn.npz")),
    Case("npz-injective-ny-lt-nx", "injective constraints need n_x <= n_y",
         setup=_npz("inj.npz", _small_problem("many-to-one", 4, 3), meta=_meta("injective")),
         api=lambda d: QAPProblem.load(d / "inj.npz"), cli=_solve("inj.npz")),
    Case("npz-bijective-nx-ne-ny", "bijective constraints need n_x == n_y",
         setup=_npz("bij.npz", meta=_meta("bijective")),
         api=lambda d: QAPProblem.load(d / "bij.npz"), cli=_solve("bij.npz")),
    Case("npz-unknown-constraints", "unknown constraint set 'injectiv'; did you mean 'injective'",
         setup=_npz("uc.npz", meta=_meta("injectiv")),
         api=lambda d: QAPProblem.load(d / "uc.npz"), cli=_solve("uc.npz")),
    Case("npz-nonsymmetric-distance", "D_X must be symmetric",
         setup=_npz("ns.npz", _small_problem(form="metric"),
                    pw_DX=np.arange(9.0).reshape(3, 3)),
         api=lambda d: QAPProblem.load(d / "ns.npz"), cli=_solve("ns.npz")),
    # ---- problems built in Python
    Case("lam-negative", "lam must be a finite number >= 0, got -0.5",
         api=lambda d: _small_problem().with_(lam=-0.5)),
    Case("lam-nan", "lam must be a finite number >= 0, got nan",
         api=lambda d: _small_problem().with_(lam=math.nan)),
    Case("lam-inf", "lam must be a finite number >= 0, got inf",
         api=lambda d: _small_problem().with_(lam=math.inf)),
    Case("lam-text", "lam must be a real number, got str", TypeError,
         api=lambda d: _small_problem().with_(lam="0.3")),
    Case("lam-bool", "lam must be a real number, got bool", TypeError,
         api=lambda d: _small_problem().with_(lam=True)),
    Case("b-wrong-shape", r"b must have shape \(3, 3\), got \(3, 4\)",
         api=lambda d: QAPProblem.from_koopmans_beckmann(np.eye(3), np.eye(3), np.zeros((3, 4)))),
    Case("cost-nan", "A contains NaN or infinite values",
         api=lambda d: QAPProblem.from_koopmans_beckmann(np.full((2, 2), np.nan), np.eye(2))),
    Case("cost-inf", "C contains NaN or infinite values",
         api=lambda d: QAPProblem.from_lawler(np.full((2, 2, 2, 2), np.inf))),
    Case("cost-not-square", r"B must be a square matrix, got shape \(2, 3\)",
         api=lambda d: QAPProblem.from_koopmans_beckmann(np.eye(2), np.ones((2, 3)))),
    Case("cost-text", "A must be a numeric array", TypeError,
         api=lambda d: QAPProblem.from_koopmans_beckmann([["a", "b"], ["c", "d"]], np.eye(2))),
    Case("distance-nonsymmetric", "D_Y must be symmetric",
         api=lambda d: QAPProblem.from_metric(np.zeros((2, 2)), np.triu(np.ones((3, 3))))),
    Case("injective-ny-lt-nx", "injective constraints need n_x <= n_y, got n_x=4, n_y=3",
         api=lambda d: _small_problem("injective", 4, 3)),
    Case("bijective-nx-ne-ny", "bijective constraints need n_x == n_y, got n_x=3, n_y=4",
         api=lambda d: _small_problem("bijective", 3, 4)),
    Case("empty-problem", "at least one point on each side",
         api=lambda d: QAPProblem.from_koopmans_beckmann(np.zeros((0, 0)), np.zeros((0, 0)))),
    Case("problem-not-a-problem", "problem must be a QAPProblem, got str", TypeError,
         api=lambda d: qapcorr.solve("chr12a.dat", "milp")),
    # ---- solvers, presets, options, limits
    Case("solver-unknown", "unknown solver 'mlip'; did you mean 'milp'",
         setup=SOLVE_SMALL, api=_solve_with(solver="mlip"),
         cli=_solve("small.npz", "--solver", "mlip")),
    Case("preset-unknown", "unknown preset 'milp-hihgs'; did you mean 'milp-highs'",
         setup=SOLVE_SMALL, api=_solve_with(preset="milp-hihgs"),
         cli=_solve("small.npz", "--preset", "milp-hihgs")),
    Case("preset-missing-file", "no such preset file", FileNotFoundError,
         setup=SOLVE_SMALL, api=lambda d: load_preset(d / "none.toml"),
         cli=_solve("small.npz", "--preset", "none.toml")),
    Case("preset-toml-syntax", "not valid TOML",
         setup=_preset_file('solver = "milp"\ntime_limit = [unclosed\n'),
         api=lambda d: load_preset(d / "p.toml"),
         cli=lambda d: _solve(CHR12A, "--preset", str(d / "p.toml"))(d)),
    Case("preset-missing-solver", "needs a string key 'solver'",
         setup=_preset_file('time_limit = 5\n'), api=lambda d: load_preset(d / "p.toml"),
         cli=lambda d: _solve(CHR12A, "--preset", str(d / "p.toml"))(d)),
    Case("preset-unknown-keys", r"unknown keys \['solvr', 'timelimit'\]",
         setup=_preset_file('solver = "milp"\nsolvr = "x"\ntimelimit = 3\n'),
         api=lambda d: load_preset(d / "p.toml"),
         cli=lambda d: _solve(CHR12A, "--preset", str(d / "p.toml"))(d)),
    Case("preset-time-limit-string", "time_limit must be a positive, finite number",
         setup=_preset_file('solver = "milp"\ntime_limit = "10"\n'),
         api=lambda d: load_preset(d / "p.toml"),
         cli=lambda d: _solve(CHR12A, "--preset", str(d / "p.toml"))(d)),
    Case("preset-time-limit-nan", "time_limit must be a positive, finite number",
         setup=_preset_file('solver = "milp"\ntime_limit = nan\n'),
         api=lambda d: load_preset(d / "p.toml")),
    Case("preset-binary", "not valid TOML", setup=_bytes("p.toml", b"\xff\xfe\x00garbage"),
         api=lambda d: load_preset(d / "p.toml")),
    Case("preset-option-time-limit", "'time_limit' cannot be a solver option",
         setup=lambda d: (SOLVE_SMALL(d), _preset_file(
             'solver = "milp"\n[options]\ntime_limit = 5\n')(d)),
         api=lambda d: qapcorr.solve(_small_problem(), preset=d / "p.toml"),
         cli=lambda d: _solve("small.npz", "--preset", str(d / "p.toml"))(d)),
    Case("preset-unknown-option", "solver 'milp' has no option 'bakend'; did you mean 'backend'",
         setup=lambda d: (SOLVE_SMALL(d), _preset_file(
             'solver = "milp"\n[options]\nbakend = "highs"\n')(d)),
         api=lambda d: qapcorr.solve(_small_problem(), preset=d / "p.toml"),
         cli=lambda d: _solve("small.npz", "--preset", str(d / "p.toml"))(d)),
    Case("option-unknown", r"solver 'milp' has no option 'frobnicate' \(valid options: .*backend",
         setup=SOLVE_SMALL, api=_solve_with(solver="milp", frobnicate=1),
         cli=_solve("small.npz", "--solver", "milp", "-o", "frobnicate=1")),
    Case("option-typo", "solver 'scip' has no option 'gapp'; did you mean 'gap'",
         setup=SOLVE_SMALL, api=_solve_with(solver="scip", gapp=0.1),
         cli=_solve("small.npz", "--solver", "scip", "-o", "gapp=0.1")),
    Case("option-not-key-value", "must look like KEY=VALUE", setup=SOLVE_SMALL,
         cli=_solve("small.npz", "-o", "gap")),
    Case("option-bad-value", "backend must be one of", setup=SOLVE_SMALL,
         api=_solve_with(solver="milp", backend="gurobi"),
         cli=_solve("small.npz", "--solver", "milp", "-o", "backend=gurobi")),
    Case("time-limit-zero", "time_limit must be > 0", setup=SOLVE_SMALL,
         api=_solve_with(time_limit=0), cli=_solve("small.npz", "--time-limit", "0")),
    Case("time-limit-negative", "time_limit must be > 0", setup=SOLVE_SMALL,
         api=_solve_with(time_limit=-1), cli=_solve("small.npz", "--time-limit", "-1")),
    Case("time-limit-nan", "time_limit must be > 0", setup=SOLVE_SMALL,
         api=_solve_with(time_limit=math.nan), cli=_solve("small.npz", "--time-limit", "nan")),
    Case("time-limit-string", "time_limit must be a number of seconds", TypeError,
         setup=SOLVE_SMALL, api=_solve_with(time_limit="ten"),
         cli=_solve("small.npz", "--time-limit", "ten"),
         cli_match="argument --time-limit: invalid float value: 'ten'"),
    Case("time-limit-bool", "time_limit must be a number of seconds", TypeError,
         api=_solve_with(time_limit=True)),
    Case("seed-string", "seed must be an integer", TypeError, setup=SOLVE_SMALL,
         api=_solve_with(seed="x"), cli=_solve("small.npz", "--seed", "x"),
         cli_match="argument --seed: invalid int value: 'x'"),
    Case("max-memory-negative", "max_memory must be > 0 bytes", setup=SOLVE_SMALL,
         api=_solve_with(solver="cvxpy", max_memory=-1),
         cli=_solve("small.npz", "--solver", "cvxpy", "--max-memory", "-1"),
         cli_match="--max-memory must be a positive size"),
    Case("max-memory-text", "max_memory must be a number of bytes", TypeError,
         setup=SOLVE_SMALL, api=_solve_with(solver="cvxpy", max_memory="lots"),
         cli=_solve("small.npz", "--solver", "cvxpy", "--max-memory", "lots"),
         cli_match="--max-memory must be a positive size"),
    Case("max-memory-exceeded", "dense Q for 3x4 needs .* above the memory budget",
         setup=SOLVE_SMALL, api=_solve_with(solver="cvxpy", max_memory=1024),
         cli=_solve("small.npz", "--solver", "cvxpy", "--max-memory", "1K")),
    Case("brute-too-large", "brute force would enumerate", api=lambda d: qapcorr.solve(
        read_qaplib(CHR12A), "brute"), cli=_solve(CHR12A, "--solver", "brute")),
    Case("solver-and-preset", "give --solver or --preset, not both", setup=SOLVE_SMALL,
         cli=_solve("small.npz", "--solver", "milp", "--preset", "milp-highs")),
    # ---- the output file
    Case("out-folder-missing", "folder .*nowhere does not exist", FileNotFoundError,
         cli=lambda d: ["solve", str(CHR12A), "--out", str(d / "nowhere" / "r.json")]),
    Case("out-is-a-directory", "is a directory", setup=_dir("outdir"),
         cli=lambda d: ["solve", str(CHR12A), "--out", str(d / "outdir")]),
    Case("out-under-a-file", "is not a folder", setup=_text("afile", "x"),
         cli=lambda d: ["solve", str(CHR12A), "--out", str(d / "afile" / "r.json")]),
    Case("out-read-only-folder", "cannot write in", setup=_readonly_dir, skip=_root_skip,
         cli=lambda d: ["solve", str(CHR12A), "--out", str(d / "ro" / "r.json")]),
    Case("out-read-only-filesystem", "cannot write in /sys", skip=_sys_skip,
         cli=lambda d: ["solve", str(CHR12A), "--out", "/sys/qapcorr-result.json"]),
    *MESH_CASES,
]


def _ids(cases):
    return [c.id for c in cases]


def _listing(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def _prepare(case: Case, d: Path) -> None:
    d.mkdir(parents=True, exist_ok=True)
    reason = case.skip(d) if case.skip else None
    if reason:
        pytest.skip(reason)
    if case.setup:
        case.setup(d)


API_CASES = [c for c in CASES if c.api is not None]
CLI_CASES = [c for c in CASES if c.cli is not None]


def test_battery_size():
    """At least 25 bad inputs, each seen by the API or the CLI."""
    assert len(CASES) >= 25 and len(set(_ids(CASES))) == len(CASES)
    assert len(CLI_CASES) >= 25 and len(API_CASES) >= 25 and len(SUBPROCESS_CASES) >= 25


@pytest.mark.parametrize("case", API_CASES, ids=_ids(API_CASES))
def test_api_raises_precisely(case, tmp_path):
    _prepare(case, tmp_path)
    with pytest.raises(case.exc) as info:
        case.api(tmp_path)
    assert type(info.value) is case.exc or case.exc is ValueError
    assert re.search(case.match, str(info.value)), str(info.value)


#: The cases also run as a user runs them, in a fresh interpreter (one per kind of input; the
#: in-process test below covers every CLI case, fast).
SUBPROCESS = {
    "dat-missing", "dat-empty", "dat-directory", "dat-binary-garbage", "dat-truncated",
    "dat-too-few-numbers", "dat-too-many-numbers", "dat-text-entry", "dat-negative-n",
    "dat-float-n", "problem-unknown-suffix", "sln-size-mismatch", "sln-value-mismatch",
    "npz-not-a-zip", "npz-zip-without-keys", "npz-b-wrong-shape", "npz-b-nan",
    "npz-lam-negative", "npz-injective-ny-lt-nx", "npz-bijective-nx-ne-ny",
    "npz-nonsymmetric-distance", "solver-unknown", "preset-unknown", "preset-toml-syntax",
    "preset-missing-solver", "preset-unknown-keys", "preset-time-limit-string",
    "option-unknown", "time-limit-zero", "time-limit-string", "max-memory-exceeded",
    "out-folder-missing", "out-is-a-directory", "out-read-only-filesystem",
}
SUBPROCESS_CASES = [c for c in CLI_CASES if c.id in SUBPROCESS]


def _check_cli(case: Case, code: int, out: str, err: str, before, after) -> None:
    assert "Traceback" not in err, err
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert re.search(case.cli_match or case.match, lines[0]), lines[0]
    assert out == ""
    assert after == before  # no output file, no temporary file left behind


@pytest.mark.parametrize("case", CLI_CASES, ids=_ids(CLI_CASES))
def test_cli_in_process_one_line_exit_2(case, tmp_path, monkeypatch, capsys):
    from qapcorr.cli import main

    _prepare(case, tmp_path)
    monkeypatch.chdir(tmp_path)
    before = _listing(tmp_path)
    try:
        code = main(case.cli(tmp_path))
    except SystemExit as exc:  # argparse errors exit through the parser
        code = exc.code
    finally:
        if (tmp_path / "ro").exists():
            (tmp_path / "ro").chmod(0o755)
    captured = capsys.readouterr()
    _check_cli(case, code, captured.out, captured.err, before, _listing(tmp_path))


def _run_subprocess(case: Case, d: Path):
    try:
        _prepare(case, d)
    except pytest.skip.Exception as exc:
        return ("skip", str(exc))
    before = _listing(d)
    proc = subprocess.run([sys.executable, "-m", "qapcorr", *case.cli(d)],
                          capture_output=True, text=True, timeout=300, cwd=d)
    return proc, before, _listing(d)


@pytest.fixture(scope="module")
def subprocess_runs(tmp_path_factory):
    """Every subprocess case, run four at a time, once per module."""
    root = tmp_path_factory.mktemp("bad-input-cli")
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {c.id: pool.submit(_run_subprocess, c, root / c.id) for c in SUBPROCESS_CASES}
        return {k: f.result() for k, f in futures.items()}


@pytest.mark.parametrize("case", SUBPROCESS_CASES, ids=_ids(SUBPROCESS_CASES))
@pytest.mark.slow
def test_cli_subprocess_one_line_exit_2(case, subprocess_runs):
    run = subprocess_runs[case.id]
    if run[0] == "skip":
        pytest.skip(run[1])
    proc, before, after = run
    _check_cli(case, proc.returncode, proc.stdout, proc.stderr, before, after)


# ---- what the bad-input paths must not break
def test_check_solution_reports_value_mismatch(tmp_path):
    _sln_value_changed(tmp_path)
    problem = read_qaplib(CHR12A)
    bad = check_solution(problem, tmp_path / "wrong.sln")
    assert not bad.matches and bad.value == 9652 and bad.objective == 9552
    assert "claims value 9652" in bad.message()
    good = check_solution(problem, CHR12A_SLN)
    assert good.matches and not good.inverted and good.objective == 9552


def test_check_solution_accepts_inverse_permutation(tmp_path):
    """QAPLIB's kra30a/tho30 store the inverse permutation; that is reported, not refused."""
    n, value, perm = read_sln(CHR12A_SLN)
    (tmp_path / "inv.sln").write_text(f"{n} {value:g}\n" + " ".join(map(str, np.argsort(perm) + 1)))
    problem = read_qaplib(CHR12A)
    if problem.objective(np.argsort(perm)) == value:  # pragma: no cover - chr12a is not so
        pytest.skip("chr12a's permutation and its inverse have the same value")
    check = check_solution(problem, tmp_path / "inv.sln", strict=True)
    assert check.matches and check.inverted and "inverse" in check.message()


def test_cli_check_sln_and_out_on_success(tmp_path):
    rng = np.random.default_rng(5)
    A, B = rng.integers(0, 9, (2, 4, 4))
    (tmp_path / "t.dat").write_text("4\n" + " ".join(map(str, A.ravel())) + "\n"
                                    + " ".join(map(str, B.ravel())) + "\n")
    best = qapcorr.solve(read_qaplib(tmp_path / "t.dat"), "brute")
    (tmp_path / "t.sln").write_text(f"4 {best.objective:g}\n"
                                    + " ".join(map(str, best.assignment + 1)) + "\n")
    out = tmp_path / "r.json"
    proc = subprocess.run([sys.executable, "-m", "qapcorr", "solve", str(tmp_path / "t.dat"),
                           "--solver", "brute", "--check-sln", str(tmp_path / "t.sln"),
                           "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "matches its permutation" in proc.stderr
    printed, written = json.loads(proc.stdout), json.loads(out.read_text())
    assert printed == written and written["sln"]["matches"]
    assert written["objective"] == best.objective
    assert _listing(tmp_path) == ["r.json", "t.dat", "t.sln"]  # the temporary file was renamed


def test_out_is_replaced_atomically_not_appended(tmp_path):
    """An existing --out file is replaced whole by the rename."""
    from qapcorr.commands.solve import write_atomic

    target = tmp_path / "r.json"
    target.write_text("old content that is longer than the new one\n")
    write_atomic(target, "{}\n")
    assert target.read_text() == "{}\n" and _listing(tmp_path) == ["r.json"]


def test_infinite_time_limit_means_no_limit():
    """``inf`` used to reach SCIP, which refuses limits above 1e20 s."""
    p = _small_problem()
    for solver in ("scip", "milp"):
        r = qapcorr.solve(p, solver, time_limit=math.inf)
        assert r.status == "optimal" and r.options["time_limit"] is None
