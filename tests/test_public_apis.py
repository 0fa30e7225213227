"""No private name of a third-party library anywhere in the project's code: only what mcap, foxglove-sdk, Ray,
MuJoCo and pydrake publish.

A private name is one that starts with an underscore (not a dunder): a module (``ray._private``,
``mcap._chunk_builder``), an attribute of one of those libraries' modules (``mujoco._functions``), or a
name-mangled attribute of any object (``writer._Writer__statistics``: the class's own private field). The check
reads every module of the project's code with ``ast``: imports, attribute chains from a name bound to one of
those libraries, name-mangled attributes on anything, and the string arguments of ``getattr`` / ``setattr`` /
``hasattr`` / ``delattr`` / ``importlib.import_module`` / ``__import__`` (a private name spelled as a
string is still private). ``test_the_check_finds_each_kind`` proves that it can fail.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the code that must keep to public APIs (tests may probe internals of their own project, not these)
CODE = ("diffbot_mj", "analytic", "comparisons", "benchmarks", "scripts")
LIBRARIES = ("mcap", "mcap_protobuf", "foxglove", "foxglove_schemas_protobuf", "ray", "mujoco", "pydrake")
_MANGLED = re.compile(r"^_[A-Za-z]\w*?__\w+$")  # _Class__attr: a class's own private field, from outside it
_NAME_CALLS = {"getattr", "setattr", "hasattr", "delattr"}
_MODULE_CALLS = {"import_module", "__import__"}


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _library(module: str) -> bool:
    return module.split(".")[0] in LIBRARIES


def _private_module(module: str) -> str | None:
    """The first private part of a library's dotted module path."""
    if not _library(module):
        return None
    return next((p for p in module.split(".") if _private(p)), None)


def violations(source: str, filename: str = "<source>") -> list[str]:
    """Every use of a library's private name in ``source``: ``"line: what"``."""
    tree = ast.parse(source, filename)
    aliases: dict[str, str] = {}   # a name bound to a library module -> its dotted path
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if _private_module(a.name):
                    out.append(f"{node.lineno}: import {a.name}")
                if _library(a.name):
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and _library(node.module):
            if _private_module(node.module):
                out.append(f"{node.lineno}: from {node.module} import ...")
            for a in node.names:
                if _private(a.name):
                    out.append(f"{node.lineno}: from {node.module} import {a.name}")
                else:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            if _MANGLED.match(node.attr):
                out.append(f"{node.lineno}: .{node.attr} (name-mangled)")
                continue
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in aliases and _private(node.attr):
                out.append(f"{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.Call) and node.args:
            fn = node.func
            name = fn.id if isinstance(fn, ast.Name) else fn.attr if isinstance(fn, ast.Attribute) else ""
            if name in _NAME_CALLS and len(node.args) > 1:
                arg = node.args[1]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    obj = node.args[0]
                    on_library = isinstance(obj, ast.Name) and obj.id in aliases
                    if _MANGLED.match(arg.value) or (on_library and _private(arg.value)):
                        out.append(f"{node.lineno}: {name}(..., {arg.value!r})")
            elif name in _MODULE_CALLS:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str) and _private_module(arg.value):
                    out.append(f"{node.lineno}: {name}({arg.value!r})")
    return sorted(set(out), key=lambda s: int(s.split(":")[0]))


def project_modules() -> list[Path]:
    files = [p for d in CODE for p in sorted((ROOT / d).rglob("*.py"))]
    return [p for p in files if not any(part in {"__pycache__", "_native", "build"} for part in p.parts)]


def test_no_private_name_of_a_library_in_the_project():
    files = project_modules()
    assert len(files) > 60 and any(p.name == "_mcapfile.py" for p in files) and any(p.name == "_ray_engine.py"
                                                                                  for p in files)
    found = {str(p.relative_to(ROOT)): v for p in files if (v := violations(p.read_text(), str(p)))}
    assert found == {}


BAD = '''
import ray._private.ray_constants
import mujoco as mj
from mcap._chunk_builder import ChunkBuilder
from mcap.writer import Writer, _private_helper
from foxglove import _foxglove_py
import importlib

w = Writer(None)
stats = w._Writer__statistics
cb = getattr(w, "_Writer__chunk_builder")
ok = hasattr(mj, "_functions")
f = mj._functions.mj_step
setattr(ray._private.ray_constants, "ENABLE_RAY_CLUSTER", False)
m = importlib.import_module("pydrake.common._module_py")
'''

GOOD = '''
import ray
import mujoco
from mcap.writer import Writer
from mcap.records import Message

class Mine:
    def __init__(self):
        self._w = Writer(None)        # our own private attribute: fine
        self.__dict__.update({})      # a dunder: not private

def f(obj):
    return mujoco.mj_step, obj._w, getattr(obj, "_w"), ray.init, Message.__name__
'''


@pytest.mark.parametrize("needle", [
    "import ray._private.ray_constants", "from mcap._chunk_builder import", "import _private_helper",
    "from foxglove import _foxglove_py", "._Writer__statistics", "'_Writer__chunk_builder'", "'_functions'",
    "mj._functions", "ray._private", "import_module('pydrake.common._module_py')"])
def test_the_check_finds_each_kind(needle):
    """Each kind of private use in BAD is reported (the check can fail), and none in GOOD."""
    found = violations(BAD)
    assert any(needle in v for v in found), (needle, found)


def test_the_check_passes_public_use_and_the_projects_own_private_names():
    assert violations(GOOD) == []
