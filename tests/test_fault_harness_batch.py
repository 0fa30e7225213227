"""Seeded random SIGINT / SIGTERM / SIGKILL over the whole life of a sweep and of run-all (real processes), the
second half of tests/test_fault_harness.py (a file of its own, so that the two halves run on two test
workers). See tests/fault_harness.py for the checks.

The commands are the shortest of each kind whose output transaction is the same as a full run's: a one-point
sweep of 0.1 s, and run-all of case A (--fast). The two chains run side by side.
"""

from __future__ import annotations

import fault_harness as fh

CHAINS = [
    (fh.Chain("sweep", ["sweep", "--scenario", "fig9", "--grid", "R_z=0", "--dt", "0.01", "--t-end", "0.1",
                        "--threads", "1"], manifest="sweep.manifest.json"), 24, 12),
    (fh.Chain("run-all", ["run-all", "--only", "A", "--fast"]), 6, 13),
]


def test_random_signals_never_orphan_or_mix_a_result(tmp_path):
    fh.check_side_by_side(CHAINS, tmp_path, least=30)
