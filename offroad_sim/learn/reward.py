"""An opt-in shaped reward for training a policy that stops for hazards (``train-policy --reward shaped``).

The env's documented reward (:mod:`offroad_sim.envs.trail_nav`) pays progress and charges 10 per
collision. On a trail with a rock that makes a crash cheap: stopping short of the rock earns the same
progress minus the last metres, and a crash costs less than 10 m of progress are worth over an
episode. After Roach (Zhang et al. 2021, "End-to-End Urban Driving by Imitating a Reinforcement
Learning Coach"), :class:`StopShapedReward` adds two terms, from ground truth the observation never sees:

* ``overspeed``: a target speed that falls linearly from ``cruise_mps`` at ``slow_from_m`` ahead of
  the nearest ground-truth hazard on the path ahead to 0 at ``stop_at_m``; each step costs
  ``overspeed_per_mps`` per m/s above it, per second. The path follows the trail from the
  vehicle's lateral offset, as wide as the stopping corridor (:func:`path_hazard_distance`), so a
  bend does not bring the roadside into it. Without a hazard within ``slow_from_m`` the target is
  unbounded and the term is 0: the reward is the env's own. With the default 5 per m/s·s, driving
  faster than 1.25 times the target costs more than the progress it earns.
* ``collision``: the env's -10 is replaced by ``-collision_penalty`` (100, more than the progress
  of the whole ramp), and the episode ends (the env's ``terminate_on_collision``).

The defaults come from the first training run under ``zed2i``: with a ramp from 14 m, 8 m/s,
2 per m/s·s and a collision cost of 50, a policy at 6-7 m/s kept more progress than overspeed cost
until 2-5 m before a rock, braked too late and too softly, and hit about half the rocks in
training after 30,000 RL steps.

The env's own terms stay in ``info["reward_info"]``; ``info["env_reward"]`` is their sum,
``info["shaping"]`` the shaping terms, ``info["target_speed_mps"]`` the target. Evaluations always
score the env's scorer, never this reward.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from offroad_sim.envs.ground_truth import first_blocked_m
from offroad_sim.envs.trail_nav import COLLISION_PENALTY
from offroad_sim.errors import InputError
from offroad_sim.vehicle import CORRIDOR

REWARDS = ("env", "shaped")


@dataclass(frozen=True)
class StopShaping:
    """The shaped reward's settings (units in the names)."""

    slow_from_m: float = 18.0
    stop_at_m: float = 3.0
    cruise_mps: float = 7.0
    overspeed_per_mps: float = 5.0
    collision_penalty: float = 100.0

    def target_speed(self, hazard_distance_m: float) -> float:
        """Target speed [m/s] at ``hazard_distance_m`` from the front bumper (inf: no hazard near)."""
        if not math.isfinite(hazard_distance_m) or hazard_distance_m > self.slow_from_m:
            return math.inf
        ramp = (hazard_distance_m - self.stop_at_m) / (self.slow_from_m - self.stop_at_m)
        return self.cruise_mps * min(max(ramp, 0.0), 1.0)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def path_hazard_distance(world, x: float, y: float, length_m: float, step_m: float = 0.2) -> float:
    """Distance [m] from the front bumper of a vehicle at (x, y) to the first blocked cell on the
    path ahead (inf: none within ``length_m``): the trail from the vehicle's arc length on, at its
    lateral offset, as wide as the stopping corridor. Ground truth, for shaping only."""
    trail = world.trail
    s0, lateral = trail.project(x, y)
    front = CORRIDOR.front_offset_m
    s = s0 + front + np.arange(0.0, length_m + step_m / 2, step_m)
    ahead = s <= trail.length_m
    if not ahead.any():
        return math.inf
    s = s[ahead]
    cx, cy = np.interp(s, trail.s, trail.points[:, 0]), np.interp(s, trail.s, trail.points[:, 1])
    yaw = np.interp(s, trail.s, np.unwrap(trail.tangent_yaw))
    offsets = lateral + np.linspace(-CORRIDOR.half_width_m, CORRIDOR.half_width_m, 9)
    return first_blocked_m(world, cx, cy, yaw, offsets, step_m)


class StopShapedReward(gym.Wrapper):
    """The env's reward plus :class:`StopShaping`'s terms (see the module docstring).

    Wraps a TrailNav env (or anything whose ``unwrapped`` is one, such as
    :class:`~offroad_sim.learn.mix.ScenarioMixEnv`).
    """

    def __init__(self, env: gym.Env, shaping: StopShaping | None = None) -> None:
        super().__init__(env)
        self.shaping = shaping or StopShaping()

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        base = self.env.unwrapped
        distance = path_hazard_distance(base.world, info["x"], info["y"], self.shaping.slow_from_m)
        target = self.shaping.target_speed(distance)
        over = max(0.0, info["speed_mps"] - target) if math.isfinite(target) else 0.0
        terms = {
            "overspeed": -self.shaping.overspeed_per_mps * over * base.control_dt,
            "collision": (COLLISION_PENALTY - self.shaping.collision_penalty) if info["collision"] else 0.0,
        }
        info["env_reward"], info["shaping"], info["target_speed_mps"] = float(reward), terms, target
        info["path_hazard_distance_m"] = distance
        return obs, float(reward) + sum(terms.values()), terminated, truncated, info


def shaped(env: gym.Env, reward: str, shaping: dict[str, Any] | None = None) -> gym.Env:
    """``env`` with the named reward: ``env`` (unchanged) or ``shaped``."""
    if reward not in REWARDS:
        raise InputError(f"--reward: {reward!r} is not allowed; allowed: {', '.join(REWARDS)}")
    return env if reward == "env" else StopShapedReward(env, StopShaping(**(shaping or {})))
