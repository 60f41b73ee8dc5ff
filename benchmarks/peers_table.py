"""The README's compact peers table from a ``drmpc compare`` output's ``table1.csv`` (a selection of its
columns, nothing recomputed).

    drmpc compare circle8 --methods robust,orca,cbf --seeds 3 --out runs/peers-circle8
    python benchmarks/peers_table.py runs/peers-circle8/table1.csv
"""

from __future__ import annotations

import csv
import sys

HEADER = (
    "method",
    "control period [s]",
    "successes",
    "unsafe runs",
    "collisions (sampled / between)",
    "d_min violations (sampled / between)",
    "deadlocked agents",
    "fallbacks",
    "time to goal [s]",
    "path length [m]",
    "cost ∫ dt",
    "min agent–agent, continuous [m]",
    "min agent–obstacle, continuous [m]",
    "input violation before clipping",
    "compute ms/agent-step (median)",
)


def fmt(x: str | None, digits: int = 3) -> str:
    if x in ("", None):
        return "n/a"
    v = float(x)
    if abs(v) < 1e-9:
        return "0"
    return f"{v:.0f}" if abs(v) >= 1000 else f"{v:.{digits}g}"


def mean_std(r: dict[str, str], key: str) -> str:
    return f"{fmt(r[key + '_mean'])} ± {fmt(r[key + '_std'], 2)}"


def row(r: dict[str, str]) -> str:
    n, reached = int(r["runs_ok"]), int(r["goal_reached_runs"])
    if reached == 0:
        ttg = f"not reached ({n} of {n})"
    else:
        ttg = f"{fmt(r['time_to_goal_mean'])} (max {fmt(r['time_to_goal_worst'])})"
        ttg += "" if reached == n else f" ({n - reached} of {n} not reached)"
    cells = (
        r["method"],
        fmt(r["control_period_mean"]),
        f"{r['success_total']}/{n}",
        f"{r['unsafe_runs']}/{n}",
        f"{r['collision_instants_total']} / {r['collisions_continuous_total']}",
        f"{r['safe_distance_instants_total']} / {r['safe_distance_continuous_total']}",
        r["deadlocked_agents_total"],
        r["fallbacks_total"],
        ttg,
        mean_std(r, "path_length"),
        mean_std(r, "cost_integral"),
        f"{mean_std(r, 'min_agent_distance_continuous')} (min {fmt(r['min_agent_distance_continuous_worst'])})",
        "n/a"
        if not r["min_obstacle_distance_continuous_mean"]
        else f"{mean_std(r, 'min_obstacle_distance_continuous')} "
        f"(min {fmt(r['min_obstacle_distance_continuous_worst'])})",
        f"{fmt(r['max_input_violation_before_clipping_mean'])} (max "
        f"{fmt(r['max_input_violation_before_clipping_worst'])})",
        mean_std(r, "solve_ms_median"),
    )
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    with open(args[0], newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    print("| " + " | ".join(HEADER) + " |")
    print("|---|" + "---:|" * (len(HEADER) - 1))
    for r in rows:
        print(row(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
