"""The one exception family of drmpc, each on a built-in type so callers can catch either."""

from __future__ import annotations


class DrmpcError(Exception):
    """Base of every error drmpc raises on purpose."""


class UsageError(DrmpcError, ValueError):
    """A bad command-line flag or argument value (exit status 2)."""


class ScenarioError(DrmpcError, ValueError):
    """An invalid scenario. ``path`` is the offending field (``agents[2].goal``), or ``""`` for the root."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)


class GeometryError(DrmpcError, ValueError):
    """A polygon is not usable: non-convex, degenerate, non-finite or badly shaped."""


class GuaranteeError(ScenarioError):
    """The scenario fails a §8 condition and the run was not forced."""


class InitialPlanError(ScenarioError):
    """No initial plan feasible for all agents together was found."""


class BatchError(ScenarioError):
    """The output folder holds another batch, or a seed could not run (the message says why)."""


class BusError(DrmpcError, RuntimeError):
    """The bus could not be set up (bad configuration, missing extra, address in use ...)."""


class MissingExtra(BusError):
    """An optional dependency is not installed; the message says which extra brings it."""

    def __init__(self, extra: str, module: str, what: str) -> None:
        super().__init__(
            f"{what} needs the '{module}' package, which is not installed; install the extra with "
            f'pip install "drmpc[{extra}]"'
        )
        self.extra = extra


class RuntimeFailure(DrmpcError, RuntimeError):
    """The distributed run could not start or complete (no initial plan, a peer never came ...)."""
