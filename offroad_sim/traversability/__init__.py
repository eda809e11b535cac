"""Traversability from a label map (FCN paper, section 2.2): presence, occupancy, path, heading, hazard.

Works on label maps from any source (oracle, learned model, a user's data set); numpy and OpenCV only.
"""

from __future__ import annotations

from offroad_sim.traversability.config import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.estimate import TraversabilityEstimate, estimate
from offroad_sim.traversability.hazard import (
    GroundGrid,
    NearFieldHazard,
    hazard_pixels,
    near_field_hazard,
    raised_pixels,
)
from offroad_sim.traversability.heading import Heading, centroid_heading, heading_error_deg
from offroad_sim.traversability.path import PathFit, TrailRegion, fit_path, main_trail_region, project_path

__all__ = [
    "GroundGrid",
    "Heading",
    "NearFieldHazard",
    "PathFit",
    "TrailRegion",
    "DEFAULT_CONFIG",
    "TraversabilityConfig",
    "TraversabilityEstimate",
    "centroid_heading",
    "estimate",
    "fit_path",
    "hazard_pixels",
    "heading_error_deg",
    "main_trail_region",
    "near_field_hazard",
    "project_path",
    "raised_pixels",
]
