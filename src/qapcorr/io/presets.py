"""Solver presets: one TOML file per configured solver run, in the top-level ``solvers/`` folder.

A preset names a solver and its options::

    # solvers/milp-highs.toml
    solver = "milp"
    description = "RLT-1 MILP on HiGHS"
    time_limit = 60
    [options]
    backend = "highs"

Experiments compare configurations by listing preset files. Presets are found (in this order)
as a path, in ``$QAPCORR_PRESETS``, in ``./solvers``, in the source checkout's ``solvers/`` and
in the copy shipped inside the wheel (``qapcorr/presets``).
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..registry import did_you_mean

__all__ = ["Preset", "load_preset", "list_presets", "preset_dirs"]


@dataclass(frozen=True)
class Preset:
    """A named solver configuration."""

    name: str
    solver: str
    time_limit: float | None = None
    options: dict = field(default_factory=dict)
    description: str = ""
    path: str = ""


def preset_dirs() -> list[Path]:
    """Folders searched for presets, first match wins."""
    # Relative to the package folder (qapcorr/), not to this module's io/ subfolder: the
    # checkout's solvers/ is two levels above the package (src layout), and the wheel ships
    # them as qapcorr/presets (pyproject's force-include).
    pkg = Path(__file__).resolve().parents[1]
    dirs = []
    if os.environ.get("QAPCORR_PRESETS"):
        dirs += [Path(p) for p in os.environ["QAPCORR_PRESETS"].split(os.pathsep) if p]
    dirs += [Path.cwd() / "solvers", pkg.parents[1] / "solvers", pkg / "presets"]
    seen, out = set(), []
    for d in dirs:
        if d.is_dir() and d.resolve() not in seen:
            seen.add(d.resolve())
            out.append(d)
    return out


def list_presets() -> dict[str, Path]:
    """``name -> path`` of every preset found."""
    found: dict[str, Path] = {}
    for d in preset_dirs():
        for f in sorted(d.glob("*.toml")):
            found.setdefault(f.stem, f)
    return found


def _parse(path: Path) -> Preset:
    """Read and validate one preset file; ``ValueError`` naming the file and the problem."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"preset {path}: not valid TOML ({exc})") from exc
    except RecursionError:
        raise ValueError(f"preset {path}: not valid TOML (nested too deeply)") from None
    except OSError as exc:
        raise ValueError(f"preset {path}: cannot be read ({exc.strerror or exc})") from exc
    if "solver" not in data or not isinstance(data["solver"], str) or not data["solver"]:
        raise ValueError(f"preset {path}: needs a string key 'solver' (a solver name)")
    unknown = set(data) - {"solver", "time_limit", "options", "description"}
    if unknown:
        raise ValueError(f"preset {path}: unknown keys {sorted(unknown)} (known: solver, "
                         "time_limit, options, description)")
    opts = data.get("options", {})
    if not isinstance(opts, dict):
        raise ValueError(f"preset {path}: 'options' must be a table")
    tl = data.get("time_limit")
    if tl is not None and (isinstance(tl, bool) or not isinstance(tl, int | float)
                           or not math.isfinite(tl) or tl <= 0):
        raise ValueError(f"preset {path}: time_limit must be a positive, finite number of "
                         f"seconds, got {tl!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ValueError(f"preset {path}: description must be a string")
    return Preset(path.stem, data["solver"], None if tl is None else float(tl), dict(opts),
                  desc, str(path))


def load_preset(name_or_path: str | os.PathLike) -> Preset:
    """Load a preset by name (see :func:`preset_dirs`) or by path to a ``.toml`` file."""
    if not isinstance(name_or_path, str | os.PathLike):
        raise TypeError(f"preset must be a name or a path, got {type(name_or_path).__name__}")
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.is_file():
        if not p.exists():
            raise FileNotFoundError(f"no such preset file: {p}")
        if p.is_dir():
            raise ValueError(f"preset {p}: is a directory, not a .toml file")
        return _parse(p)
    found = list_presets()
    key = str(name_or_path)
    if key not in found:
        raise ValueError(f"unknown preset {key!r}{did_you_mean(key, found)} "
                         f"(known: {', '.join(sorted(found))})")
    return _parse(found[key])
