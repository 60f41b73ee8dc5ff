"""Plant: the robots the controllers drive, and the disturbances drawn from W."""

from __future__ import annotations

from .disturbance import adversarial_disturbance, sample_disturbance
from .plant import Plant, agent_rng

__all__ = ["Plant", "adversarial_disturbance", "agent_rng", "sample_disturbance"]
