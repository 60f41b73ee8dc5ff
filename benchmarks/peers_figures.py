"""The README's peers figures: one run per method side by side, and the closest distance over time.

    python benchmarks/peers_figures.py                       # circle8, seed 0, robust, orca, cbf -> docs/figures/
    python benchmarks/peers_figures.py --scenario paper --methods robust,orca,cbf --seed 1 --out /tmp/figs

Each method runs once on the scenario with the given seed, exactly as one run of ``drmpc compare`` (the
scenario's own plant and draw, the peers at their own control period on ``Plant(draw_every=k)``, the same
disturbance per sampling period), then :mod:`drmpc.report.compare_plots` draws
``peers_<scenario>_trajectories.png`` and ``peers_<scenario>_min_distance.png``. Needs the ``peers`` extra
for orca (``pip install ".[peers]"``). Run from the repository root; about a minute for circle8.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from drmpc.report import metrics
from drmpc.report.compare_plots import plot_compare_trajectories, plot_min_distance
from drmpc.report.plots import save_figure
from drmpc.run import run
from drmpc.scenario import load_scenario
from drmpc.studies import parse_methods


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="circle8", help="built-in name or YAML file (default circle8)")
    ap.add_argument("--methods", default="robust,orca,cbf", help="comma-separated methods (default robust,orca,cbf)")
    ap.add_argument("--seed", type=int, default=0, help="the run's seed (default 0)")
    ap.add_argument("--out", default="docs/figures", help="output folder (default docs/figures)")
    ap.add_argument("--dpi", type=int, default=110)
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    sc = load_scenario({**sc.to_dict(), "seed": int(args.seed)})
    logs, summaries = {}, {}
    for m in parse_methods(args.methods):
        t0 = time.perf_counter()
        logs[m] = run(sc, method=m)
        summaries[m] = metrics.summarize(logs[m])
        s = summaries[m]
        print(f"{m}: {s['verdict']}, min agent-agent (continuous) {s['min_agent_distance_continuous']['value']:.3f} m "
              f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for stem, fig in (
        ("trajectories", plot_compare_trajectories(logs)),
        ("min_distance", plot_min_distance(logs, summaries=summaries)),
    ):
        path = save_figure(fig, out / f"peers_{sc.name}_{stem}.png", args.dpi)
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
