"""An interrupt while the figures are drawn ends `drmpc run` with exit 130 and no traceback, and the files that
cannot be recomputed (trajectory, plans, scenario, summary) are already written (issue #13 item 11)."""

from __future__ import annotations

import signal

import pytest

import drmpc.report.plots as plots
from drmpc.cli.app import main


@pytest.mark.parametrize("delay", [1e-4, 0.03, 0.15])
def test_sigint_while_saving_figures_exits_130(tmp_path, monkeypatch, capsys, delay):
    original = plots.save_figures
    fired = {"n": 0}

    def alarm(signum, frame):
        fired["n"] += 1
        signal.raise_signal(signal.SIGINT)  # what Ctrl-C delivers, at a moment inside matplotlib

    def save_with_interrupt(*args, **kwargs):
        signal.setitimer(signal.ITIMER_REAL, delay)
        try:
            return original(*args, **kwargs)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)

    old = signal.signal(signal.SIGALRM, alarm)
    monkeypatch.setattr(plots, "save_figures", save_with_interrupt)
    try:
        rc = main(["run", "paper", "--steps", "3", "--out", str(tmp_path / "r"), "--quiet"])
    finally:
        signal.signal(signal.SIGALRM, old)
    err = capsys.readouterr().err
    assert fired["n"] == 1, "the figures finished before the interrupt: the test did not test anything"
    assert rc == 130
    assert "Traceback" not in err and "interrupted" in err
    for name in ("trajectory.csv", "plans.csv", "scenario.yaml", "summary.json"):
        assert (tmp_path / "r" / name).is_file(), name
    assert not list((tmp_path / "r").glob("*.tmp*")), "a half-written figure was left behind"


def test_an_interrupt_swallowed_inside_a_finalizer_still_exits_130(tmp_path, monkeypatch, capsys):
    """Python ignores an exception raised in ``__del__`` or a weakref callback (it prints "Exception ignored"): a
    Ctrl-C landing there while matplotlib saves (seen in CI) must still end the command with 130."""
    original = plots.save_figures

    class Finalised:
        def __del__(self) -> None:
            signal.raise_signal(signal.SIGINT)  # the handler's KeyboardInterrupt is swallowed here

    def save_with_swallowed_interrupt(*args, **kwargs):
        out = original(*args, **kwargs)
        obj = Finalised()
        del obj
        return out

    monkeypatch.setattr(plots, "save_figures", save_with_swallowed_interrupt)
    rc = main(["run", "paper", "--steps", "3", "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 130 and "interrupted" in err
    assert (tmp_path / "r" / "summary.json").is_file()
