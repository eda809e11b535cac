"""The :class:`Driver` protocol, what one step and one episode hand back, and the scripted driver."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np


@dataclass
class EpisodeRecord:
    """What a drive produced.

    Attributes:
        score: the scorer's episode score plus the driver's name, termination and shield brakes.
        trajectory: (N, 2) rear-axle positions [m], one per step and the start.
        events: every event of the episode, in order.
        steps: control steps driven.
    """

    score: dict[str, Any]
    trajectory: np.ndarray
    events: list[dict[str, Any]]
    steps: int


class Driver(Protocol):
    """Anything that drives a ``TrailNav`` env: the pilot with any segmenter, a learned policy, a
    scripted action sequence, a user's own planner. One :func:`~offroad_sim.rollout.runner.run_driver`
    loop drives every driver.

    Optional: ``pop_events() -> list[dict]``, the driver's own events since the last call (a shield's
    brakes), which join the scorer's; ``last_step``, what the driver last saw and did (videos).
    """

    name: str

    def reset(self, env: gym.Env) -> None:
        """Called after each ``env.reset``, before the first ``act``."""
        ...

    def act(self, env: gym.Env, obs: Any, info: dict[str, Any]) -> np.ndarray:
        """The action ``[steer, throttle_brake]`` for this observation."""
        ...


class ScriptedDriver:
    """Actions from a function of the step index (benchmarks, tests)."""

    def __init__(self, action_at, name: str = "scripted") -> None:
        self._action_at, self.name, self._k = action_at, name, 0

    def reset(self, env: gym.Env) -> None:
        self._k = 0

    def act(self, env: gym.Env, obs: Any, info: dict[str, Any]) -> np.ndarray:
        self._k += 1
        return np.asarray(self._action_at(self._k - 1), dtype=np.float32)


@dataclass
class StepView:
    """What :func:`~offroad_sim.rollout.runner.run_driver` hands its ``on_step`` callback after each step.

    Attributes:
        index: step index from 0.
        obs_before: the observation the driver acted on; ``obs``, ``info``: what the step returned.
        action: the action taken.
        step_s: wall time of ``act`` + ``env.step`` [s].
        env, driver: the env and driver of the episode (for callbacks that draw).
    """

    index: int
    obs_before: Any
    action: np.ndarray
    obs: Any
    info: dict[str, Any]
    step_s: float
    env: gym.Env | None = field(default=None, repr=False)
    driver: Driver | None = field(default=None, repr=False)
