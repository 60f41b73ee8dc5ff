"""Command line: ``drmpc run | compare | montecarlo | check | bench | scenarios`` and the distributed
runtime's ``agent | launch | record | zenoh-config | export`` (:mod:`drmpc.runtime_cli`).

Exit status: 0 success (verdict safe); 1 the run's verdict is unsafe, or ``check`` found a failing
condition, or a ``compare`` run could not complete; 2 invalid input (the message names the field); 130
interrupted (what was computed is written).
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..report import save_run
from ..scenario import DRAWS, Scenario, builtin_scenarios
from .common import Progress, error, load_arg, print_verdict, run_flags


def cmd_run(args: argparse.Namespace) -> int:
    from ..report import metrics
    from ..run import run

    sc = load_arg(args)
    out = Path(args.out) if args.out else Path("runs") / sc.name
    print(
        f"drmpc run: scenario '{sc.name}' ({sc.n_agents} agents, {len(sc.obstacles)} obstacles, "
        f"dt = {sc.dt:g} s, N = {sc.horizon}, {sc.steps} steps, method {sc.controller.method}, seed {sc.seed})"
    )
    prog = Progress(enabled=not args.quiet and (sys.stderr.isatty() or args.progress))
    log = run(sc, workers=args.workers, force=args.force, progress=prog)
    if log.events and any(e.get("detail") == "injected failure" for e in log.events):
        hits = [f"{e['agent']}@{e['step']}" for e in log.events if e.get("detail") == "injected failure"]
        print(f"  injected solver failures ({len(hits)}): {', '.join(hits)}; the fallback of §9 ran each time")
    rep = log.report
    fails = [c for c in rep["conditions"] if not c["pass"]]
    if fails:
        print(f"  WARNING: guarantees do not hold ({len(fails)} failing §8 conditions; see summary.json)")
    else:
        print("  §8 sufficient conditions: all PASS (guarantees hold)")
    if log.interrupted:
        print(f"  interrupted after {log.n_steps} steps; writing what was computed")
    paths = save_run(log, out, figures=not args.no_figures, animate=args.animate)
    summary = metrics.summarize(log)
    summary["injected_failures"] = sum(e.get("detail") == "injected failure" for e in log.events)
    print_verdict(summary, out)
    _print_iss(sc, summary)
    del paths
    if log.interrupted:
        return 130
    return 0 if summary.get("verdict") == "safe" else 1


def _print_iss(sc: Scenario, summary: dict[str, Any]) -> None:
    from ..design import derive_params, iss_regions

    params, _ = derive_params(sc)
    fg = summary.get("final_goal_distance") or {}
    parts = []
    for reg in iss_regions(sc, params):
        e = fg.get(reg.agent)
        flag = "" if e is None or e <= reg.upsilon else " OUTSIDE"
        parts.append(f"{reg.agent} {reg.upsilon:.3g} m{flag}")
    print("  ISS region Upsilon (docs/theory.md): " + ", ".join(parts))


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from ..studies import batch_progress, format_summary, run_batch

    sc = load_arg(args)
    out = Path(args.out) if args.out else Path("runs") / "montecarlo" / f"{sc.name}-{sc.plant.draw}"
    workers = args.workers if args.workers is not None else min(os.cpu_count() or 1, args.seeds)
    if workers < 1:
        raise ScenarioError("--workers", f"must be a positive integer, got {workers}")
    flags = [shlex.quote(f) for f in run_flags(args)]
    reproduce = " ".join(["drmpc", "run", shlex.quote(args.scenario), "--seed", "{seed}", *flags])
    print(
        f"drmpc montecarlo: scenario '{sc.name}', seeds {sc.seed}..{sc.seed + args.seeds - 1}, disturbance "
        f"{sc.plant.draw} x {sc.plant.scale:g}, {workers} workers, output {out}/"
    )
    prog = batch_progress(enabled=not args.quiet and (sys.stderr.isatty() or args.progress))
    res = run_batch(
        sc, args.seeds, out, workers=workers, resume=args.resume, force=args.force, reproduce=reproduce, progress=prog
    )
    if res.interrupted:
        sys.stderr.write("\n")
    print(format_summary(res.summary))
    print(f"  outputs in {out}/ (runs.csv, summary.json, seeds/)")
    if res.interrupted:
        print(f"  interrupted: {len(res.rows)} seeds finished and kept; complete the batch with --resume")
        return 130
    return 0 if res.summary["check"] == "PASS" else 1


def cmd_check(args: argparse.Namespace) -> int:
    from ..design import format_report
    from ..run import prepare

    sc = load_arg(args)
    ctrl = prepare(sc)
    print(f"drmpc check: scenario '{sc.name}' is valid ({sc.n_agents} agents, {len(sc.obstacles)} obstacles)")
    if not args.no_initial and hasattr(ctrl, "plan_initial"):
        try:
            init = ctrl.plan_initial()
            print(f"initial plan: {init.method} solve, {init.status}, {init.time_s:.2f} s")
        except ScenarioError as exc:
            print(format_report(ctrl.report))
            sys.stdout.flush()
            error(str(exc))
            return 1
    print(format_report(ctrl.report))
    for p in ctrl.params:
        print(
            f"  {p.id}: alpha = {p.alpha:.4g} m, k_f = {p.k_f:.4g}, P = {p.p_f:.4g}, eps = ({p.eps_p:.4g} m, "
            f"{p.eps_theta:.4g} rad), m(N) = {p.m[-1]:.4g} m, s(N) = {p.s[-1]:.4g} m"
        )
    from ..design import iss_regions

    for reg in iss_regions(sc, list(ctrl.params)):
        print(
            f"  {reg.agent}: ISS region Upsilon = {reg.upsilon:.4g} m (b = {reg.b:.3g}, lambda = {reg.lam:.4g}, "
            f"V_inf = {reg.V_inf:.4g}; docs/theory.md)"
        )
    return 0 if ctrl.report.all_pass else 1


def cmd_bench(args: argparse.Namespace) -> int:
    import json

    from ..studies import bench, format_bench

    sc = load_arg(args)
    prog = Progress(enabled=not args.quiet and (sys.stderr.isatty() or args.progress))
    res = bench(sc, workers=args.workers, steps=args.steps, naive_steps=args.naive_steps, progress=prog)
    print(format_bench(res))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from ..studies import compare, parse_methods, print_progress

    sc = load_arg(args)
    methods = parse_methods(args.methods)
    out = Path(args.out) if args.out else Path("runs") / f"compare-{sc.name}"
    print(
        f"drmpc compare: scenario '{sc.name}', methods {', '.join(methods)}, {args.seeds} seed(s) from "
        f"{sc.seed}, disturbance scale {args.disturbance_scale:g}, {args.workers} worker(s)"
    )
    command = "drmpc compare " + " ".join(sys.argv[2:] if args.argv is None else args.argv)
    res = compare(
        sc,
        methods,
        seeds=args.seeds,
        out=out,
        workers=args.workers,
        disturbance_scale=args.disturbance_scale,
        force=args.force,
        figures=not args.no_figures,
        progress=None if args.quiet else print_progress,
        command=command,
    )
    print((out / "table1.md").read_text(encoding="utf-8"))
    print(f"  outputs in {out}/ ({res.wall_s:.1f} s)")
    return 0 if all(r["status"] == "ok" for r in res.rows) else 1


def cmd_scenarios(args: argparse.Namespace) -> int:
    items = builtin_scenarios()
    width = max((len(k) for k in items), default=0)
    for name, desc in items.items():
        print(f"  {name.ljust(width)}  {desc}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="drmpc",
        description="Distributed robust MPC for teams of nonholonomic robots (Dai et al. 2022, and beyond).",
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def scenario_arg(p: argparse.ArgumentParser) -> None:
        p.add_argument("scenario", help="built-in scenario name (see 'drmpc scenarios') or path to a YAML file")
        p.add_argument("--seed", type=int, help="override the scenario's seed")
        p.add_argument("--steps", type=int, help="override the number of closed-loop steps")
        p.add_argument("--method", help="override controller.method")

    def plant_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--disturbance", choices=DRAWS, help="override plant.draw (how w is drawn from W)")
        p.add_argument("--disturbance-scale", type=float, help="override plant.scale (> 1: beyond W, needs --force)")
        p.add_argument(
            "--fail",
            action="append",
            metavar="ID@STEP[-LAST]",
            help="force an agent's solves to fail at these steps (repeatable), e.g. a1@3 or a2@4-6",
        )
        p.add_argument(
            "--fail-prob", type=float, metavar="P", help="every solve fails with probability P (seeded per agent)"
        )

    p = sub.add_parser("run", help="run a scenario in closed loop and write trajectories, metrics and figures")
    scenario_arg(p)
    p.add_argument("--out", help="output folder (default: runs/<scenario name>)")
    plant_args(p)
    p.add_argument("--workers", type=int, default=1, help="solve the agents in K worker processes")
    p.add_argument("--force", action="store_true", help="run even when the §8 conditions fail")
    p.add_argument("--animate", action="store_true", help="also write animation.gif")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "compare",
        help="run several methods on the same disturbance realisations and write the paper's Table 1",
    )
    p.add_argument("scenario", help="built-in scenario name (see 'drmpc scenarios') or path to a YAML file")
    p.add_argument(
        "--methods",
        default="robust,nominal,capf,centralized",
        help="comma-separated methods (default: robust,nominal,capf,centralized)",
    )
    p.add_argument("--out", help="output folder (default: runs/compare-<scenario name>)")
    p.add_argument("--seeds", type=int, default=1, help="K disturbance realisations: seeds S..S+K-1 (default 1)")
    p.add_argument("--seed", type=int, help="first seed S (default: the scenario's)")
    p.add_argument("--steps", type=int, help="override the number of closed-loop steps")
    p.add_argument("--workers", type=int, default=1, help="run the (method, seed) runs in W processes")
    p.add_argument(
        "--disturbance-scale",
        type=float,
        default=1.0,
        help="scale the disturbance bound W: the plant's draws and the controllers' assumed bound together",
    )
    p.add_argument("--force", action="store_true", help="run robust even when the §8 conditions fail")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures of the run folders")
    p.add_argument("--quiet", action="store_true", help="no line per finished run")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser(
        "montecarlo", help="many closed-loop runs under independent disturbances; table, summary, guarantee check"
    )
    scenario_arg(p)
    plant_args(p)
    p.add_argument("--seeds", type=int, required=True, help="number of runs K (seeds: scenario seed + 0..K-1)")
    p.add_argument("--workers", type=int, help="worker processes (default: the number of CPUs)")
    p.add_argument("--out", help="output folder (default: runs/montecarlo/<scenario>-<draw>)")
    p.add_argument("--resume", action="store_true", help="keep the finished seeds in --out, run the missing ones")
    p.add_argument("--force", action="store_true", help="run even when the §8 conditions fail")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.set_defaults(func=cmd_montecarlo)

    p = sub.add_parser("check", help="validate a scenario and print the §8 sufficient-condition report")
    scenario_arg(p)
    plant_args(p)
    p.add_argument("--no-initial", action="store_true", help="skip the initial-plan solve (condition 6)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("bench", help="time the agents' solves (and a naive implementation of the same problems)")
    scenario_arg(p)
    p.add_argument("--workers", type=int, default=1, help="solve the agents in K worker processes")
    p.add_argument("--naive-steps", type=int, default=0, help="also solve the first M steps' problems naively")
    p.add_argument("--json", help="write the results as JSON to this file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=cmd_scenarios)

    from .runtime import add_commands

    add_commands(sub, scenario_arg)
    return ap


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    args.argv = None if argv is None else list(argv)[1:]
    # SIGTERM (kill, a job scheduler) ends a command like Ctrl-C; run() writes the steps computed so far
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.func(args))
    except ScenarioError as exc:
        error(str(exc))
        return 2
    except KeyboardInterrupt:
        error("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
