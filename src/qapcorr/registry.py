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
from collections.abc import Callable, Iterable, Iterator, Set
from typing import Generic, TypeVar

__all__ = ["Registry", "Selection", "did_you_mean", "modules_available"]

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

    The dict-like part (``name in reg``, ``reg[name]``, iteration, ``items()``, ``len``) sees the
    registered names only, exactly like the dicts the registries replace; :meth:`get` is the
    user-facing lookup: it also folds case (when asked) and follows aliases, and its failure is
    the common did-you-mean ``ValueError``.

    Parameters
    ----------
    kind : str
        What an entry is, for messages (``"solver"``, ``"descriptor"``...).
    casefold : bool
        When True, :meth:`get` looks names up in lower case (for names users type in several
        spellings, e.g. constraint sets); registered names must then be lower case.
    """

    def __init__(self, kind: str, *, casefold: bool = False):
        self.kind = kind
        self.casefold = casefold
        self._entries: dict[str, T] = {}
        self._aliases: dict[str, str] = {}

    def _check_name(self, name: object) -> str:
        if not isinstance(name, str) or not name:
            raise TypeError(f"{self.kind} names must be non-empty strings, got {name!r}")
        if self.casefold and name != name.lower():
            raise ValueError(f"{self.kind} names are looked up in lower case: register "
                             f"{name.lower()!r}, not {name!r}")
        return name

    def register(self, name: str, entry: T) -> T:
        """Add ``entry`` under ``name`` (a later entry with the same name replaces it)."""
        self._entries[self._check_name(name)] = entry
        self._aliases.pop(name, None)  # a real entry wins over an alias of the same name
        return entry

    def alias(self, alias: str, name: str) -> None:
        """Let :meth:`get` accept ``alias`` for the registered ``name`` (listings omit it)."""
        self._check_name(alias)
        if name not in self._entries:
            raise ValueError(f"cannot alias {alias!r} to {name!r}: no {self.kind} {name!r}")
        if alias in self._entries:
            raise ValueError(f"cannot alias {alias!r}: it is a registered {self.kind}")
        self._aliases[alias] = name

    def resolve(self, name: object) -> str:
        """The registered name ``name`` stands for (case folded, alias followed).

        Raises
        ------
        TypeError
            ``name`` is not a string.
        ValueError
            No such entry; the message names the closest one and lists the known names.
        """
        if not isinstance(name, str):
            raise TypeError(f"{self.kind} must be a name, got {type(name).__name__}")
        key = name.lower() if self.casefold else name
        key = self._aliases.get(key, key)
        if key not in self._entries:
            raise ValueError(f"unknown {self.kind} {name!r}{did_you_mean(key, self._entries)} "
                             f"(known: {', '.join(sorted(self._entries))})")
        return key

    def get(self, name: object) -> T:
        """The entry called ``name`` (see :meth:`resolve` for what it accepts and raises)."""
        return self._entries[self.resolve(name)]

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

    def where(self, predicate: Callable[[T], object]) -> Selection:
        """The names whose entry satisfies ``predicate``: a live set (later entries count)."""
        return Selection(self, predicate)

    def items(self) -> list[tuple[str, T]]:
        """``(name, entry)`` pairs, in registration order."""
        return list(self._entries.items())

    def values(self) -> list[T]:
        """The entries, in registration order."""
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


class Selection(Set[str]):
    """The names of a :class:`Registry` whose entry satisfies a predicate (a capability flag).

    A read-only set that asks the registry on every use, so a name registered later is in it
    when its entry qualifies -- a frozenset built at import time would miss it.

    >>> reg = Registry("number")
    >>> evens = reg.where(lambda n: n % 2 == 0)
    >>> _ = reg.register("two", 2)
    >>> "two" in evens, sorted(evens)
    (True, ['two'])
    """

    def __init__(self, registry: Registry[T], predicate: Callable[[T], object]):
        self._registry = registry
        self._predicate = predicate

    def __contains__(self, name: object) -> bool:
        return name in self._registry and bool(self._predicate(self._registry[name]))

    def __iter__(self) -> Iterator[str]:
        return (n for n, e in self._registry.items() if self._predicate(e))

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __repr__(self) -> str:
        return f"Selection({self._registry.kind!r}, {list(self)})"
