"""``drmpc launch`` is secure by default (issue #15, item 2): every process it starts gets a configuration with
mutual TLS and access control made for the run; ``--insecure`` opts out (plain TCP on loopback)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from drmpc.cli import main
from drmpc.exchange import write_configs
from drmpc.report import summarize
from drmpc.scenario import load_scenario

zenoh = pytest.importorskip("zenoh", reason='the distributed runtime needs the zenoh extra: pip install "drmpc[zenoh]"')

from drmpc.run import launch  # noqa: E402


def read_json5(path: Path) -> dict:
    """The generated files are JSON behind ``//`` comment lines."""
    text = "\n".join(line for line in path.read_text().splitlines() if not line.startswith("//"))
    return json.loads(text)


def test_run_configs_on_given_ports(tmp_path):
    ids = ["a1", "a2"]
    paths = write_configs(ids, tmp_path, run_id="r1", tls=True, ports=[41001, 41007, 41003])
    cfg = {n: read_json5(paths[n]) for n in ["recorder", *ids]}
    assert cfg["recorder"]["listen"]["endpoints"] == ["tls/127.0.0.1:41001"]
    assert cfg["a2"]["listen"]["endpoints"] == ["tls/127.0.0.1:41003"]
    assert sorted(cfg["a1"]["connect"]["endpoints"]) == ["tls/127.0.0.1:41001", "tls/127.0.0.1:41003"]
    with pytest.raises(ValueError, match="2 ports for 3 processes"):
        write_configs(ids, tmp_path, run_id="r1", tls=True, ports=[1, 2])


def run_launch(tmp_path: Path, **kw) -> tuple[object, dict[str, dict], list[str]]:
    """``launch`` of paper for 3 steps; the Zenoh configurations it wrote, read while the run goes on (the
    temporary folder with the certificates is deleted at the end)."""
    sc = load_scenario("paper")
    seen: dict[str, dict] = {}
    messages: list[str] = []

    def log(msg: str) -> None:
        messages.append(msg)
        if msg.startswith("mutual TLS"):
            folder = Path(msg.split(" in ", 1)[1].split(" (", 1)[0])
            for name in ["recorder", *sc.agent_ids]:
                seen[name] = read_json5(folder / f"{name}.json5")
                seen[name]["_files"] = sorted(p.name for p in folder.iterdir())
                seen[name]["_key_mode"] = oct((folder / f"{name}.key").stat().st_mode & 0o777)

    runlog = launch(sc, steps=3, log=log, agent_log_dir=tmp_path / "logs", timeout=180, **kw)
    return runlog, seen, messages


@pytest.mark.slow
def test_launch_runs_with_mutual_tls_and_access_control_by_default(tmp_path):
    runlog, seen, _ = run_launch(tmp_path)
    assert sorted(seen) == ["a1", "a2", "a3", "a4", "recorder"]
    run_id = runlog.meta["run_id"]
    for name, cfg in seen.items():
        tls = cfg["transport"]["link"]
        assert tls["protocols"] == ["tls"] and tls["tls"]["enable_mtls"] is True
        assert all(ep.startswith("tls/127.0.0.1:") for ep in cfg["listen"]["endpoints"] + cfg["connect"]["endpoints"])
        assert len(cfg["connect"]["endpoints"]) == 4
        acl = cfg["access_control"]
        assert acl["enabled"] and acl["default_permission"] == "deny"
        assert f"drmpc/{run_id}/agent/a2/**" in [k for r in acl["rules"] for k in r["key_exprs"]]
        assert {"ca.pem", f"{name}.pem", f"{name}.key"} <= set(cfg["_files"]) and cfg["_key_mode"] == "0o600"
    net = runlog.meta["network"]
    assert net["lost_agents"] == [] and net["bad_messages"] == 0
    assert all(a["completed_steps"] == 3 for a in net["agents"].values())
    assert runlog.states.shape == (4, 4, 3) and summarize(runlog)["verdict"] == "safe"


@pytest.mark.slow
def test_launch_insecure_and_the_cli_flag(tmp_path):
    runlog, seen, messages = run_launch(tmp_path, insecure=True)
    assert seen == {} and not [m for m in messages if "TLS" in m]
    assert runlog.meta["network"]["lost_agents"] == [] and summarize(runlog)["verdict"] == "safe"
    # the CLI: --insecure is passed through, and both modes end SAFE (exit 0)
    out = tmp_path / "cli"
    assert main(["launch", "paper", "--steps", "3", "--out", str(out), "--no-figures", "--insecure", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["verdict"] == "safe"
    out = tmp_path / "cli-tls"
    assert main(["launch", "paper", "--steps", "3", "--out", str(out), "--no-figures", "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["metrics"]["verdict"] == "safe"
