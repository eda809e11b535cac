"""Control: turns a traversability estimate into steering and throttle/brake commands."""

from __future__ import annotations

from offroad_sim.control.trail_controller import (
    ControlDecision,
    ControllerConfig,
    TrailController,
    lookahead_point,
    pure_pursuit_curvature,
)

__all__ = [
    "ControlDecision",
    "ControllerConfig",
    "TrailController",
    "lookahead_point",
    "pure_pursuit_curvature",
]
