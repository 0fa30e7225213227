"""Does the plugin's C number parser take exactly the strings the command line takes? The long fuzzing study.

    .venv/bin/python benchmarks/study_plugin_parse.py [--examples 40000] [--seed 20261215] [--json]

The property and the string strategies are tests/test_plugin_parse.py's (``diffbot_dcmotor_parse_attribute``
against ``diffbot ... --set NAME=TEXT``: the same strings accepted, with the bit-identical double, the same
refused, each refusal naming the attribute, the value and its range); the test runs a short version of it
(see ``test_c_parser_agrees_with_the_command_line``). This runs --examples strings with the same seed and,
unlike the test, does not stop at the first disagreement: it counts every outcome. Prints the counts, the
disagreement rate and its 95 % upper bound (3/N when there is none: a class of strings rarer than that among
the generated ones can still hide), the first disagreements, and the time. Exit 1 if any string disagrees.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from hypothesis import HealthCheck, given, seed, settings  # noqa: E402

import test_plugin_parse as tp  # noqa: E402
from diffbot_mj import native  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=40000, help="strings to try (default 40000; the test: "
                    "see tests/test_plugin_parse.py)")
    ap.add_argument("--seed", type=int, default=tp.SEED, help="hypothesis seed (default the test's)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if args.examples < 1:
        print(f"study_plugin_parse: --examples {args.examples}: must be >= 1", file=sys.stderr)
        return 2
    cparse = tp.CParser(native.load())
    counts: collections.Counter = collections.Counter()
    bad: list[dict] = []

    @seed(args.seed)
    @settings(max_examples=args.examples, database=None, deadline=None, suppress_health_check=list(HealthCheck))
    @given(attr=tp.ATTRS, text=tp.STRINGS)
    def one(attr, text):
        want = tp.cli_value(attr, text)
        status, got, msg = cparse(attr, text)
        if want is None and status != 0:
            ok = f"config attribute {attr} = '{text}'" in msg and "(allowed: " in msg
            kind = "both refuse" if ok else "C refuses without naming it"
        elif want is None:
            kind = "C accepts, the command line refuses"
        elif status != 0:
            kind = "C refuses, the command line accepts"
        else:
            kind = "both accept, same bits" if tp.bits(got) == tp.bits(want) else "both accept, other bits"
        counts[kind] += 1
        if kind not in ("both refuse", "both accept, same bits") and len(bad) < 20:
            bad.append({"attr": attr, "text": text, "kind": kind, "c": [status, got, msg if status else ""], "cli": want})

    t0 = time.monotonic()
    one()
    seconds = time.monotonic() - t0
    n = sum(counts.values())
    wrong = n - counts["both refuse"] - counts["both accept, same bits"]
    res = {"examples": n, "seed": args.seed, "outcomes": dict(counts), "disagreements": wrong,
           "rate": wrong / n, "rate_upper_95": (3.0 / n if wrong == 0 else None), "first": bad,
           "seconds": seconds, "load_average": os.getloadavg()}
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"{n} strings (seed {args.seed}) in {seconds:.1f} s, load {res['load_average'][0]:.2f}: "
              + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
        if wrong == 0:
            print(f"no disagreement: a class of strings at a rate above {3.0 / n:.2g} among these would have shown "
                  f"(95 %)")
        for b in bad:
            print(f"  {b['kind']}: {b['attr']} = {b['text']!r}: C {b['c']}, command line {b['cli']!r}")
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())
