"""docs/architecture.md names real modules, and the layering it states holds where it says 'never'."""

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=None)
def _parse_text(text: str) -> ast.Module:
    return ast.parse(text)


def _parse(path: Path) -> ast.Module:
    """The syntax tree of ``path``'s text, parsed once per content: the checks each walk every module, and a
    parse of the package is 0.6 s of CPU (measured: this file 6.5 s against 8.2 s). A tree is only read."""
    return _parse_text(Path(path).read_text())


def _named_modules(text: str) -> dict[str, set[str]]:
    """Package -> the modules named in the first column of its table in docs/architecture.md."""
    return {pkg: {m for mods, _ in rows for m in mods} for pkg, rows in _rows(text).items()}


def _table_problems(text: str, root: Path = ROOT) -> list[str]:
    """What the tables get wrong: a named module that does not exist, a module or package that is not named."""
    named = _named_modules(text)
    problems = []
    for pkg in ("analytic", "diffbot_mj"):
        have = {f.stem for f in (root / pkg).glob("*.py") if f.name != "__init__.py"}
        have |= {d.name for d in (root / pkg).iterdir() if (d / "__init__.py").is_file()}
        problems += [f"{pkg}/{n} named but missing" for n in sorted(named.get(pkg, set()) - have)]
        problems += [f"{pkg}/{n} exists but the table does not name it" for n in sorted(have - named.get(pkg, set()))]
    return problems


def test_the_architecture_tables_name_every_module_and_only_real_ones():
    problems = _table_problems((ROOT / "docs" / "architecture.md").read_text())
    assert not problems, "\n".join(problems)


def test_the_table_check_fails_on_a_wrong_table():
    text = (ROOT / "docs" / "architecture.md").read_text()
    assert _table_problems(text.replace("| `live` |", "| `livestream` |")) == [
        "diffbot_mj/livestream named but missing", "diffbot_mj/live exists but the table does not name it"]
    dropped = "\n".join(line for line in text.splitlines() if not line.startswith("| `limits` |"))
    assert _table_problems(dropped) == ["analytic/limits exists but the table does not name it"]


def _imports(path: Path) -> set[str]:
    tree = _parse(path)
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            out.add(("." * node.level) + mod)
    return out


def test_analytic_never_imports_mujoco_and_the_log_package_never_imports_the_simulator():
    for f in (ROOT / "analytic").glob("*.py"):
        assert not any(i == "mujoco" or i.startswith("mujoco.") or "diffbot_mj" in i for i in _imports(f)), f
    for f in (ROOT / "diffbot_mj" / "mcaplog").glob("*.py"):
        # a leaf of the MuJoCo side: mcap, protobuf, numpy, analytic, the leaves errors and provenance, itself
        bad = [i for i in _edges(f) if i.startswith("diffbot_mj")
               and not (i == "diffbot_mj"
                        or i.startswith(("diffbot_mj.errors", "diffbot_mj.provenance", "diffbot_mj.mcaplog")))]
        bad += [i for i in _imports(f) if i == "mujoco" or i.startswith("mujoco.")]
        assert not bad, (f, bad)
    assert _imports(ROOT / "diffbot_mj" / "errors.py") <= {"__future__", "signal", "os", "stat", "pathlib"}
    assert not [i for i in _imports(ROOT / "diffbot_mj" / "provenance.py") if "diffbot_mj" in i or "mujoco" in i]


# ---------------------------------------------------------------------------- private names stay private

OURS = ("diffbot_mj", "analytic")
CHECKED = ("diffbot_mj", "analytic", "comparisons", "benchmarks", "scripts", "tests")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


#: who may import a package's private modules (``diffbot_mj/render/_scene.py``) besides the package's own
#: modules: the tests and benchmarks, which test and measure the parts behind a front door
INTERNALS_OK = ("tests", "benchmarks")


def _private_module(mod_parts: list[str], root: Path) -> bool:
    """Whether the dotted module ``mod_parts`` (absolute, in this project) is a package's private module."""
    return bool(mod_parts) and _private(mod_parts[-1]) and (root.joinpath(*mod_parts).with_suffix(".py").is_file()
                                                            or (root.joinpath(*mod_parts) / "__init__.py").is_file())


