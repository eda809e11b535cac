"""Plain data of a generated world: terrain, trail, class raster, props, confounders, start, goal.

World frame: x east, y north, z up [m]. The map spans ``x in [x0, x0 + size_x]`` and
``y in [y0, y0 + size_y]``. Height vertex ``heights[r, c]`` lies at ``(x0 + c * cell_m, y0 + r * cell_m)``;
raster cell ``classes[r, c]`` covers ``[x0 + c * raster_cell_m, x0 + (c + 1) * raster_cell_m)`` in x and
likewise in y (rows run along y, row 0 at the south edge).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from offroad_sim.classes import NON_TRAVERSABLE_LUT
from offroad_sim.world.scenario import Scenario

# Confounder kinds and their bit in World.confounder_mask.
CONFOUNDER_BITS: dict[str, int] = {"shadow": 1, "puddle": 2, "mud": 4, "litter": 8}
CONFOUNDER_KINDS: tuple[str, ...] = tuple(CONFOUNDER_BITS)


def kinds_from_mask(mask_bits: int) -> list[str]:
    """Confounder kinds whose bits are set in ``mask_bits``."""
    return [kind for kind, bit in CONFOUNDER_BITS.items() if mask_bits & bit]


@dataclass(frozen=True)
class Pose2:
    """A planar pose: position [m] and heading [rad] (CCW from +x)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class PropPart:
    """One MuJoCo geom of a prop, in world coordinates.

    Attributes:
        shape: ``ellipsoid``, ``capsule``, ``cylinder`` or ``box``.
        class_id: label class of its pixels.
        pos: centre [m].
        size: MuJoCo geom size (ellipsoid radii; capsule/cylinder radius, half-length) [m].
        quat: orientation quaternion (w, x, y, z).
        rgba: colour.
        collidable: whether the vehicle collides with it.
    """

    shape: str
    class_id: int
    pos: tuple[float, float, float]
    size: tuple[float, ...]
    quat: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]
    collidable: bool


@dataclass(frozen=True)
class Prop:
    """A rock, log, tree, bush or grass tuft.

    Attributes:
        kind: ``rock``, ``log``, ``tree``, ``bush`` or ``grass``.
        x, y: ground position [m].
        parts: its geoms.
        footprint: ground polygon (K, 2) [m] of the non-traversable area, or None (traversable).
        footprint_class: class burnt into the occupancy raster inside the footprint.
    """

    kind: str
    x: float
    y: float
    parts: tuple[PropPart, ...]
    footprint: np.ndarray | None
    footprint_class: int


@dataclass(frozen=True)
class Confounder:
    """A ground-truth confounder: something that looks like a hazard but is not one.

    Attributes:
        kind: ``shadow``, ``puddle``, ``mud`` or ``litter``.
        polygon: ground footprint (K, 2) [m].
        s_m: arc length along the trail of its centre [m].
    """

    kind: str
    polygon: np.ndarray
    s_m: float


@dataclass(frozen=True)
class Trail:
    """The trail centre line, sampled every ``ds_m``.

    Attributes:
        points: (N, 2) centre-line points [m].
        s: (N,) arc length [m].
        tangent_yaw: (N,) direction of travel [rad].
        half_width_m: half the nominal width [m].
        rough: (N,) whether the sample lies on a rough segment.
    """

    points: np.ndarray
    s: np.ndarray
    tangent_yaw: np.ndarray
    half_width_m: float
    rough: np.ndarray

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def project(self, x: float, y: float) -> tuple[float, float]:
        """Arc length [m] of the nearest centre-line point and signed lateral offset [m] (left +)."""
        p = np.array([x, y], dtype=float)
        i = int(np.argmin(np.sum((self.points - p) ** 2, axis=1)))
        best: tuple[float, float, float] | None = None
        for j in (i - 1, i):
            if not 0 <= j < len(self.s) - 1:
                continue
            a, ab = self.points[j], self.points[j + 1] - self.points[j]
            t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
            rel = p - (a + t * ab)
            dist = float(np.hypot(*rel))
            if best is None or dist < best[0]:
                unit = ab / max(float(np.hypot(*ab)), 1e-12)
                lateral = float(unit[0] * rel[1] - unit[1] * rel[0])
                best = (dist, float(self.s[j] + t * (self.s[j + 1] - self.s[j])), lateral)
        assert best is not None
        return best[1], best[2]

    def point_at(self, s_m: float) -> tuple[float, float, float]:
        """Centre-line point [m] and tangent yaw [rad] at arc length ``s_m``."""
        s = float(np.clip(s_m, 0.0, self.length_m))
        x = float(np.interp(s, self.s, self.points[:, 0]))
        y = float(np.interp(s, self.s, self.points[:, 1]))
        yaw = float(np.interp(s, self.s, np.unwrap(self.tangent_yaw)))
        return x, y, yaw


