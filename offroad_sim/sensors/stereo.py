"""Single-view stereo depth: what a stereo camera would measure, from the renderer's exact depth.

No second image is matched (the way NVIDIA Isaac Sim models stereo depth). For each frame, on the
colour camera's pixel grid, with the disparity measured in pixels of the stereo pair (its own focal
length ``f = (width_px / 2) / tan(hfov / 2)``, independent of the segmentation camera's):

1. disparity ``d = f * B / Z`` from the exact planar depth ``Z``;
2. occlusion: every pixel is reprojected into a virtual second camera ``B`` to the right; a pixel
   that a nearer one covers there, or that falls outside that camera's image, has no match (a hole
   left of every foreground edge, and a band at the left border);
3. matching error: Gaussian disparity noise of ``subpixel_px``, correlated over ``correlation_px``
   pixels of the pair (a matching window), then the matcher's ``subpixel_step_px`` quantisation,
   so the depth's RMS error is ``Z^2 * sqrt(subpixel^2 + step^2 / 12) / (f * B)``;
4. low texture: pixels whose mean absolute grey-level gradient in the rendered image, over the
   matching window, is under ``min_texture`` have no match (sky, and the smoothest stretches of a
   rendered trail; a render at 128 px holds less fine texture than a real stereo pair sees, so the
   threshold is one of the rendered image, set to drop sky and little ground);
5. range: pixels outside ``[min_range_m, max_range_m]`` are dropped.

Invalid pixels are NaN.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from offroad_sim.geometry import CameraSpec
from offroad_sim.sensors.rig import DepthSpec

OCCLUSION_MARGIN_PX = (
    0.5  # a pixel is occluded when a pixel nearer by this much disparity covers it [px of the camera]
)


def _correlated_noise(
    shape: tuple[int, int], sigma: float, length_px: float, rng: np.random.Generator
) -> np.ndarray:
    """Gaussian noise of standard deviation ``sigma`` per pixel, correlated over ``length_px`` pixels
    (a Gaussian kernel of that full width at half maximum)."""
    noise = rng.standard_normal(shape, dtype=np.float32)
    s = length_px / 2.355  # FWHM -> standard deviation of the kernel
    if s >= 0.35:
        k = max(3, 2 * math.ceil(3 * s) + 1)
        kernel = cv2.getGaussianKernel(k, s).astype(np.float32)
        noise = cv2.sepFilter2D(noise, -1, kernel, kernel, borderType=cv2.BORDER_REFLECT)
        noise /= float(np.sqrt(np.sum(np.outer(kernel, kernel) ** 2)))  # back to unit variance
    return noise * np.float32(sigma)


def occluded(disparity_px: np.ndarray) -> np.ndarray:
    """H x W bool: pixels the virtual second camera (``B`` to the right) does not see, from the
    disparity in the camera's own pixels (NaN or non-positive: no point).

    A pixel at column ``u`` lands at ``u - d`` in the second camera; a pixel right of it, at ``u'``,
    covers it there when ``u' - d' <= u - d`` (it is nearer and shifts over it): with ``g = d - u``,
    when the largest ``g`` right of ``u`` exceeds ``g(u)`` (by ``OCCLUSION_MARGIN_PX``). One
    reverse running maximum per row. A pixel that lands left of the second image is not seen either.
    """
    h, w = disparity_px.shape
    d = np.where(np.isfinite(disparity_px) & (disparity_px > 0), disparity_px, 0.0).astype(np.float32)
    u = np.arange(w, dtype=np.float32)[None, :] + 0.5
    g = d - u
    right_max = np.maximum.accumulate(g[:, ::-1], axis=1)[:, ::-1]  # max of g over u' >= u
    beyond = np.full((h, w), -np.inf, np.float32)
    beyond[:, :-1] = right_max[:, 1:]  # over u' > u
    return (u - d < 0.0) | (beyond > g + OCCLUSION_MARGIN_PX)


def texture(rgb: np.ndarray, window_px: int) -> np.ndarray:
    """H x W mean absolute grey-level gradient over a ``window_px`` square [grey levels per px]."""
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    k = max(1, int(window_px) | 1)
    return cv2.blur(np.abs(gx) + np.abs(gy), (k, k), borderType=cv2.BORDER_REFLECT)


def stereo_depth(
    depth: np.ndarray, rgb: np.ndarray, camera: CameraSpec, spec: DepthSpec, rng: np.random.Generator
) -> np.ndarray:
    """The stereo model's planar depth [m] on ``camera``'s pixels, NaN where it has none (see the
    module docstring).

    Args:
        depth: H x W exact planar depth [m] (the renderer's).
        rgb: H x W x 3 uint8 image of the same frame (its gradients decide the texture).
        camera: the camera the frame was taken with.
        spec: the depth sensor (``model: stereo``).
        rng: the noise source (deterministic per seed).
    """
    z = depth.astype(np.float32, copy=False)
    scale = camera.focal_px / spec.focal_px  # camera pixels per pixel of the stereo pair
    with np.errstate(divide="ignore", invalid="ignore"):
        disparity = np.float32(spec.focal_px * spec.baseline_m) / z  # [px of the pair]
    invalid = ~np.isfinite(disparity) | (z < spec.min_range_m) | (z > spec.max_range_m)
    invalid |= occluded(disparity * np.float32(scale))
    if spec.min_texture > 0:
        window = max(1, round(spec.texture_window_px * scale))
        invalid |= texture(rgb, window) < spec.min_texture
    measured = disparity + _correlated_noise(z.shape, spec.subpixel_px, spec.correlation_px * scale, rng)
    if spec.subpixel_step_px > 0:
        step = np.float32(spec.subpixel_step_px)
        measured = np.round(measured / step) * step
    invalid |= ~(measured > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.float32(spec.focal_px * spec.baseline_m) / measured
    out[invalid] = np.nan
    return out


SGBM_BLOCK_PX = 5  # StereoSGBM's matching block [px]


def sgbm_depth(left: np.ndarray, right: np.ndarray, camera: CameraSpec, baseline_m: float, *,
               max_disparity_px: int = 64, min_range_m: float = 0.0, max_range_m: float = math.inf) -> np.ndarray:  # fmt: skip
    """Planar depth [m] from a real matcher: OpenCV's semi-global block matching (``StereoSGBM``, with
    its uniqueness and speckle filters) on a rendered pair, the second image ``baseline_m`` to the
    right, at the camera's own resolution and focal length; NaN where it finds no disparity. Slow
    next to :func:`stereo_depth`: its job is to check that model."""
    num = max(16, int(math.ceil(max_disparity_px / 16)) * 16)
    block = SGBM_BLOCK_PX
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num, blockSize=block, P1=8 * block * block, P2=32 * block * block,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=50, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_HH,
    )  # fmt: skip
    grey = [cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) for img in (left, right)]
    disparity = matcher.compute(grey[0], grey[1]).astype(np.float32) / 16.0  # fixed point, 4 fraction bits
    with np.errstate(divide="ignore"):
        z = np.float32(camera.focal_px * baseline_m) / disparity
    z[(disparity <= 0) | (z < min_range_m) | (z > max_range_m)] = np.nan
    return z
