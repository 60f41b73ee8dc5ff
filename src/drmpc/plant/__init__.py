"""Plant: the robots the controllers drive, and the disturbances drawn from W.

:class:`Plant` integrates the scenario's own model; :class:`IrsimPlant` drives ir-sim's differential drives
instead (the ``irsim`` extra, imported only when an :class:`IrsimPlant` is built).
"""

from __future__ import annotations

from .disturbance import adversarial_disturbance, sample_disturbance
from .irsim import (
    IrsimPlant,
    axle_to_head,
    euler_axle_error_bound,
    head_to_axle,
    import_irsim,
    unwrap_heading,
    wrap_angle,
)
from .plant import Plant, agent_rng

__all__ = [
    "IrsimPlant",
    "Plant",
    "adversarial_disturbance",
    "agent_rng",
    "axle_to_head",
    "euler_axle_error_bound",
    "head_to_axle",
    "import_irsim",
    "sample_disturbance",
    "unwrap_heading",
    "wrap_angle",
]
