"""The one writer of a run folder, for ``run``, ``compare``, ``montecarlo`` and the distributed recorder."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import yaml

from ..core import plain, write_text_atomic
from ..log import RunLog, write_plans_csv
from .metrics import summarize


def summary_document(log: RunLog) -> dict[str, Any]:
    """What ``summary.json`` holds, as plain JSON-able data."""
    return plain(
        {
            "scenario": log.scenario.name,
            "method": log.method,
            "report": log.report,
            "params": log.params,
            "metrics": summarize(log),
            "events": log.events,
            "interrupted": bool(log.interrupted),
            "meta": log.meta,
        }
    )


def save_run(
    log: RunLog, out_dir: str | os.PathLike[str], *, figures: bool = True, animate: bool = False
) -> dict[str, Path]:
    """Write the run into ``out_dir`` (created if needed); returns file name -> path.

    ``trajectory.csv`` is written first (the one file that cannot be recomputed), then ``plans.csv`` (the
    plans applied), ``scenario.yaml``, ``summary.json``, the figures (``figures=True``) and ``animation.gif``
    (``animate=True``). Each file is written to a temporary name and moved into place, so an interrupted save
    leaves whole files only.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    paths["trajectory.csv"] = write_text_atomic(out / "trajectory.csv", log.trajectory_csv())
    paths["plans.csv"] = write_plans_csv(out / "plans.csv", log.agent_ids, log.plans)
    doc = plain(log.scenario.to_dict(), finite=False)
    paths["scenario.yaml"] = write_text_atomic(out / "scenario.yaml", yaml.safe_dump(doc, sort_keys=False))
    text = json.dumps(summary_document(log), indent=2, allow_nan=False) + "\n"
    paths["summary.json"] = write_text_atomic(out / "summary.json", text)
    if figures:
        from .plots import save_figures

        for p in save_figures(log, out):
            paths[p.name] = p
    if animate:
        from .plots import animate as write_gif

        paths["animation.gif"] = write_gif(log, out / "animation.gif")
    return paths
