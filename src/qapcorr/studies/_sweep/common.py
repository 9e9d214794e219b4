"""Small helpers shared by the sweep modules: canonical JSON, type checks, name hints."""

from __future__ import annotations

import difflib
import json
from collections.abc import Iterable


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


def hint(name: str, known: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest known name, or ``""``."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""
