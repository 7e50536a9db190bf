"""docs/equations.md names real code: every dotted path resolves, every equation and table is there."""

import importlib
import inspect
import pathlib
import re
import types

import pytest

DOC = pathlib.Path(__file__).resolve().parents[1] / "docs" / "equations.md"
PATH = re.compile(r"`(tercap_drake(?:\.[A-Za-z_][A-Za-z0-9_]*)+)`")
EQUATION_ROW = re.compile(r"^\|\s*\((\d+)\)\s*\|", re.MULTILINE)
TABLE_ROW = re.compile(r"^\|\s*Table (\d+)\s*\|", re.MULTILINE)


def resolve(dotted: str):
    """The object a dotted path names: import the package, then walk attributes, importing a
    submodule where a module has no attribute of that name. Raises ImportError/AttributeError."""
    parts = dotted.split(".")
    obj = importlib.import_module(parts[0])
    for i, part in enumerate(parts[1:], start=2):
        if isinstance(obj, types.ModuleType) and not hasattr(obj, part):
            name = ".".join(parts[:i])
            try:
                obj = importlib.import_module(name)
                continue
            except ModuleNotFoundError as e:
                if e.name != name:
                    raise  # the module exists but its own imports fail: a real error
                raise AttributeError(f"{dotted}: {'.'.join(parts[:i - 1])} has no attribute or submodule {part!r}")
        obj = getattr(obj, part)  # AttributeError names the missing part
        if isinstance(obj, types.ModuleType) and obj.__name__ != ".".join(parts[:i]):
            raise AttributeError(f"{dotted}: {'.'.join(parts[:i])} is an imported module alias, not a submodule")
    return obj


def defined_where_named(dotted: str, obj) -> bool:
    """A module-level function or class must be named by the module that defines it (not a re-export)."""
    parent = dotted.rsplit(".", 1)[0]
    if not (inspect.isfunction(obj) or inspect.isclass(obj) or type(obj).__name__ == "CPUDispatcher"):
        return True
    if not isinstance(resolve(parent), types.ModuleType):
        return True  # a method or nested attribute: checked by getattr alone
    return getattr(obj, "__module__", parent) == parent


def doc_text() -> str:
    return DOC.read_text()


def doc_paths() -> list[str]:
    return sorted(set(PATH.findall(doc_text())))


def test_doc_names_many_paths():
    assert len(doc_paths()) > 50


@pytest.mark.parametrize("dotted", doc_paths())
def test_path_resolves(dotted):
    obj = resolve(dotted)
    assert defined_where_named(dotted, obj), (
        f"{dotted}: defined in {obj.__module__}; name the defining module in docs/equations.md")


def test_every_equation_and_table_has_a_row():
    text = doc_text()
    assert sorted(int(n) for n in EQUATION_ROW.findall(text)) == list(range(1, 20))
    assert sorted(int(n) for n in TABLE_ROW.findall(text)) == list(range(1, 6))


def test_every_row_names_code_or_says_not_implemented():
    for line in doc_text().splitlines():
        if EQUATION_ROW.match(line) or TABLE_ROW.match(line):
            assert PATH.search(line), f"no dotted path in: {line[:60]}"
            if "Not implemented" in line:
                assert line.startswith("| (5)"), f"unexpected 'Not implemented' row: {line[:60]}"


@pytest.mark.parametrize("bad", [
    "tercap_drake.perception.observer.foot_force",        # misspelled function
    "tercap_drake.perception.observr.foot_forces",        # misspelled module
    "tercap_drake.mapping.gp_map.GpField.ad",             # misspelled method
    "tercap_drake.locomotion.gait.d.TRIPODS",             # through an import alias
])
def test_resolver_rejects_wrong_paths(bad):
    with pytest.raises((ImportError, AttributeError)):
        resolve(bad)


def test_resolver_rejects_re_exports():
    # LocalTrace is importable from planner (re-exported) but defined in planner_objective.
    dotted = "tercap_drake.planning.planner.LocalTrace"
    assert not defined_where_named(dotted, resolve(dotted))
