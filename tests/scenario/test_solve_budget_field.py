"""``controller.solve_budget``: auto (0.8 dt), none, seconds; a budget above dt is refused with the numbers."""

from __future__ import annotations

from dataclasses import fields, replace

import pytest

from drmpc.errors import ScenarioError
from drmpc.scenario import SOLVE_BUDGET_FRACTION, ControllerSpec, Scenario, load_scenario, solve_budget_seconds
from drmpc.scenario.budget import DEFAULT_DT


def doc_with(budget, **top):
    d = load_scenario("paper").to_dict()
    d.update(top)
    d["controller"]["solve_budget"] = budget
    return d


def test_default_is_half_the_sample_time_and_round_trips():
    sc = load_scenario("paper")
    assert sc.controller.solve_budget == "auto"
    assert solve_budget_seconds(sc) == pytest.approx(SOLVE_BUDGET_FRACTION * sc.dt) == pytest.approx(0.48)
    assert sc.to_dict()["controller"]["solve_budget"] == "auto"
    swap = load_scenario("swap")
    assert solve_budget_seconds(swap) == pytest.approx(0.8 * 0.2)


@pytest.mark.parametrize("value, seconds", [("none", None), (0.25, 0.25), (0.6, 0.6), (1e-6, 1e-6)])
def test_none_and_numbers_up_to_dt_are_read_and_round_trip(value, seconds):
    sc = load_scenario(doc_with(value))
    assert solve_budget_seconds(sc) == seconds
    assert load_scenario(sc.to_dict()) == sc


@pytest.mark.parametrize("top", [{}, {"dt": 0.2}])
def test_a_budget_above_dt_is_refused_with_the_field_and_the_numbers(top):
    dt = top.get("dt", 0.6)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(doc_with(dt + 0.05, **top))
    assert exc.value.path == "controller.solve_budget"
    assert f"{dt + 0.05:g} s is above the sample time dt = {dt:g} s" in exc.value.message


def test_a_budget_above_dt_without_dt_in_the_document_uses_the_default_dt():
    d = doc_with(0.7)
    d.pop("dt")
    with pytest.raises(ScenarioError, match="dt = 0.6 s"):
        load_scenario(d)
    # the reader's default is the dataclass's
    assert {f.name: f.default for f in fields(Scenario)}["dt"] == DEFAULT_DT


@pytest.mark.parametrize("bad", [0, -0.1, "fast", True, [0.1], float("nan")])
def test_bad_budgets_are_refused_naming_the_field(bad):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(doc_with(bad))
    assert exc.value.path == "controller.solve_budget"


def test_a_scenario_built_in_python_is_refused_before_any_solve():
    sc = load_scenario("paper")
    bad = replace(sc, controller=replace(sc.controller, solve_budget=0.9))
    with pytest.raises(ScenarioError, match="controller.solve_budget"):
        solve_budget_seconds(bad)
    assert ControllerSpec().solve_budget == "auto"
