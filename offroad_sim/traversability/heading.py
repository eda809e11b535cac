"""The FCN paper's heading (section 3.4.2): the trail centroid seen from the image's bottom centre."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from offroad_sim.classes import ROUGH_TRAIL, SMOOTH_TRAIL
from offroad_sim.traversability.config import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.labels import as_label_map


@dataclass(frozen=True)
class Heading:
    """Heading suggested by a label map.

    Attributes:
        angle_deg: angle [deg] of the vector from the image's bottom centre (col W/2, row H) to the
            centroid; 0 = straight up the image, positive = centroid to the right of the centre.
        centroid_row: centroid row in continuous pixel coordinates (pixel centres at i + 0.5) [px].
        centroid_col: centroid column in continuous pixel coordinates (centres at j + 0.5) [px].
        smooth_only: True when the smooth-trail mask gave the centroid, False for the fallback to
            all trail classes.
    """

    angle_deg: float
    centroid_row: float
    centroid_col: float
    smooth_only: bool


def centroid_heading(labels: np.ndarray, *, config: TraversabilityConfig = DEFAULT_CONFIG) -> Heading | None:
    """Heading towards the centroid (image moments) of the smooth trail, else of all trail.

    Args:
        labels: H x W label ids.
        config: ``min_trail_pixels`` is the smallest mask used.

    Returns:
        The heading, or None when neither mask has ``min_trail_pixels`` pixels.
    """
    labels = as_label_map(labels)
    height, width = labels.shape
    smooth = labels == SMOOTH_TRAIL
    moments = cv2.moments(smooth.view(np.uint8), binaryImage=True)
    smooth_only = moments["m00"] >= config.min_trail_pixels
    if not smooth_only:
        trail = smooth | (labels == ROUGH_TRAIL)
        moments = cv2.moments(trail.view(np.uint8), binaryImage=True)
        if moments["m00"] < config.min_trail_pixels:
            return None
    row = moments["m01"] / moments["m00"] + 0.5
    col = moments["m10"] / moments["m00"] + 0.5
    angle = math.degrees(math.atan2(col - width / 2.0, height - row))
    return Heading(angle_deg=angle, centroid_row=row, centroid_col=col, smooth_only=bool(smooth_only))


def heading_error_deg(
    pred_labels: np.ndarray, true_labels: np.ndarray, *, config: TraversabilityConfig = DEFAULT_CONFIG
) -> float:
    """Absolute difference [deg] between the headings of two label maps (the paper's metric).

    Returns:
        ``float('nan')`` when either map has no trail.
    """
    pred = centroid_heading(pred_labels, config=config)
    true = centroid_heading(true_labels, config=config)
    if pred is None or true is None:
        return float("nan")
    return abs(pred.angle_deg - true.angle_deg)