def _private_uses(path: Path, root: Path = ROOT, source: str | None = None) -> list[str]:
    """Every place ``path`` reaches into a private module or name of this project. A package's private module
    (``render/_scene.py``) is imported only by the modules of its own package (``from ._scene import x``,
    ``from . import _scene``) and by the tests and benchmarks; everything else goes through the front door.
    ``source``: the text to check as if it were the file ``path`` (default: the file's own)."""
    tree = _parse(path) if source is None else ast.parse(source)
    bad, aliases = [], set()
    try:
        rel_parts = list(path.relative_to(root).parts)
    except ValueError:
        rel_parts = []
    internals_ok = bool(rel_parts) and rel_parts[0] in INTERNALS_OK
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if not (node.level > 0 or mod.split(".")[0] in OURS):
                continue
            comps = [c for c in mod.split(".") if c]
            own_package = node.level == 1
            if node.level and not own_package or not node.level and not internals_ok:
                # a private module reached from another package (or by a user of the package)
                if any(_private(c) for c in comps):
                    bad.append(f"{path.name}:{node.lineno}: from {'.' * node.level}{mod}")
            elif any(_private(c) for c in comps[:-1]) or (comps and _private(comps[-1]) and not node.level
                                                         and not _private_module(comps, root)):
                bad.append(f"{path.name}:{node.lineno}: from {'.' * node.level}{mod}")
            for a in node.names:
                if _private(a.name):
                    pkg_parts = comps if not node.level else rel_parts[:-node.level] + comps if rel_parts else []
                    module_ok = (own_package or (internals_ok and not node.level)) \
                        and _private_module(pkg_parts + [a.name], root)
                    if not module_ok:
                        bad.append(f"{path.name}:{node.lineno}: {a.name} from {'.' * node.level}{mod}")
                aliases.add(a.asname or a.name)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in OURS:
                    if any(_private(c) for c in a.name.split(".")):
                        bad.append(f"{path.name}:{node.lineno}: import {a.name}")
                    aliases.add(a.asname or a.name.split(".")[0])
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            v = node.value
            while isinstance(v, ast.Attribute):
                v = v.value
            if isinstance(v, ast.Name) and v.id in aliases:
                bad.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return bad


def _py_files(*dirs: str):
    for d in dirs:
        for f in sorted((ROOT / d).rglob("*.py")):
            if "node_modules" not in f.parts:
                yield f


def test_no_module_reaches_into_another_modules_private_names():
    bad = [b for f in _py_files(*CHECKED) for b in _private_uses(f)]
    assert not bad, "\n".join(bad)


def test_the_private_name_check_can_fail(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from diffbot_mj.simulation import _secret\nfrom analytic import rigid\nrigid._hidden()\n"
                 "from ._inner import _y\nimport diffbot_mj._native\nfrom ..render._scene import Track\n"
                 "from diffbot_mj.render import _scene\nfrom diffbot_mj.render._scene import Track\n")
    assert len(_private_uses(f)) == 7, _private_uses(f)
    # a test may reach behind the front door, never a module of another package (nor a user's script)
    t = ROOT / "tests" / "x.py"
    t_src = "from diffbot_mj.render import _scene\nfrom diffbot_mj.render._scene import Track\n"
    assert [b for b in _private_uses(t, source=t_src)] == []
    assert len(_private_uses(ROOT / "comparisons" / "x.py", source=t_src)) == 2
    assert len(_private_uses(ROOT / "diffbot_mj" / "cli.py", source="from .._scene import Track\n")) == 1
    assert _private_uses(ROOT / "diffbot_mj" / "render" / "_jobs.py",
                         source="from ._scene import Track\nfrom . import _scene\n") == []



# ---------------------------------------------------------------------------- no import circle


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _from_module(node: ast.ImportFrom, pkg: str) -> str:
    """The absolute module a ``from ... import`` statement of a module in package ``pkg`` names."""
    if not node.level:
        return node.module or ""
    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _edges(path: Path) -> set[str]:
    """The project modules ``path`` imports anywhere in it (module level or inside functions)."""
    me = _module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(_parse(path)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] in OURS}
        elif isinstance(node, ast.ImportFrom):
            mod = _from_module(node, pkg)
            if mod.split(".")[0] not in OURS:
                continue
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}     # `from pkg import module`
    return out


