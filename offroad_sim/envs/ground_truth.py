"""Ground-truth queries on a World for a vehicle pose: the stopping corridor and the footprint.

Pure numpy. The corridor rule lives in ``offroad_sim.vehicle.StoppingCorridor``; this module only
samples the world's rasters inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.vehicle import CORRIDOR, VEHICLE, StoppingCorridor
from offroad_sim.world.types import CONFOUNDER_BITS, World

SAMPLE_M = 0.1  # spacing of the corridor's sample points [m]
MAX_CORRIDOR_M = 30.0  # longest corridor sampled [m]


@dataclass(frozen=True)
class CorridorStatus:
    """What lies in the stopping corridor ahead of the vehicle (ground truth).

    Attributes:
        hazard: an obstacle or non-traversable ground lies inside it.
        hazard_distance_m: from the front bumper to the nearest such cell [m] (inf if none).
        length_m: corridor length used [m].
        confounders: confounder kinds inside it, nearest first.
    """

    hazard: bool
    hazard_distance_m: float
    length_m: float
    confounders: tuple[str, ...]


def first_blocked_m(world: World, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, lateral: np.ndarray,
                    step_m: float) -> float:  # fmt: skip
    """Along a centre line sampled every ``step_m`` [m] at ``(x, y)`` with heading ``yaw`` [m, rad],
    the distance to the first cross-section (points ``lateral`` [m] to its left) that holds a blocked
    cell [m]; inf if none."""
    wx = x[:, None] - np.sin(yaw)[:, None] * lateral[None, :]
    wy = y[:, None] + np.cos(yaw)[:, None] * lateral[None, :]
    r, c = world.raster_index(wx, wy)
    rows = np.flatnonzero(world.blocked[r, c].any(axis=1))
    return float(rows[0] * step_m) if len(rows) else math.inf


class GroundTruth:
    """Samples a world's ``blocked`` and ``confounder_mask`` rasters around a vehicle pose."""

    def __init__(self, world: World, corridor: StoppingCorridor = CORRIDOR) -> None:
        self.world = world
        self.corridor = corridor
        hw = corridor.half_width_m
        xs = corridor.front_offset_m + np.arange(0.0, MAX_CORRIDOR_M + SAMPLE_M / 2, SAMPLE_M)
        ys = np.arange(-hw, hw + SAMPLE_M / 2, SAMPLE_M)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")  # rows: distance ahead, columns: lateral
        self._cx, self._cy = gx, gy
        rear = -(VEHICLE.length_m - VEHICLE.wheelbase_m) / 2
        front = corridor.front_offset_m
        half = VEHICLE.width_m / 2
        fx, fy = np.meshgrid(np.linspace(rear, front, 9), np.linspace(-half, half, 5), indexing="ij")
        self._fx, self._fy = fx.ravel(), fy.ravel()

    def _to_world(self, x: float, y: float, yaw: float, lx: np.ndarray, ly: np.ndarray):
        c, s = math.cos(yaw), math.sin(yaw)
        return x + c * lx - s * ly, y + s * lx + c * ly

    def corridor_status(
        self, x: float, y: float, yaw: float, speed_mps: float, length_m: float | None = None
    ) -> CorridorStatus:
        """The corridor at pose (x, y, yaw) [m, rad] and speed [m/s]; ``length_m`` [m] replaces the
        stopping length of that speed (at most ``MAX_CORRIDOR_M``)."""
        length = min(self.corridor.length_m(speed_mps) if length_m is None else length_m, MAX_CORRIDOR_M)
        n = int(math.floor(length / SAMPLE_M + 1e-9)) + 1
        wx, wy = self._to_world(x, y, yaw, self._cx[:n], self._cy[:n])
        r, c = self.world.raster_index(wx, wy)
        blocked = self.world.blocked[r, c]
        rows = np.flatnonzero(blocked.any(axis=1))
        distance = float(rows[0] * SAMPLE_M) if len(rows) else math.inf
        bits = self.world.confounder_mask[r, c]
        first: dict[str, int] = {}
        for kind, bit in CONFOUNDER_BITS.items():
            hit = np.flatnonzero(((bits & bit) > 0).any(axis=1))
            if len(hit):
                first[kind] = int(hit[0])
        kinds = sorted(first, key=first.get)
        return CorridorStatus(bool(len(rows)), distance, length, tuple(kinds))

    def driven_hazard_distance(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, length_m: float) -> float:
        """The corridor along a driven path instead of the straight one: from the front bumper of
        the first of the poses ``(x, y, yaw)`` [m, rad] (the rear axle's, in driving order), the strip
        the bumper sweeps (the corridor's width) as the vehicle follows them, continued straight
        along the last heading; the distance along it to the nearest blocked cell within
        ``length_m`` [m] (at most ``MAX_CORRIDOR_M``), inf if none."""
        length = min(float(length_m), MAX_CORRIDOR_M)
        yaw = np.unwrap(np.asarray(yaw, float))
        front = self.corridor.front_offset_m
        bx = np.asarray(x, float) + front * np.cos(yaw)
        by = np.asarray(y, float) + front * np.sin(yaw)
        seg = np.hypot(np.diff(bx), np.diff(by))
        moved = np.concatenate([[True], seg > 1e-6])  # poses where the bumper stood still add nothing
        s = np.concatenate([[0.0], np.cumsum(seg)])[moved]  # the bumper track's arc length [m]
        bx, by, yaw = bx[moved], by[moved], yaw[moved]
        n = min(int(np.searchsorted(s, length)) + 1, len(s))  # up to the first pose at or past length
        bx, by, yaw, s = bx[:n], by[:n], yaw[:n], s[:n]
        at = np.arange(0.0, length + SAMPLE_M / 2, SAMPLE_M)
        on = at <= s[-1]
        px, py, pyaw = np.interp(at[on], s, bx), np.interp(at[on], s, by), np.interp(at[on], s, yaw)
        rest = at[~on] - s[-1]  # beyond the last pose: straight on
        px = np.concatenate([px, bx[-1] + rest * math.cos(yaw[-1])])
        py = np.concatenate([py, by[-1] + rest * math.sin(yaw[-1])])
        pyaw = np.concatenate([pyaw, np.full(len(rest), yaw[-1])])
        return first_blocked_m(
            self.world, px, py, pyaw, self._cy[0], SAMPLE_M
        )  # the corridor's cross-section

    def footprint_blocked(self, x: float, y: float, yaw: float) -> bool:
        """Whether any part of the vehicle's ground footprint stands on a blocked cell."""
        wx, wy = self._to_world(x, y, yaw, self._fx, self._fy)
        r, c = self.world.raster_index(wx, wy)
        return bool(self.world.blocked[r, c].any())
