"""Helpers every command group shares: loading the scenario argument, messages, the verdict, progress."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..scenario import FaultSpec, Scenario, load_scenario, parse_failure


def error(msg: str) -> None:
    print(f"drmpc: error: {msg}", file=sys.stderr)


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
    sc = load_scenario(args.scenario)
    changes: dict[str, Any] = {}
    if getattr(args, "seed", None) is not None:
        changes["seed"] = int(args.seed)
    if getattr(args, "steps", None) is not None:
        if args.steps < 1:
            raise ScenarioError("--steps", f"must be a positive integer, got {args.steps}")
        changes["steps"] = int(args.steps)
    if changes:
        sc = replace(sc, **changes)
    if getattr(args, "method", None):
        sc = load_scenario({**sc.to_dict(), "controller": {**sc.to_dict()["controller"], "method": args.method}})
    return plant_and_faults(sc, args)


def plant_and_faults(sc: Scenario, args: argparse.Namespace) -> Scenario:
    """Apply --disturbance, --disturbance-scale, --fail and --fail-prob (each checked like the file keys)."""
    plant: dict[str, Any] = {}
    if getattr(args, "disturbance", None):
        plant["draw"] = args.disturbance
    if getattr(args, "disturbance_scale", None) is not None:
        if not args.disturbance_scale > 0:
            raise ScenarioError("--disturbance-scale", f"must be a number > 0, got {args.disturbance_scale}")
        plant["scale"] = float(args.disturbance_scale)
    if plant:
        sc = replace(sc, plant=replace(sc.plant, **plant))
    fails = [parse_failure(x, "--fail", sc.agent_ids) for x in getattr(args, "fail", None) or []]
    prob = getattr(args, "fail_prob", None)
    if prob is not None and not 0.0 <= prob <= 1.0:
        raise ScenarioError("--fail-prob", f"must be a probability in [0, 1], got {prob}")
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
    for f in getattr(args, "fail", None) or []:
        out += ["--fail", f]
    if getattr(args, "fail_prob", None) is not None:
        out += ["--fail-prob", str(args.fail_prob)]
    if getattr(args, "force", False):
        out.append("--force")
    return out


def print_verdict(summary: dict[str, Any], out: Path | None) -> None:
    m = summary
    ma, mo = m.get("min_agent_distance") or {}, m.get("min_obstacle_distance") or {}
    sm = m.get("solve_ms") or {}

    def fmt(x: Any) -> str:
        return "n/a" if x is None else f"{x:.4g}"

    print(f"  verdict: {str(m.get('verdict', '?')).upper()}")
    print(f"  min agent-agent distance:    {fmt(ma.get('value'))} m (step {ma.get('step')}, {ma.get('agents')})")
    print(
        f"  min agent-obstacle distance: {fmt(mo.get('value'))} m (step {mo.get('step')}, "
        f"{mo.get('agent')} / {mo.get('obstacle')})"
    )
    print(f"  max input-bound violation:   {fmt(m.get('max_input_violation'))}")
    print(f"  total cost:                  {fmt(m.get('total_cost'))}")
    print(f"  solve time [ms]: median {fmt(sm.get('median'))}, p95 {fmt(sm.get('p95'))}, max {fmt(sm.get('max'))}")
    inj = m.get("injected_failures")
    print(f"  fallbacks: {m.get('fallbacks')}" + ("" if inj is None else f" ({inj} injected failures)"))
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
