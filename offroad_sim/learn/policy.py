"""Trained policies as drivers: the policy folder, :func:`load_policy`, :class:`PolicyDriver` and the
braking shield.

A policy folder holds ``model.zip`` (a stable-baselines3 save), ``policy.json`` (algorithm,
observation spec, the perception it was trained on, training budget, metrics, the command that made
it, and optionally ``action: {brake_deadband}``, see :func:`apply_brake_deadband`) and a card. ``default`` is
the shipped policy, ``policies/policy_stop`` (a brake head beside the network;
``policies/policy_steer``, a sibling of the same recipe, and before it ``policies/policy_default``, the
network both were trained from, were the shipped policy before it).

The shield (``shield=True``): the pilot's traversability estimate and hazard memory run beside the
policy on the same segmentation; while they hold a confirmed hazard in the stopping corridor the
throttle is replaced by the pilot's brake. Each override that begins is a ``shield_brake`` event,
counted as ``shield_brakes`` in the score; the scorer still judges every braking onset, so a shield
brake with a clear corridor is also a phantom brake.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY, HazardMemoryConfig
from offroad_sim.control.pilot import Pilot
from offroad_sim.envs.segmentation_obs import (
    ObservationSpec,
    PolicyObservation,
    check_dict_space,
    resolve_segmenter,
    segment,
)
from offroad_sim.errors import InputError
from offroad_sim.io import temp_sibling, write_json
from offroad_sim.learn.brake_head import BrakeHead, BrakeHeadConfig, make_inputs
from offroad_sim.perception.runtime.segmenter import Segmentation, start_episode
from offroad_sim.resources import POLICY_META_FILE, POLICY_MODEL_FILE, policy_dir
from offroad_sim.rollout.stack import Stack, register_driver
from offroad_sim.traversability import DEFAULT_CONFIG, TraversabilityConfig

MODEL_FILE = POLICY_MODEL_FILE
META_FILE = POLICY_META_FILE
ALGORITHMS = ("ppo", "recurrent_ppo", "sac")
RECURRENT = ("recurrent_ppo",)  # algorithms whose policy carries a state (an LSTM) through an episode
POLICY_FORMAT = 1


class PolicyError(InputError):
    """A policy folder that cannot be driven; the message names the folder, file and field."""


def apply_brake_deadband(action: np.ndarray, deadband: float) -> np.ndarray:
    """``action`` with a ``throttle_brake`` in (-``deadband``, 0) set to 0 (coasting); in place.

    A policy's brake is then a command of -``deadband`` or harder. The pilot it clones brakes at
    -0.5 or harder and otherwise holds its speed just above the -0.1 onset threshold, so a clone's
    small errors around 0 would be braking onsets, each a phantom brake; with a deadband they are
    coasting. The same mapping acts in training (:class:`BrakeDeadband`) and driving.
    """
    if deadband > 0.0 and -deadband < float(action[1]) < 0.0:
        action[1] = 0.0
    return action


class BrakeDeadband(gym.ActionWrapper):
    """:func:`apply_brake_deadband` on every action of an env (the training envs of such a policy)."""

    def __init__(self, env: gym.Env, deadband: float) -> None:
        super().__init__(env)
        self.deadband = float(deadband)

    def action(self, action):
        return apply_brake_deadband(np.array(action, np.float32, copy=True), self.deadband)


def brake_deadband(meta: dict[str, Any], where: Any = META_FILE) -> float:
    """The ``action.brake_deadband`` of a ``policy.json`` (0 when absent).

    Raises:
        PolicyError: ``action`` is not a mapping, has another key, or a deadband outside [0, 1).
    """
    action = meta.get("action", {})
    if not isinstance(action, dict) or set(action) - {"brake_deadband"}:
        raise PolicyError(f"{where}: action: expected a mapping with brake_deadband, got {action!r}")
    return check_brake_deadband(action.get("brake_deadband", 0.0), f"{where}: action.brake_deadband")


def check_brake_deadband(value: Any, where: str) -> float:
    """``value`` as a brake deadband (a number in [0, 1)); PolicyError naming ``where`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < 1.0:
        raise PolicyError(f"{where}: expected a number in [0, 1), got {value!r}")
    return float(value)


@dataclass
class LoadedPolicy:
    """A policy ready to act.

    Attributes:
        model: the stable-baselines3 model (PPO or SAC).
        spec: what it sees.
        meta: its ``policy.json`` (empty for a model still in training).
        name: folder name.
        brake_head: the learned brake beside the policy (``policy.json``'s ``brake_head``), or None.
    """

    model: Any
    spec: ObservationSpec
    meta: dict[str, Any]
    name: str
    brake_head: BrakeHead | None = None

    def __post_init__(self) -> None:
        self.deadband = brake_deadband(self.meta, self.name)  # [-]: see apply_brake_deadband
        self.recurrent = hasattr(self.model.policy, "lstm_actor")  # sb3-contrib's RecurrentPPO
        self.reset()

    def reset(self) -> None:
        """A new episode: a recurrent policy's state starts afresh (drivers call it at each reset)."""
        self._state: Any = None
        self._start = np.ones((1,), bool)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The deterministic action for one observation, clipped to [-1, 1], through the policy's
        brake deadband (:func:`apply_brake_deadband`); a recurrent policy carries its state to the
        next call."""
        if self.recurrent:
            action, self._state = self.model.predict(obs, state=self._state, episode_start=self._start,
                                                     deterministic=True)  # fmt: skip
            self._start = np.zeros((1,), bool)
        else:
            action, _ = self.model.predict(obs, deterministic=True)
        action = np.clip(np.asarray(action, np.float32).reshape(2), -1.0, 1.0)
        return apply_brake_deadband(action, self.deadband)


def algorithm_class(name: str):
    """The SB3 class of ``ppo``, ``sac`` or ``recurrent_ppo`` (sb3-contrib's RecurrentPPO)."""
    from stable_baselines3 import PPO, SAC

    if name == "recurrent_ppo":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    return {"ppo": PPO, "sac": SAC}[name]


def read_policy_meta(folder: Path) -> dict[str, Any]:
    """``policy.json`` of a policy folder, checked.

    Raises:
        PolicyError: a missing folder or file, bad JSON, or a bad field (named).
    """
    if not folder.is_dir():
        raise PolicyError(f"--policy: {folder} is not a folder (give a policy folder or 'default')")
    meta_path = folder / META_FILE
    for path in (meta_path, folder / MODEL_FILE):
        if not path.is_file():
            raise PolicyError(f"--policy: {folder} is not a policy folder: {path.name} is missing")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PolicyError(f"{meta_path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise PolicyError(f"{meta_path}: expected a JSON object")
    if meta.get("format") != POLICY_FORMAT:
        raise PolicyError(f"{meta_path}: format: expected {POLICY_FORMAT}, got {meta.get('format')!r}")
    if meta.get("algorithm") not in ALGORITHMS:
        raise PolicyError(
            f"{meta_path}: algorithm: expected one of {', '.join(ALGORITHMS)}, got {meta.get('algorithm')!r}"
        )
    try:
        ObservationSpec.from_dict(meta.get("observation"), str(meta_path))
    except InputError as exc:
        raise PolicyError(str(exc)) from None
    brake_deadband(meta, meta_path)
    if "brake_head" in meta:
        try:
            config = BrakeHeadConfig.from_dict(meta["brake_head"], str(meta_path))
        except InputError as exc:
            raise PolicyError(str(exc)) from None
        if not (folder / config.file).is_file():
            raise PolicyError(f"{meta_path}: brake_head.file: {folder / config.file} is missing")
    return meta


def load_policy(path_or_default: str | Path = "default") -> LoadedPolicy:
    """Loads a policy folder (or ``default``) for driving.

    Raises:
        PolicyError: see :func:`read_policy_meta`; also a ``model.zip`` that does not load or whose
            observation space differs from the one ``policy.json`` describes.
    """
    folder = policy_dir(path_or_default)
    meta = read_policy_meta(folder)
    spec = ObservationSpec.from_dict(meta["observation"])
    try:
        model = algorithm_class(meta["algorithm"]).load(folder / MODEL_FILE, device="cpu")
    except Exception as exc:  # a corrupt zip, a foreign pickle: the user's file, not our bug
        raise PolicyError(f"{folder / MODEL_FILE}: cannot load a {meta['algorithm']} model ({exc})") from None
    check_spaces(model.observation_space, spec.space(), folder / MODEL_FILE)
    head = None
    if "brake_head" in meta:
        try:
            head = BrakeHead.load(folder, meta["brake_head"], str(folder / META_FILE))
        except InputError as exc:
            raise PolicyError(str(exc)) from None
    return LoadedPolicy(model, spec, meta, folder.name, head)


def save_model(model, path: str | Path) -> Path:
    """``model.save`` to ``path`` (a ``.zip``) atomically: a temporary sibling, then a rename."""
    path = Path(path)
    tmp = temp_sibling(path)  # its name ends in .zip, so SB3 writes exactly there
    model.save(str(tmp))
    os.replace(tmp, path)
    return path


def save_policy(folder: str | Path, model, meta: dict[str, Any]) -> Path:
    """Writes a policy folder: ``model.zip`` (``model.save``) and ``policy.json``, each atomically.
    ``meta`` needs at least ``format``, ``algorithm`` and ``observation`` (see :func:`read_policy_meta`)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    save_model(model, folder / MODEL_FILE)
    write_json(folder / META_FILE, meta)
    return folder


def check_spaces(model_space: gym.Space, expected: gym.Space, where: Any) -> None:
    """Raises PolicyError when a model's observation space is not ``expected`` (keys, shapes, dtypes)."""

    def layout(space: gym.Space) -> dict[str, tuple]:
        return {k: (tuple(s.shape), str(s.dtype)) for k, s in getattr(space, "spaces", {"": space}).items()}

    got, want = layout(model_space), layout(expected)
    if got != want:
        raise PolicyError(f"{where}: the model's observation {got} does not match policy.json's {want}")


class _GivenSegmentation:
    """A segmenter that returns the segmentation it was handed (the shield reuses the policy's)."""

    name = "given"

    def __init__(self) -> None:
        self.current: Segmentation | None = None

    def predict(self, rgb: np.ndarray) -> Segmentation:
        return self.current


class BrakingShield:
    """The pilot's hazard test and memory beside a policy: brakes while a confirmed hazard is in the
    stopping corridor (see the module docstring)."""

    def __init__(
        self,
        env: gym.Env,
        config: TraversabilityConfig = DEFAULT_CONFIG,
        memory: HazardMemoryConfig | None = DEFAULT_HAZARD_MEMORY,
    ) -> None:
        self._given = _GivenSegmentation()
        self.pilot = Pilot(self._given, env.unwrapped.camera, config=config, memory=memory,
                           dt_s=env.unwrapped.control_dt)  # fmt: skip
        self.active = False

    def reset(self) -> None:
        self.pilot.reset()
        self.active = False

    def brake(
        self, env: gym.Env, obs: dict[str, Any], info: dict[str, Any], seg: Segmentation
    ) -> float | None:
        """The brake command (< 0) while a confirmed hazard is in the corridor, else None."""
        self._given.current = seg
        step = self.pilot.step(obs["rgb"], info["speed_mps"], depth=env.unwrapped.sensed.depth,
                               yaw_rate_rps=float(obs["state"][1]))  # fmt: skip
        self.active = bool(step.estimate.hazard.detected)
        return float(min(step.decision.throttle_brake, -1.0)) if self.active else None


@dataclass(frozen=True, eq=False)
class PolicyStep:
    """What one policy step produced (for videos and failure pictures)."""

    action: np.ndarray
    segmentation: Segmentation
    observation: dict[str, np.ndarray]
    shield_braking: bool
    head_braking: bool = False
    policy_action: np.ndarray | None = None  # the policy's own command, before its head and the shield


class PolicyDriver:
    """A trained policy (optionally with the braking shield) as a :class:`~offroad_sim.rollout.driver.Driver`.

    Args:
        policy: a policy folder, ``default``, or a :class:`LoadedPolicy`.
        perception: the segmenter in front of it: any ``--perception`` value
            (:mod:`offroad_sim.perception.runtime.resolve`).
        shield: add the braking shield.
        config, memory: the shield's traversability settings and hazard memory (and those a
            layout-3 brake head builds its ground grid and evidence with).
        perception_config: a model file's or entry point's perception config (None: beside the file).
    """

    def __init__(
        self,
        policy: str | Path | LoadedPolicy = "default",
        perception: str = "default",
        shield: bool = False,
        config: TraversabilityConfig = DEFAULT_CONFIG,
        memory: HazardMemoryConfig | None = DEFAULT_HAZARD_MEMORY,
        perception_config: str | None = None,
    ) -> None:
        self.policy = policy if isinstance(policy, LoadedPolicy) else load_policy(policy)
        self.perception, self.use_shield = perception, shield
        self.config, self.memory_config = config, memory
        self.name = f"policy/{self.policy.name}/{perception}" + ("+shield" if shield else "")
        self.segmenter = resolve_segmenter(perception, perception_config)
        self.shield: BrakingShield | None = None
        self.builder: PolicyObservation | None = None
        self.last_step: PolicyStep | None = None
        self._events: list[dict[str, Any]] = []

    def reset(self, env: gym.Env) -> None:
        frame_hw = check_dict_space(env.observation_space, "--policy")
        self.builder = PolicyObservation(self.policy.spec, frame_hw)
        self.policy.reset()
        start_episode(self.segmenter, int(env.unwrapped.world_seed))  # an error model's stream
        self.head_inputs = None
        if self.policy.brake_head is not None:
            self.head_inputs = make_inputs(self.policy.brake_head.net.layout, frame_hw, env.unwrapped.camera,
                                           self.config, self.memory_config, env.unwrapped.control_dt)  # fmt: skip
            self.policy.brake_head.check_frame(env.unwrapped.camera, self.policy.name)
            self.policy.brake_head.reset()
        if self.use_shield:
            if self.shield is None:
                self.shield = BrakingShield(env, self.config, self.memory_config)
            self.shield.reset()
        self.last_step, self._events = None, []

    def act(self, env: gym.Env, obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        seg = segment(self.segmenter, obs)
        pobs = self.builder.observe(seg, obs)
        action = self.policy.act(pobs)
        own = action.copy()
        head = self.policy.brake_head
        head_braking = head is not None and head.step(
            self.head_inputs.observe(seg, obs, env.unwrapped.sensed.depth)
        )
        if head is not None:
            action[1] = head.command(action[1])
        braking = False
        if self.shield is not None:
            was_active = self.shield.active
            brake = self.shield.brake(env, obs, info, seg)
            if brake is not None:
                braking = True
                action[1] = min(float(action[1]), brake)
                if not was_active:
                    self._events.append({"kind": "shield_brake", "t": round(float(info["time_s"]), 3),
                                         "x": float(info["x"]), "y": float(info["y"]),
                                         "speed_mps": float(info["speed_mps"])})  # fmt: skip
        self.last_step = PolicyStep(action, seg, pobs, braking, head_braking, own)
        return action

    def pop_events(self) -> list[dict[str, Any]]:
        """The driver's own events since the last call (``shield_brake``)."""
        events, self._events = self._events, []
        return events


def policy_driver(
    stack: Stack, config: TraversabilityConfig, memory: HazardMemoryConfig | None
) -> PolicyDriver:
    """The driver of a stack with a ``policy`` (registered as kind ``policy`` with the rollout layer)."""
    return PolicyDriver(stack.policy, stack.perception, shield=stack.shield, config=config, memory=memory,
                        perception_config=stack.perception_config)  # fmt: skip


register_driver("policy", policy_driver)
