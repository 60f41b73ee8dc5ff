"""Command line: ``drmpc run | compare | montecarlo | check | bench | scenarios`` (:mod:`drmpc.cli.sim`,
:mod:`drmpc.cli.studies`) and the distributed runtime's ``agent | launch | record | zenoh-config | export``
(:mod:`drmpc.cli.runtime`). This module builds the parser and runs a command.

Exit status: 0 success (verdict safe); 1 the run's verdict is unsafe, or ``check`` found a failing
condition, or a ``compare`` run could not complete; 2 invalid input (a bad flag, an unknown flag: the
sub-command's usage and the closest flag; a bad scenario file: the message names the field); 130
interrupted (what was computed is written).
"""

from __future__ import annotations

import argparse
import difflib
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from ..errors import MissingExtra, ScenarioError, UsageError
from .common import error
from .runtime import add_commands
from .sim import add_check, add_run, add_scenarios
from .studies import add_bench, add_compare, add_montecarlo


class CommandParser(argparse.ArgumentParser):
    """An argument parser that refuses unknown arguments itself, so a sub-command prints its own usage and
    the closest flag it has (``--wrokers``: did you mean ``--workers``?)."""

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        ns, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(self.unrecognized(extras))
        return ns, extras

    def unrecognized(self, extras: list[str]) -> str:
        """The message for arguments this parser does not know, with a suggestion for each unknown flag."""
        flags = sorted({s for a in self._actions for s in a.option_strings if s.startswith("--")})
        hints = []
        for arg in extras:
            if not arg.startswith("-"):
                continue
            name = arg.partition("=")[0]
            close = difflib.get_close_matches(name, flags, n=1)
            if close:
                hints.append((name, close[0]))
        msg = f"unrecognized arguments: {' '.join(extras)}"
        if len(hints) == 1:
            msg += f"; did you mean {hints[0][1]}?"
        elif hints:
            msg += "; " + ", ".join(f"{bad}: did you mean {good}?" for bad, good in hints)
        return msg


def build_parser() -> argparse.ArgumentParser:
    ap = CommandParser(
        prog="drmpc",
        description="Distributed robust MPC for teams of nonholonomic robots (Dai et al. 2022, and beyond).",
    )
    sub: Any = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_run(sub)
    add_compare(sub)
    add_montecarlo(sub)
    add_check(sub)
    add_bench(sub)
    add_scenarios(sub)
    add_commands(sub)
    return ap


class _Interrupt:
    """Whether a SIGINT/SIGTERM arrived during the command. Remembered apart from the KeyboardInterrupt it raises,
    because Python swallows an exception raised inside a finalizer or a weakref callback (matplotlib's caches
    run them while figures are saved), and the command would then end as if nothing had happened."""

    seen = False


def _interrupt(signum: int, frame: object) -> None:
    _Interrupt.seen = True
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    args.argv = None if argv is None else list(argv)[1:]
    # SIGTERM (kill, a job scheduler) ends a command like Ctrl-C; run() writes the steps computed so far
    _Interrupt.seen = False
    old_int = None
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not when SIGINT is ignored
            old_int = signal.signal(signal.SIGINT, _interrupt)
    try:
        rc = int(args.func(args))
    except (UsageError, ScenarioError, MissingExtra) as exc:  # MissingExtra: the pip line to run
        error(str(exc))
        return 2
    except KeyboardInterrupt:
        error("interrupted")
        return 130
    finally:
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)
    if _Interrupt.seen:  # its KeyboardInterrupt was swallowed (raised inside a finalizer): still an interrupt
        error("interrupted")
        return 130
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