@dataclass(frozen=True, eq=False)
class World:
    """Everything that exists in one generated world (pure data, no MuJoCo).

    Attributes:
        scenario: the recipe.
        seed: the seed that picked this world.
        x0, y0: south-west corner of the map [m].
        cell_m: height-vertex spacing [m].
        heights: (nrow, ncol) terrain heights [m].
        raster_cell_m: class-raster cell size [m].
        classes: (R, C) uint8 ground class of the terrain surface (what a camera sees on the ground).
        confounder_mask: (R, C) uint8 bit mask of confounder kinds (CONFOUNDER_BITS); the shadow bit
            is set where a tree shadow lies within reach of the trail.
        shadow: (R, C) bool, ground in the shadow of a tree (exact ray cast towards the sun).
        trail: the trail.
        props: all props.
        confounders: all confounders.
        start: vehicle start pose.
        goal: goal position (x, y) [m].
        goal_s_m: goal arc length along the trail [m].
        sun_dir: (3,) unit direction the sunlight travels (pointing down).
    """

    scenario: Scenario
    seed: int
    x0: float
    y0: float
    cell_m: float
    heights: np.ndarray
    raster_cell_m: float
    classes: np.ndarray
    confounder_mask: np.ndarray
    shadow: np.ndarray
    trail: Trail
    props: tuple[Prop, ...]
    confounders: tuple[Confounder, ...]
    start: Pose2
    goal: tuple[float, float]
    goal_s_m: float
    sun_dir: tuple[float, float, float]

    @property
    def size_x(self) -> float:
        return (self.heights.shape[1] - 1) * self.cell_m

    @property
    def size_y(self) -> float:
        return (self.heights.shape[0] - 1) * self.cell_m

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Terrain height [m], bilinear between the heightfield vertices (as MuJoCo's triangles)."""
        fx = np.clip((np.asarray(x, float) - self.x0) / self.cell_m, 0.0, self.heights.shape[1] - 1.000001)
        fy = np.clip((np.asarray(y, float) - self.y0) / self.cell_m, 0.0, self.heights.shape[0] - 1.000001)
        c = np.floor(fx).astype(int)
        r = np.floor(fy).astype(int)
        tx, ty = fx - c, fy - r
        h = self.heights
        return (
            h[r, c] * (1 - tx) * (1 - ty)
            + h[r, c + 1] * tx * (1 - ty)
            + h[r + 1, c] * (1 - tx) * ty
            + h[r + 1, c + 1] * tx * ty
        )

    def raster_index(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Raster (row, col) of world points, clipped to the map."""
        rows, cols = self.classes.shape
        c = np.clip(np.floor((np.asarray(x) - self.x0) / self.raster_cell_m).astype(np.int64), 0, cols - 1)
        r = np.clip(np.floor((np.asarray(y) - self.y0) / self.raster_cell_m).astype(np.int64), 0, rows - 1)
        return r, c

    def ground_class_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Ground class id of the terrain surface at world points."""
        r, c = self.raster_index(x, y)
        return self.classes[r, c]

    def inside(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """Whether (x, y) lies on the map, ``margin_m`` inside its edge."""
        return (
            self.x0 + margin_m <= x <= self.x0 + self.size_x - margin_m
            and self.y0 + margin_m <= y <= self.y0 + self.size_y - margin_m
        )

    @cached_property
    def occupancy(self) -> np.ndarray:
        """(R, C) uint8 class raster with the footprints of non-traversable props burnt in."""
        out = self.classes.copy()
        for prop in self.props:
            if prop.footprint is not None:
                r, c = polygon_cells(prop.footprint, self)
                out[r, c] = prop.footprint_class
        out.setflags(write=False)
        return out

    @cached_property
    def blocked(self) -> np.ndarray:
        """(R, C) bool: cells a vehicle must not enter (non-traversable ground or prop footprint)."""
        out = NON_TRAVERSABLE_LUT[self.occupancy]
        out.setflags(write=False)
        return out

    def fingerprint(self) -> str:
        """SHA-256 over every array and prop: equal fingerprints mean bit-identical worlds."""
        h = hashlib.sha256()
        h.update(repr(self.scenario.to_dict()).encode())
        t = self.trail
        for arr in (
            self.heights,
            self.classes,
            self.confounder_mask,
            self.shadow,
            t.points,
            t.s,
            t.tangent_yaw,
            t.rough,
        ):
            h.update(np.ascontiguousarray(arr).tobytes())
        for prop in self.props:
            h.update(repr((prop.kind, prop.x, prop.y, prop.parts, prop.footprint_class)).encode())
            if prop.footprint is not None:
                h.update(np.ascontiguousarray(prop.footprint).tobytes())
        for conf in self.confounders:
            h.update(conf.kind.encode())
            h.update(np.ascontiguousarray(conf.polygon).tobytes())
        h.update(repr((self.start, self.goal, self.sun_dir)).encode())
        return h.hexdigest()


def points_in_polygon(px: np.ndarray, py: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of points against a polygon (K, 2); vectorised over points."""
    inside = np.zeros(np.shape(px), dtype=bool)
    xs, ys = polygon[:, 0], polygon[:, 1]
    k = len(polygon)
    for i in range(k):
        x1, y1, x2, y2 = xs[i], ys[i], xs[(i + 1) % k], ys[(i + 1) % k]
        crosses = (y1 > py) != (y2 > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (px < x_cross)
    return inside


def polygon_cells(polygon: np.ndarray, world_or_grid) -> tuple[np.ndarray, np.ndarray]:
    """Raster (rows, cols) of the cells whose centres lie inside ``polygon``.

    ``world_or_grid`` is a World or any object with x0, y0, raster_cell_m and a ``classes`` shape.
    """
    g = world_or_grid
    rows, cols = g.classes.shape
    cell = g.raster_cell_m
    c0 = max(int(np.floor((polygon[:, 0].min() - g.x0) / cell)), 0)
    c1 = min(int(np.ceil((polygon[:, 0].max() - g.x0) / cell)) + 1, cols)
    r0 = max(int(np.floor((polygon[:, 1].min() - g.y0) / cell)), 0)
    r1 = min(int(np.ceil((polygon[:, 1].max() - g.y0) / cell)) + 1, rows)
    if c1 <= c0 or r1 <= r0:
        return np.zeros(0, int), np.zeros(0, int)
    cc, rr = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
    inside = points_in_polygon(g.x0 + (cc + 0.5) * cell, g.y0 + (rr + 0.5) * cell, polygon)
    return rr[inside], cc[inside]


def ellipse_polygon(cx: float, cy: float, a: float, b: float, yaw: float, n: int = 24) -> np.ndarray:
    """Polygon (n, 2) of an ellipse with semi-axes a (along yaw) and b [m]."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ca, sa = np.cos(yaw), np.sin(yaw)
    ex, ey = a * np.cos(t), b * np.sin(t)
    return np.stack([cx + ca * ex - sa * ey, cy + sa * ex + ca * ey], axis=1)
