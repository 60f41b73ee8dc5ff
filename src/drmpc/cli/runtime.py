"""Command line of the distributed runtime: ``drmpc agent | launch | record | zenoh-config | export``.

Registered by :func:`add_commands` from :mod:`drmpc.cli.app`. A bad flag (the drills' values ``--delay/--kill/
--inject-bad/--bad-record/--hang/--absent/--kill-recorder/--forge``, ``--crash-at``, ``--zenoh-dir``, ``--run``,
``--host``, an agent id that is not the scenario's) raises :class:`~drmpc.errors.UsageError` before any process
starts. Exit status as for ``drmpc run`` (0 safe, 1 unsafe, 2 invalid input or a missing extra, 130
interrupted: SIGTERM or Ctrl-C, the folder of what arrived is written), plus 3 when the distributed run
itself failed (the team was not up by the end of the start barrier and nobody moved, no initial plan from
the recorder, the recorder was killed by the drill ...). ``drmpc record --rebuild LOGS`` writes the run
folder from the agents' own record files.
"""

from __future__ import annotations

import argparse
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import RuntimeFailure, ScenarioError, UsageError
from .common import add_scenario_args, error
from .rosside import launch_ros, ros_bridge, ros_flags


def _guard(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Missing extras and bus errors become clear messages with exit 2, runtime failures exit 3."""

    def run(args: argparse.Namespace) -> int:
        from ..errors import BusError, MissingExtra, RuntimeFailure

        try:
            return fn(args)
        except MissingExtra as exc:
            error(str(exc))
            return 2
        except BusError as exc:
            error(str(exc))
            return 2
        except RuntimeFailure as exc:
            error(str(exc))
            return 3

    return run


def _pairs(items: list[str] | None, what: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition(":")
        if not sep or not key or not value:
            raise UsageError(f"{what}: expected AGENT:VALUE (e.g. a2:3-5), found {item!r}")
        out[key] = value
    return out


def _step(value: str, what: str, steps: int | None = None) -> int:
    """A step number of a drill flag: an integer >= 0 (and < ``steps`` when given)."""
    try:
        k = int(value)
    except ValueError:
        raise UsageError(f"{what}: expected a step number, found {value!r}") from None
    if k < 0 or (steps is not None and k >= steps):
        bound = f" and below the run's {steps} steps" if steps is not None else ""
        raise UsageError(f"{what}: the step must be >= 0{bound}, found {value!r}")
    return k


def _steps_arg(value: str, what: str) -> None:
    """A step range (``3-5``, ``2,7``) of a drill flag, checked before anything starts."""
    from ..run import parse_steps

    try:
        parse_steps(value)
    except ScenarioError as exc:
        raise UsageError(f"{what}: {exc}") from None


def _folder_run_id(folder: Path, run: str | None) -> str | None:
    """The run id a ``drmpc zenoh-config`` folder was written for (its recorder file's first line): the launch's
    run id when ``--run`` is not given; a different ``--run`` is refused when the folder has access rules (they
    name the run's keys, so every message of another run id would be dropped and nothing recorded)."""
    text = (folder / "recorder.json5").read_text(encoding="utf-8")
    m = re.match(r"// drmpc zenoh-config: recorder of run '([^']+)'", text)
    if m is None:
        return run
    written = m.group(1)
    if run is None:
        return written
    if run != written and "access_control" in text:
        raise UsageError(
            f"--run {run!r}: the folder {folder} was written for run {written!r} (its access rules allow only "
            f"drmpc/{written}/...); use --run {written} (or leave --run out), or write the folder anew with "
            f"drmpc zenoh-config --run {run} --tls"
        )
    return run


def _check_run_id(run_id: str | None) -> None:
    """``--run`` becomes a Zenoh key chunk: refuse one that cannot be, before anything starts."""
    from ..exchange import check_run_id

    if run_id is None:
        return
    try:
        check_run_id(run_id)
    except ValueError as exc:
        raise UsageError(f"--run: {exc}") from None


# ------------------------------------------------------------------------------------------------- agent


def cmd_agent(args: argparse.Namespace) -> int:
    from ..exchange import ZenohBus, require_zenoh
    from ..run import AgentNode, Faults, parse_steps
    from .common import load_arg

    require_zenoh()
    sc = load_arg(args)
    ids = list(sc.agent_ids)
    if args.id not in ids:
        raise UsageError(f"--id: {args.id!r} is not an agent of {sc.name!r}; its agents are {ids}")
    _check_run_id(args.run)
    for flag, value in (
        ("--crash-at", args.crash_at),
        ("--inject-bad", args.inject_bad),
        ("--bad-record", args.bad_record),
    ):
        if value is not None:
            _step(str(value), flag, sc.steps)
    for flag, value in (("--delay-steps", args.delay_steps), ("--fail-steps", args.fail_steps)):
        if value:
            _steps_arg(value, flag)
    forge = []
    for victim, step in _pairs(args.forge_as, "--forge-as").items():
        if victim not in ids or victim == args.id:
            raise UsageError(f"--forge-as: {victim!r} is not another agent of {sc.name!r}; its agents are {ids}")
        forge.append((victim, _step(step, f"--forge-as {victim}", sc.steps)))
    faults = Faults(
        delay_steps=parse_steps(args.delay_steps) if args.delay_steps else frozenset(),
        delay_s=args.delay_by,
        crash_at=args.crash_at,
        inject_bad=args.inject_bad,
        fail_steps=parse_steps(args.fail_steps) if args.fail_steps else frozenset(),
        forge=tuple(forge),
    )
    say = (lambda msg: None) if args.quiet else (lambda msg: print(msg, flush=True))
    ros = ros_bridge(args)
    bus = ZenohBus(args.run, args.zenoh, listen=args.listen, connect=args.connect)
    node = None
    try:
        node = AgentNode(
            sc,
            args.id,
            bus,
            steps=sc.steps,
            faults=faults,
            log=say,
            log_dir=args.log_dir,
            bad_record=args.bad_record,
            ros=ros,
        )
        say(f"drmpc agent {args.id}: run {args.run!r}, scenario {sc.name!r} ({sc.fingerprint()}), {sc.steps} steps")
        node.start(local=args.initial == "local")
        final = node.run()
    finally:
        if node is not None:
            node.close()
        else:
            bus.close()
        if ros is not None:
            ros.close()
    if ros is not None:
        say(f"drmpc agent {args.id}: ROS 2 {ros.summary()}")
    c = final["counters"]
    say(
        f"drmpc agent {args.id}: done; late plans {c['late_plans']}, lost neighbours {c['neighbours_lost']}, "
        f"bad messages {c['bad_messages']} {c['bad_by_reason'] or ''}"
    )
    return 0


# ------------------------------------------------------------------------------------------------ launch


def _report_run(log: Any, out: Path) -> int:
    from ..report import metrics
    from .common import print_verdict

    summary = metrics.summarize(log)
    net = log.meta.get("network", {})
    counts = net.get("event_counts", {})
    print("  network: " + (", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "no late, lost or bad messages"))
    if net.get("lost_agents"):
        print(f"  lost agents: {', '.join(net['lost_agents'])}")
    print_verdict(summary, out)
    if log.interrupted:
        return 130
    return 0 if summary.get("verdict") == "safe" else 1


def cmd_launch(args: argparse.Namespace) -> int:
    from .common import load_arg

    sc = load_arg(args)
    if args.start is not None:  # network.start: all (the whole team) or partial (start without the missing)
        from dataclasses import replace

        sc = replace(sc, network=replace(sc.network, start=args.start))
    _check_run_id(args.run)
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}-launch"
    # every drill value is checked here, before any process is spawned
    extra: dict[str, list[str]] = {}
    for aid, steps in _pairs(args.delay, "--delay").items():
        _steps_arg(steps, f"--delay {aid}")
        extra.setdefault(aid, []).extend(["--delay-steps", steps])
    for aid, step in _pairs(args.kill, "--kill").items():
        extra.setdefault(aid, []).extend(["--crash-at", str(_step(step, f"--kill {aid}", sc.steps))])
    for aid, step in _pairs(args.inject_bad, "--inject-bad").items():
        extra.setdefault(aid, []).extend(["--inject-bad", str(_step(step, f"--inject-bad {aid}", sc.steps))])
    for aid, step in _pairs(args.bad_record, "--bad-record").items():
        extra.setdefault(aid, []).extend(["--bad-record", str(_step(step, f"--bad-record {aid}", sc.steps))])
    hang: dict[str, tuple[int, float]] = {}
    for aid, value in _pairs(args.hang, "--hang").items():
        step, sep, secs = value.partition(":")
        try:
            seconds = float(secs)
        except ValueError:
            seconds = -1.0
        if not sep or not seconds > 0:
            raise UsageError(f"--hang: expected AGENT:STEP:SECONDS (e.g. a3:6:3), found {aid}:{value}")
        hang[aid] = (_step(step, f"--hang {aid}", sc.steps), seconds)
        if hang[aid][0] == 0:
            raise UsageError(f"--hang {aid}: the step must be >= 1 (it is stopped once its step - 1 is recorded)")
    ros_flags(args)  # checked here; the agents' --ros arguments come with the ROS side below
    forge: list[tuple[str, int, str | None]] = []
    for item in args.forge or []:  # VICTIM:STEP (no credentials) or VICTIM:STEP:BY (recorder or another agent)
        aid, _, rest = item.partition(":")
        step, _, by = rest.partition(":")
        if not aid or not step:
            raise UsageError(f"--forge: expected AGENT:STEP or AGENT:STEP:BY (e.g. a2:4 or a2:4:a1), found {item!r}")
        k = _step(step, f"--forge {aid}", sc.steps)
        if k == 0:
            raise UsageError(f"--forge {aid}: the step must be >= 1 (the plans go out once step - 1 is recorded)")
        if by and (by == aid or by not in (*sc.agent_ids, "recorder")):
            raise UsageError(
                f"--forge {item}: {by!r} must be the recorder or another agent of {sc.name!r} "
                f"({', '.join(sc.agent_ids)})"
            )
        forge.append((aid, k, by or None))
    absent = frozenset(args.absent or [])
    kill_recorder = None if args.kill_recorder is None else _step(args.kill_recorder, "--kill-recorder", sc.steps)
    for aid in extra:
        if aid not in sc.agent_ids:
            raise UsageError(f"--delay/--kill/--inject-bad: {aid!r} is not an agent of {sc.name!r}")
    for flag, names in (("--hang", hang), ("--absent", absent), ("--forge", [f[0] for f in forge])):
        for aid in names:
            if aid not in sc.agent_ids:
                raise UsageError(f"{flag}: {aid!r} is not an agent of {sc.name!r}")
    configs = None
    if args.zenoh_dir:
        d = Path(args.zenoh_dir)
        configs = {name: str(d / f"{name}.json5") for name in ["recorder", *sc.agent_ids]}
        for path in configs.values():
            if not Path(path).is_file():
                raise UsageError(f"--zenoh-dir: {path} is missing; generate the folder with drmpc zenoh-config")
        args.run = _folder_run_id(d, args.run)
    print(
        f"drmpc launch: scenario '{sc.name}' ({sc.n_agents} agents, one process each, over Zenoh on this machine), "
        f"{sc.steps} steps, seed {sc.seed}"
    )
    router = launch_ros(args, sc, out, extra)
    live = None
    try:
        if args.foxglove:  # the live view of the records as they arrive; live.mcap is its by-product
            from ..design import derive_params
            from ..ros import LiveView

            out.mkdir(parents=True, exist_ok=True)
            live = LiveView(
                sc, derive_params(sc)[0], host=args.foxglove_host, port=args.foxglove_port, mcap=out / "live.mcap"
            )
            print(f"  Foxglove: ws://{args.foxglove_host}:{live.port} (and {out / 'live.mcap'})")
        return _launch_run(args, sc, out, extra, configs, absent, hang, kill_recorder, forge, live)
    finally:
        if live is not None:
            live.close()
            if live.failed:
                print(f"  Foxglove: {live.failed} records not shown (first: {live.first_failure})")
        if router is not None:
            router.close()


def _launch_run(
    args: argparse.Namespace,
    sc: Any,
    out: Path,
    extra: dict[str, list[str]],
    configs: dict[str, str] | None,
    absent: frozenset[str],
    hang: dict[str, tuple[int, float]],
    kill_recorder: int | None,
    forge: list[tuple[str, int, str | None]],
    live: Any,
) -> int:
    from ..report import save_run
    from ..run import launch

    t0 = time.perf_counter()
    log = launch(
        sc,
        method=args.method,
        force=args.force,
        run_id=args.run,
        agent_args=extra,
        configs=configs,
        timeout=args.timeout,
        log=(lambda msg: None) if args.quiet else (lambda msg: print("  " + msg, flush=True)),
        agent_log_dir=args.logs,
        insecure=args.insecure,
        out_dir=out,
        absent=absent,
        hang=hang,
        kill_recorder=kill_recorder,
        forge=forge,
        live=live,
    )
    save_run(log, out, figures=not args.no_figures)
    (out / "progress.json").unlink(missing_ok=True)
    print(f"  run {log.meta.get('run_id')}: {time.perf_counter() - t0:.1f} s")
    return _report_run(log, out)


def cmd_rebuild(args: argparse.Namespace) -> int:
    """``drmpc record --rebuild LOGS``: the run folder from the agents' own record files."""
    import json

    from ..report import save_run
    from ..run import prepare_initial
    from ..run.distributed import prepared_from_logs, rebuild_log
    from ..scenario import load_scenario
    from .common import load_arg

    logs = Path(args.rebuild)
    if not logs.is_dir():
        raise UsageError(f"--rebuild: {logs} is not a folder of agent logs")
    run = json.loads((logs / "run.json").read_text()) if (logs / "run.json").is_file() else {}
    if args.scenario is not None:
        sc = load_arg(args)
    elif (logs / "scenario.yaml").is_file():
        sc = load_scenario(str(logs / "scenario.yaml"))
    else:
        raise UsageError(f"--rebuild: {logs} has no scenario.yaml; name the scenario")
    if not out_given(args):
        raise UsageError("--rebuild: give the run folder to write with --out")
    method = args.method or run.get("method")
    # the initial plan as the agents received it (partial start: parked robots included); else computed again
    prepared = prepared_from_logs(sc, logs, method) or prepare_initial(
        sc, method, force=bool(args.force or run.get("force"))
    )
    notes_file = logs / "launcher_events.json"
    notes = json.loads(notes_file.read_text()) if notes_file.is_file() else None
    log = rebuild_log(sc, prepared, logs, run_id=str(args.run or run.get("run_id", "")), notes=notes)
    out = Path(args.out)
    save_run(log, out, figures=not args.no_figures)
    (out / "progress.json").unlink(missing_ok=True)
    print(f"drmpc record --rebuild: run folder from the agents' records in {logs}")
    return _report_run(log, out)


def out_given(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "out", None))


def cmd_record(args: argparse.Namespace) -> int:
    from ..exchange import ZenohBus, require_zenoh
    from ..report import save_run
    from ..run import Recorder, prepare_initial
    from .common import load_arg

    if args.rebuild:
        return cmd_rebuild(args)
    if args.scenario is None:
        raise UsageError("record: name the scenario (or give --rebuild LOGS)")
    if args.run is None:
        raise UsageError("record: --run is required (the run id shared with the agents)")
    require_zenoh()
    sc = load_arg(args)
    _check_run_id(args.run)
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}-{args.run}"
    prepared = prepare_initial(sc, args.method, force=args.force)
    bus = ZenohBus(args.run, args.zenoh, listen=args.listen, connect=args.connect)
    try:
        rec = Recorder(sc, bus, prepared, run_id=args.run, log=lambda msg: print("  " + msg, flush=True), out_dir=out)
        rec.start()
        print(f"drmpc record: run {args.run!r}, scenario {sc.name!r} ({sc.fingerprint()}), waiting for the agents")
        net = sc.network
        limit = args.timeout or (2 * net.first_deadline + 30.0 + sc.steps * ((net.period or 0) + net.deadline + 2))
        try:
            rec.collect(limit)
        except KeyboardInterrupt:
            print("  recorder: interrupted; writing what arrived", flush=True)
        if rec.aborted:
            raise RuntimeFailure(
                f"the run did not start: {', '.join(rec.aborted)} not up within network.first_deadline = "
                f"{net.first_deadline:g} s; nobody moved (the start waits for the whole team)"
            )
        log = rec.runlog()
    finally:
        bus.close()
    save_run(log, out, figures=not args.no_figures)
    (out / "progress.json").unlink(missing_ok=True)
    return _report_run(log, out)


# ----------------------------------------------------------------------------------- zenoh-config, export


def cmd_zenoh_config(args: argparse.Namespace) -> int:
    from ..exchange import write_configs
    from ..scenario import load_scenario

    sc = load_scenario(args.scenario)
    hosts = _pairs(args.host, "--host")
    names = ["recorder", *sc.agent_ids]
    if args.ros and not args.tls:
        raise UsageError("--ros: add --tls (the ROS side's files are TLS certificates and access rules)")
    if args.ros_domain is not None and not 0 <= args.ros_domain <= 232:
        raise UsageError(f"--ros-domain: a ROS domain id (ROS_DOMAIN_ID) is 0..232, found {args.ros_domain}")
    ros_host = hosts.pop("ros-router", args.default_host) if args.ros else None
    for name in hosts:
        if name not in names:
            raise UsageError(f"--host {name}: not the recorder or an agent ({', '.join(names)})")
    _check_run_id(args.run)
    paths = write_configs(
        sc.agent_ids,
        args.out,
        run_id=args.run,
        tls=args.tls,
        hosts=hosts,
        default_host=args.default_host,
        base_port=args.base_port,
    )
    if args.ros:
        from ..ros import write_ros_configs

        port = args.base_port + len(names)
        folder = Path(args.out) / "ros"
        ros = write_ros_configs(sc.agent_ids, folder, domain=args.ros_domain or 0, host=ros_host, port=port)
        paths.update({f"ros/{k}": v for k, v in ros.items()})
    print(f"drmpc zenoh-config: {len(paths)} files in {args.out}/ for run {args.run!r}")
    for name in sorted(paths):
        print(f"  {paths[name]}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from ..log import export_mcap

    info = export_mcap(args.run_dir, args.mcap)
    print(f"drmpc export: {info['messages']} messages on {len(info['topics'])} topics -> {args.mcap}")
    return 0


# -------------------------------------------------------------------------------------------- registration


def add_commands(sub: Any) -> None:
    """Register ``agent``, ``launch``, ``record``, ``zenoh-config`` and ``export`` on the sub-parsers."""

    def ros_args(p: argparse.ArgumentParser, agent: bool = False) -> None:
        p.add_argument("--ros", action="store_true", help="ROS 2 on rmw_zenoh: poses, plans, markers; goal_pose, odom")
        p.add_argument("--ros-domain", type=int, metavar="D", help="ROS_DOMAIN_ID of the ROS 2 side (default 0)")
        p.add_argument("--ros-router", metavar="ENDPOINT", help="the Zenoh router (default tcp/127.0.0.1:7447)")
        if agent:
            p.add_argument("--ros-zenoh", metavar="CONFIG", help="the ROS side's Zenoh config (zenoh-config --ros)")

    def zenoh_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--zenoh", metavar="CONFIG", help="Zenoh configuration file (JSON5), e.g. from zenoh-config")
        p.add_argument("--listen", nargs="+", metavar="ENDPOINT", help="listen endpoints (replace the config's)")
        p.add_argument("--connect", nargs="+", metavar="ENDPOINT", help="connect endpoints (replace the config's)")

    p = sub.add_parser("agent", help="run one agent as its own process (distributed runtime, zenoh extra)")
    add_scenario_args(p)
    p.add_argument("--id", required=True, help="the agent id")
    p.add_argument("--run", default="default", help="run id: the key prefix drmpc/<run>/ shared by the team")
    zenoh_args(p)
    p.add_argument(
        "--initial",
        choices=("recorder", "local"),
        default="recorder",
        help="where the t = 0 plan comes from: served by the recorder (default) or computed here",
    )
    p.add_argument("--delay-steps", metavar="STEPS", help="fault injection: publish these steps' plans late (3-5)")
    p.add_argument("--delay-by", type=float, metavar="SECONDS", help="how late (default: twice the deadline)")
    p.add_argument("--crash-at", type=int, metavar="STEP", help="fault injection: SIGKILL itself at this step")
    p.add_argument("--inject-bad", type=int, metavar="STEP", help="fault injection: publish malformed plans")
    p.add_argument("--fail-steps", metavar="STEPS", help="fault injection: the solver fails at these steps")
    p.add_argument("--bad-record", type=int, metavar="STEP", help="fault injection: publish a malformed record")
    p.add_argument("--forge-as", action="append", metavar="VICTIM:STEP", help="drill: publish plans under VICTIM's key")
    p.add_argument("--log-dir", metavar="DIR", help="keep this agent's own records in DIR/<id>.records")
    p.add_argument("--quiet", action="store_true", help="no per-step lines")
    ros_args(p, agent=True)
    p.set_defaults(func=_guard(cmd_agent))

    p = sub.add_parser(
        "launch", help="one agent process per robot plus a recorder on this machine; writes the run folder"
    )
    add_scenario_args(p)
    p.add_argument("--out", help="output folder (default: runs/<scenario name>-launch)")
    p.add_argument("--run", help="run id (default: <scenario>-<random>)")
    p.add_argument("--force", action="store_true", help="run even when the §8 conditions fail")
    p.add_argument("--zenoh-dir", metavar="DIR", help="per-process Zenoh configs from drmpc zenoh-config")
    p.add_argument("--insecure", action="store_true", help="plain TCP, no certificates: any local process can publish")
    p.add_argument("--delay", action="append", metavar="AGENT:STEPS", help="delay an agent's plans (a2:3-5)")
    p.add_argument("--kill", action="append", metavar="AGENT:STEP", help="kill an agent at a step (a2:10)")
    p.add_argument("--inject-bad", action="append", metavar="AGENT:STEP", help="malformed plans from an agent")
    p.add_argument("--bad-record", action="append", metavar="AGENT:STEP", help="drill: one malformed record")
    p.add_argument("--absent", action="append", metavar="AGENT", help="drill: never start this agent")
    p.add_argument(
        "--start",
        choices=("all", "partial"),
        help="network.start: wait for the whole team (all), or start without the missing ones (partial)",
    )
    p.add_argument(
        "--hang", action="append", metavar="AGENT:STEP:SECONDS", help="drill: SIGSTOP an agent at a step, then SIGCONT"
    )
    p.add_argument("--kill-recorder", metavar="STEP", help="drill: the recorder stops at this step as if killed")
    p.add_argument(
        "--forge",
        action="append",
        metavar="AGENT:STEP[:BY]",
        help="drill: plans under AGENT's key from a process with no credentials, or BY's (recorder, another agent)",
    )
    p.add_argument("--timeout", type=float, help="give up waiting for the agents after this many seconds")
    p.add_argument("--logs", metavar="DIR", help="write each agent's output to DIR/<id>.log")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no recorder messages")
    ros_args(p)
    p.add_argument("--foxglove", action="store_true", help="live view in Foxglove (foxglove extra), plus live.mcap")
    p.add_argument("--foxglove-host", default="127.0.0.1", help="the Foxglove server's address (loopback)")
    p.add_argument("--foxglove-port", type=int, default=8765, help="the Foxglove server's port (0: any free)")
    p.set_defaults(func=_guard(cmd_launch))

    p = sub.add_parser("record", help="serve the initial plan and record a distributed run (zenoh extra)")
    p.add_argument("scenario", nargs="?", help="built-in scenario name or YAML file (optional with --rebuild)")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--steps", type=int, help="override the number of closed-loop steps")
    p.add_argument("--method", help="override controller.method")
    p.add_argument("--run", help="run id shared with the agents (required unless --rebuild)")
    p.add_argument("--rebuild", metavar="LOGS", help="make the run folder from the agents' own records in LOGS")
    p.add_argument("--out", help="output folder (default: runs/<scenario>-<run>)")
    zenoh_args(p)
    p.add_argument("--force", action="store_true", help="run even when the §8 conditions fail")
    p.add_argument("--timeout", type=float, help="give up waiting for the agents after this many seconds")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_guard(cmd_record))

    p = sub.add_parser("zenoh-config", help="write per-agent Zenoh configs (mutual TLS, access control with --tls)")
    p.add_argument("scenario", nargs="?", default="paper", help="scenario whose agents get configs (default paper)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--run", default="default", help="run id the access rules are written for")
    p.add_argument("--tls", action="store_true", help="mutual TLS with a new CA and per-agent certificates, and ACL")
    p.add_argument("--host", action="append", metavar="NAME:ADDRESS", help="address of an agent's machine")
    p.add_argument("--default-host", default="127.0.0.1", help="address of every other process (loopback)")
    p.add_argument("--base-port", type=int, default=7447, help="recorder port; agent k listens on base + k")
    p.add_argument("--ros", action="store_true", help="with --tls: also ros/ (ROS 2 router, agents, nodes; ACL)")
    p.add_argument("--ros-domain", type=int, metavar="D", help="ROS_DOMAIN_ID the ROS access rules name (default 0)")
    p.set_defaults(func=_guard(cmd_zenoh_config))

    p = sub.add_parser("export", help="write a run folder as MCAP with ROS 2 messages (mcap extra)")
    p.add_argument("run_dir", help="a run folder written by drmpc run or drmpc launch")
    p.add_argument("--mcap", required=True, metavar="FILE", help="output .mcap file")
    p.set_defaults(func=_guard(cmd_export))
