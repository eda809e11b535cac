"""Controlled test worlds: one element placed on a straight, otherwise empty stretch of trail.

:func:`case_world` is the library function behind the braking regression suites, open to anyone who
writes their own cases::

    world = case_world("trail_easy", 3, Placement("shadow", at_m=20.0, width_m=2.0))
    env.reset(options={"world": world, "speed_mps": 6.0})

The world is the base scenario's seed with a straight trail (``max_curvature_per_m = 0``) just long
enough for the case, no random confounders, no rocks or logs on the trail and no tree whose shadow
reaches the trail: the placed element is the only thing on or across the trail. Terrain, roadside
vegetation, rocks beside the trail, the rough segments and the light stay the base scenario's.
Distances are arc lengths along the trail from the vehicle's front bumper at the start [m].

Element kinds (``Placement.kind``):

* ``shadow``: a band of shade across the trail (as cast by a canopy out of view), ``width_m`` deep
  along the trail, baked into the ground texture like the trees' own shadows.
* ``puddle``, ``mud``, ``leaf_litter``: an ellipse on the trail, ``width_m`` along the trail and
  ``size_m`` across; a puddle is class puddle (traversable), mud and litter stay trail.
* ``rock``: a rock of radius ``size_m`` on the trail; ``log``: a log of radius ``size_m`` across it.
* ``gap``: two rocks of radius ``size_m``, one each side, with ``gap_m`` of clear trail between them.

Rocks, logs and gaps take an optional ``rgb`` colour (linear RGB in [0, 1]), e.g. the trail's own
colour for a rock that only its shape gives away; without it they get the scenario's rock or log
colour with its usual random tint.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from offroad_sim.classes import OBSTACLE, PUDDLE, ROUGH_TRAIL, SMOOTH_TRAIL
from offroad_sim.vehicle import CORRIDOR
from offroad_sim.world import generate as gen
from offroad_sim.world.scenario import Scenario, ScenarioError, load_scenario
from offroad_sim.world.types import (
    CONFOUNDER_BITS,
    Confounder,
    Prop,
    PropPart,
    World,
    ellipse_polygon,
    polygon_cells,
)

START_FRONT_S_M = gen.START_S_M + CORRIDOR.front_offset_m  # front bumper's trail arc length at the start [m]
FLAT_KINDS = ("shadow", "puddle", "mud", "leaf_litter")
SOLID_KINDS = ("rock", "log", "gap")
PLACE_KINDS = (*FLAT_KINDS, *SOLID_KINDS)
# Defaults per kind: width_m (extent along the trail), size_m (across, or radius) [m].
DEFAULT_WIDTH_M = {"shadow": 2.0, "puddle": 1.6, "mud": 2.0, "leaf_litter": 2.0}
DEFAULT_SIZE_M = {"puddle": 1.4, "mud": 1.8, "leaf_litter": 2.0, "rock": 0.45, "log": 0.2, "gap": 0.45}
DEFAULT_GAP_M = 2.8  # clear width between the two rocks of a gap [m] (vehicle 1.5 m, corridor 2.1 m)
SHADOW_OVERHANG_M = 1.5  # a shadow band reaches this far beyond each trail edge [m]
LOG_OVERHANG_M = 1.2  # a log reaches this far beyond each trail edge [m]
CONFOUNDER_KIND = {"leaf_litter": "litter"}  # case kind -> World confounder kind
CLEAR_AFTER_M = 15.0  # the trail stays empty this far beyond the element [m]
TAIL_M = 10.0  # trail beyond that (the goal lies GOAL_BEFORE_END_M before its end) [m]


@dataclass(frozen=True)
class Placement:
    """One element on the trail.

    Attributes:
        kind: one of ``PLACE_KINDS``.
        at_m: distance from the vehicle's front bumper at the start to the element's near edge,
            along the trail [m].
        width_m: extent along the trail (flat kinds) [m]; None: the kind's default.
        size_m: extent across the trail (flat kinds), or rock / log radius [m]; None: default.
        lateral_m: offset of the element's centre from the trail centre line, left positive [m].
        gap_m: clear width between the rocks of a ``gap`` [m].
        rgb: colour of a rock, log or gap's rocks (linear RGB in [0, 1]); None: the usual one.
    """

    kind: str
    at_m: float
    width_m: float | None = None
    size_m: float | None = None
    lateral_m: float = 0.0
    gap_m: float = DEFAULT_GAP_M
    rgb: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in PLACE_KINDS:
            raise ScenarioError(
                f"place.kind: {self.kind!r} is not allowed; allowed: {', '.join(PLACE_KINDS)}"
            )
        if self.rgb is not None:
            if self.kind not in SOLID_KINDS:
                raise ScenarioError(
                    f"place.rgb: only {', '.join(SOLID_KINDS)} take a colour, not a {self.kind}"
                )
            rgb = tuple(self.rgb) if isinstance(self.rgb, list | tuple) else ()
            if len(rgb) != 3 or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and 0.0 <= v <= 1.0 for v in rgb
            ):
                raise ScenarioError(
                    f"place.rgb: {self.rgb!r} is not allowed; allowed: three numbers in [0, 1]"
                )
            object.__setattr__(self, "rgb", tuple(float(v) for v in rgb))
        if self.width_m is None and self.kind in FLAT_KINDS:
            object.__setattr__(self, "width_m", DEFAULT_WIDTH_M[self.kind])
        if self.size_m is None and self.kind != "shadow":
            object.__setattr__(self, "size_m", DEFAULT_SIZE_M[self.kind])
        for name, lo, hi in (("at_m", 5.0, 200.0), ("width_m", 0.2, 20.0), ("size_m", 0.1, 6.0),
                             ("lateral_m", -3.0, 3.0), ("gap_m", 0.5, 8.0)):  # fmt: skip
            value = getattr(self, name)
            if value is not None and not lo <= value <= hi:
                raise ScenarioError(f"place.{name}: {value!r} is out of range; allowed: [{lo}, {hi}]")

    @property
    def depth_m(self) -> float:
        """Extent of the element along the trail [m]."""
        if self.kind in FLAT_KINDS:
            return float(self.width_m)
        return 2.0 * float(self.size_m)


def case_scenario(
    base: Scenario | str,
    placement: Placement,
    *,
    sun_elevation_deg: float | None = None,
    sun_azimuth_deg: float | None = None,
) -> Scenario:
    """The base scenario made into a case's: straight, just long enough, nothing on the trail.

    ``sun_azimuth_deg`` counts from the direction of travel (CCW, so 90 is from the left).
    """
    sc = load_scenario(base)
    length = START_FRONT_S_M + placement.at_m + placement.depth_m + CLEAR_AFTER_M + TAIL_M
    sun = sc.sun
    if sun_elevation_deg is not None:
        sun = dataclasses.replace(sun, elevation_deg=float(sun_elevation_deg))
    if sun_azimuth_deg is not None:
        sun = dataclasses.replace(sun, azimuth_deg=float(sun_azimuth_deg), azimuth_relative_to_trail=True)
    return dataclasses.replace(
        sc,
        name=f"{sc.name}+{placement.kind}",
        trail=dataclasses.replace(sc.trail, length_m=max(20.0, length), max_curvature_per_m=0.0),
        obstacles=dataclasses.replace(sc.obstacles, rocks_on_trail=0, logs_on_trail=0),
        confounders=dataclasses.replace(
            sc.confounders, shadow_trees=0, mud_patches=0, puddles=0, leaf_litter=0
        ),
        sun=sun,
    )


def case_world(
    base: Scenario | str,
    seed: int,
    placement: Placement,
    *,
    sun_elevation_deg: float | None = None,
    sun_azimuth_deg: float | None = None,
) -> World:
    """The world of one controlled case: ``placement`` on an otherwise empty straight trail.

    Deterministic: the same arguments give a bit-identical world (same fingerprint).
    """
    sc = case_scenario(base, placement, sun_elevation_deg=sun_elevation_deg, sun_azimuth_deg=sun_azimuth_deg)
    world = gen.generate_world(sc, seed)
    classes = world.classes.copy()
    mask = world.confounder_mask & np.uint8(~CONFOUNDER_BITS["shadow"] & 0xFF)
    grid = SimpleNamespace(x0=world.x0, y0=world.y0, raster_cell_m=world.raster_cell_m, classes=classes)
    props, shadow = _trees_off_the_trail(world, grid)

    kind = placement.kind
    confounders: list[Confounder] = []
    for poly in element_outlines(world, placement):
        if kind == "shadow":
            r, c = polygon_cells(poly, grid)
            shadow[r, c] = True
            mask[r, c] |= CONFOUNDER_BITS["shadow"]
        elif kind in FLAT_KINDS:
            r, c = polygon_cells(poly, grid)
            if kind != "leaf_litter":
                on_trail = np.isin(classes[r, c], (ROUGH_TRAIL, SMOOTH_TRAIL))
                r, c = r[on_trail], c[on_trail]
            if kind == "puddle":
                classes[r, c] = PUDDLE
            mask[r, c] |= CONFOUNDER_BITS[CONFOUNDER_KIND.get(kind, kind)]
        if kind in FLAT_KINDS:
            s, _ = world.trail.project(*poly.mean(axis=0))
            confounders.append(Confounder(CONFOUNDER_KIND.get(kind, kind), poly, float(s)))
    if kind in SOLID_KINDS:
        props += _solid_props(world, placement)
    for arr in (classes, mask, shadow):
        arr.setflags(write=False)
    return dataclasses.replace(
        world, classes=classes, confounder_mask=mask, shadow=shadow, props=tuple(props),
        confounders=tuple(confounders),
    )  # fmt: skip


def element_span_s(placement: Placement) -> tuple[float, float]:
    """Trail arc lengths [m] of the element's near and far edge (the trail's own s, not from the start)."""
    near = START_FRONT_S_M + placement.at_m
    return near, near + placement.depth_m


def _frame(world: World, placement: Placement) -> tuple[float, float, float, float, float]:
    """Centre (x, y) [m] of the element, trail yaw [rad] there and the left unit normal (nx, ny)."""
    near_s, far_s = element_span_s(placement)
    x, y, yaw = world.trail.point_at((near_s + far_s) / 2)
    nx, ny = -math.sin(yaw), math.cos(yaw)
    return x + nx * placement.lateral_m, y + ny * placement.lateral_m, yaw, nx, ny


def element_outlines(world: World, placement: Placement) -> list[np.ndarray]:
    """Ground outlines (K, 2) [m] of the placed element: one polygon, two for a gap's rocks."""
    cx, cy, yaw, nx, ny = _frame(world, placement)
    kind = placement.kind
    if kind == "shadow":
        half_across = world.trail.half_width_m + SHADOW_OVERHANG_M
        return [_rectangle(cx, cy, yaw, placement.depth_m / 2, half_across)]
    if kind in FLAT_KINDS:
        return [ellipse_polygon(cx, cy, placement.depth_m / 2, float(placement.size_m) / 2, yaw, 32)]
    size = float(placement.size_m)
    if kind == "log":
        return [_rectangle(cx, cy, yaw + math.pi / 2, world.trail.half_width_m + LOG_OVERHANG_M + size, size)]
    if kind == "rock":
        return [ellipse_polygon(cx, cy, size, size, 0.0, 16)]
    off = placement.gap_m / 2 + size
    return [ellipse_polygon(cx + sgn * nx * off, cy + sgn * ny * off, size, size, 0.0, 16) for sgn in (1, -1)]


