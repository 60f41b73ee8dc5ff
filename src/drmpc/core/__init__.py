"""Core: polygon geometry (the exact distances every verdict uses), the robot model (one definition for NumPy and CasADi), atomic file writes."""

from __future__ import annotations

from .geometry import (
    Polytope,
    box,
    closest_points,
    convex_hull,
    from_vertices,
    point_polygon_distance,
    polygon_distance,
    polygons_intersect,
    rot,
    sat_penetration,
    segment_distance,
    signed_distance,
)
from .io import atomic_path, plain, write_text_atomic, write_with
from .model import (
    axle_midpoint,
    casadi_step,
    euler_mismatch_bound,
    euler_np,
    euler_step,
    head_velocity_to_input,
    input_to_head_velocity,
    rhs,
    rhs_np,
    rk4_np,
    rk4_step,
    rollout_np,
    speed_bound,
)
from .stats import STAT_KEYS, describe, stats_of

__all__ = ["Polytope", "STAT_KEYS", "atomic_path", "axle_midpoint", "box", "casadi_step", "closest_points", "convex_hull", "describe", "euler_mismatch_bound", "euler_np", "euler_step", "from_vertices", "head_velocity_to_input", "input_to_head_velocity", "plain", "point_polygon_distance", "polygon_distance", "polygons_intersect", "rhs", "rhs_np", "rk4_np", "rk4_step", "rollout_np", "rot", "sat_penetration", "segment_distance", "signed_distance", "speed_bound", "stats_of", "write_text_atomic", "write_with"]
