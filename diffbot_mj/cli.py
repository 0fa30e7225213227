"""The ``diffbot`` command line.

Analytic commands import no MuJoCo; MuJoCo is imported only by the commands
that need it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import analytic
from analytic.params import ParameterError, Params, describe, resolve

ANALYTIC_MODELS = ("paper", "rigid", "paper-dae")


def _params_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", metavar="FILE.toml", help="parameter overrides from a TOML file (top level or [params])")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (SI units), repeatable; see 'diffbot params'")


def _resolve(args) -> Params:
    return resolve(args.params, args.sets)


def _fmt_state(ss: dict[str, float]) -> str:
    units = {"i_L": "A", "i_P": "A", "omega_L": "rad/s", "omega_P": "rad/s", "M_L": "N*m", "M_P": "N*m",
             "v_B": "m/s", "omega_B": "rad/s"}
    return "\n".join(f"  {k:8s} {v: .7g} {units[k]}" for k, v in ss.items())


def cmd_params(args) -> int:
    p = _resolve(args)
    for row in describe():
        print(f"{row['name']:8s} = {getattr(p, row['name']):<10.6g} [{row['unit']}]  {row['doc']}  "
              f"({row['source']}; allowed {row['range']})")
    return 0


def cmd_steady_state(args) -> int:
    case = analytic.get_case(args.case)
    p = case.params(_resolve(args))
    ss = analytic.steady_state(p, case.u_L, case.u_P, model=args.model)
    if args.json:
        print(json.dumps(ss, indent=2))
    else:
        print(f"steady state {case.name} ({case.table}; u = ({case.u_L:g}, {case.u_P:g}), "
              f"l_L = {p.l_L:g} m, l_P = {p.l_P:g} m), model {args.model}:")
        print(_fmt_state(ss))
    return 0


def cmd_simulate(args) -> int:
    sc = analytic.get_scenario(args.scenario)
    params = _resolve(args)
    out = Path(args.out)
    if args.model == "mujoco":
        import diffbot_mj

        kw = dict(dt=args.dt, integrator=args.integrator, motor=args.motor)
        if args.no_log:
            tr = diffbot_mj.simulate_scenario(sc, params, **kw)
        else:
            from diffbot_mj._runlog import streaming_log

            with streaming_log(out / "run.mcap", sc, params, args.dt, args.integrator, args.motor) as on_sample:
                tr = diffbot_mj.simulate_scenario(sc, params, on_sample=on_sample, **kw)
    else:
        tr = analytic.simulate_scenario(sc, params, model=args.model, dt=args.dt)
        if not args.no_log:
            from diffbot_mj import mcaplog

            mcaplog.write_run(out / "run.mcap", {args.model: tr}, sc.params(params),
                              {"scenario": sc.name, "dt": args.dt}, reference=None)
    path = tr.write_csv(out / "trajectory.csv")
    print(f"wrote {path} ({tr.data.shape[0]} rows, t = 0 .. {tr.t[-1]:g} s, dt = {args.dt:g} s, "
          f"model {args.model}, scenario {sc.name})")
    if not args.no_log:
        print(f"wrote {out / 'run.mcap'} (open it in Foxglove with foxglove/diffbot-layout.json)")
    if args.model == "mujoco":
        extra = ("t",) + tuple(c for c in tr.columns if c not in analytic.COLUMNS)
        cpath = tr.write_csv(out / "contacts.csv", columns=extra)
        print(f"wrote {cpath} (contact normal loads N_*, friction demand fd_*, slip speeds slip_*, tilt)")
        from diffbot_mj import assess

        feas = assess(tr, tr.meta["params"]["mu"])
        for f in feas.findings:
            if not f.ok:
                print(f"WARNING: assumption broken: {f.assumption}: {f.message}", file=sys.stderr)
    return 0


def cmd_compare(args) -> int:
    import diffbot_mj

    target = args.scenario
    params = _resolve(args)
    out = Path(args.out)
    kw = dict(dt=args.dt, integrator=args.integrator, motor=args.motor, out_dir=out)
    if args.no_log:
        res = diffbot_mj.compare(target, params, **kw)
    else:
        from diffbot_mj._compare import _case_scenario
        from diffbot_mj._runlog import streaming_log

        sc = (_case_scenario(analytic.get_case(target), params) if target in analytic.CASES
              else analytic.get_scenario(target))
        with streaming_log(out / "run.mcap", sc, params, args.dt, args.integrator, args.motor) as on_sample:
            res = diffbot_mj.compare(target, params, on_sample=on_sample, references=on_sample.references, **kw)
    print(res.table)
    print(f"wrote {out / 'metrics.json'}, {out / 'trajectory.csv'}" + ("" if args.no_log else f", {out / 'run.mcap'}"))
    if not res.ok:
        for f in res.failures:
            print(f"FAIL: {f}", file=sys.stderr)
        return 1
    return 0


def cmd_recover(args) -> int:
    from diffbot_mj import mcaplog

    rep = mcaplog.recover(args.src, args.dst)
    state = "was complete, copied" if rep.complete else f"was cut short ({rep.stopped_because})"
    print(f"{args.src} {state}: wrote {args.dst} with {rep.chunks} complete chunk(s), {rep.messages} message(s), "
          f"{rep.metadata} metadata and {rep.attachments} attachment record(s); {rep.bytes_dropped} byte(s) dropped"
          + ("" if rep.last_log_time_ns is None else f"; last log time {rep.last_log_time_ns * 1e-9:.3f} s"))
    return 0


def cmd_sweep(args) -> int:
    from diffbot_mj import sweep as sw

    grid = sw.parse_grid(args.grid)
    res = sw.sweep(args.scenario, grid, _resolve(args), dt=args.dt, integrator=args.integrator, t_end=args.t_end,
                   threads=args.threads)
    title = f"{args.scenario}: MuJoCo (plugin, {args.integrator}, dt {args.dt:g} s) over " + " x ".join(grid)
    paths = sw.write(res, Path(args.out), title)
    print((Path(args.out) / "sweep.md").read_text())
    print("wrote " + ", ".join(map(str, paths)))
    return 0


def cmd_reproduce(args) -> int:
    from analytic._reproduction import write_reproduction

    path = write_reproduction(Path(args.out))
    print(f"wrote {path}")
    return 0


def cmd_run_all(args) -> int:
    from diffbot_mj.run_all import run_all

    return run_all(Path(args.out), _resolve(args), fast=args.fast)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="diffbot", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("params", help="list the parameters (SI), their source and allowed range")
    _params_args(p)
    p.set_defaults(fn=cmd_params)

    p = sub.add_parser("steady-state", help="the 8 steady-state values of a case of Tables III-VI")
    p.add_argument("--case", required=True, choices=sorted(analytic.CASES))
    p.add_argument("--model", default="paper", choices=("paper", "rigid"))
    p.add_argument("--json", action="store_true", help="JSON with keys i_L i_P omega_L omega_P M_L M_P v_B omega_B")
    _params_args(p)
    p.set_defaults(fn=cmd_steady_state)

    p = sub.add_parser("simulate", help="run a scenario, write DIR/trajectory.csv")
    p.add_argument("--scenario", required=True, choices=sorted(analytic.SCENARIOS))
    p.add_argument("--model", default="paper", choices=ANALYTIC_MODELS + ("mujoco",))
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--dt", type=float, default=1e-3, help="output step (and MuJoCo timestep) [s]")
    p.add_argument("--motor", default="plugin", choices=("plugin", "callback", "builtin"), help="MuJoCo only")
    p.add_argument("--integrator", default="rk4", choices=("rk4", "implicitfast", "euler"), help="MuJoCo only")
    p.add_argument("--no-log", action="store_true", help="do not write DIR/run.mcap")
    _params_args(p)
    p.set_defaults(fn=cmd_simulate)

    p = sub.add_parser("compare", help="MuJoCo against both analytic models; DIR/metrics.json")
    p.add_argument("--scenario", required=True, choices=sorted(analytic.SCENARIOS) + sorted(analytic.CASES),
                   help="a scenario, or a steady-state case A-D")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--motor", default="plugin", choices=("plugin", "callback", "builtin"))
    p.add_argument("--integrator", default="rk4", choices=("rk4", "implicitfast", "euler"))
    p.add_argument("--no-log", action="store_true", help="do not write DIR/run.mcap")
    _params_args(p)
    p.set_defaults(fn=cmd_compare)

    p = sub.add_parser("recover", help="restore every complete chunk of a cut MCAP log into a valid file")
    p.add_argument("src")
    p.add_argument("dst")
    p.set_defaults(fn=cmd_recover)

    p = sub.add_parser("sweep", help="rollouts of a scenario over a parameter grid (native plugin, threads)")
    p.add_argument("--scenario", required=True, choices=sorted(analytic.SCENARIOS))
    p.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...", required=True,
                   help="a parameter and its values, repeatable (the grid is their product)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--t-end", type=float, default=None, help="shorter than the scenario [s]")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--integrator", default="rk4", choices=("rk4", "implicitfast", "euler"))
    _params_args(p)
    p.set_defaults(fn=cmd_sweep)

    p = sub.add_parser("reproduce", help="regenerate the paper-reproduction document")
    p.add_argument("--out", default="docs/paper-reproduction.md")
    p.set_defaults(fn=cmd_reproduce)

    p = sub.add_parser("run-all", help="the main job: every paper experiment, plots and a report")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--fast", action="store_true", help="short runs, for tests")
    _params_args(p)
    p.set_defaults(fn=cmd_run_all)

    from diffbot_mj.identify import add_parser as add_identify_parser

    add_identify_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.fn(args) or 0)
    except (ParameterError, analytic.inputs.InputError, ValueError, KeyError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        print(f"diffbot {args.cmd}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
