"""Scenario schema of the comparison: the baseline methods and ``controller.capf`` (validation names the field)."""

from __future__ import annotations

import pytest
from test_scenario import assert_plain, doc, raises_at, with_value

from drmpc.scenario import METHODS, CapfSpec, load_scenario


def test_baseline_methods_are_known():
    assert {"robust", "nominal", "capf", "centralized"} <= set(METHODS)


def test_capf_defaults_and_round_trip():
    s = load_scenario(doc())
    assert s.controller.capf == CapfSpec()
    d = doc()
    d["controller"]["method"] = "capf"
    d["controller"]["capf"] = {"k_a": 0.2, "k_c": 0, "k_r": 2, "influence": 0.9, "swirl": 0.0}
    s = load_scenario(d)
    assert s.controller.capf == CapfSpec(k_a=0.2, k_c=0.0, k_r=2.0, influence=0.9, swirl=0.0)
    out = s.to_dict()
    assert_plain(out)
    assert out["controller"]["capf"] == {"k_a": 0.2, "k_c": 0.0, "k_r": 2.0, "influence": 0.9, "swirl": 0.0}
    assert load_scenario(out) == s
    # a partial mapping keeps the other defaults
    d["controller"]["capf"] = {"k_r": 3.0}
    assert load_scenario(d).controller.capf == CapfSpec(k_r=3.0)


def test_unknown_capf_key_names_the_field_and_suggests():
    err = raises_at(with_value("controller.capf.k_rep", 1.0), "controller.capf.k_rep")
    assert "did you mean 'k_r'?" in str(err) and "influence" in str(err)
    err = raises_at(with_value("controller.cpaf", {}), "controller.cpaf")
    assert "did you mean 'capf'?" in str(err)


@pytest.mark.parametrize(
    "path, value, words",
    [
        ("controller.capf.k_a", 0.0, "> 0"),
        ("controller.capf.k_a", -0.1, "> 0"),
        ("controller.capf.k_c", -1.0, ">= 0"),
        ("controller.capf.k_r", float("nan"), "finite"),
        ("controller.capf.k_r", "1.5", "quotes"),
        ("controller.capf.influence", 0, "> 0"),
        ("controller.capf.influence", True, "boolean"),
        ("controller.capf.swirl", -0.5, ">= 0"),
        ("controller.capf", 0.1, "mapping"),
    ],
)
def test_bad_capf_gains_name_the_field(path, value, words):
    err = raises_at(with_value(path, value), path)
    assert words in str(err)


@pytest.mark.parametrize("method", ["capf", "centralized"])
def test_baseline_method_is_accepted_and_written(method):
    d = doc()
    d["controller"]["method"] = method
    s = load_scenario(d)
    assert s.controller.method == method and s.to_dict()["controller"]["method"] == method
    raises_at(with_value("controller.method", "centralised"), "controller.method")