def test_the_package_has_no_import_circle():
    files = list(_py_files("diffbot_mj", "analytic"))
    mods = {_module_name(f): f for f in files}
    graph = {m: {e for e in _edges(f) if e in mods and e != m} for m, f in mods.items()}
    # a package's __init__ is imported before any of its modules: importing `diffbot_mj` (or
    # `analytic`) is not an edge back into a module that imports it
    for m in graph:
        graph[m] -= {".".join(m.split(".")[:i]) for i in range(1, m.count(".") + 1)}
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for e in sorted(graph[m]):
            if state.get(e) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(e):] + [e]))
            if e not in state:
                visit(e, stack + [e])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


# ---------------------------------------------------------------------------- public modules say what is public


def test_every_module_declares_its_public_names():
    import importlib

    missing, wrong, unlisted = [], [], []
    for f in _py_files("diffbot_mj", "analytic"):
        name = _module_name(f)
        if f.name in ("__main__.py",) or ".mjcf" in name or ".foxglove" in name:
            continue
        mod = importlib.import_module(name)
        listed = getattr(mod, "__all__", None)
        if listed is None:
            missing.append(name)
            continue
        wrong += [f"{name}.{n}" for n in listed if not hasattr(mod, n)]
        if f.name == "__init__.py":
            continue
        for node in _parse(f).body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_") \
                    and node.name not in listed:
                unlisted.append(f"{name}.{node.name}")
    assert not missing, f"modules without __all__: {missing}"
    assert not wrong, f"__all__ names that do not exist: {wrong}"
    assert not unlisted, f"public functions/classes missing from __all__ (list them or make them private): {unlisted}"


# ---------------------------------------------------------------------------- the "may import" table

def _rows(text: str) -> dict[str, list[tuple[list[str], str]]]:
    """Package -> its table's rows in order: (the row's modules, its last cell: what they may import)."""
    rows: dict[str, list] = {}
    section = None
    for line in text.splitlines():
        m = re.match(r"`(analytic|diffbot_mj)/`", line)
        if m:
            section = m.group(1)
        elif line.startswith("| `") and section:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows.setdefault(section, []).append(([n.rstrip("/") for n in re.findall(r"`([A-Za-z_/]+)`", cells[0])],
                                                 cells[-1]))
    return rows


