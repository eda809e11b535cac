"""offroad-sim: a closed-loop test bed for camera-based off-road navigation.

Importing the package registers ``OffroadSim/TrailNav-v0`` (already wrapped in ``TraversalScore``).
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium.envs.registration import WrapperSpec

from offroad_sim.envs import ENV_ID, TraversalScore

__version__ = "0.2.2"
__all__ = [
    "ENV_ID",
    "ObservationSpec",
    "Segmentation",
    "SegmentationObservation",
    "Segmenter",
    "TraversalScore",
    "VecSegmentation",
    "__version__",
    "case_world",
    "load_policy",
    "load_segmenter",
    "policy_kwargs",
]
# Imported on first use: they pull in torch and stable-baselines3.
_LAZY = {
    "ObservationSpec": "offroad_sim.envs.segmentation_obs",
    "SegmentationObservation": "offroad_sim.envs.segmentation_obs",
    "VecSegmentation": "offroad_sim.envs.segmentation_obs",
    "load_policy": "offroad_sim.learn.policy",
    "case_world": "offroad_sim.world.placement",
    "load_segmenter": "offroad_sim.perception.runtime.load",
    "Segmenter": "offroad_sim.perception.runtime.segmenter",
    "Segmentation": "offroad_sim.perception.runtime.segmenter",
}


def policy_kwargs(**options):
    """SB3 ``policy_kwargs`` for label-map observations (see :mod:`offroad_sim.learn.features`)."""
    from offroad_sim.learn.features import policy_kwargs as make

    return make(**options)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'offroad_sim' has no attribute {name!r}")


if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="offroad_sim.envs.trail_nav:TrailNavEnv",
        # No TimeLimit wrapper: the env truncates itself after a budget that grows with the trail
        # (TrailNavEnv.max_episode_steps), so a 1 km trail can be driven to its end.
        additional_wrappers=(
            WrapperSpec(
                name="TraversalScore", entry_point="offroad_sim.envs.scoring:TraversalScore", kwargs={}
            ),
        ),
    )
