"""The package's functions and classes follow the project's docstring style (Google style).

Every public function and class of every module of ``diffbot_mj`` and ``analytic`` (a front door's names, and
the public names of the modules behind the doors, which the project's own code and its tests read) names each
of its parameters under ``Args:`` and, when its return annotation is not None, says what it returns under
``Returns:`` (or ``Yields:``); a class whose ``__init__`` takes arguments names each under ``Args:`` or, for a
dataclass's fields, ``Attributes:``.
A ``typing.Protocol`` is a structural type, never instantiated: it has no arguments to name.
A lazy door's names are resolved by reading them (``getattr``), which imports the private module.
The checked doors are the packages' (``diffbot_mj.<package>``) and the top-level ones users import first.
"""

import importlib
import inspect
import re
import typing
from pathlib import Path

import pytest

PACKAGES = ("cli", "closedloop", "comparison", "drake", "events", "experiment", "identify", "mainjob", "mcaplog", "outdir",
            "outputs", "render", "report", "simulation", "sweep")
#: the top-level doors, checked beside the packages' (imported by their own name)
TOP_DOORS = ("diffbot_mj", "analytic")

#: a section header of a Google-style docstring, e.g. "Args:" alone on its line
_HEADER = re.compile(r"^(?P<indent>[ \t]*)(?P<name>[A-Z][A-Za-z ]*):[ \t]*$")
#: an entry of Args: / Attributes:, e.g. "dt: ...", "dt (float): ...", "qpos_start, qpos_final: ...", "**kw: ..."
_ENTRY = re.compile(r"^(?P<names>\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?:\([^)]*\))?\s*:")


def sections(doc: str) -> dict[str, list[str]]:
    """Section name -> its lines (indented under the header), for every ``Name:`` header of ``doc``."""
    out: dict[str, list[str]] = {}
    lines = (doc or "").expandtabs().splitlines()
    i = 0
    while i < len(lines):
        m = _HEADER.match(lines[i])
        if not m:
            i += 1
            continue
        indent = len(m["indent"])
        body = []
        i += 1
        while i < len(lines) and (not lines[i].strip() or len(lines[i]) - len(lines[i].lstrip()) > indent):
            body.append(lines[i])
            i += 1
        out.setdefault(m["name"], []).extend(body)
    return out


def entry_names(body: list[str]) -> set[str]:
    """The names documented by a section's entries (the lines at its first entry's indentation), stars kept."""
    text = [ln for ln in body if ln.strip()]
    if not text:
        return set()
    indent = min(len(ln) - len(ln.lstrip()) for ln in text)
    names = set()
    for ln in text:
        if len(ln) - len(ln.lstrip()) != indent:
            continue
        m = _ENTRY.match(ln.strip())
        if m:
            names |= {n.strip() for n in m["names"].split(",")}
    return names


def _documents(names: set[str], param: inspect.Parameter) -> bool:
    if param.kind is inspect.Parameter.VAR_POSITIONAL:
        return bool({param.name, f"*{param.name}"} & names)
    if param.kind is inspect.Parameter.VAR_KEYWORD:
        return bool({param.name, f"**{param.name}"} & names)
    return param.name in names


def _returns_something(annotation) -> bool:
    return annotation is not inspect.Signature.empty and annotation not in (None, "None")


def docstring_problems(obj, label: str | None = None) -> list[str]:
    """What the docstring of a function or class lacks; empty when it follows the style."""
    label = label or getattr(obj, "__qualname__", repr(obj))
    doc = inspect.getdoc(obj) or ""
    if not doc.strip():
        return [f"{label}: no docstring"]
    problems = []
    secs = sections(doc)
    if inspect.isclass(obj):
        init = obj.__init__
        # object's or a builtin's __init__, or a Protocol's: no arguments of its own
        if not inspect.isfunction(init) or typing.Protocol in obj.__mro__:
            return []
        params = list(inspect.signature(init).parameters.values())[1:]
        names = entry_names(secs.get("Args", [])) | entry_names(secs.get("Attributes", []))
        where = "Args: or Attributes:"
    else:
        sig = inspect.signature(obj)
        params = [p for p in sig.parameters.values() if p.name not in ("self", "cls")]
        names = entry_names(secs.get("Args", []))
        where = "Args:"
        if _returns_something(sig.return_annotation) and not ("Returns" in secs or "Yields" in secs):
            ann = sig.return_annotation
            shown = ann if isinstance(ann, str) else inspect.formatannotation(ann)
            problems.append(f"{label}: returns {shown} but has no Returns: (or Yields:)")
    if params and not names and where == "Args:" and "Args" not in secs:
        problems.append(f"{label}: no Args: section")
    missing = [p.name for p in params if not _documents(names, p)]
    if missing:
        problems.append(f"{label}: {where} does not name {', '.join(missing)}")
    return problems


