"""The cache of stages 1--3 (qapcorr.shapes.cache) and the two-process preparation.

Real meshes (the bundled 4344-vertex TOSCA wolves) with few samples and eigenpairs; every test
uses its own folder (tmp_path), never the user's cache.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import joblib
import numpy as np
import pytest

from qapcorr.cli import main
from qapcorr.shapes.cache import (
    CACHE_ENV,
    cache_dir,
    cache_info,
    clear_cache,
    entry_key,
)
from qapcorr.shapes.mesh import Mesh
from qapcorr.shapes.prepare import (
    PARALLEL_MIN_WORK,
    _auto_workers,
    _params,
    as_mesh,
    cached_spectrum,
    prepare_shape,
    prepare_shapes,
)
from qapcorr.shapes.spectral import spectrum

DATA = Path(__file__).resolve().parents[2] / "src" / "qapcorr" / "data"
OPTS = dict(n_samples=12, n_eigs=3)


@pytest.fixture(scope="module")
def wolf() -> Mesh:
    return as_mesh(DATA / "wolf0.off")


@pytest.fixture(scope="module")
def wolf1() -> Mesh:
    return as_mesh(DATA / "wolf1.off")


def _entries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.npz"))


def _hit(shape) -> bool:
    return shape.timings["lbo"] == 0.0 and shape.timings["sampling"] == 0.0


def assert_same(a, b) -> None:
    """Array for array, dtype included (what "bit-identical" means here)."""
    pairs = [(a.scaled.vertices, b.scaled.vertices), (a.scaled.faces, b.scaled.faces),
             (a.scaled.vertex_map, b.scaled.vertex_map),
             (a.spectrum.evals, b.spectrum.evals), (a.spectrum.evecs, b.spectrum.evecs),
             (a.spectrum.mass, b.spectrum.mass), (a.samples.indices, b.samples.indices),
             (a.samples.distances, b.samples.distances), (a.samples.radii, b.samples.radii)]
    for x, y in pairs:
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    assert a.factor == b.factor and a.spectrum.kind == b.spectrum.kind
    assert a.mesh.name == b.mesh.name and a.scaled.n_original == b.scaled.n_original


def test_a_hit_is_the_computed_result(wolf, tmp_path):
    computed = prepare_shape(wolf, **OPTS, cache=False)
    miss = prepare_shape(wolf, **OPTS, cache=tmp_path)
    assert not _hit(miss) and miss.timings["cache"] > 0 and len(_entries(tmp_path)) == 1
    hit = prepare_shape(wolf, **OPTS, cache=tmp_path)
    assert _hit(hit) and hit.timings["cache"] > 0 and hit.timings["geodesics"] > 0
    assert_same(hit, computed)
    assert_same(miss, computed)
    # the heat solver is rebuilt on load and gives the stored rows again
    v = int(hit.samples.indices[2])
    np.testing.assert_allclose(hit.heat.from_vertex(v), hit.samples.distances[2], rtol=1e-6,
                               atol=1e-7)
    # the name is not part of the key; the hit carries the caller's name
    renamed = Mesh(wolf.vertices, wolf.faces, "another-name")
    again = prepare_shape(renamed, **OPTS, cache=tmp_path)
    assert _hit(again) and again.mesh.name == again.scaled.name == "another-name"
    assert len(_entries(tmp_path)) == 1


def test_a_cached_spectrum_is_the_computed_one(wolf, tmp_path):
    computed = spectrum(wolf, 9, seed=1)
    miss = cached_spectrum(wolf, 9, seed=1, cache=tmp_path)
    assert len(_entries(tmp_path)) == 1
    hit = cached_spectrum(wolf, 9, seed=1, cache=tmp_path)
    for s in (miss, hit):
        for name in ("evals", "evecs", "mass"):
            a, b = getattr(s, name), getattr(computed, name)
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)
        assert s.kind == computed.kind
    # its own entry: another k, kind or seed misses, and a prepared shape never collides
    cached_spectrum(wolf, 8, seed=1, cache=tmp_path)
    cached_spectrum(wolf, 9, kind="cotan", seed=1, cache=tmp_path)
    prepare_shape(wolf, **OPTS, cache=tmp_path)
    assert len(_entries(tmp_path)) == 4
    cached_spectrum(wolf, 10, seed=1, cache=False)
    assert len(_entries(tmp_path)) == 4


@pytest.fixture(scope="module")
def filled(wolf, tmp_path_factory) -> Path:
    """A cache folder holding the entry of ``wolf`` with ``OPTS``."""
    folder = tmp_path_factory.mktemp("filled")
    prepare_shape(wolf, **OPTS, cache=folder)
    return folder


@pytest.mark.parametrize("change", [
    dict(n_samples=13), dict(n_eigs=4), dict(laplacian="cotan"), dict(scale="mean-distance"),
    dict(seed=1), dict(start=5), "vertex", "vertex_map"])
def test_every_keyed_input_changes_the_key(wolf, filled, change):
    mesh, opts = wolf, dict(OPTS)
    if change == "vertex":
        v = wolf.vertices.copy()
        v[100, 1] += 1e-9
        mesh = Mesh(v, wolf.faces, wolf.name)
    elif change == "vertex_map":  # same surface, other file ids (a dropped component)
        mesh = Mesh(wolf.vertices, wolf.faces, wolf.name, wolf.vertex_map + 1,
                    wolf.n_original + 1)
    else:
        opts.update(change)
    assert entry_key(mesh, _params(**opts)) != entry_key(wolf, _params(**OPTS))
    before = len(_entries(filled))
    shape = prepare_shape(mesh, **opts, cache=filled)
    assert not _hit(shape) and len(_entries(filled)) == before + 1
    assert _hit(prepare_shape(mesh, **opts, cache=filled))


def _rewrite(path: Path, **changes) -> None:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _truncate(p):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _flip_a_byte(p):
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0xFF
    p.write_bytes(bytes(b))


def _header(p, **fields):
    with np.load(p) as data:
        meta = json.loads(str(data["meta"]))
    _rewrite(p, meta=np.array(json.dumps(dict(meta, **fields))))


def _drop(path: Path, name: str) -> None:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != name}
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


CORRUPTIONS = {
    "truncated": _truncate,
    "garbage": lambda p: p.write_bytes(b"not a cache entry\n" * 50),
    "empty": lambda p: p.write_bytes(b""),
    "flipped byte": _flip_a_byte,
    "a pickle": lambda p: p.write_bytes(__import__("pickle").dumps({"evals": [1, 2, 3]})),
    "pickled member": lambda p: _rewrite(p, evals=np.array([object()], dtype=object)),
    "no header": lambda p: _rewrite(p, meta=np.array(3.0)),
    "old format": lambda p: _header(p, format=0),
    "other version": lambda p: _header(p, qapcorr="0.0.1"),
    "other key": lambda p: _header(p, key="0" * 64),
    "missing array": lambda p: _drop(p, "radii"),
    "wrong shape": lambda p: _rewrite(p, evecs=np.zeros((4344, 2))),
    "wrong kind": lambda p: _rewrite(p, indices=np.zeros(12)),
}


@pytest.mark.parametrize("how", list(CORRUPTIONS))
def test_a_bad_entry_is_recomputed_and_replaced(wolf, tmp_path, caplog, how):
    good = prepare_shape(wolf, **OPTS, cache=tmp_path)
    (entry,) = _entries(tmp_path)
    CORRUPTIONS[how](entry)
    with caplog.at_level(logging.WARNING, logger="qapcorr"):
        again = prepare_shape(wolf, **OPTS, cache=tmp_path)
    assert not _hit(again)  # recomputed, not trusted
    assert_same(again, good)
    assert any("discarding entry" in r.getMessage() for r in caplog.records)
    # ... and the replacement is a good entry again
    assert _entries(tmp_path) == [entry] and _hit(prepare_shape(wolf, **OPTS, cache=tmp_path))


def test_cache_off_writes_nothing(wolf, tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "c"))
    for off in (False, None):
        s = prepare_shape(wolf, **OPTS, cache=off)
        assert "cache" not in s.timings
    prepare_shapes(wolf, wolf, OPTS, OPTS, workers=1, cache=False)
    assert not (tmp_path / "c").exists()
    with pytest.raises(TypeError, match="cache must be"):
        prepare_shape(wolf, **OPTS, cache=1)


def test_the_environment_variable_moves_the_cache(wolf, tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "moved"))
    assert cache_dir() == tmp_path / "moved"
    prepare_shape(wolf, **OPTS)  # cache=True is the default
    assert len(_entries(tmp_path / "moved")) == 1
    assert cache_info() == {"folder": str(tmp_path / "moved"), "entries": 1,
                            "bytes": _entries(tmp_path / "moved")[0].stat().st_size}
    # without it: the platform's user cache folder (checked, not written)
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "qapcorr"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == Path.home() / ".cache" / "qapcorr"
    # the folder is platformdirs' answer for this platform (~/Library/Caches on macOS, ...)
    import platformdirs

    assert cache_dir() == Path(platformdirs.user_cache_dir("qapcorr", appauthor=False))


def test_clear_cache_empties_the_folder(wolf, tmp_path):
    prepare_shape(wolf, **OPTS, cache=tmp_path)
    prepare_shape(wolf, **dict(OPTS, seed=2), cache=tmp_path)
    (tmp_path / "notes.txt").write_text("not an entry")
    assert cache_info(tmp_path)["entries"] == 2
    assert clear_cache(tmp_path) == 2
    assert cache_info(tmp_path) == {"folder": str(tmp_path), "entries": 0, "bytes": 0}
    assert (tmp_path / "notes.txt").exists()  # only entries are deleted
    assert clear_cache(tmp_path / "absent") == 0


def test_cli_cache_info_and_clear(wolf, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    prepare_shape(wolf, **OPTS)
    assert main(["cache", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["folder"] == str(tmp_path) and info["entries"] == 1 and info["bytes"] > 0
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "entries: 1" in out and str(tmp_path) in out
    assert main(["cache", "clear"]) == 0
    assert capsys.readouterr().out.strip() == f"removed 1 cache entry from {tmp_path}"
    assert main(["cache", "info", "--json", "--dir", str(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)["entries"] == 0
    # bad input: one line on stderr, exit 2
    (tmp_path / "file").write_text("x")
    for argv in (["cache", "info", "--dir", str(tmp_path / "file")],
                 ["cache", "clear", "--dir", " "]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and err.startswith("qapcorr: error:")
    with pytest.raises(SystemExit) as exc:  # argparse's usage error, made one line by the CLI
        main(["cache", "purge"])
    assert exc.value.code == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1


# ---- two shapes, two processes

def test_two_processes_give_the_serial_result(wolf, wolf1, tmp_path):
    opts_x, opts_y = dict(OPTS, start=3), dict(OPTS, n_samples=15, start=7)
    sx, sy = prepare_shapes(wolf, wolf1, opts_x, opts_y, workers=1, cache=False)
    px, py = prepare_shapes(wolf, wolf1, opts_x, opts_y, workers=2, cache=False)
    assert_same(px, sx)
    assert_same(py, sy)
    v = int(py.samples.indices[1])  # Y's heat solver was rebuilt here
    np.testing.assert_allclose(py.heat.from_vertex(v), sy.samples.distances[1], rtol=1e-6,
                               atol=1e-7)
    # with the cache: both computed (in two processes) and stored, then both found
    cx, cy = prepare_shapes(wolf, wolf1, opts_x, opts_y, workers=2, cache=tmp_path)
    assert not _hit(cx) and not _hit(cy) and len(_entries(tmp_path)) == 2
    hx, hy = prepare_shapes(wolf, wolf1, opts_x, opts_y, workers=2, cache=tmp_path)
    assert _hit(hx) and _hit(hy)
    assert_same(hy, sy)


def test_a_cached_shape_is_not_sent_to_a_worker(wolf, wolf1, tmp_path):
    prepare_shape(wolf1, **OPTS, cache=tmp_path)  # Y is cached, X is not
    x, y = prepare_shapes(wolf, wolf1, OPTS, OPTS, workers=2, cache=tmp_path)
    assert _hit(y) and not _hit(x)
    # Y in a worker would have failed in the worker (a RuntimeError): found, it is not computed
    bad_x = dict(OPTS, scale="volume")
    with pytest.raises(ValueError, match="scale must be"):
        prepare_shapes(wolf, wolf1, bad_x, OPTS, workers=2, cache=tmp_path)


def test_worker_errors_and_a_failing_parent(wolf):
    with pytest.raises(RuntimeError, match=r"preparing wolf0 in a child process failed: "
                                           r"ValueError: scale must be") as exc:
        prepare_shapes(wolf, wolf, OPTS, dict(OPTS, scale="volume"), workers=2, cache=False)
    assert "\n" not in str(exc.value) and isinstance(exc.value.__cause__, ValueError)
    # X fails here while Y is in the worker (queued or running: cancelled or killed): X's
    # error, and the next pair still works
    for bad in (dict(scale="volume"), dict(laplacian="nope")):
        with pytest.raises(ValueError, match="scale must be|Laplacian"):
            prepare_shapes(wolf, wolf, dict(OPTS, **bad), OPTS, workers=2, cache=False)
    x, y = prepare_shapes(wolf, wolf, OPTS, OPTS, workers=2, cache=False)
    assert_same(x, y)


def _choice() -> int:
    return _auto_workers(10 * PARALLEL_MIN_WORK)


@pytest.mark.parametrize("backend", ["threading", "loky"])
def test_no_nested_processes_inside_joblib(backend):
    expected = 2 if joblib.cpu_count() >= 2 else 1
    assert _choice() == expected
    assert _auto_workers(PARALLEL_MIN_WORK - 1) == 1
    # a sweep's joblib workers (threads or loky processes): workers=None stays serial
    got = joblib.Parallel(n_jobs=2, backend=backend)(joblib.delayed(_choice)() for _ in range(2))
    assert got == [1, 1]
    with joblib.parallel_config(n_jobs=1):
        assert _choice() == 1


def test_an_unwritable_cache_is_a_warning(wolf, tmp_path, caplog):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with caplog.at_level(logging.WARNING, logger="qapcorr"):
        shape = prepare_shape(wolf, **OPTS, cache=blocker)
    assert shape.samples.indices.shape == (12,) and blocker.read_text() == "not a folder"
    assert any("cannot write" in r.getMessage() for r in caplog.records)
