"""Data shipped inside the package, so the demos need nothing from outside.

* ``qaplib/chr12a.dat`` (+ ``.sln``): a small QAPLIB instance for ``qapcorr solve``.
* meshes for ``qapcorr demo``.

Provenance and terms (the TOSCA meshes: academic use only) are in ``README.md`` beside this
file; the qapcorr licence does not cover these files.
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent


def qaplib_path(name: str = "chr12a") -> Path:
    """Path of a bundled QAPLIB ``.dat`` file."""
    path = HERE / "qaplib" / f"{name}.dat"
    if not path.exists():
        known = sorted(p.stem for p in (HERE / "qaplib").glob("*.dat"))
        raise ValueError(f"no bundled QAPLIB instance {name!r} (bundled: {', '.join(known)})")
    return path
