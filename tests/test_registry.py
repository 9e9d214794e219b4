"""``qapcorr.registry.Registry`` itself, and that every name table of the package is one.

Real registries and real modules throughout: availability is checked against modules that are
(``numpy``) and are not (a name no package uses) on this interpreter's path.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import pytest

from qapcorr.registry import Registry, did_you_mean, modules_available

MISSING = "qapcorr_registry_test_no_such_module"


@dataclass(frozen=True)
class Backend:
    name: str
    requires: tuple[str, ...] = ()


class SelfChecking:
    """An entry that answers availability itself (like ``SolverInfo``)."""

    def __init__(self, ok: bool):
        self.ok = ok

    def is_available(self) -> bool:
        return self.ok


def test_lookup_listing_and_dict_view():
    reg: Registry[int] = Registry("colour")
    assert reg.register("red", 1) == 1
    reg.register("green", 2)
    assert reg.get("red") == 1 and reg["green"] == 2
    assert reg.names() == ("red", "green")  # registration order
    assert list(reg) == ["red", "green"] and len(reg) == 2 and sorted(reg) == ["green", "red"]
    assert "red" in reg and "blue" not in reg and 1 not in reg
    assert reg.items() == [("red", 1), ("green", 2)] and reg.values() == [1, 2]
    with pytest.raises(KeyError):
        reg["blue"]  # the dict view stays a dict: no suggestion, no alias


def test_unknown_name_message():
    reg: Registry[int] = Registry("colour")
    for i, name in enumerate(("red", "green", "blue")):
        reg.register(name, i)
    with pytest.raises(ValueError) as exc:
        reg.get("gren")
    assert str(exc.value) == ("unknown colour 'gren'; did you mean 'green'? "
                              "(known: blue, green, red)")
    with pytest.raises(ValueError) as exc:
        reg.get("purple")
    assert str(exc.value) == "unknown colour 'purple' (known: blue, green, red)"


def test_non_string_names():
    reg: Registry[int] = Registry("colour")
    reg.register("red", 1)
    with pytest.raises(TypeError, match="colour must be a name, got int"):
        reg.get(3)
    with pytest.raises(TypeError, match="non-empty strings"):
        reg.register("", 1)
    with pytest.raises(TypeError, match="non-empty strings"):
        reg.register(None, 1)  # type: ignore[arg-type]


def test_replacement_keeps_position():
    reg: Registry[Backend] = Registry("backend")
    reg.register("a", Backend("a"))
    reg.register("b", Backend("b"))
    new = Backend("a", requires=(MISSING,))
    reg.register("a", new)
    assert reg.get("a") is new and reg.names() == ("a", "b")


def test_availability_by_requires_and_by_the_entry():
    reg: Registry[object] = Registry("backend")
    reg.register("plain", Backend("plain"))
    reg.register("numpy", Backend("numpy", requires=("numpy", "numpy.linalg")))
    reg.register("missing", Backend("missing", requires=("numpy", MISSING)))
    reg.register("broken-parent", Backend("broken-parent", requires=(f"{MISSING}.child",)))
    reg.register("says-no", SelfChecking(False))
    reg.register("says-yes", SelfChecking(True))
    assert reg.available() == ("plain", "numpy", "says-yes")
    assert reg.is_available("numpy") and not reg.is_available("missing")
    assert not reg.is_available("broken-parent")
    with pytest.raises(ValueError, match="unknown backend 'nmupy'; did you mean 'numpy'"):
        reg.is_available("nmupy")
    # found on the path, not imported
    assert modules_available(["json"]) and not modules_available([MISSING])


def test_aliases_and_case_folding():
    reg: Registry[int] = Registry("set", casefold=True)
    reg.register("many-to-one", 1)
    reg.alias("many_to_one", "many-to-one")
    assert reg.get("Many-To-One") == 1 and reg.get("MANY_TO_ONE") == 1
    assert reg.resolve("many_to_one") == "many-to-one"
    assert reg.names() == ("many-to-one",) and "many_to_one" not in reg  # listings omit aliases
    with pytest.raises(ValueError, match=r"unknown set 'Many-To-On'; did you mean 'many-to-one'"):
        reg.get("Many-To-On")
    with pytest.raises(ValueError, match="no set 'nope'"):
        reg.alias("x", "nope")
    with pytest.raises(ValueError, match="lower case"):
        reg.register("Upper", 2)


def test_where_is_live():
    reg: Registry[Backend] = Registry("backend")
    needs = reg.where(lambda b: bool(b.requires))
    reg.register("a", Backend("a"))
    assert set(needs) == set() and len(needs) == 0
    reg.register("b", Backend("b", requires=("numpy",)))
    assert "b" in needs and "a" not in needs and "zzz" not in needs and needs == {"b"}


def test_did_you_mean():
    assert did_you_mean("mlip", ["milp", "lp"]) == "; did you mean 'milp'?"
    assert did_you_mean("zzzz", ["milp"]) == ""


# ---------------------------------------------------------------- the package's own tables
def _package_registries() -> list[Registry]:
    from qapcorr.cli import command_registry
    from qapcorr.core.constraints import CONSTRAINT_SETS
    from qapcorr.shapes.descriptors import DESCRIPTORS
    from qapcorr.shapes.distances import METRICS
    from qapcorr.shapes.spectral import LAPLACIANS
    from qapcorr.solvers.base import REGISTRY
    from qapcorr.studies._sweep.instances import INSTANCE_KINDS

    return [REGISTRY, CONSTRAINT_SETS, DESCRIPTORS, METRICS, LAPLACIANS, INSTANCE_KINDS,
            command_registry()]


@pytest.mark.parametrize("reg", _package_registries(), ids=lambda r: r.kind)
def test_every_table_gives_the_common_message(reg):
    assert isinstance(reg, Registry) and len(reg) >= 3
    name = reg.names()[0]
    with pytest.raises(ValueError) as exc:
        reg.get(name + "x")
    known = ", ".join(sorted(reg))
    assert str(exc.value) == (f"unknown {reg.kind} {name + 'x'!r}; did you mean {name!r}? "
                              f"(known: {known})")
    assert re.fullmatch(r"[\w -]+", reg.kind)
