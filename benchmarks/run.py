"""drmpc speed benchmarks: writes benchmarks/results.json and prints the tables of RESULTS.md.

    python benchmarks/run.py            # everything (about 10-20 minutes on 2 cores)
    python benchmarks/run.py --quick    # paper and circle8 only
    python benchmarks/run.py --grids    # also the old scaling scenarios grid8 ... grid64 (built in)

Scaling runs on the dense families of the navigation suite (benchmarks/make_suite.py): ``circleN`` (N robots
swapping through the centre of a circle: everybody meets everybody) and ``forestN`` (N robots crossing a
seeded forest in two opposing flows), N = 8 ... 64; the built-ins where they exist, generated otherwise. A team
size that cannot run (a refused §8 condition, no initial plan) is recorded with its error and the run goes on.

Every figure is measured in this process, on this machine, in this run; ratios compare runs made here.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

from drmpc.errors import ScenarioError
from drmpc.run import run
from drmpc.scenario import TERMINAL_MODES, Scenario, TerminalSpec, load_scenario
from drmpc.studies import bench, format_bench, machine

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import make_suite  # noqa: E402  (the generator of the suite's scenes, next to this file)

#: the dense scaling families and their team sizes
DENSE: dict[str, tuple[int, ...]] = {"circle": (8, 16, 32, 64), "forest": (8, 16, 32)}


def dense(family: str, n: int) -> Scenario:
    """``circleN`` / ``forestN``: the built-in when there is one, else generated as the suite generates it."""
    name = f"{family}{n}" if (family, n) != ("forest", 8) else "forest"
    try:
        return load_scenario(name)
    except ScenarioError:
        doc = make_suite.circle(n) if family == "circle" else make_suite.forest(n)
        return load_scenario(doc)


def sweep_circle(n: int) -> dict:
    """n robots on a circle swapping to the antipodal points (all of them meet near the centre); the radius
    keeps neighbouring goals 3.3 m apart so their terminal regions stay disjoint (condition 5)."""
    radius = max(2.6, 1.65 / np.sin(np.pi / n))
    agents = []
    for i in range(n):
        a = 2 * np.pi * i / n
        s = [radius * np.cos(a), radius * np.sin(a)]
        g = [-s[0] + 0.05 * np.sin(a), -s[1] - 0.05 * np.cos(a)]
        agents.append(
            {"id": f"c{i}", "start": [float(s[0]), float(s[1]), float(a + np.pi)], "goal": [float(g[0]), float(g[1])]}
        )
    return {
        "name": f"sweep{n}",
        "dt": 0.6,
        "horizon": 12,
        "steps": 30,
        "seed": 0,
        "workspace": [-radius - 1.0, radius + 1.0, -radius - 1.0, radius + 1.0],
        "disturbance": {"position": 0.005, "heading": 0.002},
        "agents": agents,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="paper and circle8 only")
    ap.add_argument("--grids", action="store_true", help="also the old grid8 ... grid64 scaling scenarios")
    ap.add_argument("--sweeps-only", action="store_true", help="only the horizon and neighbour sweeps")
    ap.add_argument("--out", default=str(HERE / "results.json"))
    args = ap.parse_args()
    results: dict = {"machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M"), "runs": {}}
    if args.sweeps_only and Path(args.out).exists():
        results = json.loads(Path(args.out).read_text())

    def record(key: str, r: dict) -> None:
        results["runs"][key] = r
        print(f"\n[{key}]\n{format_bench(r)}", flush=True)
        Path(args.out).write_text(json.dumps(results, indent=2))

    paper = load_scenario("paper")
    if not args.sweeps_only:
        record("paper", bench(paper, naive_steps=paper.steps))
        record("paper_workers2", bench(paper, workers=2))
        families = {"circle": (8,)} if args.quick else DENSE
        for family, sizes in families.items():
            for n in sizes:
                sc = dense(family, n)
                for workers in (1, 2):
                    key = f"{family}{n}" + ("_workers2" if workers == 2 else "")
                    try:
                        record(key, bench(sc, steps=30, workers=workers))
                    except ScenarioError as exc:  # refused (a §8 condition, no initial plan): a result too
                        results["runs"][key] = {"agents": sc.n_agents, "error": str(exc)[:300]}
                        print(f"[{key}] {str(exc)[:300]}", flush=True)
        for n in (8, 16, 32, 64) if args.grids else ():
            sc = load_scenario(f"grid{n}")
            record(f"grid{n}", bench(sc, steps=30))
            record(f"grid{n}_workers2", bench(sc, steps=30, workers=2))
    if not args.quick:
        # horizon sweep on paper. Strict terminal mode only works for N = 12 and 15 there: for N = 10 the goals
        # are out of reach around the obstacles, and from N = 18 the announced margins s(N) = m(N) + N e
        # leave no room for the terminal sets (condition 2/5 fail). The sweep therefore times the hold terminal
        # mode where it exists (issue #11: goals at any distance), else the relaxed one (terminal cost only; the
        # guarantees do not hold, as the report says) for every N; the keys keep the old name.
        mode = "hold" if "hold" in TERMINAL_MODES else "relaxed"
        relaxed = replace(paper.controller, terminal=TerminalSpec(mode=mode))
        for N in (8, 12, 16, 20, 24):
            try:
                record(f"paper_relaxed_N{N}", bench(replace(paper, horizon=N, controller=relaxed), force=True))
            except Exception as exc:
                results["runs"][f"paper_relaxed_N{N}"] = {"error": str(exc)[:300]}
                print(f"[paper_relaxed_N{N}] {exc}")
        # neighbour sweep: everybody meets everybody near the centre; solve time by slots in use
        by_slots: dict[int, list[float]] = defaultdict(list)
        for n in (2, 3, 4, 5, 6):
            sc = load_scenario(sweep_circle(n))
            try:
                log = run(sc)
            except Exception as exc:  # an infeasible team size is a result too
                results["runs"][f"sweep{n}"] = {"error": str(exc)[:300]}
                print(f"[sweep{n}] {exc}")
                continue
            slots = log.meta.get("slots")
            results["runs"][f"sweep{n}"] = {
                "agents": n,
                "solve_ms_median": float(np.median(log.solve_ms)),
                "solve_ms_p95": float(np.percentile(log.solve_ms, 95)),
                "fallbacks": log.fallbacks,
            }
            if slots is not None:
                for s, ms in zip(np.asarray(slots).ravel(), log.solve_ms.ravel(), strict=True):
                    by_slots[int(s)].append(float(ms))
            print(f"[sweep{n}] {results['runs'][f'sweep{n}']}", flush=True)
        results["solve_ms_by_slots"] = {
            str(s): {"count": len(v), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}
            for s, v in sorted(by_slots.items())
        }
        print("\nsolve time by slots in use:", json.dumps(results["solve_ms_by_slots"], indent=1))
    Path(args.out).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
