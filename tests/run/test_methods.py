"""The one registry of control methods: the schema's names, in its order, each building its team controller."""

from __future__ import annotations

from dataclasses import replace

import pytest

from drmpc.errors import ScenarioError
from drmpc.run import CONTROLLERS, CapfTeam, CentralizedTeam, DistributedTeam, prepare
from drmpc.scenario import METHODS, load_scenario


def test_the_registry_names_exactly_the_schema_methods_in_order():
    assert tuple(CONTROLLERS) == METHODS


@pytest.mark.parametrize(
    ("method", "cls"),
    [("robust", DistributedTeam), ("nominal", DistributedTeam), ("capf", CapfTeam), ("centralized", CentralizedTeam)],
)
def test_prepare_builds_the_registered_controller(method, cls):
    sc = replace(load_scenario("paper"), steps=2)
    ctrl = prepare(sc, method)
    try:
        assert type(ctrl) is cls and ctrl.method == method
    finally:
        ctrl.close()


def test_an_unknown_method_is_a_scenario_error():
    with pytest.raises(ScenarioError, match="unknown method 'magic'"):
        prepare(load_scenario("paper"), "magic")