def door_callables(package: str) -> list[tuple[str, object]]:
    """``(package.name, object)`` of every function and class the package's door offers."""
    pkg = importlib.import_module(package if package in TOP_DOORS else f"diffbot_mj.{package}")
    out = []
    for name in pkg.__all__:
        obj = getattr(pkg, name)                    # a lazy door imports the owning module here
        if inspect.isfunction(obj) or inspect.isclass(obj):
            out.append((f"{package}.{name}", obj))
    return out


ROOT = Path(__file__).resolve().parents[1]


def module_names() -> list[str]:
    """Every module of ``diffbot_mj`` and ``analytic``, by its dotted name, from the source tree."""
    out = []
    for top in TOP_DOORS:
        for f in sorted((ROOT / top).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def module_callables(name: str) -> list[tuple[str, object]]:
    """``(module.name, object)`` of every public function and class defined in the module (its ``__all__``, or
    its names without a leading underscore), not the names it imports."""
    mod = importlib.import_module(name)
    names = getattr(mod, "__all__", None) or [n for n in vars(mod) if not n.startswith("_")]
    return [(f"{name}.{n}", o) for n in names if (inspect.isfunction(o := getattr(mod, n, None)) or inspect.isclass(o))
            and o.__module__ == name]


def test_every_public_function_and_class_of_every_module_documents_its_arguments_and_return():
    names = module_names()
    assert len(names) > 100 and "diffbot_mj.sweep._point" in names and "analytic.params" in names, names
    found = [c for n in names for c in module_callables(n)]
    assert len(found) > 500, len(found)
    problems = [p for label, obj in found for p in docstring_problems(obj, label)]
    assert not problems, f"{len(problems)} problems:\n" + "\n".join(problems)


@pytest.mark.parametrize("package", PACKAGES + TOP_DOORS)
def test_every_door_function_and_class_documents_its_arguments_and_return(package):
    found = door_callables(package)
    assert found, f"{package}'s door offers no function or class"
    problems = [p for label, obj in found for p in docstring_problems(obj, label)]
    assert not problems, "\n".join(problems)


def test_the_check_names_what_a_bad_docstring_lacks():
    def bad(path, dt: float, *rest, **options) -> int:
        """Does something.

        Args:
            path: the file.
        """

    def good(path, dt: float, *rest, **options) -> int:
        """Does something.

        Args:
            path: the file.
            dt: the time step [s].
            *rest: more paths.
            **options: passed on.

        Returns:
            The count.
        """

    def bare(x) -> None:
        """No sections."""

    class Bad:
        """A class whose arguments are not named."""

        def __init__(self, a, b=1):
            self.a, self.b = a, b

    problems = docstring_problems(bad, "bad")
    assert "bad: returns int but has no Returns: (or Yields:)" in problems
    assert "bad: Args: does not name dt, rest, options" in problems
    assert docstring_problems(good, "good") == []
    assert docstring_problems(bare, "bare") == ["bare: no Args: section", "bare: Args: does not name x"]
    assert docstring_problems(Bad, "Bad") == ["Bad: Args: or Attributes: does not name a, b"]

    class Shape(typing.Protocol):
        """A structural type: nothing to name."""

        def area(self) -> float: ...

    assert docstring_problems(Shape, "Shape") == []
    # an entry's continuation lines (deeper indentation) name nothing
    assert entry_names(["    a: one,", "        b: not an entry", "    c, d: two"]) == {"a", "c", "d"}
