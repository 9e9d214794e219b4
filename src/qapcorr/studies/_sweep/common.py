"""Small helpers shared by the sweep modules: canonical JSON and type checks.

Name hints are :func:`qapcorr.registry.did_you_mean`, shared with every registry.
"""

from __future__ import annotations

import json


def canonical(obj) -> str:
    """Compact JSON with sorted keys: the same data gives the same text (keys, caches)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def check_type(value, types: tuple[type, ...], where: str) -> None:
    """``TypeError`` naming ``where`` unless ``value`` is one of ``types``."""
    # bool is an int subclass: accept it only where bool is asked for.
    ok = isinstance(value, types) and (bool in types or not isinstance(value, bool))
    if not ok:
        want = " or ".join(t.__name__ for t in types)
        raise TypeError(f"{where} must be {want}, got {type(value).__name__} {value!r}")

