"""Helpers every command group shares: the scenario and plant flags, loading the scenario argument, flag
errors, messages, the verdict, progress.

A bad flag raises :class:`~drmpc.errors.UsageError`; a bad scenario file raises
:class:`~drmpc.errors.ScenarioError`. Both print as ``drmpc: error: ...`` and exit 2 (:func:`drmpc.cli.main`).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import ScenarioError, UsageError
from ..report import solve_time_line
from ..scenario import DRAWS, FaultSpec, Scenario, load_scenario, parse_failure


def error(msg: str) -> None:
    print(f"drmpc: error: {msg}", file=sys.stderr)


@contextmanager
def flag_errors() -> Iterator[None]:
    """Around the check of a flag's value: a :class:`ScenarioError` raised there is the flag's fault, and is
    re-raised as a :class:`UsageError` with the same message."""
    try:
        yield
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The scenario argument and the overrides every scenario command takes."""
    p.add_argument("scenario", help="built-in scenario name (see 'drmpc scenarios') or path to a YAML file")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--steps", type=int, help="override the number of closed-loop steps")
    p.add_argument("--method", help="override controller.method")


def add_plant_args(p: argparse.ArgumentParser) -> None:
    """The plant's disturbance and the injected solver failures (:func:`plant_and_faults` applies them)."""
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


#: the plants ``--plant`` chooses from: the scenario's own, or ir-sim's differential drives
PLANTS = ("default", "irsim")


def add_plant_choice(p: argparse.ArgumentParser) -> None:
    """``--plant``: which plant the closed loop drives (:func:`plant_choice` checks it)."""
    p.add_argument(
        "--plant",
        choices=PLANTS,
        default="default",
        help="the robots the controllers drive: default (the scenario's own plant) or irsim (ir-sim's "
        "differential drives; needs the irsim extra)",
    )


def plant_choice(args: argparse.Namespace) -> str | None:
    """``None`` for the scenario's own plant, else the plant's name; ir-sim missing is a clean error (exit 2)
    naming the extra, before anything is run."""
    name = getattr(args, "plant", None) or "default"
    if name == "default":
        return None
    from ..errors import MissingExtra
    from ..plant import import_irsim

    try:
        import_irsim()
    except MissingExtra as exc:
        raise UsageError(f"--plant irsim: {exc}") from None
    return name


