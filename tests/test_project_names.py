"""Every name the project's code reads off one of its own modules exists there.

The benchmarks and the comparison scripts are not run by the test suite, so a module split or a rename that
leaves one of them calling a name that moved would only show when someone runs it (a benchmark's ``--maps``
run stopping at its first map, say). This reads every file of ``diffbot_mj``, ``analytic``, ``comparisons``,
``benchmarks``, ``scripts`` and ``tests`` with ``ast`` and checks, against the imported modules:

* ``from diffbot_mj.x import name`` / ``from analytic.x import name``: ``name`` is a module or an attribute of
  ``x``;
* ``alias.name`` (read or assigned) where ``alias`` is bound to a project module by an import;
* ``monkeypatch.setattr(alias, "name", ...)`` and ``setattr("diffbot_mj.x.name", ...)``: the patched name exists
  (a patch of an absent name would test nothing).

``test_the_check_finds_each_kind`` proves that it can fail.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CODE = ("diffbot_mj", "analytic", "comparisons", "benchmarks", "scripts", "tests")
PROJECT = ("diffbot_mj", "analytic")


def _project(module: str | None) -> bool:
    return bool(module) and module.split(".")[0] in PROJECT


def _module_or_none(name: str):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name == name:          # not a module (an attribute); a module that fails to import is reported
            return None
        raise


def _has(module: str, name: str) -> bool:
    """``module`` has ``name``: an attribute, or a submodule (which is an attribute only once imported)."""
    return hasattr(importlib.import_module(module), name) or _module_or_none(f"{module}.{name}") is not None


def problems_in(path: Path, shown: str) -> list[str]:
    """What ``path`` reads off a project module that the module does not have.

    Args:
        path: a Python file.
        shown: the file's name in the messages.

    Returns:
        One message per missing name: file, line, module and name.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    aliases: dict[str, str] = {}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if _project(a.name):
                    # ``import diffbot_mj.sweep`` binds ``diffbot_mj``; ``import x.y as z`` binds z to x.y
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and _project(node.module):
            parent = importlib.import_module(node.module)
            for a in node.names:
                if a.name == "*":
                    continue
                sub = _module_or_none(f"{node.module}.{a.name}")
                if sub is not None:
                    aliases[a.asname or a.name] = sub.__name__
                elif not hasattr(parent, a.name):
                    out.append(f"{shown}:{node.lineno}: {node.module} has no {a.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            if not _has(aliases[node.value.id], node.attr):
                out.append(f"{shown}:{node.lineno}: {aliases[node.value.id]} has no {node.attr}")
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "setattr"
              and len(node.args) >= 2):
            target, name = node.args[0], node.args[1]
            if (isinstance(target, ast.Name) and target.id in aliases and isinstance(name, ast.Constant)
                    and isinstance(name.value, str)):
                if not _has(aliases[target.id], name.value):
                    out.append(f"{shown}:{node.lineno}: setattr of {aliases[target.id]}.{name.value}, which is absent")
            elif isinstance(target, ast.Constant) and isinstance(target.value, str) and _project(target.value):
                mod, _, attr = target.value.rpartition(".")
                if not _has(mod, attr):
                    out.append(f"{shown}:{node.lineno}: setattr of {target.value}, which is absent")
    return out


def test_every_project_name_the_code_reads_exists():
    files = sorted(p for d in CODE for p in (ROOT / d).rglob("*.py") if "node_modules" not in p.parts)
    assert len(files) > 250 and any(p.parent.name == "benchmarks" for p in files)
    problems = [m for p in files for m in problems_in(p, str(p.relative_to(ROOT)))]
    assert not problems, "\n".join(problems)


def test_the_check_finds_each_kind(tmp_path):
    f = tmp_path / "bench_x.py"
    f.write_text("from diffbot_mj.sweep import _cost as cost\n"
                 "from analytic.params import resolve\n"
                 "from analytic.overrides import resolve as fine\n"
                 "import analytic.control as control\n"
                 "cost.CACHE_BYTES = 0\n"
                 "control.Odometry\n"
                 "def test(monkeypatch):\n"
                 "    monkeypatch.setattr(cost, 'shared_references', None)\n"
                 "    monkeypatch.setattr('diffbot_mj.sweep._cost.clear_references', None)\n"
                 "    monkeypatch.setattr(cost, 'FloorRun', None)\n")
    assert problems_in(f, "bench_x.py") == [
        "bench_x.py:2: analytic.params has no resolve",
        "bench_x.py:5: diffbot_mj.sweep._cost has no CACHE_BYTES",
        "bench_x.py:6: analytic.control has no Odometry",
        "bench_x.py:8: setattr of diffbot_mj.sweep._cost.shared_references, which is absent",
        "bench_x.py:9: setattr of diffbot_mj.sweep._cost.clear_references, which is absent",
    ]
