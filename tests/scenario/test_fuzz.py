"""Fuzzed scenario input: YAML text and files, valid-looking and broken.

Loading raises nothing but ScenarioError; ``drmpc check`` never prints a traceback and exits 0, 1 or 2.
"""

import copy
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drmpc.cli import main
from drmpc.errors import ScenarioError
from drmpc.scenario import Scenario, load_scenario

PAPER_FILE = Path(__file__).parents[1] / "data" / "valid_scenario.yaml"
PAPER_TEXT = PAPER_FILE.read_text(encoding="utf-8")
PAPER: dict[str, Any] = yaml.safe_load(PAPER_TEXT)
FULL: dict[str, Any] = load_scenario(PAPER).to_dict()

WORDS = [
    *FULL,
    *FULL["controller"],
    *FULL["plant"],
    *FULL["faults"],
    "adversarial",
    "bound",
    "uniform",
    "rk4",
    "a1@3",
    "a2@4-6",
    "a9@1",
    "auto",
    "strict",
    "relaxed",
    "hold",
    "box",
    "polygon",
    "length",
    "width",
    "center",
    "id",
    "start",
    "goal",
    "vertices",
]
_scalars = (
    st.none()
    | st.booleans()
    | st.integers(-3, 50)
    | st.integers()
    | st.floats()
    | st.floats(-10, 10)
    | st.text(max_size=8)
    | st.sampled_from(WORDS)
)
_keys = st.sampled_from(WORDS) | st.text(max_size=6)
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_keys, inner, max_size=4),
    max_leaves=12,
)
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ALPHABET = ":-[]{},'\"&*!|>%@` \n\t#0123456789.aexyz~"


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def mutated_documents(draw: Any) -> dict[str, Any]:
    """The paper-like test scenario (short or fully filled in) with 1-3 keys deleted, replaced or added."""
    d = copy.deepcopy(draw(st.sampled_from([PAPER, FULL])))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(_paths(d)))
        if not path:
            continue
        parent: Any = d
        for part in path[:-1]:
            parent = parent[part]
        key = path[-1]
        op = draw(st.sampled_from(["delete", "replace", "add"]))
        if op == "delete":
            del parent[key]
        elif op == "replace":
            parent[key] = draw(_values)
        elif isinstance(parent[key], dict):
            parent[key][draw(_keys)] = draw(_values)
        elif isinstance(parent[key], list):
            parent[key].append(draw(_values))
    return d


def _dump(doc: Any) -> str:
    try:
        return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    except yaml.YAMLError:
        return "{}"


@st.composite
def yaml_texts(draw: Any) -> str:
    """YAML text: a dumped mutated document, optionally with a few characters spliced in or cut out."""
    text = draw(st.sampled_from([PAPER_TEXT, _dump(draw(mutated_documents())), _dump(draw(_values))]))
    for _ in range(draw(st.integers(0, 3))):
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 10)))
        text = text[:i] + draw(st.text(alphabet=ALPHABET, max_size=5)) + text[j:]
    return text


def _load_file(text: str | bytes, suffix: str = ".yaml") -> None:
    with tempfile.TemporaryDirectory(prefix="drmpc-fuzz-") as tmp:
        p = Path(tmp) / f"fuzzed{suffix}"
        p.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
        try:
            sc = load_scenario(p)
        except ScenarioError as err:
            assert str(err)
        else:
            assert isinstance(sc, Scenario) and load_scenario(sc.to_dict()) == sc


@FAST
@given(yaml_texts())
def test_fuzzed_yaml_files_only_raise_scenario_error(text):
    _load_file(text)


@settings(max_examples=40, deadline=None)
@given(st.binary(max_size=200) | st.binary(max_size=20).map(lambda b: PAPER_TEXT.encode()[:300] + b))
def test_arbitrary_bytes_only_raise_scenario_error(data):
    _load_file(data)


@FAST
@given(mutated_documents())
def test_mutated_documents_with_the_new_keys_only_raise_scenario_error(doc):
    try:
        sc = load_scenario(doc)
    except ScenarioError:
        return
    assert load_scenario(sc.to_dict()) == sc


def _check(capsys: Any, args: list[str]) -> int:
    code = main(args)
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err
    assert code in (0, 1, 2), (code, out.err)
    if code == 2:
        assert out.err.startswith("drmpc: error: ")
    return code


CLI_FUZZ = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@CLI_FUZZ
@given(text=yaml_texts())
def test_check_never_prints_a_traceback(tmp_path_factory, capsys, text):
    p = tmp_path_factory.mktemp("check") / "scenario.yaml"
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    _check(capsys, ["check", str(p), "--no-initial"])


@settings(CLI_FUZZ, max_examples=25)
@given(doc=mutated_documents())
def test_check_of_mutated_scenarios_never_prints_a_traceback(tmp_path_factory, capsys, doc):
    p = tmp_path_factory.mktemp("check") / "scenario.yaml"
    p.write_text(_dump(doc), encoding="utf-8")
    _check(capsys, ["check", str(p), "--no-initial"])


@pytest.mark.parametrize(
    "text",
    [PAPER_TEXT, PAPER_TEXT.replace("agents:", "agents: [", 1)],
    ids=["valid", "broken"],
)
def test_check_in_a_subprocess_exits_cleanly(tmp_path, text):
    p = tmp_path / "scenario.yaml"
    p.write_text(text, encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "drmpc.cli", "check", str(p), "--no-initial"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in proc.stdout + proc.stderr
    assert proc.returncode in (0, 1, 2)
    if text == PAPER_TEXT:
        assert proc.returncode == 0 and "HOLD" in proc.stdout
    else:
        assert proc.returncode == 2 and proc.stderr.startswith("drmpc: error: ")
