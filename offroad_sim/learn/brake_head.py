"""A learned brake beside a policy: a classifier that predicts, from what the vehicle senses, whether
the ground-truth stopping corridor holds a hazard, and brakes hard while it does.

The policy regresses ``[steer, throttle_brake]``; a regressed brake is a shallow dip wherever the
policy is unsure, and every dip below the onset threshold is a braking onset (a phantom brake when
the corridor is clear). The brake head makes the stop a decision instead: a small CNN reads the
segmenter's label maps (the newest two frames), its confidence and the rig's sensed depth, cropped
to the image band the corridor can appear in, plus the speed, and outputs the probability that the
scorer's ``hazard_ahead`` is true now. Above ``on`` for ``confirm_steps`` control steps the command
becomes ``brake`` (full braking); it is released after ``release_steps`` steps below ``off``. With
``caution`` set, a step at or above it (and below braking) caps the command at 0: the vehicle coasts
and slows where the head is unsure, which shortens the corridor it must see, and a coast is no
braking onset (:mod:`offroad_sim.envs.scoring`). With ``max_speed_mps`` set, it coasts above that
speed: the speed limit the head's range allows.

Ground truth is the label in training only (the scorer's own corridor, so a brake the head learns is
the brake the scorer calls justified); it never reaches the head's input.

Training: :mod:`offroad_sim.learn.brake_training` (``offroad-sim train-brake``).

A policy folder with a head has ``brake_head.pt`` and a ``brake_head`` section in ``policy.json``
(:class:`BrakeHeadConfig`); :class:`~offroad_sim.learn.policy.PolicyDriver` applies it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from offroad_sim.classes import NUM_CLASSES
from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write

HEAD_FILE = "brake_head.pt"
FRAMES = 2  # label maps the head sees, the newest last
ROW_FROM = 0.25  # the crop: rows from this fraction of the image height to the bottom
COL_FROM, COL_TO = 0.125, 0.875  # columns between these fractions of the width (the corridor's band)
SPEED_SCALE_MPS = 10.0
LAYOUTS = (1, 2)  # BrakeNet layouts: 2 is the default, 1 the first head's (0.2.2)


@dataclass(frozen=True)
class BrakeHeadConfig:
    """When the head brakes, as written in ``policy.json``'s ``brake_head``.

    Attributes:
        on: brake when the hazard probability is at least this for ``confirm_steps`` steps.
        off: release after ``release_steps`` steps below this (hysteresis, ``off`` <= ``on``).
        confirm_steps, release_steps: control steps [-].
        brake: the ``throttle_brake`` command while braking (-1 = full braking).
        caution: coast (command at most 0) on a step whose probability is at least this while not
            braking; None: never (``caution`` <= ``on``).
        max_speed_mps: coast above this speed [m/s]; None: no limit. The head sees a hazard from a
            range, and a stop from speed v needs about ``v * latency + v**2 / (2 * decel)``: above
            the speed whose stop fits in that range it brakes too late, whatever it sees.
        file: the network's weights beside ``policy.json``.
    """

    on: float = 0.5
    off: float = 0.3
    confirm_steps: int = 1
    release_steps: int = 3
    brake: float = -1.0
    caution: float | None = None
    max_speed_mps: float | None = None
    file: str = HEAD_FILE

    def __post_init__(self) -> None:
        for name in ("on", "off"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v < 1.0:
                raise InputError(f"brake_head.{name}: expected a probability in (0, 1), got {v!r}")
        if self.off > self.on:
            raise InputError(f"brake_head.off: expected at most on ({self.on}), got {self.off}")
        for name in ("confirm_steps", "release_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 50:
                raise InputError(f"brake_head.{name}: expected a whole number in 1..50, got {v!r}")
        b = self.brake
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not -1.0 <= b <= -0.2:
            raise InputError(f"brake_head.brake: expected a number in [-1, -0.2], got {b!r}")
        c = self.caution
        if c is not None and (
            isinstance(c, bool) or not isinstance(c, (int, float)) or not 0.0 < c <= self.on
        ):
            raise InputError(
                f"brake_head.caution: expected null or a probability in (0, on={self.on}], got {c!r}"
            )

        m = self.max_speed_mps
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, float)) or not 1.0 <= m <= 30.0):
            raise InputError(f"brake_head.max_speed_mps: expected null or a speed in [1, 30] m/s, got {m!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, raw: Any, source: str) -> BrakeHeadConfig:
        """From ``policy.json``'s ``brake_head``; InputError naming ``source`` and the key otherwise."""
        fields = {f.name for f in dataclasses.fields(cls)}
        if not isinstance(raw, dict):
            raise InputError(
                f"{source}: brake_head: expected a mapping with {', '.join(sorted(fields))}, got {raw!r}"
            )
        unknown = sorted(set(raw) - fields)
        if unknown:
            raise InputError(
                f"{source}: brake_head.{unknown[0]}: unknown key; allowed: {', '.join(sorted(fields))}"
            )
        try:
            return cls(**raw)
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None


