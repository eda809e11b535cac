"""The pilot (segmenter -> traversability -> hazard memory -> controller) as a :class:`~.driver.Driver`."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY, HazardMemoryConfig
from offroad_sim.control.pilot import Pilot, PilotStep
from offroad_sim.control.trail_controller import ControllerConfig, TrailController
from offroad_sim.perception.runtime.resolve import make_segmenter as segmenter_for
from offroad_sim.perception.runtime.segmenter import Segmenter, start_episode
from offroad_sim.traversability import DEFAULT_CONFIG, TraversabilityConfig


def make_segmenter(perception: str, env: gym.Env, perception_config: str | None = None) -> Segmenter:
    """``oracle`` (ground truth of the env's current frame), ``default``, a checkpoint folder, a model
    file or an entry point (see :mod:`offroad_sim.perception.runtime.resolve`)."""
    return segmenter_for(perception, lambda: env.unwrapped.frame.labels, perception_config)


def make_pilot(
    env: gym.Env,
    perception: str = "oracle",
    config: TraversabilityConfig = DEFAULT_CONFIG,
    memory: HazardMemoryConfig | None = DEFAULT_HAZARD_MEMORY,
    perception_config: str | None = None,
) -> Pilot:
    """The pilot for a ``TrailNav`` env: its segmenter (see :func:`make_segmenter`), camera and frame rate."""
    return Pilot(
        make_segmenter(perception, env, perception_config),
        env.unwrapped.camera,
        config=config,
        memory=memory,
        dt_s=env.unwrapped.control_dt,
    )


def pilot_step(pilot: Pilot, env: gym.Env, obs: dict[str, Any], info: dict[str, Any]) -> PilotStep:
    """One pilot step on a ``TrailNav`` dict observation: RGB, measured speed and yaw rate, and the
    rig's depth (NaN where it has none; exact with the ``ideal`` rig)."""
    return pilot.step(
        obs["rgb"], info["speed_mps"], depth=env.unwrapped.sensed.depth, yaw_rate_rps=float(obs["state"][1])
    )


class PilotDriver:
    """The pilot as a :class:`~.driver.Driver`.

    Attributes:
        last_step: the pilot's last :class:`PilotStep` (what the video shows), or None.
    """

    def __init__(
        self,
        perception: str = "oracle",
        config: TraversabilityConfig = DEFAULT_CONFIG,
        memory: HazardMemoryConfig | None = DEFAULT_HAZARD_MEMORY,
        controller: ControllerConfig | None = None,
        *,
        perception_config: str | None = None,
    ) -> None:
        self.perception, self.config, self.memory_config = perception, config, memory
        self.perception_config = perception_config
        self.controller_config = controller
        self.name = f"pilot/{perception}"
        self.pilot: Pilot | None = None
        self.last_step: PilotStep | None = None

    def reset(self, env: gym.Env) -> None:
        if self.pilot is None:  # the segmenter is loaded once, the pilot's state cleared per episode
            self.pilot = make_pilot(
                env, self.perception, self.config, self.memory_config, self.perception_config
            )
        else:
            self.pilot.reset()
        start_episode(self.pilot.segmenter, int(env.unwrapped.world_seed))  # an error model's stream
        if self.controller_config is not None:
            self.pilot.controller = TrailController(self.controller_config)
        self.last_step = None

    def act(self, env: gym.Env, obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        self.last_step = pilot_step(self.pilot, env, obs, info)
        return self.last_step.action
