"""Seeded random SIGINT / SIGTERM / SIGKILL over the whole life of a sweep and of run-all (real processes), the
second half of tests/test_fault_harness.py (a file of its own, so that the two halves run on two test
workers). See tests/fault_harness.py for the checks.

The commands are the shortest of each kind whose output transaction is the same as a full run's: a one-point
sweep of 0.1 s, and run-all of case A (--fast). The two chains run side by side.
"""

from __future__ import annotations

import fault_harness as fh

#: The short version of benchmarks/bench_faults.py (500 trials), the first trials of the same seeded sequences
#: as before (24 and 6). A fault that a fraction p of the signal times triggers is found with probability
#: 1 - (1 - p)^N: the sweep's 12 trials 0.93 at p = 0.2 (0.72 at p = 0.1); run-all's 4 trials 0.59 at p = 0.2.
#: run-all's output transaction is compare's (diffbot_mj.outdir.OutputDir: 15 trials in
#: tests/test_fault_harness.py, 0.965); what is run-all's own (its render workers outliving it) has the 4.
#: A run-all trial costs about 4 sweep trials (clean runs measured: 5.5 s against 1.4 s).
SWEEP_TRIALS, RUN_ALL_TRIALS = 12, 4
CHAINS = [
    (fh.Chain("sweep", ["sweep", "--scenario", "fig9", "--grid", "R_z=0", "--dt", "0.01", "--t-end", "0.1",
                        "--threads", "1"], manifest="sweep.manifest.json"), SWEEP_TRIALS, 12),
    (fh.Chain("run-all", ["run-all", "--only", "A", "--fast"]), RUN_ALL_TRIALS, 13),
]


def test_random_signals_never_orphan_or_mix_a_result(tmp_path):
    fh.check_side_by_side(CHAINS, tmp_path, least=SWEEP_TRIALS + RUN_ALL_TRIALS)
