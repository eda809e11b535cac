"""Deprecated alias of :mod:`offroad_sim.rollout.pool` (moved in 0.2.0; this alias goes in 0.3.0)."""

import warnings

from offroad_sim.rollout.pool import *  # noqa: F403

warnings.warn(
    "offroad_sim.eval.pool moved to offroad_sim.rollout.pool; the old path goes in 0.3.0",
    DeprecationWarning,
    stacklevel=2,
)
