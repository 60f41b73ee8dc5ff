"""Log: the RunLog as data, its CSV files, the MCAP export, run provenance."""

from __future__ import annotations

from .export import MSGTYPES, OFFERED_QOS, PLAN_COLUMNS, export_mcap, msgdefs, read_plans_csv, write_plans_csv
from .meta import package_version, safe_fingerprint
from .runlog import TRAJECTORY_COLUMNS, RunLog, read_trajectory_csv

__all__ = [
    "MSGTYPES",
    "OFFERED_QOS",
    "PLAN_COLUMNS",
    "RunLog",
    "TRAJECTORY_COLUMNS",
    "export_mcap",
    "msgdefs",
    "package_version",
    "read_plans_csv",
    "read_trajectory_csv",
    "safe_fingerprint",
    "write_plans_csv",
]
