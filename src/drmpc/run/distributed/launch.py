"""``drmpc launch``: one ``drmpc agent`` process per robot on this machine, this process the recorder.

Over Zenoh on loopback (peers, explicit endpoints, multicast scouting off), or with given Zenoh configuration
files; the agents' logs go to a temporary folder that is kept when an agent failed.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from ...exchange import check_run_id
from ...log import RunLog
from ...scenario import Scenario
from .initial import prepare_initial
from .recorder import Recorder


def free_ports(n: int) -> list[int]:
    """``n`` distinct TCP ports free on 127.0.0.1 right now."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports


def _terminate(procs: list[subprocess.Popen[Any]], grace: float = 3.0) -> None:
    for p in procs:
        if p.poll() is None:
            try:
                p.terminate()
            except OSError:
                pass
    t_end = time.time() + grace
    for p in procs:
        try:
            p.wait(timeout=max(t_end - time.time(), 0.05))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


def launch(
    scenario: Scenario,
    *,
    method: str | None = None,
    steps: int | None = None,
    force: bool = False,
    run_id: str | None = None,
    agent_args: dict[str, list[str]] | None = None,
    configs: dict[str, str] | None = None,
    timeout: float | None = None,
    log: Callable[[str], None] | None = None,
    agent_log_dir: str | os.PathLike[str] | None = None,
    insecure: bool = False,
) -> RunLog:
    """Run ``scenario`` as one ``drmpc agent`` process per robot plus this process as the recorder, over Zenoh
    on this machine (peers, explicit loopback endpoints, multicast scouting off); returns the recorded log
    (:func:`drmpc.report.save_run` writes its folder).

    ``agent_args``: extra command-line arguments per agent id (fault injection). ``configs``: Zenoh
    configuration files per name (agent ids and ``recorder``, e.g. from ``drmpc zenoh-config``), whose
    endpoints are then used as they are. Without ``configs`` every process gets a configuration with mutual TLS
    and access control generated for this run (certificates of a new CA, in the temporary folder, deleted
    with it): only these processes can connect, each publishing only under its own keys. ``insecure``: plain
    TCP on loopback instead, and any local process can publish any plan (README, "Trust model").
    """
    from ...exchange import ZenohBus, require_zenoh

    require_zenoh()
    log = log or (lambda msg: None)
    method = method or scenario.controller.method
    T = int(steps if steps is not None else scenario.steps)
    if T != scenario.steps:
        scenario = replace(scenario, steps=T)
    run_id = check_run_id(run_id or f"{scenario.name}-{uuid.uuid4().hex[:8]}")
    ids = list(scenario.agent_ids)
    work = Path(tempfile.mkdtemp(prefix="drmpc-launch-"))
    import yaml

    from ...core import plain

    scen_file = work / "scenario.yaml"
    scen_file.write_text(yaml.safe_dump(plain(scenario.to_dict(), finite=False), sort_keys=False), encoding="utf-8")
    if configs is None and not insecure:  # secure by default: per-run certificates and access rules
        from ...exchange import write_configs

        t_tls = time.perf_counter()
        paths = write_configs(ids, work / "zenoh", run_id=run_id, tls=True, ports=free_ports(len(ids) + 1))
        configs = {name: str(paths[name]) for name in ["recorder", *ids]}
        log(
            f"mutual TLS and access control: configurations and certificates of this run in {work / 'zenoh'} "
            f"({time.perf_counter() - t_tls:.2f} s)"
        )
    if configs is None:
        ports = free_ports(len(ids) + 1)
        eps = {name: f"tcp/127.0.0.1:{port}" for name, port in zip(["recorder", *ids], ports, strict=True)}
    t0 = time.time()
    procs: list[subprocess.Popen[Any]] = []
    logs = Path(agent_log_dir) if agent_log_dir is not None else work
    logs.mkdir(parents=True, exist_ok=True)
    bus = None
    try:
        if configs is None:
            bus = ZenohBus(run_id, None, listen=[eps["recorder"]], connect=[eps[a] for a in ids])
        else:
            bus = ZenohBus(run_id, configs["recorder"])
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        for aid in ids:
            cmd = [sys.executable, "-m", "drmpc", "agent", str(scen_file), "--id", aid, "--run", run_id]
            cmd += ["--method", method]
            if configs is None:
                others = [eps[n] for n in ["recorder", *ids] if n != aid]
                cmd += ["--listen", eps[aid], "--connect", *others]
            else:
                cmd += ["--zenoh", configs[aid]]
            cmd += (agent_args or {}).get(aid, [])
            fh = open(logs / f"{aid}.log", "w", encoding="utf-8")  # noqa: SIM115 - closed with the process
            procs.append(subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env))
            fh.close()
        prepared = prepare_initial(scenario, method, force=force)
        rec = Recorder(scenario, bus, prepared, steps=T, run_id=run_id, log=log)
        rec.start()
        net = scenario.network
        per_step = (net.period or 0.0) + net.deadline + 2.0
        limit = timeout if timeout is not None else 2 * net.first_deadline + 30.0 + T * per_step
        rec.collect(limit)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        runlog = rec.runlog(
            {
                "wall_s": time.time() - t0,
                "agent_exit_codes": {aid: p.poll() for aid, p in zip(ids, procs, strict=True)},
                "build_s": prepared.build_s,
            }
        )
    finally:
        _terminate(procs)
        if bus is not None:
            bus.close()
        codes = [p.returncode for p in procs]
        if agent_log_dir is not None or (codes and all(c == 0 for c in codes)):
            import shutil

            shutil.rmtree(work, ignore_errors=True)
        else:
            log(f"agent logs kept in {work}")
    return runlog
