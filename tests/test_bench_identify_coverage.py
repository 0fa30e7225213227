"""The coverage benchmark's own machinery: its linearised reference and its process pool.

benchmarks/bench_identify_coverage.py compares each replicate's fitted z (estimate - truth over its standard
error) with the z of the fit linearised at the truth with the noise model known: exact Gaussian least squares,
whose intervals cover in 95 % of draws by construction. Here: that reference is right (its coverage over
draws), that the fit reaches it, and that a worker that dies costs its replicate a row, not the run.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_identify_coverage as B  # noqa: E402

from analytic import identify as I  # noqa: E402


@pytest.mark.parametrize("case", ["white", "ar1", "offset+nuisance"])
def test_the_linearised_reference_covers_in_95_percent(case):
    # 400 fixed draws: a correct reference's count has sd sqrt(0.95 * 0.05 / 400) = 1.1 %; the band is
    # +-2.5 % (2.3 sd). A wrong noise level in the reference moves it far outside: with the AR(1) innovations
    # weighed at the AR(1) noise's own level (3.2 x too wide) every draw covers (measured 100 %).
    cov = B.linear_coverage("paper", case, 400)
    assert all(0.925 <= v <= 0.975 for v in cov.values()), cov


@pytest.mark.parametrize("case,seed", [("white", 1), ("offset+nuisance", 0)])
def test_the_fit_reaches_its_linearisation(case, seed):
    # The fit's z differs from the linearised one by its estimated noise levels (each signal's sigma from
    # 2001 samples: relative error 1/sqrt(2 n) = 1.6 %, so 0.05 at |z| = 3) and its AR model choice; measured
    # at most 0.065 (white, seed 1) and 0.049 (offsets as nuisance, seed 0: z = -3.41 for R).
    row = B.replicate("paper", case, seed)
    assert row["status"] == "ok"
    dz = {n: abs(row["z"][n] - row["z_linear"][n]) for n in B.FREE}
    assert max(dz.values()) < 0.1, dz
    # the draw decides coverage: the fit covers where its linearisation does
    assert all(row["cover"][n] == (abs(row["z_linear"][n]) <= I.Z95) for n in B.FREE)


def _job(part, case, seed, engine):
    if seed == 1:
        os._exit(3)          # the worker dies (as under the out-of-memory killer or a stray kill)
    return {"part": part, "case": case, "seed": seed, "status": "ok", "cover": dict.fromkeys(B.FREE, True),
            "seconds": 0.0}


def test_a_dead_worker_costs_its_replicate_a_row_not_the_run(capsys):
    jobs = [("paper", "white", s, "identify") for s in range(4)]
    rows = B.run_jobs(jobs, 2, fn=_job)
    by_seed = {r["seed"]: r["status"] for r in rows}
    assert by_seed == {0: "ok", 1: "worker-died", 2: "ok", 3: "ok"}
    s = B.summarise(rows)["paper/white"]
    assert s["n"] == 3 and s["failed"] == 1
    assert "1 replicates did not finish" in " ".join(B.targets({"paper/white": s}))
    assert "a worker process died" in capsys.readouterr().err
