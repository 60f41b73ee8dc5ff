"""``drmpc launch``: one ``drmpc agent`` process per robot on this machine, this process the recorder.

Over Zenoh on loopback (peers, explicit endpoints, multicast scouting off), or with given Zenoh configuration
files; the agents' logs (their output and their own record files, with ``scenario.yaml`` and ``run.json`` for
``drmpc record --rebuild``) go to a temporary folder that is kept when an agent failed.

The start is all or nothing: if an agent is not up within ``network.first_deadline`` nobody moves and
:func:`launch` raises :class:`~drmpc.errors.RuntimeFailure` naming it. Drills (see :func:`launch`): ``absent``
agents are never started, ``hang`` stops an agent's process (SIGSTOP) for some seconds at a step,
``kill_recorder`` makes the recorder stop at a step as if killed (the run folder then holds the steps before;
the agents go on and keep their records for ``drmpc record --rebuild``), ``forge`` publishes plans under an
agent's key from a session with no credentials, the recorder's, or another agent's own. With access rules
the agents log Zenoh's access-control decisions and the refused messages are counted from their logs
(:mod:`~drmpc.run.distributed.refusals`). SIGTERM or Ctrl-C: the agents are stopped, their own records merged,
and the log of what arrived is returned (interrupted).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from ...errors import RuntimeFailure
from ...exchange import check_run_id, plan_topic
from ...log import RunLog
from ...scenario import Scenario
from ..faults import forged_plans
from .initial import prepare_initial
from .recorder import Recorder
from .refusals import ACL_LOG, count_refusals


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


def _write_notes(logs: Path, notes: list[dict[str, Any]]) -> None:
    """The events from outside the agents (the launcher's drills, the recorder's start, refusals) next to the
    agents' logs, for ``drmpc record --rebuild``."""
    (logs / "launcher_events.json").write_text(json.dumps(notes, indent=1, default=str) + "\n", encoding="utf-8")


def _refusals(rec: Recorder, logs: Path, ids: list[str], run_id: str) -> None:
    """Count the messages the agents' processes refused by the access rules (:func:`count_refusals`) into the
    recorder's log: ``meta.network.access_refused`` and one ``access_refused`` event per receiver and kind."""
    rec.access_refused = count_refusals(logs, ids, run_id)
    for aid, d in rec.access_refused.items():
        for name, n in sorted(d["by"].items()):
            why = f"{n} messages refused by the access rules ({name}), from Zenoh's log of {aid}'s process"
            rec.notes.append({"step": 0, "agent": aid, "kind": "access_refused", "detail": why, "count": n})


def _signal(proc: subprocess.Popen[Any], sig: int) -> None:
    if proc.poll() is None:
        try:
            os.kill(proc.pid, sig)
        except OSError:
            pass


def _wait(proc: subprocess.Popen[Any], seconds: float) -> None:
    try:
        proc.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        pass


