"""The study commands: ``drmpc compare`` (the paper's Table 1; with ``--suite`` the navigation suite),
``drmpc montecarlo`` (many seeds, the guarantee check) and ``drmpc bench`` (solve times)."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from ..errors import UsageError
from ..scenario import DRAWS
from .common import (
    Progress,
    add_plant_args,
    add_plant_choice,
    add_scenario_args,
    flag_errors,
    load_arg,
    plant_choice,
    run_flags,
)


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from ..studies import batch_progress, format_summary, run_batch

    sc = load_arg(args)
    plant = plant_choice(args)
    out = Path(args.out) if args.out else Path("runs") / "montecarlo" / f"{sc.name}-{sc.plant.draw}"
    workers = args.workers if args.workers is not None else min(os.cpu_count() or 1, args.seeds)
    if workers < 1:
        raise UsageError(f"--workers: must be a positive integer, got {workers}")
    flags = [shlex.quote(f) for f in run_flags(args)]
    reproduce = " ".join(["drmpc", "run", shlex.quote(args.scenario), "--seed", "{seed}", *flags])
    print(
        f"drmpc montecarlo: scenario '{sc.name}', seeds {sc.seed}..{sc.seed + args.seeds - 1}, disturbance "
        f"{sc.plant.draw} x {sc.plant.scale:g}, {workers} workers, output {out}/"
        + ("" if plant is None else f", plant {plant}")
    )
    prog = batch_progress(enabled=not args.quiet and (sys.stderr.isatty() or args.progress))
    res = run_batch(
        sc,
        args.seeds,
        out,
        workers=workers,
        resume=args.resume,
        force=args.force,
        reproduce=reproduce,
        progress=prog,
        plant=plant,
    )
    if res.interrupted:
        sys.stderr.write("\n")
    print(format_summary(res.summary))
    print(f"  outputs in {out}/ (runs.csv, summary.json, seeds/)")
    if res.interrupted:
        print(f"  interrupted: {len(res.rows)} seeds finished and kept; complete the batch with --resume")
        return 130
    return 0 if res.summary["check"] == "PASS" else 1


def cmd_bench(args: argparse.Namespace) -> int:
    from ..studies import bench, format_bench

    sc = load_arg(args)
    prog = Progress(enabled=not args.quiet and (sys.stderr.isatty() or args.progress))
    res = bench(sc, workers=args.workers, steps=args.steps, naive_steps=args.naive_steps, progress=prog)
    print(format_bench(res))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


def cmd_suite(args: argparse.Namespace) -> int:
    """``drmpc compare --suite NAME``: every scenario of the suite (:func:`drmpc.studies.run_suite`)."""
    from ..studies import (
        DEFAULT_SUITE_METHODS,
        GOAL_TOLERANCE,
        parse_methods,
        print_suite_progress,
        run_suite,
        scaled_scenario,
        suite_scenarios,
    )

    if args.scenario is not None:
        raise UsageError(f"give a scenario or --suite, not both (found {args.scenario!r} and --suite {args.suite})")
    if args.seed is not None:
        raise UsageError("--seed: not with --suite (each scenario's seeds start at its own seed)")
    plant = plant_choice(args)
    with flag_errors():
        methods = parse_methods(args.methods or DEFAULT_SUITE_METHODS)
        scenarios = [scaled_scenario(sc, args.disturbance_scale) for sc in suite_scenarios(args.suite)]
    out = Path(args.out) if args.out else Path("runs") / f"suite-{args.suite.replace(',', '-')}"
    draw = args.disturbance or "adversarial"
    print(
        f"drmpc compare --suite {args.suite}: {len(scenarios)} scenarios ({', '.join(sc.name for sc in scenarios)}), "
        f"methods {', '.join(methods)}, {args.seeds} seed(s) each, disturbance {draw}"
        + (f" x {args.disturbance_scale:g}" if args.disturbance_scale != 1.0 else "")
        + f", {args.workers} worker(s)"
        + ("" if plant is None else f", plant {plant}")
    )
    command = "drmpc compare " + " ".join(sys.argv[2:] if args.argv is None else args.argv)
    with flag_errors():
        res = run_suite(
            scenarios,
            methods,
            seeds=args.seeds,
            workers=args.workers,
            out=out,
            draw=draw,
            steps=args.steps,
            goal_tolerance=GOAL_TOLERANCE if args.goal_tolerance is None else args.goal_tolerance,
            force=args.force,
            figures=not args.no_figures,
            plant=plant,
            progress=None if args.quiet else print_suite_progress,
            command=command,
        )
    print((out / "suite.md").read_text(encoding="utf-8"))
    print(f"  outputs in {out}/ ({res.wall_s:.1f} s)")
    return 0 if all(r["status"] == "ok" for r in res.rows) else 1


def cmd_compare(args: argparse.Namespace) -> int:
    from ..studies import DEFAULT_METHODS, compare, parse_methods, print_progress

    if args.suite is not None:
        return cmd_suite(args)
    if args.scenario is None:
        raise UsageError("give a scenario (a built-in name or a YAML file) or --suite NAME")
    # --disturbance-scale scales W here (compare's scaled_scenario), not plant.scale on top of it: both would
    # draw scale^2 x W, outside the scaled W (condition 0a failed for any scale != 1)
    sc = load_arg(argparse.Namespace(**{**vars(args), "disturbance_scale": None}))
    plant = plant_choice(args)
    with flag_errors():
        methods = parse_methods(args.methods or DEFAULT_METHODS)
    out = Path(args.out) if args.out else Path("runs") / f"compare-{sc.name}"
    print(
        f"drmpc compare: scenario '{sc.name}', methods {', '.join(methods)}, {args.seeds} seed(s) from "
        f"{sc.seed}, disturbance scale {args.disturbance_scale:g}, {args.workers} worker(s)"
        + ("" if plant is None else f", plant {plant}")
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
        plant=plant,
    )
    print((out / "table1.md").read_text(encoding="utf-8"))
    print(f"  outputs in {out}/ ({res.wall_s:.1f} s)")
    return 0 if all(r["status"] == "ok" for r in res.rows) else 1


def add_compare(sub: Any) -> None:
    p = sub.add_parser(
        "compare",
        help="run several methods on the same disturbance realisations and write the paper's Table 1",
    )
    p.add_argument("scenario", nargs="?", help="built-in scenario name (see 'drmpc scenarios') or path to a YAML file")
    p.add_argument(
        "--suite",
        help="instead of one scenario, a suite: 'nav' (the navigation suite) or a comma-separated list of "
        "scenarios; writes suite.csv, suite.md and suite_runs.csv",
    )
    p.add_argument(
        "--methods",
        help="comma-separated methods (default: robust,nominal,capf,centralized; with --suite: robust)",
    )
    p.add_argument("--out", help="output folder (default: runs/compare-<scenario name>, runs/suite-<suite>)")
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
    p.add_argument(
        "--disturbance",
        choices=DRAWS,
        help="override plant.draw (how w is drawn from W; default: the scenario's, with --suite adversarial)",
    )
    p.add_argument(
        "--goal-tolerance",
        type=float,
        help="with --suite: a robot has arrived within this distance of its goal [m] (default 0.1)",
    )
    p.add_argument("--force", action="store_true", help="run robust even when the §8 conditions fail")
    add_plant_choice(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures of the run folders")
    p.add_argument("--quiet", action="store_true", help="no line per finished run")
    p.set_defaults(func=cmd_compare)


def add_montecarlo(sub: Any) -> None:
    p = sub.add_parser(
        "montecarlo", help="many closed-loop runs under independent disturbances; table, summary, guarantee check"
    )
    add_scenario_args(p)
    add_plant_args(p)
    add_plant_choice(p)
    p.add_argument("--seeds", type=int, required=True, help="number of runs K (seeds: scenario seed + 0..K-1)")
    p.add_argument("--workers", type=int, help="worker processes (default: the number of CPUs)")
    p.add_argument("--out", help="output folder (default: runs/montecarlo/<scenario>-<draw>)")
    p.add_argument("--resume", action="store_true", help="keep the finished seeds in --out, run the missing ones")
    p.add_argument("--force", action="store_true", help="run even when the §8 conditions fail")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.set_defaults(func=cmd_montecarlo)


def add_bench(sub: Any) -> None:
    p = sub.add_parser("bench", help="time the agents' solves (and a naive implementation of the same problems)")
    add_scenario_args(p)
    p.add_argument("--workers", type=int, default=1, help="solve the agents in K worker processes")
    p.add_argument("--naive-steps", type=int, default=0, help="also solve the first M steps' problems naively")
    p.add_argument("--json", help="write the results as JSON to this file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.set_defaults(func=cmd_bench)
