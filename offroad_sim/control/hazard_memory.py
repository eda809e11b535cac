"""Hazard memory: near-field hazard evidence kept on the ground across frames by dead reckoning.

A single frame's hazard test forgets a rock as soon as it leaves the bottom of the image or its
pixels drop below the confidence gate, and it brakes on a shadow that one frame mislabels. The
memory keeps per-cell evidence in an odometry frame integrated from the measured speed and yaw
rate (what wheel encoders and a gyro give; no global pose is used):

* a cell that holds a hazard cluster in this frame, or has one next to it, gains one unit of
  evidence (capped);
* a cell seen as traversable in this frame, with no non-traversable pixel of any confidence and
  no hazard cluster in or next to it, loses one;
* a cell not seen keeps what it has, so a hazard below the image's near edge is still known;
* frames taken before the vehicle has moved ``min_travel_m`` since the last frame used add nothing:
  at a standstill every frame shows the same view, so repeating it is no new evidence (a vehicle
  waiting in front of a rock that the model, up close, takes for trail keeps waiting).

A hazard counts for braking once its cell holds ``confirm_frames`` units, and keeps counting until
its evidence is gone. A confirmed cell inside the stopping corridor that starts braking the vehicle,
or is seen as a hazard again while it brakes, gets ``max_evidence``, so that releasing the brake
takes ``max_evidence`` views of it free (hysteresis: a real obstacle whose confidence flickers
while the vehicle waits in front of it, or that the model takes for trail in the last close-up
frames before it passes under the image, is not released after a few doubtful frames; released that
way, the pilot drove into rocks at 1-3 m/s on rock_on_trail worlds 600 and 624; given it only when
seen again, a rock confirmed from afar with 3 units and missed close up was released after 3 free
views, 2.8 m before it, on world 1437). Hazards are seen from ``grid_x_max_m`` (15 m) on, far
beyond the stopping corridor, so a real obstacle is confirmed long before the corridor reaches it,
while a label flicker close to the vehicle is not.

No bursts: once a hazard's brake was released, its patch (the braking cells, the remembered hazard
cells linked to them by chains of cells at most ``rebrake_radius_m`` apart, and the cells within
that radius of them) does not brake again for ``rebrake_hold_s`` unless the corridor changed: a
hazard in cells outside the patch brakes at once, and so does a released one that came within the
braking distance ``v^2 / (2 a)`` (``a`` the corridor's braking deceleration), so a real obstacle is
never driven into. Without the hold, a patch of mud whose labels flicker brakes, is released after
``max_evidence`` free views and is confirmed again a few frames later: two braking onsets a
fraction of a second apart. The patch, not only the braking cells: a 2 m mud patch taken for an
obstacle braked the vehicle with its near cells; released, its far cells entered the corridor and
braked again 1 s later (trail_rough world 1415).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.traversability import NearFieldHazard, TraversabilityConfig
from offroad_sim.traversability.hazard import GroundGrid, clustered_cells, in_corridor


@dataclass(frozen=True)
class HazardMemoryConfig:
    """Parameters of ``HazardMemory``.

    Attributes:
        confirm_frames: evidence a cell needs before it counts as a hazard [frames].
        max_evidence: cap on a cell's evidence; a confirmed cell seen free this many times is
            forgotten [frames].
        min_free_hits: fewest traversable pixels in a cell, without any non-traversable pixel, for
            the cell to be seen free this frame [px].
        min_travel_m: travel since the last frame used before a frame adds evidence [m].
        cell_m: side of a memory cell in the odometry frame [m].
        keep_behind_m: cells farther than this behind the rear axle are dropped [m].
        rebrake_hold_s: after a release, the released cells brake again only this much later, or
            within the braking distance [s].
        rebrake_radius_m: hazard cells this close to a released patch (along each axis) belong to
            it [m].
    """

    confirm_frames: int = 3
    max_evidence: int = 6
    min_free_hits: int = 4
    min_travel_m: float = 0.1
    cell_m: float = 0.2
    keep_behind_m: float = 2.0
    rebrake_hold_s: float = 1.0
    rebrake_radius_m: float = 0.4

    def __post_init__(self) -> None:
        if self.confirm_frames < 1:
            raise ValueError(f"confirm_frames must be >= 1, got {self.confirm_frames}")
        if self.max_evidence < self.confirm_frames:
            raise ValueError("max_evidence must be at least confirm_frames")
        if self.rebrake_hold_s < 0.0:
            raise ValueError(f"rebrake_hold_s must be >= 0, got {self.rebrake_hold_s}")
        if self.cell_m <= 0.0:
            raise ValueError(f"cell_m must be positive, got {self.cell_m}")
        if self.rebrake_radius_m < 0.0:
            raise ValueError(f"rebrake_radius_m must be >= 0, got {self.rebrake_radius_m}")


DEFAULT_HAZARD_MEMORY = HazardMemoryConfig()


_CODE_OFFSET = 1 << 20  # cell indices are stored as (kx + OFFSET) * BASE + (ky + OFFSET)
_CODE_BASE = 1 << 21


def _square(radius: int) -> np.ndarray:
    """Code offsets of the cells within ``radius`` cells along each axis."""
    steps = range(-radius, radius + 1)
    return np.array([dx * _CODE_BASE + dy for dx in steps for dy in steps], dtype=np.int64)


_NEIGHBOURS = _square(1)


class HazardMemory:
    """Hazard evidence on the ground, carried between frames by dead reckoning.

    A cell's evidence counts the frames in which it or one of its eight neighbours held a hazard
    cluster, so a hazard whose cell index jitters by one between frames (pixel and cell
    quantisation) still gains one unit per frame. Only cells that held a cluster themselves brake.

    Args:
        config: memory parameters.
        dt_s: time between frames [s].
    """

    def __init__(self, config: HazardMemoryConfig = DEFAULT_HAZARD_MEMORY, dt_s: float = 0.1) -> None:
        if dt_s <= 0.0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        self.config = config
        self.dt_s = dt_s
        self._release_square = _square(math.floor(config.rebrake_radius_m / config.cell_m + 1e-9))
        self.reset()

    def reset(self) -> None:
        """Forgets all evidence and puts the odometry frame on the vehicle."""
        self.pose = np.zeros(3)  # odometry-frame x [m], y [m], yaw [rad] of the rear axle
        self._codes = np.zeros(0, dtype=np.int64)  # sorted cell codes
        self._evidence = np.zeros(0, dtype=np.int64)  # frames with a cluster in the neighbourhood
        self._hit = np.zeros(0, dtype=bool)  # the cell itself held a cluster
        self._confirmed = np.zeros(0, dtype=bool)  # reached confirm_frames since it was last empty
        self._last_speed: float | None = None
        self.odometer_m = 0.0  # distance travelled since reset [m]
        self._used_at_m: float | None = None  # odometer at the last frame that added evidence [m]
        self.clock_s = 0.0  # time since reset [s]
        self._braking_codes = np.zeros(0, dtype=np.int64)  # cells that held the brake at the last frame
        self._released_codes = np.zeros(0, dtype=np.int64)  # cells (and neighbours) of the last release
        self._released_at_s = -math.inf
        self.held = False  # the last frame's hazard was held back by the re-brake hold

    @property
    def cells(self) -> int:
        """Number of cells holding evidence."""
        return len(self._codes)

    def remembered_m(self) -> np.ndarray:
        """(N, 4) vehicle-frame x [m], y [m], evidence and confirmed flag (1/0) of the cells that held
        a hazard cluster."""
        x, y = self._cells_in_vehicle_frame(self._codes[self._hit])
        return np.stack([x, y, self._evidence[self._hit], self._confirmed[self._hit]], axis=1)

    def _advance(self, speed_mps: float, yaw_rate_rps: float) -> None:
        """Integrates the motion since the last frame (mean speed, constant yaw rate)."""
        if self._last_speed is None:
            self._last_speed = speed_mps
            return
        ds = 0.5 * (self._last_speed + speed_mps) * self.dt_s
        dyaw = yaw_rate_rps * self.dt_s
        x, y, yaw = self.pose
        mid = yaw + 0.5 * dyaw
        self.pose = np.array([x + ds * math.cos(mid), y + ds * math.sin(mid), yaw + dyaw])
        self.odometer_m += abs(ds)
        self._last_speed = speed_mps

    def _grid_codes(self, grid: GroundGrid, mask: np.ndarray) -> np.ndarray:
        """Sorted unique codes of the memory cells under the centres of the grid cells in ``mask``."""
        ix, iy = np.nonzero(mask)
        x = grid.x_min_m + (ix + 0.5) * grid.cell_m
        y = grid.y_min_m + (iy + 0.5) * grid.cell_m
        px, py, yaw = self.pose
        c, s = math.cos(yaw), math.sin(yaw)
        cell = self.config.cell_m
        kx = np.floor((px + c * x - s * y) / cell).astype(np.int64)
        ky = np.floor((py + s * x + c * y) / cell).astype(np.int64)
        return np.unique((kx + _CODE_OFFSET) * _CODE_BASE + (ky + _CODE_OFFSET))

    def _cells_in_vehicle_frame(self, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle-frame x, y [m] of the centres of the cells with these codes."""
        cell = self.config.cell_m
        ox = (codes // _CODE_BASE - _CODE_OFFSET + 0.5) * cell
        oy = (codes % _CODE_BASE - _CODE_OFFSET + 0.5) * cell
        px, py, yaw = self.pose
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = ox - px, oy - py
        return c * dx + s * dy, -s * dx + c * dy

    def update(
        self,
        hazard: NearFieldHazard,
        speed_mps: float,
        yaw_rate_rps: float,
        config: TraversabilityConfig,
    ) -> NearFieldHazard:
        """Adds this frame's evidence and returns the remembered hazard in this frame's corridor.

        Args:
            hazard: this frame's hazard test (its grid holds the frame's pixel counts, its corridor
                length is the one to test).
            speed_mps: measured speed at this frame [m/s].
            yaw_rate_rps: measured yaw rate over the last step [rad/s], positive = left.
            config: the traversability settings that built the grid.
        """
        hit = self.accumulate(hazard.grid, speed_mps, yaw_rate_rps, config)
        return self._corridor_hazard(hazard, config, speed_mps, hits_now=hit, yaw_rate_rps=yaw_rate_rps)

    def accumulate(
        self, grid: GroundGrid, speed_mps: float, yaw_rate_rps: float, config: TraversabilityConfig
    ) -> np.ndarray | None:
        """Moves the odometry frame and adds this frame's evidence, without the corridor test (the
        part of :meth:`update` that is a map of the ground, not a decision). Returns the codes of
        the cells that held a hazard cluster in this frame, or None for a frame that added nothing
        (taken before the vehicle moved ``min_travel_m``)."""
        cfg = self.config
        self._advance(float(speed_mps), float(yaw_rate_rps))
        self.clock_s += self.dt_s
        if self._used_at_m is not None and self.odometer_m - self._used_at_m < cfg.min_travel_m:
            return None
        self._used_at_m = self.odometer_m
        blocked = clustered_cells(grid.non_traversable, config)  # the whole grid, not only the corridor
        hit = self._grid_codes(grid, blocked)
        near = np.unique((hit[:, None] + _NEIGHBOURS[None, :]).ravel())
        seen_free = (
            (grid.traversable >= cfg.min_free_hits) & (grid.non_traversable == 0) & (grid.unconfident == 0)
        )
        free = np.setdiff1d(self._grid_codes(grid, seen_free), near)

        codes = np.union1d(self._codes, near)
        evidence = np.zeros(len(codes), dtype=np.int64)
        is_hit = np.zeros(len(codes), dtype=bool)
        confirmed = np.zeros(len(codes), dtype=bool)
        old = np.searchsorted(codes, self._codes)
        evidence[old] = self._evidence
        is_hit[old] = self._hit
        confirmed[old] = self._confirmed
        evidence[np.searchsorted(codes, near)] += 1
        is_hit[np.searchsorted(codes, hit)] = True
        known_free = free[np.isin(free, codes, assume_unique=True)]
        evidence[np.searchsorted(codes, known_free)] -= 1
        x, _ = self._cells_in_vehicle_frame(codes)
        keep = (evidence > 0) & (x >= -cfg.keep_behind_m)
        self._codes = codes[keep]
        self._evidence = np.minimum(evidence[keep], cfg.max_evidence)
        self._hit = is_hit[keep]
        self._confirmed = confirmed[keep] | (self._hit & (self._evidence >= cfg.confirm_frames))
        return hit

    def _corridor_hazard(
        self,
        hazard: NearFieldHazard,
        config: TraversabilityConfig,
        speed_mps: float,
        hits_now: np.ndarray | None = None,
        yaw_rate_rps: float = 0.0,
    ) -> NearFieldHazard:
        """The nearest confirmed cell inside this frame's corridor, less the released cells within
        ``rebrake_hold_s`` of their release (unless within the braking distance). The braking cells
        that did not brake at the last frame, and those that hold one of this frame's hazard
        clusters (codes ``hits_now``), get ``max_evidence``: only that many free views release
        them."""
        result = self._corridor_test(hazard, config, speed_mps, hits_now, yaw_rate_rps)
        braking = self._braking_codes
        if not result.detected and len(braking):  # released this frame
            patch = _connected(braking, self._codes[self._hit], self._release_square)
            released = np.unique((patch[:, None] + self._release_square[None, :]).ravel())
            if self._in_hold():
                released = np.union1d(released, self._released_codes)
            self._released_codes, self._released_at_s = released, self.clock_s
            self._braking_codes = np.zeros(0, dtype=np.int64)
        return result

    def _in_hold(self) -> bool:
        """Whether the last release was at most ``rebrake_hold_s`` ago (the scorer's burst window
        includes its end)."""
        return self.clock_s - self._released_at_s <= self.config.rebrake_hold_s + 1e-9

    def _corridor_test(
        self, hazard: NearFieldHazard, config: TraversabilityConfig, speed_mps: float, hits_now,
        yaw_rate_rps: float = 0.0,
    ) -> NearFieldHazard:  # fmt: skip
        cfg = self.config
        self.held = False
        x, y = self._cells_in_vehicle_frame(self._codes[self._confirmed])
        corridor = config.corridor
        front = corridor.front_offset_m
        inside, x = in_corridor(
            x,
            y,
            hazard.corridor_length_m,
            config,
            float(speed_mps),
            float(yaw_rate_rps),
            near_slack_m=cfg.cell_m,
        )
        if not np.any(inside):
            return _replace(hazard, math.inf)
        index = np.flatnonzero(self._confirmed)[inside]
        codes, distance = self._codes[index], np.maximum(x[inside] - front, 0.0)
        if self._in_hold():
            v = max(float(speed_mps), 0.0)
            reach = v * v / (2.0 * corridor.brake_decel_mps2)
            fresh = ~np.isin(codes, self._released_codes) | (distance <= reach)
            if not np.any(fresh):
                self.held = True
                return _replace(hazard, math.inf)
            index, codes, distance = index[fresh], codes[fresh], distance[fresh]
        renewed = ~np.isin(codes, self._braking_codes)
        if hits_now is not None:
            renewed |= np.isin(codes, hits_now)
        self._evidence[index[renewed]] = cfg.max_evidence
        self._braking_codes = codes
        return _replace(hazard, float(np.min(distance)))


def _connected(seeds: np.ndarray, codes: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Sorted codes of ``seeds`` and of the cells among ``codes`` linked to them by chains of cells
    each within ``offsets`` (code offsets) of the last."""
    patch = frontier = np.unique(seeds)
    while len(frontier):
        near = np.unique((frontier[:, None] + offsets[None, :]).ravel())
        frontier = np.setdiff1d(codes[np.isin(codes, near)], patch)
        patch = np.union1d(patch, frontier)
    return patch


def _replace(hazard: NearFieldHazard, distance_m: float) -> NearFieldHazard:
    return NearFieldHazard(
        detected=math.isfinite(distance_m),
        distance_m=distance_m,
        corridor_length_m=hazard.corridor_length_m,
        grid=hazard.grid,
    )