def forger_endpoints(configs: dict[str, str] | None, eps: dict[str, str] | None, ports: list[int]) -> list[str]:
    """Where the forgery drill's process without credentials tries to connect: every process's endpoint, as
    plain TCP and as TLS without a certificate (with ``--insecure``: the plain TCP endpoints, which take it)."""
    if eps is not None:
        return list(eps.values())
    out = []
    for port in ports:
        out += [f"tcp/127.0.0.1:{port}", f"tls/127.0.0.1:{port}"]
    if not out and configs is not None:  # given configuration files: their listen endpoints, read as JSON
        for path in configs.values():
            try:
                lines = Path(path).read_text(encoding="utf-8").splitlines()
                text = "\n".join(ln for ln in lines if not ln.strip().startswith("//"))
                for ep in json.loads(text).get("listen", {}).get("endpoints", []):
                    addr = str(ep).partition("/")[2]
                    out += [f"tcp/{addr}", f"tls/{addr}"]
            except (OSError, ValueError, AttributeError):
                continue
    return out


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
    out_dir: str | os.PathLike[str] | None = None,
    absent: frozenset[str] = frozenset(),
    hang: dict[str, tuple[int, float]] | None = None,
    kill_recorder: int | None = None,
    forge: list[tuple[str, int, str | None]] | None = None,
    live: Any = None,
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
    ``out_dir``: the recorder rewrites the run folder's
    ``trajectory.csv`` and ``progress.json`` after every completed step. Drills: ``absent`` agents are never
    started (the start barrier then aborts the run); ``hang[id] = (step, seconds)``: that agent's process is
    stopped (SIGSTOP) when its record of step - 1 arrives and continued (SIGCONT) ``seconds`` later;
    ``kill_recorder``: the recorder stops at that step as if killed, the agents go on, and
    :class:`RuntimeFailure` is raised once they are done (rebuild the folder from their logs).
    ``forge``: ``(victim, step, by)`` drills, each publishing the victim's part of the initial plan as its plans
    of steps step.. under the victim's key (:func:`~drmpc.run.faults.forged_plans`): ``by = None`` - a Zenoh
    session of this process with no credentials, opened at the start, which tries every endpoint as plain TCP
    and as TLS without a certificate (under mutual TLS it connects to nobody; with ``insecure`` to everybody),
    once a record of step - 1 arrives; ``by = "recorder"`` - the recorder's own session (its valid
    certificate); ``by = <agent id>`` - that agent's process with its own session and certificate, at its step
    ``step`` (``drmpc agent --forge-as``). With the access rules only the victim's certificate may publish there.
    With access rules, the agents' processes log Zenoh's access-control decisions (``RUST_LOG``, TRACE level of
    the access-control interceptor, into their ``<id>.log``), and every message an agent's process refused is
    counted from its log into ``meta["network"]["access_refused"]`` (:func:`count_refusals`).
    ``live``: an object whose ``record(agent, step, record)`` is called with every record kept, as it arrives
    (``drmpc launch --foxglove``: :class:`drmpc.ros.LiveView`).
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
    ports: list[int] = []
    eps: dict[str, str] | None = None
    if configs is None and not insecure:  # secure by default: per-run certificates and access rules
        from ...exchange import write_configs

        t_tls = time.perf_counter()
        ports = free_ports(len(ids) + 1)
        paths = write_configs(ids, work / "zenoh", run_id=run_id, tls=True, ports=ports)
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
    if logs != work:
        (logs / "scenario.yaml").write_text(scen_file.read_text(encoding="utf-8"), encoding="utf-8")
    run_doc = {"run_id": run_id, "method": method, "steps": T, "force": bool(force)}
    (logs / "run.json").write_text(json.dumps(run_doc, indent=1) + "\n", encoding="utf-8")
    procs_by_id: dict[str, subprocess.Popen[Any]] = {}
    forge = list(forge or [])
    agent_args = {k: list(v) for k, v in (agent_args or {}).items()}
    for victim, at, by in forge:
        if by is not None and by != "recorder":
            agent_args.setdefault(by, []).extend(["--forge-as", f"{victim}:{at}"])
    acl = configs is not None and any("access_control" in Path(c).read_text(encoding="utf-8") for c in configs.values())
    notes: list[dict[str, Any]] = []
    hang = dict(hang or {})
    killed = False
    bus = forger = None
    try:
        if configs is None:
            bus = ZenohBus(run_id, None, listen=[eps["recorder"]], connect=[eps[a] for a in ids])
        else:
            bus = ZenohBus(run_id, configs["recorder"])
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        if acl:  # Zenoh's only trace of a refused message: a TRACE line of its access-control interceptor
            env["RUST_LOG"] = ",".join(x for x in (os.environ.get("RUST_LOG", ""), ACL_LOG) if x)
        for aid in ids:
            if aid in absent:
                notes.append({"step": 0, "agent": aid, "kind": "drill_absent", "detail": f"{aid} never started"})
                continue
            cmd = [sys.executable, "-m", "drmpc", "agent", str(scen_file), "--id", aid, "--run", run_id]
            cmd += ["--method", method, "--log-dir", str(logs)]
            if configs is None:
                others = [eps[n] for n in ["recorder", *ids] if n != aid]
                cmd += ["--listen", eps[aid], "--connect", *others]
            else:
                cmd += ["--zenoh", configs[aid]]
            cmd += (agent_args or {}).get(aid, [])
            fh = open(logs / f"{aid}.log", "w", encoding="utf-8")  # noqa: SIM115 - closed with the process
            procs.append(subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env))
            procs_by_id[aid] = procs[-1]
            fh.close()

        outside = [f for f in forge if f[2] in (None, "recorder")]
        if any(f[2] is None for f in outside):  # a process with no credentials (a separate Zenoh session)
            forger = ZenohBus(run_id, None, listen=["tcp/127.0.0.1:0"], connect=forger_endpoints(configs, eps, ports))

        def on_record(aid: str, step: int) -> None:
            if live is not None:
                live.record(aid, step, rec.records[aid][step])
            for item in list(outside):
                victim, at, by = item
                via = forger if by is None else bus
                if step == at - 1 and via is not None:
                    outside.remove(item)
                    j = ids.index(victim)
                    payloads = forged_plans(scenario, prepared.params[j], prepared.init.X[j], at, T)
                    for payload in payloads:
                        via.publish(plan_topic(victim), payload)
                    if by is None:
                        peers = len(list(via.session.info.peers_zid()))
                        who = f"a process with no credentials (connected to {peers} of the {len(ids) + 1} processes)"
                    else:
                        who = "the recorder's session (its own certificate)"
                    why = f"drill: {who} published {len(payloads)} plans under {victim}'s key (steps {at}+)"
                    notes.append({"step": at, "agent": victim, "kind": "drill_forge", "detail": why})
                    log(why)
            if aid in hang and step == hang[aid][0] - 1 and aid in procs_by_id:
                at, seconds = hang.pop(aid)
                proc = procs_by_id[aid]
                _signal(proc, signal.SIGSTOP)
                timer = threading.Timer(seconds, _signal, args=(proc, signal.SIGCONT))
                timer.daemon = True
                timer.start()
                why = f"drill: {aid}'s process stopped (SIGSTOP) for {seconds:g} s at step {at}"
                notes.append({"step": at, "agent": aid, "kind": "drill_hang", "detail": why})
                log(why)

        prepared = prepare_initial(scenario, method, force=force)
        rec = Recorder(
            scenario,
            bus,
            prepared,
            steps=T,
            run_id=run_id,
            log=log,
            out_dir=out_dir,
            on_record=on_record,
            kill_at=kill_recorder,
        )
        rec.start()
        net = scenario.network
        per_step = (net.period or 0.0) + net.deadline + 2.0
        limit = timeout if timeout is not None else 2 * net.first_deadline + 30.0 + T * per_step
        interrupted = False
        try:
            rec.collect(limit)
        except KeyboardInterrupt:
            interrupted = True
            log("recorder: interrupted; writing what arrived")
        if rec.aborted:
            for p in procs:
                _wait(p, 10)
            raise RuntimeFailure(
                f"the run did not start: {', '.join(rec.aborted)} not up within network.first_deadline = "
                f"{net.first_deadline:g} s; nobody moved (the start waits for the whole team)"
            )
        if rec.dead:
            killed = True
            notes.append(
                {
                    "step": int(kill_recorder or 0),
                    "agent": "recorder",
                    "kind": "drill_recorder_killed",
                    "detail": (
                        f"drill: the recorder stopped at step {kill_recorder} as if killed; folder rebuilt from the "
                        "agents' own records"
                    ),
                }
            )
            t_end = time.time() + limit
            for p in procs:
                _wait(p, max(t_end - time.time(), 0.1))
            if acl:
                _refusals(rec, logs, [a for a in ids if a in procs_by_id], run_id)
            _write_notes(logs, [*rec.notes, *notes])
            raise RuntimeFailure(
                f"drill: the recorder was killed at step {kill_recorder}; the run folder holds steps up to "
                f"{rec.written - 1}; rebuild it with: drmpc record --rebuild {logs} --out DIR"
            )
        if not interrupted:
            for p in procs:
                _wait(p, 10)
        else:  # the agents stop now; what they recorded up to here is in their own logs
            _terminate(procs)
        rec.notes.extend(notes)
        if acl:
            _refusals(rec, logs, [a for a in ids if a in procs_by_id], run_id)
        _write_notes(logs, rec.notes)
        merged = rec.merge_logs(logs)
        if merged:
            log(f"recorder: {merged} records taken from the agents' own logs")
        runlog = rec.runlog(
            {
                "wall_s": time.time() - t0,
                "agent_exit_codes": {aid: (procs_by_id[aid].poll() if aid in procs_by_id else None) for aid in ids},
                "build_s": prepared.build_s,
                "records_from_agent_logs": merged,
                **({"stopped_by": "signal or Ctrl-C"} if interrupted else {}),
            }
        )
    finally:
        _terminate(procs)
        if bus is not None:
            bus.close()
        if forger is not None:
            forger.close()
        codes = [p.returncode for p in procs]
        if agent_log_dir is not None or (not killed and codes and all(c == 0 for c in codes)):
            import shutil

            shutil.rmtree(work, ignore_errors=True)
        else:
            log(f"agent logs kept in {work}")
    return runlog
