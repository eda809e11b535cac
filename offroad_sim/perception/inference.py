"""Deprecated alias of :mod:`offroad_sim.perception.runtime` (moved in 0.2.0; this alias goes in 0.3.0)."""

import warnings

from offroad_sim.perception.runtime import *  # noqa: F403
from offroad_sim.perception.runtime import __all__  # noqa: F401

warnings.warn(
    "offroad_sim.perception.inference moved to offroad_sim.perception.runtime; the old path goes in 0.3.0",
    DeprecationWarning,
    stacklevel=2,
)
