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
speed (or, with ``over_speed_command`` below 0, drags the brakes lightly): the speed limit the head's
range allows. With ``hold_still_mps`` set, a stop the head has brought to a standstill is held: at a
standstill every frame shows the same view, and a rock at the bumper is below it, so a release there
would rest on no new evidence (the rule the pilot's hazard memory follows, ``min_travel_m``). With
``hold_lead_steps`` it is held from the step whose command will act at a standstill: the speed
extrapolated over the latency, not the frame's. With ``release_coast_steps`` the vehicle coasts for a
while after a release: the head's label is the corridor at the vehicle's speed, so braking for a rock
it lets go before the stop, and the policy would accelerate towards the rock again.

Layout 3 (:class:`GridBrakeNet`, :class:`GridInputs`) reads, instead of the image crops, the ground
the pilot's hazard test sees: this frame's labelled and raised pixels binned on a 0.2 m grid 15 m
ahead, and the evidence a hazard memory has gathered on it over the episode by dead reckoning. The
image head's evidence for a rock is strong only 3-5 m ahead; on the grid a rock is seen, and
remembered, from 8-10 m. The memory's corridor test and its hysteresis are not used: what brakes
is the network, and when is :class:`BrakeHeadConfig`'s.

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
from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY, HazardMemory, HazardMemoryConfig
from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write
from offroad_sim.resources import POLICY_HEAD_FILE
from offroad_sim.traversability import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.hazard import near_field_hazard
from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD, CORRIDOR

HEAD_FILE = POLICY_HEAD_FILE
FRAMES = 2  # label maps the head sees, the newest last
ROW_FROM = 0.25  # the crop: rows from this fraction of the image height to the bottom
COL_FROM, COL_TO = 0.125, 0.875  # columns between these fractions of the width (the corridor's band)
SPEED_SCALE_MPS = 10.0
LAYOUTS = (1, 2, 3)  # 1, 2: BrakeNet's (image crops; 1 is the first head's); 3: GridBrakeNet's (ground grid)
IMAGE_KEYS = ("labels", "confidence", "depth", "speed")  # the inputs of layouts 1 and 2
GRID_KEYS = ("grid", "speed", "yaw_rate")  # the inputs of layout 3
GRID_CHANNELS = ("non_traversable", "traversable", "unconfident", "raised", "evidence")
EVIDENCE_SCALE = float(DEFAULT_HAZARD_MEMORY.max_evidence)  # the default cap on a cell's evidence [frames]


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
        over_speed_command: the ``throttle_brake`` command at most above ``max_speed_mps``: 0 coasts
            (downhill the vehicle still gains speed); a value in (``BRAKE_COMMAND_THRESHOLD`` = -0.1,
            0) drags the brakes lightly (-0.08: about 0.6 m/s^2 on flat ground), less than the
            scorer counts as braking, about what a real vehicle's engine braking gives.
        hold_still_mps: while braking below this speed [m/s], steps below ``off`` do not count
            towards the release: a stop brought to a standstill holds while the vehicle stands (as the
            pilot's does); None: release as at any speed.
        hold_lead_steps: the hold compares, instead of the sensed speed, that speed extrapolated this
            many control steps ahead at its change over the last step [-]. The speed is sensed when the
            frame is taken and the command acts a latency later: braking hard, the vehicle has
            stopped while the frame's speed is still above ``hold_still_mps``, and a rock at the
            bumper, out of view, lets the probability fall then. 0: the sensed speed itself.
        release_coast_steps: after a release the command is at most 0 (the vehicle coasts) for this
            many control steps [-]. The head's label is the scorer's corridor, whose length falls
            with the speed: braking for a rock, the rock leaves the corridor before the vehicle
            stops, the probability falls, and the policy accelerates towards it again. Coasting,
            the vehicle comes on at the speed it was let go at. 0: the policy's command at once.
        file: the network's weights beside ``policy.json``.
    """

    on: float = 0.5
    off: float = 0.3
    confirm_steps: int = 1
    release_steps: int = 3
    brake: float = -1.0
    caution: float | None = None
    max_speed_mps: float | None = None
    over_speed_command: float = 0.0
    hold_still_mps: float | None = None
    hold_lead_steps: float = 0.0
    release_coast_steps: int = 0
    file: str = HEAD_FILE

    def __post_init__(self) -> None:
        for name in ("on", "off"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v < 1.0:
                raise InputError(f"brake_head.{name}: expected a probability in (0, 1), got {v!r}")
        if self.off > self.on:
            raise InputError(f"brake_head.off: expected at most on ({self.on}), got {self.off}")
        for name, lo, hi in (
            ("confirm_steps", 1, 50),
            ("release_steps", 1, 50),
            ("release_coast_steps", 0, 200),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise InputError(f"brake_head.{name}: expected a whole number in {lo}..{hi}, got {v!r}")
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
        o = self.over_speed_command
        if isinstance(o, bool) or not isinstance(o, (int, float)) or not BRAKE_COMMAND_THRESHOLD < o <= 0.0:
            raise InputError(  # at the threshold itself float32 rounding makes it a brake
                f"brake_head.over_speed_command: expected a command in ({BRAKE_COMMAND_THRESHOLD:g}, 0], got {o!r}"
            )

        h = self.hold_still_mps
        if h is not None and (isinstance(h, bool) or not isinstance(h, (int, float)) or not 0.0 < h <= 2.0):
            raise InputError(f"brake_head.hold_still_mps: expected null or a speed in (0, 2] m/s, got {h!r}")
        k = self.hold_lead_steps
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not 0.0 <= k <= 10.0:
            raise InputError(
                f"brake_head.hold_lead_steps: expected a number of control steps in [0, 10], got {k!r}"
            )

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

    def observe(
        self, seg, obs: dict[str, np.ndarray], depth_m: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """This step's inputs from the segmentation and the dict observation (``depth_m``, the rig's
        depth in metres, is layout 3's; these crops read the observation's ``depth_dm``)."""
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


class GridInputs:
    """Layout 3's input of each step, on the pilot's local ground grid (x 0-15 m ahead of the rear
    axle, y +-3 m, 0.2 m cells; :class:`~offroad_sim.traversability.hazard.GroundGrid`): this frame's
    pixel counts per cell (non-traversable, traversable, non-traversable left out for low confidence,
    and those there because depth shows them rising), built from the segmenter's labels and
    confidence and the rig's sensed depth exactly as the pilot's hazard test builds them, and the
    evidence a :class:`~offroad_sim.control.hazard_memory.HazardMemory` has gathered over the
    episode's frames at each cell (dead reckoning from the measured speed and yaw rate). Only the
    memory's map is used, not its corridor test: what brakes is the network. ``grid`` (5, nx, ny)
    uint8 (counts clipped at 255, evidence in frames), ``speed`` and ``yaw_rate`` (1,) float32
    [m/s, rad/s, positive = left].

    Args:
        camera: the env's :class:`~offroad_sim.geometry.CameraSpec`.
        config: the traversability settings of the pilot under this rig
            (:meth:`~offroad_sim.rollout.stack.Stack.traversability`).
        memory: hazard-memory settings (None: the default memory's).
        dt_s: control period [s].
    """

    def __init__(self, camera, config: TraversabilityConfig = DEFAULT_CONFIG,
                 memory: HazardMemoryConfig | None = None, dt_s: float = 0.1) -> None:  # fmt: skip
        self.camera, self.config = camera, config
        self.memory = HazardMemory(memory or DEFAULT_HAZARD_MEMORY, dt_s)

    def clear(self) -> None:
        self.memory.reset()

    def observe(
        self, seg, obs: dict[str, np.ndarray], depth_m: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        speed, yaw_rate = float(obs["state"][0]), float(obs["state"][1])
        grid = near_field_hazard(seg.labels, self.camera, speed_mps=speed, depth=depth_m,
                                 confidence=seg.confidence, config=self.config, yaw_rate_rps=yaw_rate).grid  # fmt: skip
        self.memory.accumulate(grid, speed, yaw_rate, self.config)
        nx, ny = grid.non_traversable.shape
        evidence = np.zeros((nx, ny), np.float32)
        x, y, ev, _ = self.memory.remembered_m().T
        ix = np.floor((x - grid.x_min_m) / grid.cell_m).astype(np.intp)
        iy = np.floor((y - grid.y_min_m) / grid.cell_m).astype(np.intp)
        on = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        np.maximum.at(evidence, (ix[on], iy[on]), ev[on])
        raised = grid.raised if grid.raised is not None else np.zeros((nx, ny), np.int64)
        counts = [grid.non_traversable, grid.traversable, grid.unconfident, raised, evidence]
        return {
            "grid": np.stack([np.minimum(c, 255) for c in counts]).astype(np.uint8),
            "speed": np.array([speed], np.float32),
            "yaw_rate": np.array([yaw_rate], np.float32),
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
        if layout not in (1, 2):
            raise InputError(f"brake head: BrakeNet's layout {layout!r} is not 1 or 2 (3 is GridBrakeNet's)")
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

    input_keys = IMAGE_KEYS

    @staticmethod
    def mirror(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The batch seen in a mirror (left and right swapped): the crops flipped."""
        return {k: v.flip(-1) if v.ndim == 4 else v for k, v in batch.items()}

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
        return _probability(self, inputs)

    def shape(self) -> dict[str, Any]:
        """What :func:`load_net` needs to rebuild it."""
        return {"height": self.height, "width": self.width}


class GridBrakeNet(nn.Module):
    """Layout 3: per cell of the ground grid (:class:`GridInputs`), the counts (log-scaled) and the
    memory's evidence, with the cell's forward and lateral position, how far beyond the scorer's
    stopping corridor at this speed it lies (forward distance from the front bumper less
    ``StoppingCorridor.length_m(speed)``, negative inside: the physics of a stop, not a decision),
    the speed and the yaw rate. Three 3x3 layers (the last dilated: a 1.4 m field, enough for a
    rock and its rim) score every cell, and a soft maximum over the cells that hold (or border) a
    non-traversable, unconfident or raised pixel or remembered evidence, and a learnt logit of "nothing
    there", gives the logit: "is any of them a hazard in the corridor the command acts on".

    Args:
        nx, ny: grid cells forward and across.
        cell_m, y_min_m: cell side and the grid's right edge [m] (its near edge is the rear axle).
        camera: as :class:`BrakeNet`'s (the grid is built from that camera's pixels).
        channels: width of the per-cell layers.
    """

    layout = 3
    input_keys = GRID_KEYS

    def __init__(self, nx: int, ny: int, cell_m: float = 0.2, y_min_m: float = -3.0,
                 camera: tuple = (128, 128, 60.0, 12.0, 1.6), channels: int = 16) -> None:  # fmt: skip
        super().__init__()
        self.nx, self.ny, self.channels = int(nx), int(ny), channels
        self.cell_m, self.y_min_m = float(cell_m), float(y_min_m)
        self.camera = tuple(float(c) for c in camera)
        x = (torch.arange(self.nx, dtype=torch.float32) + 0.5) * self.cell_m
        y = self.y_min_m + (torch.arange(self.ny, dtype=torch.float32) + 0.5) * self.cell_m
        xx, yy = torch.meshgrid(x, y, indexing="ij")
        self.register_buffer("xy", torch.stack([xx, yy])[None], persistent=False)
        self.front_m = CORRIDOR.front_offset_m
        c = channels
        n_in = len(GRID_CHANNELS) + 5  # the grid's, forward, lateral, beyond the corridor, speed, yaw rate
        self.cell = nn.Sequential(
            nn.Conv2d(n_in, c, kernel_size=3, padding=1), nn.ReLU(),
            nn.Conv2d(c, c, kernel_size=3, padding=1), nn.ReLU(),
            nn.Conv2d(c, c, kernel_size=3, padding=2, dilation=2), nn.ReLU(),
        )  # fmt: skip
        self.score = nn.Conv2d(c, 1, kernel_size=1)
        self.nothing = nn.Parameter(torch.full((1, 1), -3.0))  # the logit of a grid with nothing in it

    @staticmethod
    def mirror(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The batch seen in a mirror: the grid's lateral axis flipped, the yaw rate negated."""
        return {**batch, "grid": batch["grid"].flip(-1), "yaw_rate": -batch["yaw_rate"]}

    def forward(self, grid, speed, yaw_rate) -> torch.Tensor:
        """Logits (B,) of (B, 5, nx, ny) uint8 grids and (B, 1) speed [m/s] and yaw rate [rad/s]."""
        g = grid.float()
        counts = torch.log1p(g[:, :4]) / math.log(256.0)
        evidence = g[:, 4:5] / EVIDENCE_SCALE
        b = g.shape[0]
        length = CORRIDOR.length_m(speed.float())
        xy = self.xy.expand(b, -1, -1, -1)
        beyond = (xy[:, :1] - self.front_m - length[:, :, None, None]) / 5.0
        per = lambda t: t.float()[:, :, None, None].expand(-1, 1, self.nx, self.ny)  # noqa: E731
        x = torch.cat([counts, evidence, xy[:, :1] / 10.0, xy[:, 1:] / 2.0, beyond, per(speed) / SPEED_SCALE_MPS,
                       per(yaw_rate)], dim=1)  # fmt: skip
        logits = self.score(self.cell(x))
        # only cells with something in or next to them can be the hazard: the rest would drown the few
        # that matter in a soft maximum over 2,250 cells, and learn nothing
        something = torch.nn.functional.max_pool2d(
            (g[:, [0, 2, 3, 4]].sum(1, keepdim=True) > 0).float(), 3, 1, 1
        )
        logits = logits.masked_fill(something == 0, -torch.inf).flatten(1)
        return torch.logsumexp(torch.cat([logits, self.nothing.expand(b, 1)], dim=1), dim=1)

    def probability(self, inputs: dict[str, np.ndarray]) -> float:
        """The hazard probability of one step's :class:`GridInputs`."""
        return _probability(self, inputs)

    def shape(self) -> dict[str, Any]:
        return {"nx": self.nx, "ny": self.ny, "cell_m": self.cell_m, "y_min_m": self.y_min_m}


def _probability(net, inputs: dict[str, np.ndarray]) -> float:
    with torch.no_grad():
        t = {k: torch.as_tensor(inputs[k])[None] for k in net.input_keys}
        return float(torch.sigmoid(net(**t))[0])


def make_inputs(layout: int, frame_hw: tuple[int, int], camera, config: TraversabilityConfig = DEFAULT_CONFIG,
                memory: HazardMemoryConfig | None = None, dt_s: float = 0.1):  # fmt: skip
    """The per-step input builder of a net of ``layout``: :class:`BrakeInputs` (1, 2) or
    :class:`GridInputs` (3)."""
    if layout == 3:
        return GridInputs(camera, config, memory, dt_s)
    return BrakeInputs(frame_hw)


def save_net(net: BrakeNet | GridBrakeNet, path: str | Path) -> Path:
    """The network's weights and shape, atomically."""
    blob = {**net.shape(), "camera": list(net.camera), "channels": net.channels, "layout": net.layout,
            "state_dict": net.state_dict()}  # fmt: skip
    return atomic_write(path, lambda p: torch.save(blob, p))


def load_net(path: str | Path) -> BrakeNet | GridBrakeNet:
    """A network written by :func:`save_net`; InputError naming the file otherwise."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        layout = int(blob.get("layout", 1))
        if layout == 3:
            net = GridBrakeNet(int(blob["nx"]), int(blob["ny"]), float(blob["cell_m"]), float(blob["y_min_m"]),
                               tuple(blob["camera"]), int(blob["channels"]))  # fmt: skip
        else:
            net = BrakeNet(int(blob["height"]), int(blob["width"]), tuple(blob["camera"]), int(blob["channels"]),
                           layout)  # fmt: skip
        net.load_state_dict(blob["state_dict"])
    except Exception as exc:  # a missing, corrupt or foreign file: the user's, not our bug
        raise InputError(f"{path}: not a brake head ({type(exc).__name__}: {exc})") from None
    net.eval()
    return net


class BrakeHead:
    """The head as it drives: probability, then the on/off hysteresis of :class:`BrakeHeadConfig`."""

    def __init__(self, net: BrakeNet | GridBrakeNet, config: BrakeHeadConfig) -> None:
        self.net, self.config = net, config
        self.reset()

    @classmethod
    def load(cls, folder: str | Path, raw: Any, source: str) -> BrakeHead:
        config = BrakeHeadConfig.from_dict(raw, source)
        return cls(load_net(Path(folder) / config.file), config)

    def reset(self) -> None:
        self.braking = self.coasting = self.over_speed = False
        self.probability = 0.0
        self._above = self._below = self._coast_left = 0
        self._last_speed: float | None = None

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
        speed = float(inputs["speed"][0])
        last, self._last_speed = self._last_speed, speed
        ahead = speed if last is None else speed + c.hold_lead_steps * (speed - last)
        if self.braking and c.hold_still_mps is not None and ahead < c.hold_still_mps:
            self._below = 0  # at a standstill: no new evidence, the stop holds
        elif self.braking:
            self._below = self._below + 1 if p < c.off else 0
            if self._below >= c.release_steps:
                self.braking, self._above, self._coast_left = False, 0, c.release_coast_steps
        else:
            self._above = self._above + 1 if p >= c.on else 0
            if self._above >= c.confirm_steps:
                self.braking, self._below = True, 0
        too_fast = c.max_speed_mps is not None and speed > c.max_speed_mps
        after_release = not self.braking and self._coast_left > 0  # the release step counts as the first
        self._coast_left = self._coast_left - 1 if after_release else 0
        self.over_speed = not self.braking and too_fast
        unsure = c.caution is not None and p >= c.caution
        self.coasting = not self.braking and (too_fast or unsure or after_release)
        return self.braking

    def command(self, throttle_brake: float) -> float:
        """The policy's ``throttle_brake`` after the last :meth:`step`: ``brake`` while braking, at most
        ``over_speed_command`` above ``max_speed_mps``, at most 0 while coasting (unsure), unchanged
        otherwise."""
        if self.braking:
            return min(float(throttle_brake), self.config.brake)
        if self.over_speed:
            return min(float(throttle_brake), self.config.over_speed_command)
        if self.coasting:
            return min(float(throttle_brake), 0.0)
        return float(throttle_brake)
