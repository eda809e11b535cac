"""The traversability estimate of one label map: presence, occupancy, path, heading, hazard."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from offroad_sim.classes import NUM_CLASSES, SKY, TRAVERSABLE_LUT
from offroad_sim.geometry import CameraSpec
from offroad_sim.traversability.config import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.hazard import NearFieldHazard, near_field_hazard
from offroad_sim.traversability.heading import Heading, centroid_heading
from offroad_sim.traversability.labels import as_label_map, class_mask
from offroad_sim.traversability.path import (
    TRAIL_LUT,
    PathFit,
    TrailRegion,
    fit_region,
    main_trail_region,
    project_path,
)


@dataclass(frozen=True, eq=False)
class TraversabilityEstimate:
    """Everything the controller and the plots need from one label map.

    Attributes:
        presence: a trail (rough or smooth) with at least ``min_trail_pixels`` pixels is in view.
        trail_pixels: number of rough + smooth trail pixels [px].
        occupancy_image: share of all pixels that are traversable (``TRAVERSABLE_CLASSES``).
        occupancy_ground: share of the non-sky pixels that are traversable (0 when all is sky).
        path: centre line of the main trail region, or None.
        path_ground_m: (N, 2) ground projection of the path, (x forward, y left) [m] in the vehicle
            frame, near to far; (0, 2) without a path.
        heading: the paper's centroid heading, or None without trail.
        hazard: the near-field hazard test.
        near_class_share: (NUM_CLASSES,) share of each class among the near-band pixels (bottom
            image rows whose flat ground lies within ``near_field_m``) between the main region's left
            and right edges; over all non-sky near-band pixels when the region does not reach the
            near band; zeros when the near band holds no such pixel.
    """

    presence: bool
    trail_pixels: int
    occupancy_image: float
    occupancy_ground: float
    path: PathFit | None
    path_ground_m: np.ndarray
    heading: Heading | None
    hazard: NearFieldHazard
    near_class_share: np.ndarray

    @property
    def heading_deg(self) -> float:
        """Heading angle [deg] (positive = to the right in the image), NaN without trail."""
        return float("nan") if self.heading is None else self.heading.angle_deg


def estimate(
    labels: np.ndarray,
    camera: CameraSpec,
    *,
    speed_mps: float = 0.0,
    depth: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    config: TraversabilityConfig = DEFAULT_CONFIG,
    yaw_rate_rps: float = 0.0,
) -> TraversabilityEstimate:
    """Estimates traversability from a label map, following the FCN paper's three criteria.

    Args:
        labels: H x W uint8 label ids (``offroad_sim.classes``) from any source.
        camera: the camera that saw them; its size must be W x H.
        speed_mps: current speed [m/s], sets the stopping-corridor length.
        depth: optional H x W planar depth [m]; without it the ground is taken as flat.
        confidence: optional H x W per-pixel confidence in [0, 1].
        config: all thresholds.
        yaw_rate_rps: measured yaw rate [rad/s] (the hazard test's arc under ``latency_s``).

    Raises:
        ValueError: when a map's shape does not match the camera.
    """
    labels = as_label_map(labels)
    shape = (camera.height, camera.width)
    for name, image in (("labels", labels), ("depth", depth), ("confidence", confidence)):
        if image is not None and image.shape != shape:
            raise ValueError(f"{name} has shape {image.shape}, the camera sees {shape}")

    trail_pixels = int(np.count_nonzero(class_mask(labels, TRAIL_LUT)))
    traversable = int(np.count_nonzero(class_mask(labels, TRAVERSABLE_LUT)))
    ground = labels.size - int(np.count_nonzero(labels == SKY))

    region = main_trail_region(labels, config=config)
    path = None if region is None else fit_region(region, confidence=confidence, config=config)
    path_ground = np.zeros((0, 2)) if path is None else project_path(path, camera, depth=depth, config=config)
    return TraversabilityEstimate(
        presence=trail_pixels >= config.min_trail_pixels,
        trail_pixels=trail_pixels,
        occupancy_image=traversable / labels.size,
        occupancy_ground=traversable / ground if ground > 0 else 0.0,
        path=path,
        path_ground_m=path_ground,
        heading=centroid_heading(labels, config=config),
        hazard=near_field_hazard(
            labels,
            camera,
            speed_mps=speed_mps,
            depth=depth,
            confidence=confidence,
            config=config,
            yaw_rate_rps=yaw_rate_rps,
        ),  # fmt: skip
        near_class_share=_near_class_share(labels, region, camera, config.near_field_m),
    )


@lru_cache(maxsize=16)
def _near_band_top(camera: CameraSpec, near_field_m: float) -> int:
    """First image row of the near band: below it, flat ground (centre column) lies within ``near_field_m``.

    Ground distance only grows towards the horizon, so the band is the bottom of the image.
    """
    rows = np.arange(camera.height)
    x = camera.ground_points(rows + 0.5, np.full(camera.height, camera.width / 2.0))[:, 0]
    near = np.isfinite(x) & (x <= near_field_m)
    return int(np.argmax(near)) if near.any() else camera.height


def _near_class_share(
    labels: np.ndarray, region: TrailRegion | None, camera: CameraSpec, near_field_m: float
) -> np.ndarray:
    top = _near_band_top(camera, near_field_m)
    pixels = np.zeros(0, dtype=labels.dtype)
    if region is not None:
        in_band = region.rows >= top
        if np.any(in_band):
            cols = np.arange(labels.shape[1])
            span = (cols >= region.left[in_band, None]) & (cols <= region.right[in_band, None])
            pixels = labels[region.rows[in_band]][span]
    if pixels.size == 0:
        band = labels[top:]
        pixels = band[band != SKY]
    counts = np.bincount(pixels, minlength=NUM_CLASSES)[:NUM_CLASSES]
    return counts / pixels.size if pixels.size else np.zeros(NUM_CLASSES)
