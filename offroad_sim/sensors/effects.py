"""Camera effects on a rendered colour frame: motion blur, auto-exposure with a lag, sensor noise
and JPEG compression. Labels are never touched (they stay the ground truth of the frame's geometry).
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from offroad_sim.geometry import CameraSpec
from offroad_sim.sensors.rig import CameraEffects

BLUR_TAPS = 3  # images averaged along the motion during the exposure
GAIN_RANGE = (0.25, 4.0)  # the auto-exposure's gain limits


def motion_blur(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraSpec,
    speed_mps: float,
    yaw_rate_rps: float,
    exposure_s: float,
) -> np.ndarray:
    """The frame averaged over the exposure: each pixel moves along its image flow for a forward
    translation of ``speed * exposure`` (by its depth: near ground streaks, far terrain does not) and
    a yaw of ``yaw_rate * exposure`` (a horizontal shift)."""
    h, w = depth.shape
    f = camera.focal_px
    dx, dy = _offsets(h, w)  # from the image centre [px]
    z = np.where(np.isfinite(depth) & (depth > 0.5), depth, np.inf).astype(np.float32)
    acc = rgb.astype(np.float32)
    for k in range(1, BLUR_TAPS):
        t = exposure_s * k / (BLUR_TAPS - 1)
        forward = speed_mps * t  # the camera moved this far forward: points look farther from the centre
        shrink = np.maximum(z - forward, 0.5) / z
        map_x = dx * shrink + np.float32(w / 2.0 - 0.5 - f * math.tan(yaw_rate_rps * t))
        map_y = dy * shrink + np.float32(h / 2.0 - 0.5)
        acc += cv2.remap(rgb, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return (acc * np.float32(1.0 / BLUR_TAPS) + np.float32(0.5)).astype(np.uint8)


@lru_cache(maxsize=8)
def _offsets(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float32)
    return cols - np.float32(w / 2.0 - 0.5), rows - np.float32(h / 2.0 - 0.5)


class AutoExposure:
    """A gain that drives the mean grey level to ``target`` with time constant ``tau_s``: after a
    step in brightness (out of a shadow into sun) the image is over- or under-exposed for a while."""

    def __init__(self, target: float, tau_s: float) -> None:
        self.target, self.tau_s = target, tau_s
        self.gain: float | None = None

    def reset(self) -> None:
        self.gain = None

    def apply(self, rgb: np.ndarray, dt_s: float) -> np.ndarray:
        mean = float(rgb.mean()) / 255.0
        wanted = float(np.clip(self.target / max(mean, 1e-3), *GAIN_RANGE))
        if self.gain is None:  # the first frame of an episode is exposed right
            self.gain = wanted
        else:  # first order in log gain
            a = 1.0 - math.exp(-dt_s / self.tau_s)
            self.gain = math.exp(math.log(self.gain) + a * (math.log(wanted) - math.log(self.gain)))
        return np.clip(rgb.astype(np.float32) * self.gain + 0.5, 0, 255).astype(np.uint8)


def sensor_noise(rgb: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian noise of ``sigma`` on [0, 1] intensities, rounded back to 8 bits."""
    noisy = rgb.astype(np.float32) + rng.standard_normal(rgb.shape, dtype=np.float32) * np.float32(
        255 * sigma
    )
    return np.clip(noisy + 0.5, 0, 255).astype(np.uint8)


def jpeg(rgb: np.ndarray, quality: int) -> np.ndarray:
    """The frame after JPEG compression at ``quality`` (1..100)."""
    ok, data = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return np.ascontiguousarray(cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1])


def apply_effects(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraSpec,
    effects: CameraEffects,
    exposure: AutoExposure | None,
    rng: np.random.Generator,
    *,
    speed_mps: float,
    yaw_rate_rps: float,
    dt_s: float,
) -> np.ndarray:
    """Every effect of ``effects`` in the order a camera applies them: blur during the exposure,
    exposure gain, sensor noise, compression."""
    out = rgb
    if effects.exposure_ms > 0:
        out = motion_blur(out, depth, camera, speed_mps, yaw_rate_rps, effects.exposure_ms / 1000.0)
    if exposure is not None:
        out = exposure.apply(out, dt_s)
    if effects.noise_sigma > 0:
        out = sensor_noise(out, effects.noise_sigma, rng)
    if effects.jpeg_quality > 0:
        out = jpeg(out, effects.jpeg_quality)
    return out
