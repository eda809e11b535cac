"""Policies on segmentation observations: the class-id features extractor for stable-baselines3."""

from offroad_sim.learn.features import ClassIdExtractor, policy_kwargs

__all__ = ["ClassIdExtractor", "policy_kwargs"]
