"""Provenance of a run: package versions and the scenario fingerprint."""

from __future__ import annotations

from ..scenario import Scenario


def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("drmpc")
    except Exception:  # pragma: no cover - running from a source tree
        return "0+unknown"


def safe_fingerprint(scenario: Scenario) -> str | None:
    try:
        return scenario.fingerprint()
    except NotImplementedError:
        return None