def crop_box(height: int, width: int) -> tuple[slice, slice]:
    """Rows and columns of a (height, width) camera image the head reads [px]."""
    return slice(int(round(ROW_FROM * height)), height), slice(
        int(round(COL_FROM * width)), int(round(COL_TO * width))
    )


class BrakeInputs:
    """The head's input of each step of one episode: ``labels`` (FRAMES, h, w) uint8 class ids, the
    newest last; ``confidence`` (1, h, w) uint8 (max softmax x 255; 255 for the oracle); ``depth``
    (1, h, w) uint8 decimetres (0 = invalid); ``speed`` (1,) float32 [m/s]. Crops of the camera
    image (:func:`crop_box`), at its full resolution."""

    def __init__(self, frame_hw: tuple[int, int]) -> None:
        self.rows, self.cols = crop_box(*frame_hw)
        self._history: np.ndarray | None = None

    def clear(self) -> None:
        self._history = None

    def observe(self, seg, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        labels = np.asarray(seg.labels)[self.rows, self.cols].astype(np.uint8)
        if self._history is None:
            self._history = np.repeat(labels[None], FRAMES, axis=0)
        else:
            self._history = np.concatenate([self._history[1:], labels[None]])
        conf = seg.confidence
        conf = (np.full(labels.shape, 255, np.uint8) if conf is None
                else np.rint(np.asarray(conf)[self.rows, self.cols] * 255.0).astype(np.uint8))  # fmt: skip
        if "depth_dm" not in obs:
            raise InputError("brake head: the env gives no depth_dm (make it with obs_type='dict')")
        depth = np.asarray(obs["depth_dm"])
        depth = depth[..., 0] if depth.ndim == 3 else depth
        return {
            "labels": self._history.copy(),
            "confidence": conf[None],
            "depth": depth[self.rows, self.cols][None].astype(np.uint8),
            "speed": np.array([obs["state"][0]], np.float32),
        }


class BrakeNet(nn.Module):
    """Per pixel of the crop: the one-hot labels, confidence, and the point the sensed depth puts
    there in the vehicle's frame (forward and lateral distance, height above the ground plane; from
    the camera's intrinsics and mounting), with the speed. Layout 2 (the default): a 2x2 stride-2
    layer reads every pixel (a rock 9 m ahead is 3-6 px wide at 128 px), then a 1x1, a 3x3 and a
    dilated 3x3 layer (a 14 px field: enough to tell a flat shadow from a rising rock by the heights
    around it) score every location; layout 1 (0.2.2's first head) keeps every second pixel and has
    a 1x1, a 1x1 and a 3x3 layer. A soft maximum over locations gives the logit: "a hazard somewhere
    in the corridor this speed needs". The geometry is what the pilot's corridor and rise tests
    compute; here the network learns the test.

    Args:
        height, width: crop size [px] (:func:`crop_box`).
        camera: ``(frame_height px, frame_width px, fovy deg, pitch deg, lens height m)`` of the
            camera the crops come from.
        channels: width of the per-location layers.
        layout: 2 or 1 (above).
    """

    def __init__(self, height: int, width: int, camera: tuple = (128, 128, 60.0, 12.0, 1.6),
                 channels: int = 24, layout: int = 2) -> None:  # fmt: skip
        super().__init__()
        if layout not in LAYOUTS:
            raise InputError(f"brake head: layout {layout!r} is not one of {LAYOUTS}")
        self.height, self.width, self.channels, self.layout = height, width, channels, layout
        self.camera = tuple(float(c) for c in camera)
        frame_h, frame_w, fovy, pitch, lens_m = self.camera
        rows, cols = crop_box(int(frame_h), int(frame_w))
        f = frame_h / 2.0 / math.tan(math.radians(fovy) / 2.0)
        v = (torch.arange(rows.start, rows.stop, dtype=torch.float32) + 0.5 - frame_h / 2.0) / f
        u = (torch.arange(cols.start, cols.stop, dtype=torch.float32) + 0.5 - frame_w / 2.0) / f
        if (len(v), len(u)) != (height, width):
            raise InputError(
                f"brake head: a {height}x{width} px crop does not come from a {frame_w:g}x{frame_h:g} px camera"
            )
        th = math.radians(pitch)
        vv, uu = torch.meshgrid(v, u, indexing="ij")
        # per metre of planar depth: forward, lateral and downward distance of the pixel's point
        ray = torch.stack([math.cos(th) - vv * math.sin(th), uu, math.sin(th) + vv * math.cos(th)])
        self.register_buffer("ray", ray[None])
        self.lens_m = lens_m
        n_in = FRAMES * NUM_CLASSES + 1 + 5  # labels, confidence, forward, lateral, height, valid, speed
        c = channels
        if layout == 2:
            self.pixel = nn.Sequential(
                nn.Conv2d(n_in, c, kernel_size=2, stride=2), nn.ReLU(),
                nn.Conv2d(c, c, kernel_size=1), nn.ReLU(),
                nn.Conv2d(c, c, kernel_size=3, padding=1), nn.ReLU(),
                nn.Conv2d(c, c, kernel_size=3, padding=2, dilation=2), nn.ReLU(),
            )  # fmt: skip
        else:
            self.pixel = nn.Sequential(
                nn.Conv2d(n_in, c, kernel_size=1), nn.ReLU(),
                nn.Conv2d(c, c, kernel_size=1), nn.ReLU(),
                nn.Conv2d(c, c, kernel_size=3, padding=1), nn.ReLU(),
            )  # fmt: skip
        self.score = nn.Conv2d(c, 1, kernel_size=1)

    def forward(self, labels, confidence, depth, speed) -> torch.Tensor:
        """Logits (B,) of (B, FRAMES, h, w) ids, (B, 1, h, w) confidence and depth (uint8), (B, 1) speed."""
        ray = self.ray
        if self.layout == 1:
            labels, confidence, depth = labels[..., ::2, ::2], confidence[..., ::2, ::2], depth[..., ::2, ::2]
            ray = ray[..., ::2, ::2]
        ids = torch.arange(NUM_CLASSES, dtype=labels.dtype, device=labels.device).view(1, 1, -1, 1, 1)
        onehot = (labels.unsqueeze(2) == ids).flatten(1, 2).float()  # B, F * C, h, w
        d = depth.float() / 10.0  # [m]
        valid = (depth > 0).float()
        point = d * ray  # B, 3, h, w: forward, lateral, down [m]
        height = (self.lens_m - point[:, 2:3]) * valid
        v = (speed.float() / SPEED_SCALE_MPS)[:, :, None, None].expand(-1, 1, *d.shape[2:])
        x = torch.cat([onehot, confidence.float() / 255.0, point[:, 0:1] / 10.0, point[:, 1:2] / 2.0, height,
                       valid, v], dim=1)  # fmt: skip
        logits = self.score(self.pixel(x)).flatten(1)
        return torch.logsumexp(logits, dim=1) - math.log(logits.shape[1])

    def probability(self, inputs: dict[str, np.ndarray]) -> float:
        """The hazard probability of one step's :class:`BrakeInputs`."""
        with torch.no_grad():
            t = {k: torch.as_tensor(v)[None] for k, v in inputs.items()}
            return float(torch.sigmoid(self(t["labels"], t["confidence"], t["depth"], t["speed"]))[0])


def save_net(net: BrakeNet, path: str | Path) -> Path:
    """The network's weights and shape, atomically."""
    blob = {"height": net.height, "width": net.width, "camera": list(net.camera), "channels": net.channels,
            "layout": net.layout, "state_dict": net.state_dict()}  # fmt: skip
    return atomic_write(path, lambda p: torch.save(blob, p))


def load_net(path: str | Path) -> BrakeNet:
    """A network written by :func:`save_net`; InputError naming the file otherwise."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        net = BrakeNet(int(blob["height"]), int(blob["width"]), tuple(blob["camera"]), int(blob["channels"]),
                       int(blob.get("layout", 1)))  # fmt: skip
        net.load_state_dict(blob["state_dict"])
    except Exception as exc:  # a missing, corrupt or foreign file: the user's, not our bug
        raise InputError(f"{path}: not a brake head ({type(exc).__name__}: {exc})") from None
    net.eval()
    return net


class BrakeHead:
    """The head as it drives: probability, then the on/off hysteresis of :class:`BrakeHeadConfig`."""

    def __init__(self, net: BrakeNet, config: BrakeHeadConfig) -> None:
        self.net, self.config = net, config
        self.braking = self.coasting = False
        self.probability = 0.0
        self._above = self._below = 0

    @classmethod
    def load(cls, folder: str | Path, raw: Any, source: str) -> BrakeHead:
        config = BrakeHeadConfig.from_dict(raw, source)
        return cls(load_net(Path(folder) / config.file), config)

    def reset(self) -> None:
        self.braking = self.coasting = False
        self.probability = 0.0
        self._above = self._below = 0

    def check_frame(self, camera: Any, where: Any) -> None:
        """Raises InputError when ``camera`` (a :class:`~offroad_sim.geometry.CameraSpec`) is not the
        camera the head was trained with (size, field of view, pitch, lens height)."""
        got = (camera.height, camera.width, camera.fovy_deg, camera.pitch_deg, camera.height_m)
        if not np.allclose(got, self.net.camera):
            want = self.net.camera
            raise InputError(
                f"{where}: brake_head: trained on a {want[1]:g}x{want[0]:g} px camera (fovy {want[2]:g} deg, "
                f"pitch {want[3]:g} deg, lens {want[4]:g} m), but this env's is {got[1]}x{got[0]} px (fovy "
                f"{got[2]:g} deg, pitch {got[3]:g} deg, lens {got[4]:g} m); drive it with the camera it was trained with"
            )

    def step(self, inputs: dict[str, np.ndarray]) -> bool:
        """Whether to brake this step."""
        p = self.probability = self.net.probability(inputs)
        c = self.config
        if self.braking:
            self._below = self._below + 1 if p < c.off else 0
            if self._below >= c.release_steps:
                self.braking, self._above = False, 0
        else:
            self._above = self._above + 1 if p >= c.on else 0
            if self._above >= c.confirm_steps:
                self.braking, self._below = True, 0
        too_fast = c.max_speed_mps is not None and float(inputs["speed"][0]) > c.max_speed_mps
        self.coasting = not self.braking and (too_fast or (c.caution is not None and p >= c.caution))
        return self.braking

    def command(self, throttle_brake: float) -> float:
        """The policy's ``throttle_brake`` after the last :meth:`step`: ``brake`` while braking, at most 0
        while coasting (unsure, or above ``max_speed_mps``), unchanged otherwise."""
        if self.braking:
            return min(float(throttle_brake), self.config.brake)
        if self.coasting:
            return min(float(throttle_brake), 0.0)
        return float(throttle_brake)
