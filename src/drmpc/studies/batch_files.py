"""A Monte Carlo batch on disk: its identity, one JSON record per finished seed, and the table ``runs.csv``.

Every seed's record is written atomically to ``DIR/seeds/seed_SSSSS.json`` and stamped with the batch id
(:func:`batch_id`: the scenario as run and ``force``), so a folder of another batch is refused and a resumed
batch reads back exactly what an uninterrupted one holds. ``runs.csv`` is rebuilt from the records, sorted by
seed, with floats in their shortest exact form.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from pathlib import Path
from typing import Any

from ..core import write_text_atomic
from ..errors import BatchError
from ..scenario import Scenario

#: version of the seed records' format
FORMAT_VERSION = 1

#: columns of ``runs.csv`` before the per-agent final errors
BATCH_COLUMNS: tuple[str, ...] = (
    "seed",
    "verdict",
    "guarantee",
    "first_break",
    "first_theory_break",
    "min_agent_distance",
    "min_agent_step",
    "min_agent_pair",
    "min_obstacle_distance",
    "min_obstacle_step",
    "min_obstacle_pair",
    "collisions",
    "d_min_violations",
    "input_violations",
    "max_input_violation",
    "state_violations",
    "max_state_violation",
    "fallbacks",
    "injected_failures",
    "infeasible_steps",
    "suboptimal_steps",
    "iss_ok",
    "total_cost",
    "steps",
    "wall_s",
)


def batch_id(scenario: Scenario, force: bool) -> str:
    """Identifies a batch: the scenario as run (every default filled in, base seed included) and ``force``."""
    text = json.dumps({"scenario": scenario.to_dict(), "force": bool(force)}, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def seed_file(out: Path, seed: int) -> Path:
    """Where seed ``seed``'s record lives: ``out/seeds/seed_SSSSS.json``."""
    return Path(out) / "seeds" / f"seed_{int(seed):05d}.json"


def read_seed_files(out: Path, bid: str) -> dict[int, dict[str, Any]]:
    """The finished seeds of batch ``bid`` in ``out/seeds`` (BatchError if a file belongs to another)."""
    folder = Path(out) / "seeds"
    found: dict[int, dict[str, Any]] = {}
    if not folder.is_dir():
        return found
    for f in sorted(folder.glob("seed_*.json")):
        try:
            rec = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise BatchError("--resume", f"{f} is unreadable ({exc}); delete it and resume again") from None
        if not isinstance(rec, dict) or rec.get("batch") != bid:
            raise BatchError(
                "--out",
                f"{f} belongs to another batch (another scenario, disturbance, failures or --force); use a "
                "new --out folder or delete the old one",
            )
        found[int(rec["seed"])] = rec
    return found


def write_seed(out: Path, bid: str, rec: dict[str, Any]) -> Path:
    """Write one seed's record into ``out/seeds`` (atomically, stamped with the format and the batch id)."""
    rec = {"format": FORMAT_VERSION, "batch": bid, **rec}
    return write_text_atomic(seed_file(out, rec["seed"]), json.dumps(rec, indent=1, allow_nan=False) + "\n")


def table_rows(records: dict[int, dict[str, Any]]) -> list[dict[str, Any]]:
    """The table rows of the records, sorted by seed."""
    return [records[s]["row"] for s in sorted(records)]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    """``runs.csv``: one row per seed, sorted by seed; floats in their shortest exact form."""
    extra = sorted({k for r in rows for k in r if k not in BATCH_COLUMNS})
    cols = list(BATCH_COLUMNS) + extra
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in sorted(rows, key=lambda r: r["seed"]):
        w.writerow([_cell(r.get(c)) for c in cols])
    return write_text_atomic(path, buf.getvalue())