class Progress:
    """A one-line progress bar on stderr (only when it is a terminal, unless forced)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.fallbacks = 0

    def __call__(self, done: int, total: int, results: list[Any]) -> None:
        self.fallbacks += sum(r.status != "ok" for r in results)
        if not self.enabled:
            return
        width = 30
        frac = done / max(total, 1)
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        el = time.perf_counter() - self.t0
        eta = el / frac - el if frac > 0 else 0.0
        ms = max((r.solve_ms for r in results), default=0.0)
        sys.stderr.write(
            f"\r  [{bar}] {done}/{total} steps  {el:5.1f}s  eta {eta:4.0f}s  slowest solve {ms:6.1f} ms  "
            f"fallbacks {self.fallbacks}"
        )
        sys.stderr.flush()
        if done == total:
            sys.stderr.write("\n")

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def load_arg(args: argparse.Namespace) -> Scenario:
    """The scenario of the command line: the file or built-in name, then the flags that override it."""
    sc = load_scenario(args.scenario)
    changes: dict[str, Any] = {}
    if getattr(args, "seed", None) is not None:
        changes["seed"] = int(args.seed)
    if getattr(args, "steps", None) is not None:
        if args.steps < 1:
            raise UsageError(f"--steps: must be a positive integer, got {args.steps}")
        changes["steps"] = int(args.steps)
    if changes:
        sc = replace(sc, **changes)
    if getattr(args, "method", None):
        with flag_errors():  # the file loaded above: what fails now is the method
            sc = load_scenario({**sc.to_dict(), "controller": {**sc.to_dict()["controller"], "method": args.method}})
    return plant_and_faults(sc, args)


def plant_and_faults(sc: Scenario, args: argparse.Namespace) -> Scenario:
    """Apply --disturbance, --disturbance-scale, --fail and --fail-prob (each checked like the file keys)."""
    plant: dict[str, Any] = {}
    if getattr(args, "disturbance", None):
        plant["draw"] = args.disturbance
    if getattr(args, "disturbance_scale", None) is not None:
        if not args.disturbance_scale > 0:
            raise UsageError(f"--disturbance-scale: must be a number > 0, got {args.disturbance_scale}")
        plant["scale"] = float(args.disturbance_scale)
    if plant:
        sc = replace(sc, plant=replace(sc.plant, **plant))
    with flag_errors():
        fails = [parse_failure(x, "--fail", sc.agent_ids) for x in getattr(args, "fail", None) or []]
    prob = getattr(args, "fail_prob", None)
    if prob is not None and not 0.0 <= prob <= 1.0:
        raise UsageError(f"--fail-prob: must be a probability in [0, 1], got {prob}")
    if fails or prob is not None:
        sc = replace(
            sc,
            faults=FaultSpec(
                fail=sc.faults.fail + tuple(fails),
                probability=sc.faults.probability if prob is None else float(prob),
            ),
        )
    return sc


def run_flags(args: argparse.Namespace) -> list[str]:
    """The flags of ``drmpc run`` that reproduce this scenario (for the commands a summary prints)."""
    out: list[str] = []
    for flag, key in (
        ("--steps", "steps"),
        ("--method", "method"),
        ("--disturbance", "disturbance"),
        ("--disturbance-scale", "disturbance_scale"),
    ):
        v = getattr(args, key, None)
        if v is not None:
            out += [flag, str(v)]
    if getattr(args, "plant", None) not in (None, "default"):
        out += ["--plant", str(args.plant)]
    for f in getattr(args, "fail", None) or []:
        out += ["--fail", f]
    if getattr(args, "fail_prob", None) is not None:
        out += ["--fail-prob", str(args.fail_prob)]
    if getattr(args, "force", False):
        out.append("--force")
    return out


def plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 obstacle"``, ``"2 obstacles"``, ``"0 obstacles"``."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def _distance_line(value: Any, where: str) -> str:
    return f"{value:.4g} m ({where})"


def verdict_lines(summary: dict[str, Any]) -> list[str]:
    """The safety part of a run's summary, as printed: the verdict, the collision and d_min-violation counts
    (continuous and sampled), the minimum distances (sampled, then continuous) and ir-sim's own flags."""
    m = summary
    lines = [f"  verdict: {str(m.get('verdict', '?')).upper()}"]
    ev = m.get("safety_events") or {}
    sam, con = ev.get("sampled"), ev.get("continuous")
    if sam is None:  # a summary without the continuous check: the instant counts
        sam = {"collisions": m.get("collisions"), "d_min_violations": m.get("safe_distance_violations")}
    if con is not None:
        line = (
            f"  collisions: {con['collisions']} continuous, {sam['collisions']} sampled; d_min violations: "
            f"{con['d_min_violations']} continuous, {sam['d_min_violations']} sampled"
        )
        pc, pv = int(con.get("possible_collisions", 0)), int(con.get("possible_d_min_violations", 0))
        if pc or pv:
            info = m.get("intersample") or {}
            bound = max((info.get(k) or 0.0 for k in ("bound_agents_m", "bound_obstacles_m")), default=0.0)
            line += (
                f"; possible within the sub-sampling bound {bound:.2g} m: {plural(pc, 'collision')}, "
                f"{plural(pv, 'd_min violation')}"
            )
        lines.append(line)
    else:
        lines.append(f"  collisions: {sam['collisions']} sampled; d_min violations: {sam['d_min_violations']} sampled")
    ma, mo = m.get("min_agent_distance") or {}, m.get("min_obstacle_distance") or {}
    ca, co = m.get("min_agent_distance_continuous") or {}, m.get("min_obstacle_distance_continuous") or {}
    if ma.get("value") is None:
        lines.append("  min agent-agent distance:    no other agent")
    else:
        text = _distance_line(ma["value"], f"step {ma.get('step')}, {' / '.join(ma.get('agents') or [])}")
        if ca.get("value") is not None:
            where = f"step {ca['step']} + {ca['fraction']:.2f}, {' / '.join(ca.get('agents') or [])}"
            text += "; continuous " + _distance_line(ca["value"], where)
        lines.append(f"  min agent-agent distance:    {text}")
    if mo.get("value") is None:
        lines.append("  min agent-obstacle distance: no obstacles")
    else:
        text = _distance_line(mo["value"], f"step {mo.get('step')}, {mo.get('agent')} / {mo.get('obstacle')}")
        if co.get("value") is not None:
            where = f"step {co['step']} + {co['fraction']:.2f}, {co.get('agent')} / {co.get('obstacle')}"
            text += "; continuous " + _distance_line(co["value"], where)
        lines.append(f"  min agent-obstacle distance: {text}")
    flags = m.get("plant_collision_flags")
    if flags:
        n = int(flags.get("collision_robot_steps", 0))
        line = f"  ir-sim collision flags: {plural(n, 'robot-step')}"
        if flags.get("objects"):
            line += f" ({', '.join(flags['objects'])})"
        if flags.get("clipped_inputs"):
            line += f"; {plural(int(flags['clipped_inputs']), 'input')} clipped by ir-sim"
        lines.append(line)
    return lines


def print_verdict(summary: dict[str, Any], out: Path | None) -> None:
    m = summary
    sm = m.get("solve_ms") or {}

    def fmt(x: Any) -> str:
        return "n/a" if x is None else f"{x:.4g}"

    for line in verdict_lines(m):
        print(line)
    print(f"  max input-bound violation:   {fmt(m.get('max_input_violation'))}")
    print(f"  total cost:                  {fmt(m.get('total_cost'))}")
    print(f"  solve time [ms]: median {fmt(sm.get('median'))}, p95 {fmt(sm.get('p95'))}, max {fmt(sm.get('max'))}")
    if m.get("solve_time"):
        print(solve_time_line(m["solve_time"]))
    inj = m.get("injected_failures")
    print(f"  fallbacks: {m.get('fallbacks')}" + ("" if inj is None else f" ({plural(int(inj), 'injected failure')})"))
    print(f"  suboptimal steps (early-stopped solves, iterate checked and applied): {m.get('suboptimal', 0)}")
    if m.get("passages") or m.get("kept"):
        print(
            f"  passage steps (formulation §9.2): {m.get('passages', 0)}, candidates kept meanwhile by the "
            f"neighbours: {m.get('kept', 0)}"
        )
    fg = m.get("final_goal_distance") or {}
    wr = m.get("within_terminal_radius") or {}
    print(
        "  final distance to goal: "
        + ", ".join(
            f"{k} {v:.3g} m{'' if wr.get(k) in (None, True) else ' (outside terminal radius)'}" for k, v in fg.items()
        )
    )
    if out is not None:
        print(f"  outputs in {out}/")