def _rectangle(cx: float, cy: float, yaw: float, half_along: float, half_across: float) -> np.ndarray:
    ca, sa = math.cos(yaw), math.sin(yaw)
    u = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * [half_along, half_across]
    return np.stack([cx + ca * u[:, 0] - sa * u[:, 1], cy + sa * u[:, 0] + ca * u[:, 1]], axis=1)


def _trees_off_the_trail(world: World, grid: SimpleNamespace) -> tuple[list[Prop], np.ndarray]:
    """The world's props less every tree whose shadow comes near the trail, and the shadow raster
    of the trees kept (each tree ray-cast once; the kept ones set no confounder bit)."""
    rc = world.raster_cell_m
    reach = world.trail.half_width_m + gen.SHADOW_NEAR_TRAIL_M + 1.0
    dist, _ = gen._stamp_distance(
        world.trail.points, world.x0 + rc / 2, world.y0 + rc / 2, rc, world.classes.shape, reach
    )
    terrain = SimpleNamespace(x0=world.x0, y0=world.y0, cell_m=world.cell_m, heights=world.heights)
    shadow = np.zeros_like(world.shadow)
    props = []
    for prop in world.props:
        if prop.kind == "tree":
            own_mask, own_shadow = np.zeros_like(world.confounder_mask), np.zeros_like(shadow)
            if gen._tree_shadows(
                [prop], world.trail, grid, dist, own_mask, own_shadow, world.sun_dir, terrain
            ):
                continue  # its shadow reaches the trail: the case would not test one thing
            shadow |= own_shadow
        props.append(prop)
    return props, shadow


