"""Segmentation observations for learning: a segmenter's label maps (and confidence) in front of a policy.

:class:`SegmentationObservation` wraps a ``TrailNav-v0`` made with ``obs_type="dict"``; its
observation is a ``Dict``:

* ``labels``: ``(frames, size, size)`` uint8 class ids 0..7 (YCOR), the last ``frames`` label maps,
  oldest first, downsampled from the camera by nearest neighbour (channel-first, what SB3's
  checkers and ``VecFrameStack`` take as an image). The bounds are [0, 255] so that SB3 sees an
  image space; the values are ids, never brightness (see :mod:`offroad_sim.learn.features`).
* ``confidence`` (only with ``ObservationSpec(confidence=True)``): ``(1, size, size)`` uint8, the
  segmenter's max softmax probability of the newest frame times 255 (255 for the oracle).
* ``depth`` (only with ``ObservationSpec(depth=True)``): ``(1, size, size)`` uint8, the rig's sensed
  planar depth of the newest frame in decimetres (the env's ``depth_dm``: 0 = invalid or beyond
  25.5 m), downsampled by nearest neighbour like the labels. It is what a stereo camera gives, so a
  policy can see geometry (a rock's rise) as the pilot does.
* ``state``: ``[speed m/s, yaw rate rad/s, last steer, last throttle_brake]``: what wheel encoders
  and a gyro give. No pose, map or ground truth reaches the policy.

:class:`VecSegmentation` gives the same observations for a vector env of plain ``dict`` envs, with
every frame of a step segmented in one batched forward pass in the main process, so the workers only
render. Both share :class:`PolicyObservation`, which keeps the frame history.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from offroad_sim.envs.trail_nav import STATE_HIGH, STATE_LOW
from offroad_sim.errors import InputError
from offroad_sim.perception.runtime.resolve import reads_truth, resolve_segmenter
from offroad_sim.perception.runtime.segmenter import Segmentation, Segmenter, predict_batch, start_episode

STATE_INDEX = np.array([0, 1, 4, 5])  # speed, yaw rate, last steer, last throttle_brake in the env's state
POLICY_STATE = ("speed_mps", "yaw_rate_rps", "last_steer", "last_throttle_brake")


@dataclass(frozen=True)
class ObservationSpec:
    """What a policy sees.

    Attributes:
        size_px: label maps are downsampled to ``size_px`` x ``size_px`` [px] (8..256).
        frames: label maps kept, the newest last (1..8).
        confidence: add the newest frame's max softmax probability as a ``confidence`` image.
        depth: add the newest frame's sensed depth as a ``depth`` image [dm].
    """

    size_px: int = 64
    frames: int = 2
    confidence: bool = False
    depth: bool = False

    def __post_init__(self) -> None:
        for name, lo, hi in (("size_px", 8, 256), ("frames", 1, 8)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise InputError(f"observation.{name}: expected a whole number in {lo}..{hi}, got {v!r}")
        for name in ("confidence", "depth"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"observation.{name}: expected true or false, got {getattr(self, name)!r}")

    def space(self) -> spaces.Dict:
        """The observation space (see the module docstring)."""
        s = self.size_px
        keys: dict[str, spaces.Space] = {"labels": spaces.Box(0, 255, (self.frames, s, s), np.uint8)}
        if self.confidence:
            keys["confidence"] = spaces.Box(0, 255, (1, s, s), np.uint8)
        if self.depth:
            keys["depth"] = spaces.Box(0, 255, (1, s, s), np.uint8)
        keys["state"] = spaces.Box(STATE_LOW[STATE_INDEX], STATE_HIGH[STATE_INDEX], dtype=np.float32)
        return spaces.Dict(keys)

    def to_dict(self) -> dict[str, Any]:
        """The ``policy.json`` form; ``depth`` only when set, so that older folders read the same."""
        out = dataclasses.asdict(self)
        if not self.depth:
            del out["depth"]
        return {**out, "state": list(POLICY_STATE)}

    @classmethod
    def from_dict(cls, raw: Any, source: str = "policy.json") -> ObservationSpec:
        """The spec of a ``policy.json``'s ``observation``.

        Raises:
            InputError: not a mapping, an unknown key or a bad value (the message names ``source``).
        """
        if not isinstance(raw, dict):
            raise InputError(
                f"{source}: observation: expected a mapping with size_px, frames, confidence, depth, got {raw!r}"
            )
        unknown = set(raw) - {"size_px", "frames", "confidence", "depth", "state"}
        if unknown:
            raise InputError(
                f"{source}: observation.{sorted(unknown)[0]}: unknown key; allowed: size_px, frames, confidence, depth, state"
            )
        if raw.get("state", list(POLICY_STATE)) != list(POLICY_STATE):
            raise InputError(
                f"{source}: observation.state: expected {list(POLICY_STATE)}, got {raw['state']!r}"
            )
        try:
            return cls(**{k: v for k, v in raw.items() if k != "state"})
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None


def nearest_index(source: int, size: int) -> np.ndarray:
    """Source pixel index of each of ``size`` output pixels, nearest neighbour (pixel centres)."""
    return np.minimum(((np.arange(size) + 0.5) * source / size).astype(np.int64), source - 1)


class PolicyObservation:
    """Builds one env's policy observations from its segmentations and keeps its frame history.

    Args:
        spec: what the policy sees.
        frame_hw: camera (height, width) [px].
    """

    def __init__(self, spec: ObservationSpec, frame_hw: tuple[int, int]) -> None:
        self.spec = spec
        self._rows = nearest_index(frame_hw[0], spec.size_px)[:, None]
        self._cols = nearest_index(frame_hw[1], spec.size_px)[None, :]
        self._history = np.zeros((spec.frames, spec.size_px, spec.size_px), np.uint8)
        self._started = False

    def _parts(
        self, seg: Segmentation, state: np.ndarray, depth_dm: np.ndarray | None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        labels = np.asarray(seg.labels)[self._rows, self._cols]
        extra: dict[str, np.ndarray] = {}
        if self.spec.confidence:
            conf = seg.confidence
            small = (
                np.full(labels.shape, 255, np.uint8)
                if conf is None
                else np.rint(np.asarray(conf)[self._rows, self._cols] * 255.0).astype(np.uint8)
            )
            extra["confidence"] = small[None]
        if self.spec.depth:
            if depth_dm is None:
                raise InputError(
                    "observation.depth: the env gives no depth_dm (make it with obs_type='dict')"
                )
            depth = np.asarray(depth_dm)
            depth = depth[..., 0] if depth.ndim == 3 else depth
            extra["depth"] = depth[self._rows, self._cols][None].copy()
        extra["state"] = np.asarray(state, np.float32)[STATE_INDEX].copy()
        return labels, extra

    def reset(
        self, seg: Segmentation, state: np.ndarray, depth_dm: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The first observation of an episode: the history filled with its first frame.
        ``depth_dm`` is the env's (H, W, 1) ``depth_dm``, needed only with ``spec.depth``."""
        labels, extra = self._parts(seg, state, depth_dm)
        self._history[:] = labels
        self._started = True
        return {"labels": self._history.copy(), **extra}

    def observe(self, seg: Segmentation, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """:meth:`reset` for the first frame since construction or :meth:`clear`, then :meth:`step`
        (a driver's view, which sees no episode boundaries), of the env's ``dict`` observation."""
        part = self.step if self._started else self.reset
        return part(seg, obs["state"], obs.get("depth_dm"))

    def clear(self) -> None:
        """Forgets the history: the next :meth:`observe` starts an episode."""
        self._started = False

    def step(
        self, seg: Segmentation, state: np.ndarray, depth_dm: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The next observation: the oldest frame dropped, this one appended."""
        labels, extra = self._parts(seg, state, depth_dm)
        self._history[:-1] = self._history[1:]
        self._history[-1] = labels
        return {"labels": self._history.copy(), **extra}


def check_dict_space(space: gym.Space, where: str) -> tuple[int, int]:
    """The camera (height, width) of a ``TrailNav`` ``dict`` observation space.

    Raises:
        InputError: not a ``dict`` observation (the message says how to make one).
    """
    if not isinstance(space, spaces.Dict) or not {"rgb", "labels", "state"} <= set(space.spaces):
        raise InputError(f"{where}: needs a TrailNav-v0 env made with obs_type='dict', got {space}")
    h, w = space["rgb"].shape[:2]
    return int(h), int(w)


def segment(segmenter: Segmenter | None, obs: dict[str, np.ndarray]) -> Segmentation:
    """One ``dict`` observation's segmentation: the ground truth in it for the oracle (None), an
    error model's corruption of it, else the segmenter's prediction from the colour."""
    if segmenter is None:
        return Segmentation(labels=obs["labels"][..., 0])
    if reads_truth(segmenter):
        return segmenter.predict_truth(obs["labels"][..., 0])
    return segmenter.predict(obs["rgb"])


class SegmentationObservation(gym.Wrapper):
    """A segmenter's label maps, confidence and the vehicle state as the observation of a ``dict`` env.

    Args:
        env: a ``TrailNav-v0`` made with ``obs_type="dict"`` (with its ``TraversalScore``).
        perception: any ``--perception`` value (:mod:`offroad_sim.perception.runtime.resolve`) or a
            segmenter object.
        perception_config: a model file's or entry point's perception config (None: beside the file).
        spec: what the policy sees (:class:`ObservationSpec`).

    Attributes:
        last_segmentation: the newest frame's :class:`Segmentation` (full camera size).
    """

    def __init__(
        self,
        env: gym.Env,
        perception: str | Segmenter = "oracle",
        spec: ObservationSpec | None = None,
        perception_config: str | None = None,
    ) -> None:
        super().__init__(env)
        frame_hw = check_dict_space(env.observation_space, "SegmentationObservation")
        self.obs_spec = spec or ObservationSpec()
        self.segmenter = resolve_segmenter(perception, perception_config)
        self.builder = PolicyObservation(self.obs_spec, frame_hw)
        self.observation_space = self.obs_spec.space()
        self.last_segmentation: Segmentation | None = None
        self.episodes = 0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        # an error model's stream: new at every episode, the same for the same world and episode count
        start_episode(self.segmenter, [int(self.env.unwrapped.world_seed), self.episodes])
        self.episodes += 1
        self.last_segmentation = segment(self.segmenter, obs)
        return self.builder.reset(self.last_segmentation, obs["state"], obs.get("depth_dm")), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.last_segmentation = segment(self.segmenter, obs)
        obs = self.builder.step(self.last_segmentation, obs["state"], obs.get("depth_dm"))
        return obs, reward, terminated, truncated, info


class VecSegmentation(VecEnvWrapper):
    """:class:`SegmentationObservation` for a vector env of ``dict`` envs, with all the frames of a
    step (and the terminal frames of finished episodes) segmented in one batched forward pass.

    The observations are those of ``SegmentationObservation`` on each env (tested), including
    ``info["terminal_observation"]``.
    """

    def __init__(
        self,
        venv: VecEnv,
        perception: str | Segmenter = "oracle",
        spec: ObservationSpec | None = None,
        perception_config: str | None = None,
    ) -> None:
        frame_hw = check_dict_space(venv.observation_space, "VecSegmentation")
        self.obs_spec = spec or ObservationSpec()
        super().__init__(venv, observation_space=self.obs_spec.space())
        self.segmenter = resolve_segmenter(perception, perception_config)
        self.builders = [PolicyObservation(self.obs_spec, frame_hw) for _ in range(venv.num_envs)]
        # an error model keeps a random field per episode: one per env, restarted at each of its
        # episodes from (env index, episode count)
        self.per_env = None
        if self.segmenter is not None and reads_truth(self.segmenter):
            self.per_env = [self.segmenter] + [
                resolve_segmenter(perception, perception_config) for _ in range(venv.num_envs - 1)
            ]
        self.episodes = [0] * venv.num_envs

    def _start(self, i: int) -> None:
        if self.per_env is not None:
            start_episode(self.per_env[i], [i, self.episodes[i]])
        self.episodes[i] += 1

    def _segment(self, frames: list[dict[str, np.ndarray]], envs: list[int] | None) -> list[Segmentation]:
        """Segmentations of ``frames``, frame ``j`` of env ``envs[j]`` (for per-env segmenters)."""
        if self.segmenter is None:
            return [segment(None, f) for f in frames]
        if self.per_env is not None:
            return [segment(self.per_env[i], f) for f, i in zip(frames, envs, strict=True)]
        return predict_batch(self.segmenter, np.stack([f["rgb"] for f in frames]))

    @staticmethod
    def _split(obs: dict[str, np.ndarray], n: int) -> list[dict[str, np.ndarray]]:
        return [{k: v[i] for k, v in obs.items()} for i in range(n)]

    def _stack(self, per_env: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        return {k: np.stack([o[k] for o in per_env]) for k in self.observation_space.spaces}

    def reset(self):
        frames = self._split(self.venv.reset(), self.num_envs)
        for i in range(self.num_envs):
            self._start(i)
        segs = self._segment(frames, list(range(self.num_envs)))
        return self._stack(
            [
                b.reset(s, f["state"], f.get("depth_dm"))
                for b, s, f in zip(self.builders, segs, frames, strict=True)
            ]
        )

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        frames = self._split(obs, self.num_envs)
        done = [i for i in range(self.num_envs) if dones[i] and "terminal_observation" in infos[i]]
        terminals = [infos[i]["terminal_observation"] for i in done]
        if self.per_env is None:  # one batch: this step's frames, then the finished episodes' last
            segs = self._segment(frames + terminals, None)
        else:  # the finished episodes' last frames on their episode's stream, then the new ones'
            ends = self._segment(terminals, done)
            for i in done:
                self._start(i)
            segs = self._segment(frames, list(range(self.num_envs))) + ends
        terminal = dict(zip(done, segs[self.num_envs :], strict=True))
        out = []
        for i, (builder, frame) in enumerate(zip(self.builders, frames, strict=True)):
            if i in terminal:  # the finished episode's last frame, then the new episode's first
                last = infos[i]["terminal_observation"]
                infos[i]["terminal_observation"] = builder.step(
                    terminal[i], last["state"], last.get("depth_dm")
                )
                out.append(builder.reset(segs[i], frame["state"], frame.get("depth_dm")))
            else:
                out.append(builder.step(segs[i], frame["state"], frame.get("depth_dm")))
        return self._stack(out), rewards, dones, infos
