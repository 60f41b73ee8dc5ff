"""The report's results on a real run are plain Python data: no numpy scalar anywhere in them."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from drmpc.design import derive_params
from drmpc.report import (
    check_iss,
    check_run,
    check_safety,
    d_min,
    longest_run,
    metrics,
    rho,
    summarize,
    summary_document,
    terminal_radii,
    total_cost,
)
from drmpc.run import run
from drmpc.scenario import load_scenario

PLAIN_LEAVES = (float, int, bool, str, type(None))


def non_plain(value: Any, path: str = "") -> list[str]:
    """Where ``value`` holds anything but dict/list containers and float/int/bool/str/None leaves.

    Exact types: ``np.float64`` is a subclass of ``float`` and ``np.bool_`` prints like ``bool``, so an
    ``isinstance`` check would let them through.
    """
    if type(value) is dict:
        bad = [f"{path}: key {k!r} ({type(k).__name__})" for k in value if type(k) is not str]
        return bad + [p for k, v in value.items() for p in non_plain(v, f"{path}/{k}")]
    if type(value) is list:
        return [p for n, v in enumerate(value) for p in non_plain(v, f"{path}[{n}]")]
    return [] if type(value) in PLAIN_LEAVES else [f"{path or '.'}: {type(value).__module__}.{type(value).__name__}"]


def test_the_walk_finds_numpy_scalars_and_tuples():
    np = pytest.importorskip("numpy")
    assert non_plain({"a": [1, 2.0, None, "x", True], "b": {"c": False}}) == []
    found = non_plain({"a": np.float64(1.0), "b": [np.int64(2)], "c": {"d": np.bool_(True)}, "e": (1,), 1: 0})
    assert found == [
        ": key 1 (int)",
        "/a: numpy.float64",
        "/b[0]: numpy.int64",
        "/c/d: numpy.bool",
        "/e: builtins.tuple",
    ]


@pytest.fixture(scope="module")
def short_run():
    """Long enough (15 steps) for the agents to enter the level set, where the A2 ratios are computed."""
    sc = replace(load_scenario("paper"), steps=15)
    params, _ = derive_params(sc)
    return run(sc), params


def test_summary_of_a_real_run_is_plain(short_run):
    log, _ = short_run
    s = summarize(log)
    assert s["n_steps"] == 15 and s["min_agent_distance"]["value"] is not None  # a real summary, not an empty one
    assert non_plain(s) == []
    assert non_plain(summary_document(log)) == []


def test_summary_of_a_baseline_run_is_plain():
    log = run(replace(load_scenario("paper"), steps=4), method="capf")
    assert non_plain(summarize(log)) == []


def test_guarantee_checks_of_a_real_run_are_plain(short_run):
    log, params = short_run
    chk = check_run(log, params)
    assert set(chk["agents"]) == set(log.agent_ids)
    assert chk["counts"]["upper_bound_checked"] > 0  # the ratios J / (p_f ||e||^2) were computed
    assert non_plain(chk) == []
    assert non_plain(check_safety(log)) == []
    assert non_plain(check_iss(log, params)) == []


def test_check_run_is_its_safety_half_and_its_iss_half(short_run):
    log, params = short_run
    chk, safety, iss = check_run(log, params), check_safety(log), check_iss(log, params)
    assert chk["agents"] == iss["agents"] and chk["iss_ok"] == iss["iss_ok"]
    assert chk["first_theory"] == iss["first_theory"]
    assert chk["counts"] == {**iss["counts"], **safety["counts"]}
    assert chk["first_break"] == {**safety["first_break"], **iss["first_break"]}


def test_scalar_results_are_plain(short_run):
    log, _ = short_run
    values = {
        "total_cost": total_cost(log),
        "d_min": d_min(log),
        "terminal_radii": terminal_radii(log),
        "rho": rho(log, 0),
        "longest_run": longest_run(log.status[0] == "ok"),
        "agent_index": metrics.agent_index(log, log.agent_ids[-1]),
    }
    assert non_plain(values) == []