def _project_imports(path: Path, root: Path) -> set[str]:
    """Every import of ``analytic`` or ``diffbot_mj`` in ``path`` (in functions too), as absolute dotted names."""
    out = set()
    for node in ast.walk(_parse(path)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = path.relative_to(root).with_suffix("").parts[:-node.level]
                names = ([".".join(base + (node.module,))] if node.module else
                         [".".join(base + (a.name,)) for a in node.names])
            else:
                names = [node.module or ""]
        else:
            continue
        out |= {n for n in names if n.split(".")[0] in ("analytic", "diffbot_mj")}
    return out


def _import_problems(text: str, root: Path = ROOT) -> list[str]:
    """Each import the table's "may import" column does not allow (the rule in docs/architecture.md)."""
    problems = []
    for pkg, rows in _rows(text).items():
        leaves = {m for mods, cell in rows if cell.startswith("—") for m in mods}
        for i, (mods, cell) in enumerate(rows):
            allowed = {n.rstrip("/") for n in re.findall(r"`([A-Za-z_./]+)`", cell)} | set(mods) | leaves
            if "above" in cell:
                allowed |= {m for ms, _ in rows[:i] for m in ms}
            for m in mods:
                files = [root / pkg / f"{m}.py"] if (root / pkg / f"{m}.py").exists() else \
                    sorted((root / pkg / m).glob("*.py"))
                for f in files:
                    for imp in sorted(_project_imports(f, root)):
                        parts = imp.split(".")
                        if parts[0] != pkg:
                            continue            # diffbot_mj on analytic: always allowed; analytic on diffbot_mj: tested apart
                        if len(parts) == 1 or parts[1] == "__version__" or parts[1] in allowed:
                            continue
                        problems.append(f"{pkg}/{f.relative_to(root / pkg)} imports {imp}, which its row does not allow "
                                        f"({cell})")
    return problems


def test_every_import_is_one_the_may_import_table_allows():
    problems = _import_problems((ROOT / "docs" / "architecture.md").read_text())
    assert not problems, "\n".join(problems)


def test_the_import_check_fails_on_an_edge_the_table_does_not_have():
    text = (ROOT / "docs" / "architecture.md").read_text()
    old = ("| `simulation` (the run, the speed bound, the warnings that reset), `checks`, `events` "
           "(the settled-contact trust check) |")
    assert old in text
    got = _import_problems(text.replace(old, "| `simulation`, `checks` |"))
    assert got and all(g.startswith("diffbot_mj/comparison/_compare.py imports diffbot_mj.events") for g in got), got


def _deferred_table(text: str) -> list[tuple[list[str], list[str]]]:
    """The rows of "Imports deferred for their cost": (packages, the modules that may import them in functions;
    ``mcaplog/`` stands for every module of that package)."""
    sec = text.split("## Imports deferred for their cost", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in sec.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            mods = re.findall(r"`([A-Za-z_/]+)`", re.sub(r"\([^)]*\)", "", cells[1]))      # not the (notes)
            rows.append((re.findall(r"`([A-Za-z_.]+)`", cells[0]), mods))
    return rows


def _function_level_imports(root: Path = ROOT) -> set[tuple[str, str]]:
    """(module, dotted third-party name) of every import inside a function of ``analytic`` or ``diffbot_mj``;
    the module as ``sweep`` or ``mcaplog/info`` (``analytic.x`` for the analytic package)."""
    import sys

    found = set()
    for pkg in ("analytic", "diffbot_mj"):
        for f in sorted((root / pkg).rglob("*.py")):
            rel = f.relative_to(root / pkg).with_suffix("").as_posix()
            mod = rel if pkg == "diffbot_mj" else f"analytic.{rel}"
            for fn in ast.walk(_parse(f)):
                if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                for node in ast.walk(fn):
                    if isinstance(node, ast.Import):
                        names = [a.name for a in node.names]
                    elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                        names = [f"{node.module}.{a.name}" for a in node.names]
                    else:
                        continue
                    found |= {(mod, n) for n in names
                              if n.split(".")[0] not in sys.stdlib_module_names | {"analytic", "diffbot_mj"}}
    return found


def _deferred_problems(text: str, root: Path = ROOT) -> list[str]:
    rows = _deferred_table(text)

    def listed(mod: str, name: str) -> bool:
        return any(any(name == p or name.startswith(p + ".") for p in pkgs)
                   and any(mod == m or (m.endswith("/") and mod.startswith(m)) for m in mods) for pkgs, mods in rows)

    return [f"{mod} imports {name} inside a function, which \"Imports deferred for their cost\" does not list"
            for mod, name in sorted(_function_level_imports(root)) if not listed(mod, name)]


def test_a_third_party_import_inside_a_function_is_one_the_doc_lists_with_its_cost():
    problems = _deferred_problems((ROOT / "docs" / "architecture.md").read_text())
    assert not problems, "\n".join(problems)


def test_the_deferred_import_check_fails_on_an_unlisted_one(tmp_path):
    text = (ROOT / "docs" / "architecture.md").read_text()
    pkg = tmp_path / "diffbot_mj"
    pkg.mkdir()
    (tmp_path / "analytic").mkdir()
    (pkg / "plots.py").write_text("def f():\n    import matplotlib.pyplot as plt\n    from numpy import linalg\n")
    (pkg / "mainjob").mkdir()
    (pkg / "mainjob" / "_holds_figures.py").write_text("def f():\n    import matplotlib.pyplot as plt\n    import os\n")
    got = _deferred_problems(text, tmp_path)
    assert got == ["plots imports matplotlib.pyplot inside a function, which \"Imports deferred for their cost\" "
                   "does not list",
                   "plots imports numpy.linalg inside a function, which \"Imports deferred for their cost\" "
                   "does not list"], got


# ---------------------------------------------------------------------------- a project import inside a function defers a cost


def _lazy_exports(root: Path) -> dict[str, dict[str, str]]:
    """Each lazy front door (``diffbot_mj`` and the packages whose ``__init__`` has an ``_EXPORTS``) -> its
    names -> the module that owns them."""
    out = {}
    for init in [root / "diffbot_mj" / "__init__.py", *sorted((root / "diffbot_mj").glob("*/__init__.py"))]:
        if not init.is_file():
            continue
        pkg = ".".join(init.parent.relative_to(root).parts)
        for node in _parse(init).body:
            if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "_EXPORTS" for t in node.targets):
                out[pkg] = {k: f"{pkg}.{v.lstrip('.')}" for k, v in ast.literal_eval(node.value).items()}
    return out


def _targets(node, me: str, is_pkg: bool, mods: set[str], lazy: dict[str, dict[str, str]]) -> list[str]:
    """The dotted names an import statement loads: project modules by name, third-party names as written."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = _from_module(node, me if is_pkg else me.rpartition(".")[0])
    out = []
    for a in node.names:
        sub = f"{base}.{a.name}"
        out.append(sub if sub in mods else lazy.get(base, {}).get(a.name, base))
    return out


def _undeferred_project_imports(text: str, root: Path = ROOT) -> list[str]:
    """Every project import inside a function whose module, imported at the top instead, would load none of the
    packages "Imports deferred for their cost" lists that the importing module does not load already (through its
    own top-level imports, transitively)."""
    costly = {p for pkgs, _ in _deferred_table(text) for p in pkgs}
    sec = text.split("Deferred through the project's own modules:", 1)[1].split("\n\n", 1)[0]
    costly |= set(re.findall(r"`([A-Za-z_][A-Za-z_.]*)` \(", sec))
    files = {}
    for pkg in OURS:
        for f in sorted((root / pkg).rglob("*.py")):
            rel = f.relative_to(root).with_suffix("")
            files[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = f
    mods, lazy = set(files), _lazy_exports(root)
    top: dict[str, list[str]] = {}
    inner: dict[str, list[tuple[int, list[str]]]] = {}
    for m, f in files.items():
        tree = _parse(f)
        is_pkg = f.name == "__init__.py"
        funcs = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
        in_func = {id(n) for fn in funcs for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))}
        top[m] = [t for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom)) and id(n) not in in_func
                  for t in _targets(n, m, is_pkg, mods, lazy)]
        inner[m] = [(n.lineno, _targets(n, m, is_pkg, mods, lazy)) for fn in funcs for n in fn.body
                    for n in ast.walk(n) if isinstance(n, (ast.Import, ast.ImportFrom))]
    memo: dict[str, set[str]] = {}

    def loads(m: str) -> set[str]:
        """The listed packages importing ``m`` loads (its packages' __init__ first)."""
        if m not in memo:
            memo[m] = set()
            got = {p for t in top.get(m, []) for p in costly if t == p or t.startswith(p + ".")}
            for t in top.get(m, []):
                if t in mods:
                    got |= loads(t)
            parts = m.split(".")
            got |= {x for i in range(1, len(parts)) for x in loads(".".join(parts[:i]))}
            memo[m] = got
        return memo[m]

    problems = set()
    for m, stmts in inner.items():
        if m in ("diffbot_mj.__main__", "diffbot_mj.native"):
            continue                  # their reasons are others (the doc names them)
        for line, targets in stmts:
            ours = [t for t in targets if t in mods]
            if ours and not any(loads(t) - loads(m) for t in ours):
                problems.add(f"{files[m].relative_to(root)}:{line} imports {', '.join(sorted(set(ours)))} inside a "
                             "function, but at the top it would load nothing listed that the module does not load "
                             "already: import it at the top")
    return sorted(problems)


def test_a_project_import_inside_a_function_defers_a_listed_cost():
    """An import inside a function hides an edge of the module graph; it is there only where it keeps a listed
    package (the table above) out of a command that does not need it."""
    problems = _undeferred_project_imports((ROOT / "docs" / "architecture.md").read_text())
    assert not problems, "\n".join(problems)


def test_the_project_deferral_check_fails_on_an_import_that_defers_nothing(tmp_path):
    text = (ROOT / "docs" / "architecture.md").read_text()
    (tmp_path / "analytic").mkdir()
    (tmp_path / "analytic" / "__init__.py").write_text("")
    pkg = tmp_path / "diffbot_mj"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("_EXPORTS = {'build': 'sim'}\n")
    (pkg / "sim.py").write_text("import mujoco\n")
    (pkg / "pure.py").write_text("import numpy\n")
    (pkg / "cli.py").write_text("def f():\n    from . import sim\n\n\ndef g():\n    from .pure import x\n"
                                "    from diffbot_mj import build\n")
    (pkg / "runner.py").write_text("import mujoco\n\n\ndef f():\n    from . import sim\n")
    got = _undeferred_project_imports(text, tmp_path)
    assert [g.split(" inside")[0] for g in got] == ["diffbot_mj/cli.py:6 imports diffbot_mj.pure",
                                                    "diffbot_mj/runner.py:5 imports diffbot_mj.sim"], got


# ---------------------------------------------------------------------------- packages: a small front door each

#: the most names a package's front door (its ``__init__``'s ``__all__``) offers
FRONT_DOOR_MAX = 15


def _packages(root: Path = ROOT) -> dict[str, list[str]]:
    """``diffbot_mj``'s packages -> the names of their front door: a literal ``__all__``, or a lazy door's
    ``_EXPORTS`` (:func:`_lazy_exports`, whose ``__all__`` is built from it)."""
    lazy = _lazy_exports(root)
    out = {}
    for d in sorted((root / "diffbot_mj").iterdir()):
        init = d / "__init__.py"
        if not init.is_file():
            continue
        names = list(lazy.get(f"diffbot_mj.{d.name}", {}))
        for node in _parse(init).body:
            if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in node.targets) \
                    and not names:
                names = list(ast.literal_eval(node.value))
        out[d.name] = names
    return out


def _door_problems(root: Path = ROOT) -> list[str]:
    """A front door over ``FRONT_DOOR_MAX`` names; a module outside a package using a name of it that its front
    door does not offer (``from .render import x``, ``from . import render`` then ``render.x``, and the same
    spelled absolutely)."""
    doors = _packages(root)
    problems = [f"diffbot_mj/{p}/__init__.py offers {len(n)} names, more than {FRONT_DOOR_MAX}"
                for p, n in doors.items() if len(n) > FRONT_DOOR_MAX]
    for f in sorted((root / "diffbot_mj").rglob("*.py")):
        rel = f.relative_to(root / "diffbot_mj").parts
        home = rel[0] if len(rel) > 1 else None          # the package the file belongs to
        depth = len(rel)                                  # dots that reach diffbot_mj
        tree = _parse(f)
        door_alias = {}
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level == depth:
                mod = node.module or ""
            elif not node.level and (node.module or "").startswith("diffbot_mj"):
                mod = (node.module or "").removeprefix("diffbot_mj").lstrip(".")
            else:
                continue
            pkg = mod.split(".")[0]
            if mod and pkg in doors and pkg != home:
                if mod != pkg:
                    problems.append(f"{f.relative_to(root)}:{node.lineno} imports {mod} behind {pkg}'s front door")
                problems += [f"{f.relative_to(root)}:{node.lineno} imports {a.name} from {pkg}, whose front door "
                             "does not offer it" for a in node.names if a.name not in doors[pkg]]
            elif not mod:
                door_alias |= {a.asname or a.name: a.name for a in node.names if a.name in doors and a.name != home}
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in door_alias:
                pkg = door_alias[node.value.id]
                if node.attr not in doors[pkg]:
                    problems.append(f"{f.relative_to(root)}:{node.lineno} uses {pkg}.{node.attr}, which {pkg}'s "
                                    "front door does not offer")
    return sorted(set(problems))


def test_every_package_is_used_through_its_small_front_door():
    problems = _door_problems()
    assert not problems, "\n".join(problems)


def test_the_front_door_check_fails_on_a_name_behind_the_door(tmp_path):
    pkg = tmp_path / "diffbot_mj"
    (pkg / "render").mkdir(parents=True)
    (pkg / "render" / "__init__.py").write_text("__all__ = ['video']\n")
    (pkg / "render" / "_video.py").write_text("def video():\n    pass\n\ndef frames():\n    pass\n")
    (pkg / "big").mkdir()
    (pkg / "big" / "__init__.py").write_text(f"__all__ = {[f'n{i}' for i in range(FRONT_DOOR_MAX + 1)]}\n")
    (pkg / "cli.py").write_text("from .render import video, frames\nfrom . import render\nrender.frames()\n"
                                "render.video()\nfrom .render._video import frames\n")
    assert _door_problems(tmp_path) == [
        "diffbot_mj/big/__init__.py offers 16 names, more than 15",
        "diffbot_mj/cli.py:1 imports frames from render, whose front door does not offer it",
        "diffbot_mj/cli.py:3 uses render.frames, which render's front door does not offer",
        "diffbot_mj/cli.py:5 imports frames from render, whose front door does not offer it",
        "diffbot_mj/cli.py:5 imports render._video behind render's front door"]
