"""Command-line flags: a bad value is a UsageError (``drmpc: error: ...``, exit 2), an unknown flag gets the
sub-command's usage and the closest flag it has, a bad scenario file stays a ScenarioError."""

import subprocess
import sys

import pytest
import yaml

from drmpc.cli import build_parser, main
from drmpc.errors import ScenarioError, UsageError
from drmpc.scenario import load_scenario

#: (sub-command, valid arguments, a misspelt flag with its value, the flag meant): every sub-command
TYPOS = [
    ("run", ["paper"], ["--wrokers", "2"], "--workers"),
    ("compare", ["paper"], ["--mehtods", "robust"], "--methods"),
    ("montecarlo", ["paper", "--seeds", "2"], ["--reusme"], "--resume"),
    ("check", ["paper"], ["--no-intial"], "--no-initial"),
    ("bench", ["paper"], ["--naive-stesp", "2"], "--naive-steps"),
    ("scenarios", [], ["--hepl"], "--help"),
    ("agent", ["paper", "--id", "a1"], ["--crahs-at", "3"], "--crash-at"),
    ("launch", ["paper"], ["--dleay", "a2:3-5"], "--delay"),
    ("record", ["paper", "--run", "r"], ["--tiemout", "5"], "--timeout"),
    ("zenoh-config", ["paper", "--out", "x"], ["--defualt-host", "h"], "--default-host"),
    ("export", ["x", "--mcap", "x.mcap"], ["--mcpa", "y.mcap"], "--mcap"),
]


def test_every_sub_command_is_covered():
    (commands,) = [a.choices for a in build_parser()._actions if isinstance(a.choices, dict)]
    assert set(commands) == {t[0] for t in TYPOS}


@pytest.mark.parametrize("command, args, typo, meant", TYPOS, ids=[t[0] for t in TYPOS])
def test_an_unknown_flag_prints_the_sub_command_usage_and_the_closest_flag(capsys, command, args, typo, meant):
    with pytest.raises(SystemExit) as exc:
        main([command, *args, *typo])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: drmpc {command} "), err
    assert "COMMAND ..." not in err  # not the top-level usage
    last = err.strip().splitlines()[-1]
    assert last == f"drmpc {command}: error: unrecognized arguments: {' '.join(typo)}; did you mean {meant}?"


def test_unknown_arguments_without_a_close_flag_and_the_equals_form(capsys):
    with pytest.raises(SystemExit):
        main(["run", "paper", "--wrokers=2"])
    assert capsys.readouterr().err.endswith("unrecognized arguments: --wrokers=2; did you mean --workers?\n")
    with pytest.raises(SystemExit):
        main(["scenarios", "extra"])
    err = capsys.readouterr().err
    assert err.startswith("usage: drmpc scenarios") and err.endswith("unrecognized arguments: extra\n")
    with pytest.raises(SystemExit):
        main(["run", "paper", "--wrokers", "2", "--fial", "a1@2"])
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.endswith("--wrokers: did you mean --workers?, --fial: did you mean --fail?")


def test_the_installed_command_exits_2_on_an_unknown_flag():
    proc = subprocess.run(
        [sys.executable, "-m", "drmpc", "run", "paper", "--wrokers", "2"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("usage: drmpc run ") and "did you mean --workers?" in proc.stderr


#: (arguments, what the message says); {tmp} is a fresh folder
BAD_FLAGS = [
    (["run", "paper", "--steps", "0"], "--steps: must be a positive integer, got 0"),
    (["run", "paper", "--fail", "a9@1"], "--fail: unknown agent id 'a9'"),
    (["run", "paper", "--fail", "a1@5-3"], "--fail: the range 5-3 is empty"),
    (["run", "paper", "--fail-prob", "2"], "--fail-prob: must be a probability in [0, 1], got 2.0"),
    (["check", "paper", "--disturbance-scale", "0"], "--disturbance-scale: must be a number > 0, got 0.0"),
    (["check", "paper", "--method", "magic"], "controller.method"),
    (["montecarlo", "paper", "--seeds", "2", "--workers", "0"], "--workers: must be a positive integer, got 0"),
    (["compare", "paper", "--methods", "apf"], "--methods: unknown method 'apf'"),
    (["launch", "paper", "--delay", "a9:1-2"], "--delay/--kill/--inject-bad: 'a9' is not an agent of 'paper'"),
    (["launch", "paper", "--kill", "a2"], "--kill: expected AGENT:VALUE (e.g. a2:3-5), found 'a2'"),
    (["launch", "paper", "--zenoh-dir", "{tmp}/none"], "--zenoh-dir: {tmp}/none/recorder.json5 is missing"),
    (["launch", "paper", "--run", "a b"], "--run: run id 'a b': use 1-64 letters"),
    (["agent", "paper", "--id", "zz"], "--id: 'zz' is not an agent of 'paper'; its agents are ['a1', 'a2',"),
    (["agent", "paper", "--id", "a1", "--run", "a/b"], "--run: run id 'a/b'"),
    (["record", "paper", "--run", "*"], "--run: run id '*'"),
    (["zenoh-config", "paper", "--out", "{tmp}/z", "--host", "zz:10.0.0.5"], "--host zz: not the recorder or an agent"),
    (["zenoh-config", "paper", "--out", "{tmp}/z", "--host", "a1"], "--host: expected AGENT:VALUE"),
    (["zenoh-config", "paper", "--out", "{tmp}/z", "--run", "a b"], "--run: run id 'a b'"),
]


@pytest.mark.parametrize("argv, says", BAD_FLAGS, ids=[" ".join(a[:1] + a[2:]) for a, _ in BAD_FLAGS])
def test_a_bad_flag_is_a_usage_error(tmp_path, capsys, argv, says):
    if argv[0] in ("agent", "record"):
        pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    says = says.replace("{tmp}", str(tmp_path))
    args = build_parser().parse_args(argv)
    args.argv = argv[1:]
    with pytest.raises(UsageError) as exc:
        args.func(args)
    assert not isinstance(exc.value, ScenarioError)
    assert says in str(exc.value)
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err == f"drmpc: error: {exc.value}\n" and captured.out == ""
    assert not (tmp_path / "z").exists()  # refused before anything is written


def test_a_bad_scenario_file_stays_a_scenario_error(tmp_path, capsys):
    doc = load_scenario("paper").to_dict()
    doc["agents"][2]["goal"] = [50.0, 1.0]
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(doc))
    args = build_parser().parse_args(["run", str(f), "--steps", "1"])
    with pytest.raises(ScenarioError) as exc:
        args.func(args)
    assert not isinstance(exc.value, UsageError) and exc.value.path == "agents[2].goal"
    assert main(["run", str(f), "--steps", "1"]) == 2
    assert capsys.readouterr().err == f"drmpc: error: {exc.value}\n"


def test_launch_refuses_a_run_id_the_folders_access_rules_do_not_name(tmp_path, capsys):
    """A ``zenoh-config --tls`` folder's access rules name its run's keys: a launch under another ``--run`` would
    have every message dropped and record nothing, so it is refused before any process starts."""
    pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
    pytest.importorskip("cryptography", reason="needs cryptography for --tls")
    z = tmp_path / "z"
    assert main(["zenoh-config", "paper", "--out", str(z), "--run", "r1", "--tls"]) == 0
    capsys.readouterr()
    assert main(["launch", "paper", "--zenoh-dir", str(z), "--run", "r2", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--run 'r2': the folder" in err and "written for run 'r1'" in err and "use --run r1" in err
    assert not (tmp_path / "o").exists()
