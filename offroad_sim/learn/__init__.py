"""Policies on segmentation observations: the class-id features extractor, behaviour cloning from the
pilot, RL training (SB3), the braking shield and :func:`~offroad_sim.learn.policy.load_policy`."""

from offroad_sim.learn.features import ClassIdExtractor, policy_kwargs

__all__ = ["ClassIdExtractor", "policy_kwargs"]
