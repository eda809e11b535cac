"""Hand-made worlds with known terrain, raster and props, for exactness and vehicle tests."""

from __future__ import annotations

import math

import numpy as np

from offroad_sim.classes import GRASS, OBSTACLE, SMOOTH_TRAIL
from offroad_sim.world import Pose2, Prop, PropPart, Scenario, Trail, World
from offroad_sim.world.scenario import SunSpec, TerrainSpec
from offroad_sim.world.types import ellipse_polygon

DEFAULT_START = Pose2(-20.0, 0.0, 0.0)


def make_world(
    *,
    size_m: float = 64.0,
    grade: float = 0.0,
    classes: np.ndarray | None = None,
    props: tuple[Prop, ...] = (),
    shadows: str = "off",
    start: Pose2 = DEFAULT_START,
) -> World:
    """A square world centred on the origin: ground rising ``grade`` (dz/dx) along +x, 0.5 m cells."""
    cell, rc = 0.5, 0.1
    n = round(size_m / cell)
    x0 = y0 = -size_m / 2
    xs = x0 + np.arange(n + 1) * cell
    heights = np.tile(grade * (xs - x0), (n + 1, 1)).astype(np.float64)
    rows = cols = round(size_m / rc)
    if classes is None:
        classes = np.full((rows, cols), GRASS, dtype=np.uint8)
        ys = y0 + (np.arange(rows) + 0.5) * rc
        classes[np.abs(ys) < 1.7] = SMOOTH_TRAIL
    s = np.linspace(0.0, size_m - 4.0, 200)
    pts = np.stack([x0 + 2.0 + s, np.zeros_like(s)], axis=1)
    trail = Trail(
        points=pts, s=s, tangent_yaw=np.zeros_like(s), half_width_m=1.7, rough=np.zeros(len(s), bool)
    )
    sc = Scenario(
        name="handmade", terrain=TerrainSpec(tile_m=16.0, cell_m=cell), sun=SunSpec(shadows=shadows)
    )
    el = math.radians(sc.sun.elevation_deg)
    return World(
        scenario=sc,
        seed=0,
        x0=x0,
        y0=y0,
        cell_m=cell,
        heights=heights,
        raster_cell_m=rc,
        classes=classes,
        confounder_mask=np.zeros((rows, cols), np.uint8),
        shadow=np.zeros((rows, cols), bool),
        trail=trail,
        props=props,
        confounders=(),
        start=start,
        goal=(float(pts[-1, 0]), 0.0),
        goal_s_m=float(s[-1]),
        sun_dir=(-math.cos(el), 0.0, -math.sin(el)),
    )


def rock(x: float, y: float, radius: float = 0.5, ground_z: float = 0.0) -> Prop:
    """A spherical obstacle sitting on the ground at (x, y)."""
    part = PropPart(
        "ellipsoid",
        OBSTACLE,
        (x, y, ground_z + radius * 0.8),
        (radius,) * 3,
        (1, 0, 0, 0),
        (0.5, 0.5, 0.5, 1),
        True,
    )
    return Prop("rock", x, y, (part,), ellipse_polygon(x, y, radius, radius, 0.0), OBSTACLE)
