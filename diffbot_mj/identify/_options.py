"""``diffbot identify``: fit the analytic model to a run log; write the estimates, their intervals and plots.

The command's options, registered on the CLI's parser; the CLI imports the command itself
(:mod:`diffbot_mj.identify`) when it runs: it needs scipy.stats and scipy.signal, which cost every other command 0.5 s of CPU at
its start (measured: scipy.stats 0.41 s, scipy.signal 0.10 s more, of the 1.3 s of ``diffbot params``).
"""

from __future__ import annotations

import argparse

from analytic.fitmodels import FIT_MODELS

from .. import budget

__all__ = ["DEFAULT_FISHER_NOISE", "add_parser"]

#: ``--fisher``'s assumed noise when ``--noise`` is not given: a fraction of each signal's peak
DEFAULT_FISHER_NOISE = 0.01


def add_parser(sub) -> argparse.ArgumentParser:
    """Register ``diffbot identify``'s options on the CLI's subparsers (the caller sets the command to run).

    Args:
        sub: the subparsers of the ``diffbot`` parser (``ArgumentParser.add_subparsers()``).

    Returns:
        The ``identify`` subparser.
    """
    p = sub.add_parser("identify", help="fit the analytic model's parameters to a run log (run.mcap or CSV)",
                       description=__doc__.split("\n\n")[0].replace("``", ""))
    p.add_argument("--log", required=True, metavar="FILE", help="run.mcap of this project, or a trajectory.csv")
    p.add_argument("--free", required=True, metavar="NAME,NAME,...",
                   help="the parameters to fit, e.g. R,L,K,R_z,k_v,k_omega (see 'diffbot params')")
    p.add_argument("--model", default=None, choices=FIT_MODELS,
                   help="forward model: paper (16-18, exact ZOH, fast) or rigid (with the CoG terms; "
                        "matches MuJoCo to 1e-5 or better). Default from the log: rigid for MuJoCo's robot "
                        "in a run.mcap, the analytic robot's own model, paper for a CSV")
    p.add_argument("--nuisance", default=None, metavar="KIND,KIND",
                   help="sensor nuisance parameters fitted jointly and reported apart: offsets (one additive "
                        "offset per signal), gains (one relative gain error per signal), delay (one transport delay "
                        ">= 0 s from the inputs to every signal), any comma-separated subset, e.g. offsets,delay")
    p.add_argument("--robot", default=None, help="MCAP only: which robot's signals (default mujoco)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory, written as a whole when the fit ends: identified.toml, identify.json, "
                        "identify.md, identify.html and its figures (fit.png, residuals.png, acf.png)")
    p.add_argument("--overwrite", action="store_true", help="replace an --out that holds earlier results")
    p.add_argument("--params", metavar="FILE.toml", help="starting values over the log's own parameters")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="a starting (or fixed) value, repeatable; applied last")
    p.add_argument("--fisher", action="store_true",
                   help="no fit: the Fisher information of the log's inputs for the --free parameters at the "
                        "starting values (DIR/fisher.json, fisher.md)")
    p.add_argument("--bootstrap", type=int, default=None, metavar="N",
                   help="also the profile likelihood of every free parameter (11 points) and a moving-block "
                        "bootstrap of N >= 100 refits, on all cores; their 95 %% intervals beside the covariance's "
                        "in identify.md and DIR/uncertainty.json")
    p.add_argument("--inputs", default=None, metavar="all|NAME,NAME",
                   help="with --fisher: also score candidate inputs (fig8, fig9, fig10, steps, chirp, prbs, or all) "
                        "on the log's grid at the same noise, best first, in fisher.md and fisher.json; "
                        "'diffbot simulate --scenario prbs' runs the prbs one")
    p.add_argument("--noise", type=float, default=None,
                   help=f"with --fisher: the assumed noise, a fraction of each signal's peak in (0, 1) "
                        f"(default {DEFAULT_FISHER_NOISE:g})")
    budget.add_memory_arg(p)
    return p