def _solid_props(world: World, placement: Placement) -> list[Prop]:
    """The placed rock, log or gap rocks (collidable obstacles)."""
    size = float(placement.size_m)
    outlines = element_outlines(world, placement)
    rgb_rng = np.random.default_rng(np.random.SeedSequence([world.seed, 11]))

    def colour(base: tuple[float, float, float]) -> tuple[float, float, float, float]:
        return gen._rgba(rgb_rng, base, 0.15) if placement.rgb is None else (*placement.rgb, 1.0)

    if placement.kind == "log":
        cx, cy, yaw, _, _ = _frame(world, placement)
        ground = float(world.height_at(cx, cy))
        half_len = world.trail.half_width_m + LOG_OVERHANG_M
        part = PropPart("capsule", OBSTACLE, (cx, cy, ground + 0.8 * size), (size, half_len),
                        gen._quat_lying(yaw + math.pi / 2), colour((0.4, 0.28, 0.17)), True)  # fmt: skip
        return [Prop("log", cx, cy, (part,), outlines[0], OBSTACLE)]
    out = []
    for poly in outlines:
        x, y = (float(v) for v in poly.mean(axis=0))
        part = PropPart("ellipsoid", OBSTACLE, (x, y, float(world.height_at(x, y)) + 0.35 * size),
                        (size, size, 0.75 * size), gen._IDENTITY, colour((0.47, 0.45, 0.42)), True)  # fmt: skip
        out.append(Prop("rock", x, y, (part,), poly, OBSTACLE))
    return out
