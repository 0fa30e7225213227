"""docs/architecture.md names real modules, and the layering it states holds where it says 'never'."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_module_the_architecture_names_exists():
    text = (ROOT / "docs" / "architecture.md").read_text()
    names = set()
    for line in text.splitlines():
        if line.startswith("| `"):
            names |= set(re.findall(r"`([A-Za-z_/]+)`", line.split("|")[1]))
    assert len(names) > 20, names
    section = None
    for line in text.splitlines():
        if line.startswith("`analytic/`"):
            section = "analytic"
        elif line.startswith("`diffbot_mj/`"):
            section = "diffbot_mj"
        elif line.startswith("| `") and section:
            for n in re.findall(r"`([A-Za-z_/]+)`", line.split("|")[1]):
                p = ROOT / section / n.rstrip("/")
                assert p.with_suffix(".py").exists() or p.is_dir(), f"{section}/{n} named but missing"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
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
        bad = [i for i in _imports(f) if any(k in i for k in ("_runner", "_compare", "_model", "run_all", "sweep"))]
        assert not bad, (f, bad)
    assert _imports(ROOT / "diffbot_mj" / "errors.py") <= {"__future__", "signal"}
