"""Deprecated alias of :mod:`offroad_sim.perception.data.palettes` (moved in 0.2.0; this alias goes in 0.3.0)."""

import warnings

from offroad_sim.perception.data.palettes import *  # noqa: F403

warnings.warn(
    "offroad_sim.perception.palettes moved to offroad_sim.perception.data.palettes; the old path goes in 0.3.0",
    DeprecationWarning,
    stacklevel=2,
)
