"""The README's Python API example runs as written, saved as a script (workers=2 spawns processes that
import it: it needs its ``if __name__ == "__main__":`` guard)."""

import ast
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import drmpc

ROOT = Path(__file__).resolve().parents[2]


def example_code() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "\n## Python API\n" in text, "README.md has no 'Python API' section"
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m is not None, "the README's Python API section has no python code block"
    return m.group(1)


def test_the_example_uses_names_that_exist_and_guards_its_entry_point():
    tree = ast.parse(example_code())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = __import__(node.module, fromlist=["_"])
            for a in node.names:
                assert hasattr(mod, a.name), f"from {node.module} import {a.name}"
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "drmpc":
            assert hasattr(drmpc, node.attr), f"drmpc.{node.attr}"
    guards = [
        n
        for n in tree.body
        if isinstance(n, ast.If) and ast.unparse(n.test).replace("'", '"') == '__name__ == "__main__"'
    ]
    assert len(guards) == 1, "the example needs `if __name__ == '__main__':` (workers=2 spawns processes)"


@pytest.mark.slow
def test_the_readme_example_runs_as_a_script(tmp_path):
    code = example_code()
    (tmp_path / "example.py").write_text(code, encoding="utf-8")
    src = str(Path(drmpc.__file__).resolve().parents[1])  # the drmpc these tests import
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "example.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900
    )
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    # every path the example names, and the files its comments (and the table above it) say are there
    named = re.findall(r"\"(runs/[^\"]+)\"", code)
    assert {"runs/paper", "runs/cmp", "runs/mc"} <= set(named)
    for path in named:
        assert (tmp_path / path).exists(), path
    for path in (
        "runs/paper/scenario.yaml",
        "runs/paper/trajectory.csv",
        "runs/paper/summary.json",
        "runs/paper/fig3_trajectories.png",
        "runs/cmp/table1.md",
        "runs/mc/summary.json",
        "runs/mc/runs.csv",
    ):
        assert (tmp_path / path).is_file(), path
    assert "verdict: safe" in proc.stdout and "guarantee check: PASS" in proc.stdout, proc.stdout
    print(f"README example: {wall:.1f} s")


def test_the_frames_example_is_right():
    """README "Frames": the yaml block loads as a robot whose body centre is 0.2 m behind the head point, whose
    axle is then ℓ behind it, and whose radius about the head point is the one the text states."""
    import yaml

    from drmpc.core import axle_midpoint
    from drmpc.scenario import load_scenario

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n### Frames: everything is about the head point\n", 1)[1].split("\n## ", 1)[0]
    robot = yaml.safe_load(re.search(r"```yaml\n(.*?)```", section, re.S).group(1))["robot"]
    doc = load_scenario("paper").to_dict()
    doc["robot"] = robot
    for a in doc["agents"]:
        for k in ("offset", "footprint"):
            a[k] = robot[k]
    sc = load_scenario(doc)
    body = sc.agents[0].body
    assert np.allclose(body.vertices.min(axis=0), [-0.5, -0.2]) and np.allclose(body.vertices.max(axis=0), [0.1, 0.2])
    assert f"{sc.agents[0].robot.rho:.3f} m here" in section
    # start: [1.2, 2.0, 0.0] puts the axle at (1, 2), which is the body's centre
    c = axle_midpoint(np.array([1.2, 2.0, 0.0]), 0.2)
    assert np.allclose(c, [1.0, 2.0]) and np.allclose(body.centroid + [1.2, 2.0], c)
