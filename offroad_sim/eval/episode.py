"""Deprecated alias of :mod:`offroad_sim.rollout` (moved in 0.2.0; this alias goes in 0.3.0)."""

import warnings

from offroad_sim.rollout import *  # noqa: F403
from offroad_sim.rollout import __all__  # noqa: F401

warnings.warn(
    "offroad_sim.eval.episode moved to offroad_sim.rollout; the old path goes in 0.3.0",
    DeprecationWarning,
    stacklevel=2,
)
