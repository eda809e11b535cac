"""Optimum path (the FCN paper's third criterion): a polynomial centre line of the main trail region."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from offroad_sim.classes import PUDDLE, TRAIL_CLASSES
from offroad_sim.geometry import CameraSpec, camera_to_vehicle_dirs
from offroad_sim.traversability.config import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.labels import as_label_map, class_mask

# Rough or smooth trail, and the same plus puddle, by label id.
TRAIL_LUT = np.zeros(256, dtype=bool)
TRAIL_LUT[list(TRAIL_CLASSES)] = True
_TRAIL_PUDDLE_LUT = TRAIL_LUT.copy()
_TRAIL_PUDDLE_LUT[PUDDLE] = True


@dataclass(frozen=True, eq=False)
class PathFit:
    """Centre line col = p(row) of the main trail region, in continuous pixel coordinates.

    Pixel centres are at (row i + 0.5, col j + 0.5), so a trail filling columns ``a:b`` is centred at
    ``(a + b) / 2``.

    Attributes:
        coefficients: polynomial coefficients of p, highest power first (``np.polyval`` order).
        rows: rows [px] of the curve's points, one per image row from the bottom of the region to its
            top (near to far).
        cols: p(rows) [px].
        rows_used: number of image rows that entered the fit.
        length_px: length of the curve through its points [px].
        mean_abs_curvature_per_px: mean of |p''| / (1 + p'^2)^1.5 over the points [1/px].
    """

    coefficients: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    rows_used: int
    length_px: float
    mean_abs_curvature_per_px: float

    @property
    def degree(self) -> int:
        """Degree of the fitted polynomial (may be below the configured one)."""
        return len(self.coefficients) - 1


@dataclass(frozen=True, eq=False)
class TrailRegion:
    """The largest connected trail component and its extent per image row.

    Attributes:
        mask: H x W bool mask of the component.
        rows: indices of the rows the component touches, top to bottom.
        left: leftmost column index of the component in each of those rows.
        right: rightmost column index in each row.
        counts: component pixels in each row.
    """

    mask: np.ndarray
    rows: np.ndarray
    left: np.ndarray
    right: np.ndarray
    counts: np.ndarray


def main_trail_region(
    labels: np.ndarray, *, config: TraversabilityConfig = DEFAULT_CONFIG
) -> TrailRegion | None:
    """Largest 8-connected component of trail pixels (plus puddle if configured).

    Returns:
        The region, or None when no component has ``min_trail_pixels`` pixels.
    """
    lut = _TRAIL_PUDDLE_LUT if config.include_puddle_in_path else TRAIL_LUT
    trail = class_mask(as_label_map(labels), lut)
    count, components, stats, _ = cv2.connectedComponentsWithStats(trail.view(np.uint8), connectivity=8)
    if count <= 1:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < config.min_trail_pixels:
        return None
    top = stats[best, cv2.CC_STAT_TOP]
    bottom = top + stats[best, cv2.CC_STAT_HEIGHT]
    mask = components == best
    band = mask[top:bottom]
    counts = np.count_nonzero(band, axis=1)
    present = counts > 0
    band = band[present]
    return TrailRegion(
        mask=mask,
        rows=np.flatnonzero(present) + top,
        left=np.argmax(band, axis=1),
        right=mask.shape[1] - 1 - np.argmax(band[:, ::-1], axis=1),
        counts=counts[present],
    )


def fit_path(
    labels: np.ndarray,
    *,
    confidence: np.ndarray | None = None,
    config: TraversabilityConfig = DEFAULT_CONFIG,
) -> PathFit | None:
    """Fits col = p(row) to the per-row midpoints of the main trail region.

    Args:
        labels: H x W label ids.
        confidence: optional H x W confidence in [0, 1]; a row's weight is its width times the mean
            confidence of its region pixels.
        config: region, row and degree settings.

    Returns:
        The fit, or None when there is no region or fewer than ``min_path_rows`` usable rows.
    """
    region = main_trail_region(labels, config=config)
    return None if region is None else fit_region(region, confidence=confidence, config=config)


def fit_region(
    region: TrailRegion,
    *,
    confidence: np.ndarray | None = None,
    config: TraversabilityConfig = DEFAULT_CONFIG,
) -> PathFit | None:
    """Weighted least-squares centre-line fit of an already found region (see ``fit_path``)."""
    keep = region.counts >= config.min_row_pixels
    rows, left, right = region.rows[keep], region.left[keep], region.right[keep]
    weights = (right - left + 1).astype(np.float64)
    if confidence is not None:
        row_conf = np.sum(confidence[rows] * region.mask[rows], axis=1) / region.counts[keep]
        weights *= row_conf
        positive = weights > 0.0
        rows, left, right, weights = rows[positive], left[positive], right[positive], weights[positive]
    if rows.size < config.min_path_rows:
        return None
    degree = min(config.path_degree, rows.size - 1)
    coefficients = _weighted_polyfit(rows + 0.5, (left + right + 1) / 2.0, weights, degree)

    curve_rows = np.arange(region.rows[-1], region.rows[0] - 1, -1) + 0.5
    curve_cols = np.polyval(coefficients, curve_rows)
    length = float(np.sum(np.hypot(np.diff(curve_rows), np.diff(curve_cols))))
    first = np.polyval(np.polyder(coefficients), curve_rows) if degree >= 1 else np.zeros_like(curve_rows)
    second = np.polyval(np.polyder(coefficients, 2), curve_rows) if degree >= 2 else np.zeros_like(curve_rows)
    curvature = np.abs(second) / (1.0 + first * first) ** 1.5
    return PathFit(
        coefficients=coefficients,
        rows=curve_rows,
        cols=curve_cols,
        rows_used=int(rows.size),
        length_px=length,
        mean_abs_curvature_per_px=float(np.mean(curvature)),
    )


def _weighted_polyfit(x: np.ndarray, y: np.ndarray, weights: np.ndarray, degree: int) -> np.ndarray:
    """Minimises sum(w * (p(x) - y)^2); coefficients highest power first."""
    root_w = np.sqrt(weights)
    design = np.vander(x, degree + 1) * root_w[:, None]
    scale = np.linalg.norm(design, axis=0)
    scale[scale == 0.0] = 1.0
    solution = np.linalg.lstsq(design / scale, y * root_w, rcond=None)[0]
    return solution / scale


def project_path(
    path: PathFit,
    camera: CameraSpec,
    *,
    depth: np.ndarray | None = None,
    config: TraversabilityConfig = DEFAULT_CONFIG,
) -> np.ndarray:
    """Projects the path's image points to the ground, in the vehicle frame.

    Uses the planar depth at each point's pixel when ``depth`` is given and valid there
    (0 < depth < ``far_limit_m``), else the flat-ground intersection; points that hit neither
    (above the horizon) or lie farther than ``far_limit_m`` from the rear axle are dropped.

    Returns:
        (N, 2) array of (x forward, y left) [m], ordered near to far (bottom to top of the image).
    """
    rows, cols = path.rows, path.cols
    ground = camera.ground_points(rows, cols)
    if depth is not None:
        pix_rows = np.clip(rows.astype(np.intp), 0, camera.height - 1)
        pix_cols = np.clip(np.floor(cols).astype(np.intp), 0, camera.width - 1)
        d = depth[pix_rows, pix_cols].astype(np.float64)
        good = np.isfinite(d) & (d > 0.0) & (d < config.far_limit_m)
        rays = np.stack(
            [
                (cols - camera.width / 2.0) / camera.focal_px,
                (rows - camera.height / 2.0) / camera.focal_px,
                np.ones_like(rows),
            ],
            axis=-1,
        )
        measured = camera.origin_vehicle + camera_to_vehicle_dirs(rays, camera.pitch_deg) * d[:, None]
        ground = np.where(good[:, None], measured, ground)
    xy = ground[:, :2]
    with np.errstate(invalid="ignore"):
        keep = np.hypot(xy[:, 0], xy[:, 1]) <= config.far_limit_m
    return xy[keep]
