"""The rig applied to each rendered frame: what the camera delivers (:class:`SensedFrame`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.geometry import CameraSpec
from offroad_sim.sensors.effects import AutoExposure, apply_effects
from offroad_sim.sensors.rig import Rig
from offroad_sim.sensors.stereo import sgbm_depth, stereo_depth

SEED_SALT = 0x5E45  # the sensor's random stream is its own: (world seed, salt)
BANK_FRAMES = 4  # a noise bank holds this many frames' worth of standard normal values


class NoiseBank:
    """Standard normal noise drawn once per episode; each call takes a window at a random offset
    (drawing 50 k normal values costs about 0.6 ms here, a window a microsecond). Deterministic per
    seed like the stream it draws from."""

    def __init__(self, rng: np.random.Generator, size: int) -> None:
        self.rng, self.values = rng, rng.standard_normal(BANK_FRAMES * size, dtype=np.float32)
        self.values.setflags(write=False)

    def standard_normal(self, shape: tuple[int, ...], dtype=np.float32) -> np.ndarray:
        n = int(np.prod(shape))
        if n > len(self.values):
            return self.rng.standard_normal(shape, dtype=dtype)
        start = int(self.rng.integers(0, len(self.values) - n + 1))
        return self.values[start : start + n].reshape(shape)


@dataclass(frozen=True, eq=False)
class SensedFrame:
    """One frame as the vehicle senses it.

    Attributes:
        rgb: (H, W, 3) uint8, the colour image after the camera's effects (None without colour).
        depth: (H, W) float32 planar depth [m] of the rig's depth model; NaN where it has none.
    """

    rgb: np.ndarray | None
    depth: np.ndarray | None


class Sensor:
    """Applies a rig to frames, keeping the state its effects need (the auto-exposure's gain) and a
    random stream seeded per world, so the same world seed senses the same frames."""

    def __init__(self, rig: Rig, camera: CameraSpec, dt_s: float) -> None:
        self.rig, self.camera, self.dt_s = rig, camera, dt_s
        fx = rig.effects
        self.exposure = (
            AutoExposure(fx.auto_exposure_target, fx.auto_exposure_tau_s) if fx.auto_exposure_tau_s else None
        )
        self.reset(0)

    def reset(self, seed: int) -> None:
        """A new episode on world ``seed``: the random stream and the auto-exposure start afresh."""
        rng = np.random.default_rng([int(seed), SEED_SALT])
        needs_noise = self.rig.depth.model == "stereo" or self.rig.effects.noise_sigma > 0
        size = self.camera.width * self.camera.height * 3
        self.rng = NoiseBank(rng, size) if needs_noise else rng
        if self.exposure is not None:
            self.exposure.reset()

    def sense(self, rgb: np.ndarray | None, depth: np.ndarray | None, speed_mps: float = 0.0,
              yaw_rate_rps: float = 0.0, *, with_depth: bool = True, right_view=None) -> SensedFrame:  # fmt: skip
        """The sensed frame of a rendered one (the same arrays where the rig changes nothing), from
        the exact ``depth`` [m]; ``with_depth=False``: no depth wanted (``depth`` only drives the
        motion blur). Without colour (``rgb`` None) the stereo model skips its texture test.
        ``right_view()``: the second camera's rendered image, for the ``sgbm`` model."""
        rig = self.rig
        sensed_depth = depth if with_depth else None
        if with_depth and depth is not None and rig.depth.model == "stereo":
            spec = rig.depth if rgb is not None else dataclasses.replace(rig.depth, min_texture=0.0)
            sensed_depth = stereo_depth(depth, rgb, self.camera, spec, self.rng)  # texture: the scene's
        elif with_depth and depth is not None and rig.depth.model == "sgbm":
            if rgb is None or right_view is None:
                raise ValueError("the sgbm depth model needs the colour image and the second view")
            spec = rig.depth
            max_d = self.camera.focal_px * spec.baseline_m / max(spec.min_range_m, 0.5)
            sensed_depth = sgbm_depth(rgb, right_view(), self.camera, spec.baseline_m, max_disparity_px=int(math.ceil(max_d)),
                                      min_range_m=spec.min_range_m, max_range_m=spec.max_range_m)  # fmt: skip
        if rgb is not None and rig.effects.any:
            rgb = apply_effects(rgb, depth, self.camera, rig.effects, self.exposure, self.rng, speed_mps=speed_mps,
                                yaw_rate_rps=yaw_rate_rps, dt_s=self.dt_s)  # fmt: skip
        return SensedFrame(rgb, sensed_depth)
