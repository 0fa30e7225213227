"""Every JSON the tool writes is strict JSON: no ``NaN``, ``Infinity`` or ``-Infinity`` tokens (which
Python's json module writes by default and most other readers refuse).

Two sides: every ``json.dump``/``json.dumps`` call of the package passes ``allow_nan=False`` (so a non-finite
value is a loud error at the writer, never a file another reader cannot parse; the writers of results run
their values through ``outdir.json_safe`` first, which turns them into ``null`` and names them), and a
result that holds non-finite values is written as ``null``.
"""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

from diffbot_mj.outdir import json_safe, write_json

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("diffbot_mj", "analytic", "comparisons")


def _json_writes():
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            tree = ast.parse(f.read_text(), str(f))
            for node in ast.walk(tree):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                        and node.func.attr in ("dump", "dumps") and isinstance(node.func.value, ast.Name)
                        and node.func.value.id == "json"):
                    yield f.relative_to(ROOT), node


def test_every_json_writer_of_the_package_refuses_nan_and_infinity():
    calls = list(_json_writes())
    assert len(calls) >= 10, calls                  # the scan finds the writers (it cannot pass vacuously)
    lax = [f"{f}:{n.lineno}" for f, n in calls
           if not any(k.arg == "allow_nan" and isinstance(k.value, ast.Constant) and k.value.value is False
                      for k in n.keywords)]
    assert not lax, f"json.dump(s) without allow_nan=False: {lax}"


def test_a_result_with_non_finite_values_is_written_as_strict_json(tmp_path):
    errors: dict[str, str] = {}
    obj = {"a": math.nan, "b": [1.0, math.inf, -math.inf], "c": {"d": 2.5}}
    assert json_safe(obj, errors) == {"a": None, "b": [1.0, None, None], "c": {"d": 2.5}}
    assert errors == {"a": "not finite (nan)", "b[1]": "not finite (inf)", "b[2]": "not finite (-inf)"}
    text = write_json(tmp_path / "x.json", obj).read_text()
    assert not any(t in text for t in ("NaN", "Infinity")), text

    def strict(token):
        raise AssertionError(f"non-strict token {token}")

    assert json.loads(text, parse_constant=strict)["b"] == [1.0, None, None]

