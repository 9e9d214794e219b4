"""One registry helper for every name table of the package.

Solvers, constraint sets, descriptors, distance metrics, Laplacians, sweep instance kinds and CLI
commands are all looked up by name. Each table is a :class:`Registry`: the same lookup, the same
``ValueError`` with a did-you-mean hint and the known names, the same listing, and for optional
backends the same ``is_available()`` (an entry that declares ``requires``, the modules it
imports, is available when they can be found -- without importing them).

>>> from qapcorr.registry import Registry
>>> colours = Registry("colour")
>>> _ = colours.register("red", 1)
>>> colours.get("red")
1
>>> colours.get("rde")
Traceback (most recent call last):
...
ValueError: unknown colour 'rde'; did you mean 'red'? (known: red)
"""

from __future__ import annotations

import difflib
import importlib.util
from collections.abc import Iterable, Iterator
from typing import Generic, TypeVar

__all__ = ["Registry", "did_you_mean", "modules_available"]

T = TypeVar("T")


def did_you_mean(name: object, known: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``known`` to ``name``, or ``""``."""
    close = difflib.get_close_matches(str(name), list(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def modules_available(modules: Iterable[str]) -> bool:
    """True when every module in ``modules`` can be imported (found on the path, not imported)."""
    try:
        return all(importlib.util.find_spec(m) is not None for m in modules)
    except (ImportError, ValueError):  # a parent package that is missing or broken
        return False


class Registry(Generic[T]):
    """Entries by name, in registration order.

    Parameters
    ----------
    kind : str
        What an entry is, for messages (``"solver"``, ``"descriptor"``...).
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T) -> T:
        """Add ``entry`` under ``name`` (a later entry with the same name replaces it)."""
        if not isinstance(name, str) or not name:
            raise TypeError(f"{self.kind} names must be non-empty strings, got {name!r}")
        self._entries[name] = entry
        return entry

    def get(self, name: object) -> T:
        """The entry called ``name``.

        Raises
        ------
        TypeError
            ``name`` is not a string.
        ValueError
            No such entry; the message names the closest one and lists the known names.
        """
        if not isinstance(name, str):
            raise TypeError(f"{self.kind} must be a name, got {type(name).__name__}")
        try:
            return self._entries[name]
        except KeyError:
            raise ValueError(f"unknown {self.kind} {name!r}{did_you_mean(name, self._entries)} "
                             f"(known: {', '.join(sorted(self._entries))})") from None

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def available(self) -> tuple[str, ...]:
        """The names whose entry is usable here (see :meth:`is_available`)."""
        return tuple(n for n in self._entries if self.is_available(n))

    def is_available(self, name: str) -> bool:
        """Whether the entry's optional backend is installed.

        An entry with an ``is_available()`` method answers itself; one with a ``requires``
        attribute (module names) is available when they are importable; any other always is.
        """
        entry = self.get(name)
        check = getattr(entry, "is_available", None)
        if callable(check):
            return bool(check())
        return modules_available(getattr(entry, "requires", ()))

    def items(self) -> list[tuple[str, T]]:
        return list(self._entries.items())

    def values(self) -> list[T]:
        return list(self._entries.values())

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __getitem__(self, name: str) -> T:
        return self._entries[name]

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._entries)})"
