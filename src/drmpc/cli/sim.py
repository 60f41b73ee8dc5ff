"""The closed-loop commands: ``drmpc run`` (a scenario in closed loop, written to a run folder), ``drmpc check``
(the scenario and its §8 report) and ``drmpc scenarios`` (the built-in ones)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..report import save_run
from ..scenario import Scenario, builtin_scenarios
from .common import (
    Progress,
    add_plant_args,
    add_plant_choice,
    add_scenario_args,
    error,
    load_arg,
    plant_choice,
    plural,
    print_verdict,
)


def cmd_run(args: argparse.Namespace) -> int:
    from ..report import metrics
    from ..run import run

    sc = load_arg(args)
    plant = plant_choice(args)
    out = Path(args.out) if args.out else Path("runs") / sc.name
    print(
        f"drmpc run: scenario '{sc.name}' ({plural(sc.n_agents, 'agent')}, {plural(len(sc.obstacles), 'obstacle')}, "
        f"dt = {sc.dt:g} s, N = {sc.horizon}, {plural(sc.steps, 'step')}, method {sc.controller.method}, "
        f"seed {sc.seed})" + ("" if plant is None else f", plant {plant}")
    )
    prog = Progress(enabled=not args.quiet and (sys.stderr.isatty() or args.progress))
    live = None
    if args.foxglove:  # the live view (drmpc.ros.LiveView); its MCAP is a by-product in the run folder
        from ..design import derive_params
        from ..ros import LiveView

        out.mkdir(parents=True, exist_ok=True)
        live = LiveView(
            sc, derive_params(sc)[0], host=args.foxglove_host, port=args.foxglove_port, mcap=out / "live.mcap"
        )
        print(f"  Foxglove: ws://{args.foxglove_host}:{live.port} (and {out / 'live.mcap'})")
    try:
        log = run(
            sc, workers=args.workers, force=args.force, progress=prog if live is None else live.chain(prog), plant=plant
        )
    finally:
        if live is not None:
            live.close()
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
    save_run(log, out, figures=not args.no_figures, animate=args.animate)
    summary = metrics.summarize(log)
    summary["injected_failures"] = sum(e.get("detail") == "injected failure" for e in log.events)
    print_verdict(summary, out)
    _print_iss(sc, summary)
    if log.interrupted:
        return 130
    return 0 if summary.get("verdict") == "safe" else 1


def _print_iss(sc: Scenario, summary: dict[str, Any]) -> None:
    from ..design import derive_params, iss_regions

    params, _ = derive_params(sc)
    if any(p.mode == "hold" for p in params):  # the hold mode certifies safety, not convergence: no region
        print("  ISS region: not certified in the hold terminal mode (progress is measured, not proven)")
        return
    fg = summary.get("final_goal_distance") or {}
    parts = []
    for reg in iss_regions(sc, params):
        e = fg.get(reg.agent)
        flag = "" if e is None or e <= reg.upsilon else " OUTSIDE"
        parts.append(f"{reg.agent} {reg.upsilon:.3g} m{flag}")
    print("  ISS region Upsilon (docs/theory.md): " + ", ".join(parts))


def necessary_failures(ctrl: Any) -> str:
    """What makes an initial plan impossible before any search: an empty terminal set, or condition 6a (a goal
    out of one horizon's reach). ``""`` when nothing does."""
    empty = [p.id for p in getattr(ctrl, "params", []) if p.terminal_empty]
    far = [c.agent for c in ctrl.report.conditions if c.id == "6a" and not c.passed and c.agent not in empty]
    why = []
    if empty:
        why.append(f"the terminal set of {', '.join(empty)} is empty")
    if far:
        why.append(f"condition 6a fails for {', '.join(far)} (the terminal set is out of one horizon's reach)")
    return "; ".join(why)


def cmd_check(args: argparse.Namespace) -> int:
    from ..design import format_report, iss_regions
    from ..run import prepare

    sc = load_arg(args)
    ctrl = prepare(sc)
    print(
        f"drmpc check: scenario '{sc.name}' is valid ({plural(sc.n_agents, 'agent')}, "
        f"{plural(len(sc.obstacles), 'obstacle')})"
    )
    blocking = necessary_failures(ctrl)
    if blocking and not args.no_initial and hasattr(ctrl, "plan_initial"):
        # no initial plan can satisfy the terminal constraint: searching for one would take long and end by
        # blaming reach or obstacles; the report below names what blocks, once
        print(format_report(ctrl.report))
        print(f"initial plan not searched: {blocking}; fix that first (the FAIL lines above say by how much)")
        return 1
    if not args.no_initial and hasattr(ctrl, "plan_initial"):
        try:
            init = ctrl.plan_initial()
            print(f"initial plan: {init.method} solve, {init.status}, {init.time_s:.2f} s")
        except ScenarioError as exc:
            print(format_report(ctrl.report))
            sys.stdout.flush()
            said = any(c.id == "6" and c.detail == exc.message for c in ctrl.report.conditions)
            # the FAIL 6 line above already holds the paragraph: the error line points at it (printed once)
            error(f"{exc.path}: no initial plan (the FAIL 6 line above says why)" if said else str(exc))
            return 1
    print(format_report(ctrl.report))
    for p in ctrl.params:
        if p.terminal_empty:  # a negative "radius" is never a result (conditions 2-5 say why)
            print(f"  {p.id}: terminal set empty (see the FAIL lines above); no ISS region")
            continue
        print(
            f"  {p.id}: alpha = {p.alpha:.4g} m, k_f = {p.k_f:.4g}, P = {p.p_f:.4g}, eps(1) = ({p.eps_p[1]:.4g} m, "
            f"{p.eps_theta[1]:.4g} rad), eps(N) = ({p.eps_p[-1]:.4g} m, {p.eps_theta[-1]:.4g} rad), "
            f"sigma = {p.sigma:.4g} m, m(N) = {p.m[-1]:.4g} m, s(N) = {p.s[-1]:.4g} m"
        )
    if any(p.mode == "hold" for p in ctrl.params):
        print(f"  navigation: {navigation_line(sc, list(ctrl.params))}")
        print("  ISS region: not certified in the hold terminal mode (progress is measured, not proven)")
        return 0 if ctrl.report.all_pass else 1
    for reg in iss_regions(sc, [p for p in ctrl.params if not p.terminal_empty]):
        print(
            f"  {reg.agent}: ISS region Upsilon = {reg.upsilon:.4g} m (b = {reg.b:.3g}, lambda = {reg.lam:.4g}, "
            f"V_inf = {reg.V_inf:.4g}; docs/theory.md)"
        )
    return 0 if ctrl.report.all_pass else 1


def navigation_line(sc: Any, params: list[Any]) -> str:
    """What decides who goes first where in the hold mode (docs/formulation.md §9.1): the team schedule, the team
    roundabout, or the rules; with the schedule's makespan against the run's length."""
    from ..agents import routing_on, team_ring, uses_schedule

    if not any(routing_on(sc, p) for p in params) and sc.controller.schedule != "on":
        return "no routing (every goal within reach in sight): the goals are the references"
    schedule = uses_schedule(sc, params)
    if schedule is not None:
        order = ", ".join(params[k].id for k in schedule.order)
        line = f"team schedule (§9.1), priority {order}, planned makespan {schedule.makespan:.1f} s"
        run = sc.steps * sc.dt
        if schedule.makespan + sc.horizon * sc.dt > run:
            line += (
                f"; the run ({sc.steps} steps, {run:g} s) is shorter than it plus a horizon "
                f"({schedule.makespan + sc.horizon * sc.dt:.1f} s): raise steps to reach every goal"
            )
        return line
    ring = team_ring(sc, params)
    if ring is not None and len(ring[2]) == len(params):
        return f"team roundabout about ({ring[0][0]:.2f}, {ring[0][1]:.2f}), radius {ring[1]:.2f} m (every robot)"
    why = "controller.schedule: off" if sc.controller.schedule == "off" else "the schedule search found none"
    line = f"route rules (§9.1: yielding, right-hand rule, roundabouts found on the way; {why})"
    if sc.controller.schedule != "off" and len(params) > 1 and sc.obstacles:
        from ..design import hold_distance, obstacle_clearance

        d_min = float(sc.controller.d_min)
        D = max(hold_distance(p, q, d_min) for k, p in enumerate(params) for q in params[k + 1 :])
        R = max(obstacle_clearance(p, d_min) for p in params)
        wall = max(float(p.alpha) for p in params)
        from ..agents.passage import handshake_radius, passages_in_range

        need = handshake_radius(params, float(sc.dt), int(sc.horizon), d_min)
        doors = (
            "are crossed one robot at a time by passage steps (§9.2, simulator and runtime)"
            if passages_in_range(sc, params)
            else f"are not crossed: passage steps need communication.radius >= {need:.3g} m (§9.2)"
        )
        line += (
            f"; doors narrower than 2 R_obs = {2 * R:.3g} m {doors}, but two robots pass each other only where hold "
            f"points fit D_ij = {D:.3g} m apart "
            f"side by side: a corridor about R_obs + D_ij + r_p(N) + beta = {R + D + wall:.3g} m wide along a wall, "
            f"R_obs + D_ij + R_obs = {2 * R + D:.3g} m between obstacles"
        )
    return line


def cmd_scenarios(args: argparse.Namespace) -> int:
    items = builtin_scenarios()
    width = max((len(k) for k in items), default=0)
    for name, desc in items.items():
        print(f"  {name.ljust(width)}  {desc}")
    return 0


def add_run(sub: Any) -> None:
    p = sub.add_parser("run", help="run a scenario in closed loop and write trajectories, metrics and figures")
    add_scenario_args(p)
    p.add_argument("--out", help="output folder (default: runs/<scenario name>)")
    add_plant_args(p)
    add_plant_choice(p)
    p.add_argument("--workers", type=int, default=1, help="solve the agents in K worker processes")
    p.add_argument("--force", action="store_true", help="run even when the §8 conditions fail")
    p.add_argument("--animate", action="store_true", help="also write animation.gif")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not on a terminal")
    p.add_argument("--foxglove", action="store_true", help="live view in Foxglove (foxglove extra), plus live.mcap")
    p.add_argument("--foxglove-host", default="127.0.0.1", help="the Foxglove server's address (loopback)")
    p.add_argument("--foxglove-port", type=int, default=8765, help="the Foxglove server's port (0: any free)")
    p.set_defaults(func=cmd_run)


def add_check(sub: Any) -> None:
    p = sub.add_parser("check", help="validate a scenario and print the §8 sufficient-condition report")
    add_scenario_args(p)
    add_plant_args(p)
    p.add_argument("--no-initial", action="store_true", help="skip the initial-plan solve (condition 6)")
    p.set_defaults(func=cmd_check)


def add_scenarios(sub: Any) -> None:
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=cmd_scenarios)
