"""Gymnasium environments and wrappers (scoring, perception in the loop)."""

from offroad_sim.envs.scoring import TraversalScore

ENV_ID = "OffroadSim/TrailNav-v0"
MAX_EPISODE_STEPS = 600  # the shortest step budget of an episode (60 s at 10 Hz); see TrailNavEnv

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", "TraversalScore"]
