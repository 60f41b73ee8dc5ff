"""Run every outsider scene (benchmarks/outsider/*.yaml) through `drmpc check` and `drmpc run`, one at a time,
and write the results table (results.md, results.json) next to this script.

The scenes were written from the documentation only (README "Scenario files", `drmpc check`'s messages,
docs/formulation.md) with default controller settings; see README.md in this folder. Each scene's seed is its
own `seed:` key. Runs are serial on purpose: the solve budget is wall-clock, so parallel runs on a small machine
stop more solves. The load average (os.getloadavg) is recorded before and after every run.

    PYTHONPATH=$PWD/src python benchmarks/outsider/run_all.py                 # all scenes, default budget
    PYTHONPATH=$PWD/src python benchmarks/outsider/run_all.py --budget-none   # copies with solve_budget: none
    PYTHONPATH=$PWD/src python benchmarks/outsider/run_all.py --then-none     # both: a missed goal again, no budget
    PYTHONPATH=$PWD/src python benchmarks/outsider/run_all.py --only doorway2 --figures
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
GOAL_TOLERANCE = 0.1  # m: a goal is reached when the head point ends within this of it (the nav suite's tolerance)


def scenes(only: list[str] | None) -> list[Path]:
    """The scene files, in name order (all, or those named in ``only``)."""
    files = sorted(HERE.glob("*.yaml"))
    if only:
        files = [f for f in files if f.stem in only]
        missing = set(only) - {f.stem for f in files}
        if missing:
            sys.exit(f"run_all: no scene named {', '.join(sorted(missing))} in {HERE}")
    return files


def with_budget_none(path: Path, tmp: Path) -> Path:
    """A copy of the scene whose controller has ``solve_budget: none`` (deterministic; tells load from behaviour)."""
    data = yaml.safe_load(path.read_text())
    data.setdefault("controller", {})["solve_budget"] = "none"
    out = tmp / path.name
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def drmpc(*args: str) -> subprocess.CompletedProcess[str]:
    """`python -m drmpc ARGS` with this interpreter and environment."""
    return subprocess.run([sys.executable, "-m", "drmpc", *args], capture_output=True, text=True, check=False)


def check(path: Path) -> dict:
    """`drmpc check`: exit status, the FAIL condition ids, the error line."""
    res = drmpc("check", str(path))
    fails = re.findall(r"^\s+FAIL\s+(\w+)\.", res.stdout, flags=re.M)
    err = [ln for ln in res.stderr.splitlines() if ln.startswith("drmpc: error")]
    return {"rc": res.returncode, "fails": sorted(set(fails)), "error": err[0] if err else ""}


def run(path: Path, out: Path, figures: bool) -> dict:
    """`drmpc run` into ``out``; the numbers of its summary.json."""
    args = ["run", str(path), "--out", str(out), "--quiet"] + ([] if figures else ["--no-figures"])
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = drmpc(*args)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    row = {"rc": res.returncode, "wall_s": round(wall, 1), "load": [round(load0, 2), round(load1, 2)]}
    summary = out / "summary.json"
    if not summary.exists():
        row["error"] = (res.stderr.strip().splitlines() or ["no summary.json"])[-1]
        return row
    s = json.loads(summary.read_text())
    m = s["metrics"]
    goals = m["final_goal_distance"]
    kinds = Counter(e["kind"] for e in s.get("events", []))
    st = m["solve_time"]
    row.update(
        verdict=m["verdict"],
        collisions=m["collisions"],
        d_min_violations=m["safe_distance_violations"],
        min_agent_m=(m["min_agent_distance_continuous"] or {}).get("value"),
        min_obstacle_m=(m["min_obstacle_distance_continuous"] or {}).get("value"),
        goals_reached=sum(d <= GOAL_TOLERANCE for d in goals.values()),
        agents=len(goals),
        final_goal_m={k: round(v, 3) for k, v in goals.items()},
        steps_to_goal=m.get("steps_to_goal"),
        fallbacks=m["fallbacks"],
        suboptimal=m["suboptimal"],
        budget_stops=st.get("budget_hits"),
        solve_p99_ms=round(st["per_agent_ms"]["p99"], 1),
        solve_max_ms=round(st["per_agent_ms"]["max"], 1),
        stalls=kinds.get("stall", 0),
        yields=kinds.get("yield", 0),
        hubs=kinds.get("hub", 0),
        mode=(s.get("report") or {}).get("mode"),
    )
    return row


def table(rows: list[dict]) -> str:
    """The markdown table of the rows."""
    head = (
        "| scene | budget | check | verdict | goals reached (≤ 0.1 m) | largest final distance [m] | fallbacks | "
        "budget stops | suboptimal | stalls | min agent / obstacle [m] | p99 / max solve [ms] | wall [s] | load |\n"
        "|---|---|---|---|---|---:|---:|---:|---:|---:|---|---|---:|---|\n"
    )
    lines = []
    for r in rows:
        c = r["check"]
        verdict_check = "PASS" if c["rc"] == 0 else "refused: FAIL " + ", ".join(c["fails"])
        x = r.get("run")
        if not x:
            lines.append(f"| {r['scene']} | {r['budget']} | {verdict_check} | not run | | | | | | | | | | |")
            continue
        if "verdict" not in x:
            lines.append(f"| {r['scene']} | {r['budget']} | {verdict_check} | error: {x.get('error')} |" + " |" * 10)
            continue

        def f(v: float | None) -> str:
            return "n/a" if v is None else f"{v:.3f}"

        lines.append(
            f"| {r['scene']} | {r['budget']} | {verdict_check} | {x['verdict'].upper()} | "
            f"{x['goals_reached']}/{x['agents']} | {max(x['final_goal_m'].values()):.3f} | {x['fallbacks']} | "
            f"{x['budget_stops']} | {x['suboptimal']} | {x['stalls']} | {f(x['min_agent_m'])} / "
            f"{f(x['min_obstacle_m'])} | {x['solve_p99_ms']} / {x['solve_max_ms']} | {x['wall_s']} | "
            f"{x['load'][0]}–{x['load'][1]} |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the scenes; write results.md and results.json (or the --tag'ed names). Exit 1 if any run is unsafe."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="*", help="scene names (file stems) to run")
    ap.add_argument("--budget-none", action="store_true", help="run copies with controller.solve_budget: none")
    ap.add_argument(
        "--then-none",
        action="store_true",
        help="after the default runs, run every scene that missed a goal again with solve_budget: none",
    )
    ap.add_argument("--figures", action="store_true", help="also write the PNG figures")
    ap.add_argument("--out", default="runs/outsider", help="folder for the run outputs")
    ap.add_argument("--tag", default="", help="suffix of the results files (results<TAG>.md)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:

        def one(path: Path, none: bool) -> dict:
            scene = with_budget_none(path, Path(tmp)) if none else path
            budget = "none" if none else "default"
            row = {"scene": path.stem, "budget": budget, "check": check(scene)}
            if row["check"]["rc"] == 0:
                row["run"] = run(scene, Path(a.out) / f"{path.stem}-{budget}", a.figures)
            print(table([row]).splitlines()[-1], flush=True)
            return row

        files = scenes(a.only)
        rows = [one(path, a.budget_none) for path in files]
        if a.then_none and not a.budget_none:
            missed = [r["scene"] for r in rows if (x := r.get("run")) and x.get("goals_reached") != x.get("agents")]
            rows += [one(path, True) for path in files if path.stem in missed]
    (HERE / f"results{a.tag}.json").write_text(json.dumps(rows, indent=1) + "\n")
    (HERE / f"results{a.tag}.md").write_text(table(rows))
    return 1 if any((r.get("run") or {}).get("verdict") == "unsafe" for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
