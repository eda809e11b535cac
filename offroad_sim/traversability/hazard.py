"""Near-field hazard: non-traversable pixels on a local ground grid inside the stopping corridor."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from offroad_sim.classes import NON_TRAVERSABLE_LUT, SKY, TRAVERSABLE_LUT
from offroad_sim.geometry import CameraSpec
from offroad_sim.traversability.config import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.labels import as_label_map, class_mask
from offroad_sim.traversability.path import TRAIL_LUT


@dataclass(frozen=True, eq=False)
class GroundGrid:
    """Pixel hits per ground cell in the vehicle frame (x forward, y left, origin under the rear axle).

    Cell ``[ix, iy]`` covers ``x in x_min_m + cell_m * [ix, ix + 1)`` and
    ``y in y_min_m + cell_m * [iy, iy + 1)``; ``iy`` grows to the left.

    Attributes:
        cell_m: cell side [m].
        x_min_m: near edge of the grid [m].
        y_min_m: right edge of the grid (most negative y) [m].
        non_traversable: (nx, ny) int counts of non-traversable pixels (confident ones only when a
            confidence threshold applies).
        traversable: (nx, ny) int counts of traversable pixels.
        unconfident: (nx, ny) int counts of non-traversable pixels left out of ``non_traversable``
            for their low confidence (zeros without a confidence threshold).
        raised: (nx, ny) int counts of the pixels in ``non_traversable`` that are there because they
            rise from the ground (:func:`raised_pixels`), not for their label; None without depth.
    """

    cell_m: float
    x_min_m: float
    y_min_m: float
    non_traversable: np.ndarray
    traversable: np.ndarray
    unconfident: np.ndarray
    raised: np.ndarray | None = None

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid [m]."""
        nx, ny = self.non_traversable.shape
        return (
            self.x_min_m,
            self.x_min_m + nx * self.cell_m,
            self.y_min_m,
            self.y_min_m + ny * self.cell_m,
        )


@dataclass(frozen=True, eq=False)
class NearFieldHazard:
    """Outcome of the near-field hazard test.

    Attributes:
        detected: True when a hazard cell lies inside the stopping corridor.
        distance_m: distance ahead of the front bumper [m] of the nearest non-traversable pixel in a
            hazard cell; ``inf`` when nothing was detected.
        corridor_length_m: corridor length used, ahead of the front bumper [m].
        grid: the local ground grid.
    """

    detected: bool
    distance_m: float
    corridor_length_m: float
    grid: GroundGrid


@lru_cache(maxsize=16)
def _pixel_geometry(camera: CameraSpec) -> tuple[np.ndarray, ...]:
    """Raveled float32 per-pixel ray x, y, z components (vehicle frame, unit camera z) and flat-ground x, y [m].

    Flat-ground coordinates are NaN above the horizon.
    """
    rows, cols = np.mgrid[0 : camera.height, 0 : camera.width]
    ground = camera.ground_points(rows.ravel() + 0.5, cols.ravel() + 0.5)
    rays = camera.rays_vehicle.reshape(-1, 3)
    arrays = tuple(
        np.ascontiguousarray(a, dtype=np.float32)
        for a in (rays[:, 0], rays[:, 1], rays[:, 2], ground[:, 0], ground[:, 1])
    )
    for a in arrays:
        a.setflags(write=False)
    return arrays


_TRAIL_OR_BLOCKED_LUT = TRAIL_LUT | NON_TRAVERSABLE_LUT


def clustered_cells(hits: np.ndarray, config: TraversabilityConfig = DEFAULT_CONFIG) -> np.ndarray:
    """(nx, ny) bool: cells with a hit whose neighbourhood (``hazard_cluster_cells``) holds at least
    ``min_hazard_hits`` hits, from (nx, ny) counts of non-traversable pixels per cell."""
    hits = hits.astype(np.float32, copy=False)
    k = 2 * config.hazard_cluster_cells + 1
    cluster = cv2.boxFilter(hits, -1, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return (hits > 0.0) & (cluster >= config.min_hazard_hits)


def hazard_pixels(labels: np.ndarray, config: TraversabilityConfig = DEFAULT_CONFIG) -> np.ndarray:
    """H x W bool: non-traversable pixels with ``hazard_erode_px`` non-traversable pixels below them.

    The bottom rows of each region, which a segmenter spills onto the ground in front of an object,
    drop out (and so do the image's last rows)."""
    blocked = NON_TRAVERSABLE_LUT[as_label_map(labels)]
    k = config.hazard_erode_px
    if k == 0:
        return blocked
    kept = blocked.copy()
    for shift in range(1, k + 1):
        kept[:-shift] &= blocked[shift:]
        kept[-shift:] = False
    return kept


def raised_pixels(
    labels: np.ndarray,
    points: np.ndarray,
    valid: np.ndarray,
    config: TraversabilityConfig = DEFAULT_CONFIG,
    *,
    lut: np.ndarray = TRAIL_LUT,
    min_rise_m: np.ndarray | None = None,
    run_slack_m: np.ndarray | None = None,
) -> np.ndarray:
    """H x W bool: pixels of the classes in ``lut`` (default: trail) on the face of something that
    rises from the ground.

    A pixel is raised when, for some k in 1..``obstacle_max_rows``, its point stands at least
    ``obstacle_min_rise_m`` over the point of the pixel k rows below it and the rise exceeds
    ``obstacle_min_slope`` times the horizontal distance between the two (a positive-obstacle test
    on point pairs, as in stereo obstacle detection). Terrain, however hilly, rises gently; a
    shadow, mud or a puddle does not rise at all. So this catches an object the segmenter labelled
    trail and never a flat confounder.

    Args:
        labels: H x W label ids.
        points: H x W x 3 points (x forward, y left, z up) in the vehicle frame [m].
        valid: H x W bool, pixels whose point is known.
        config: ``obstacle_min_rise_m`` (0: nothing is raised), slope and rows.
        lut: 256 bools by label id, the classes tested.
        min_rise_m: optional H x W rise each pixel must clear instead of ``obstacle_min_rise_m``
            (at least that; larger where the depth is noisy) [m].
        run_slack_m: optional H x W horizontal distance added to each pair's run before the slope
            test [m]: depth noise along the ray moves two points together or apart, and a flat
            pair whose run it shrank would pass for a steep face.
    """
    labels = as_label_map(labels)
    raised = np.zeros(labels.shape, dtype=bool)
    if config.obstacle_min_rise_m <= 0.0:
        return raised
    candidate = lut[labels] & valid
    rows = np.flatnonzero(candidate.any(axis=1))
    if len(rows) == 0:
        return raised
    # Only the rows with candidates, and the rows below them where their feet can be.
    h, k_max = labels.shape[0], min(config.obstacle_max_rows, labels.shape[0] - 1)
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    x, y, z = (np.ascontiguousarray(points[r0 : min(h, r1 + k_max), :, i]) for i in range(3))
    foot_ok, cand, out = valid[r0 : min(h, r1 + k_max)], candidate[r0:r1], raised[r0:r1]
    slope2 = config.obstacle_min_slope**2
    need = config.obstacle_min_rise_m if min_rise_m is None else min_rise_m[r0:r1]
    slack = None if run_slack_m is None else run_slack_m[r0:r1]
    for k in range(1, k_max + 1):
        n = min(r1 - r0, len(z) - k)
        if n <= 0:
            break
        rise = z[:n] - z[k : k + n]
        dx, dy = x[:n] - x[k : k + n], y[:n] - y[k : k + n]
        with np.errstate(invalid="ignore"):  # rise >= min_rise > 0, so squaring keeps the order
            if slack is None:
                steep = rise * rise > slope2 * (dx * dx + dy * dy)
            else:
                run = np.sqrt(dx * dx + dy * dy) + slack[:n]
                steep = rise * rise > slope2 * (run * run)
            face = (rise >= (need if min_rise_m is None else need[:n])) & steep
        out[:n] |= face & cand[:n] & foot_ok[k : k + n]
    return raised


def near_field_hazard(
    labels: np.ndarray,
    camera: CameraSpec,
    *,
    speed_mps: float = 0.0,
    depth: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    config: TraversabilityConfig = DEFAULT_CONFIG,
    yaw_rate_rps: float = 0.0,
) -> NearFieldHazard:
    """Bins labelled pixels on the ground and tests the stopping corridor for non-traversable hits.

    Pixels are placed with ``camera.backproject`` when ``depth`` (planar, metres) is given, else on
    the flat ground (``camera.ground_points``). Sky pixels, pixels with depth outside
    (0, ``far_limit_m``), points higher than ``clearance_height_m`` (with depth) and pixels off the grid
    are skipped. Non-traversable pixels count as in :func:`hazard_pixels`; with depth, so do the
    trail-labelled pixels of :func:`raised_pixels` (whatever their confidence), and with
    ``hazard_needs_rise`` a non-traversable pixel counts only if it rises too. A cell is a hazard when it
    holds a non-traversable pixel inside the corridor (``hazard_side_margin_m`` inside its sides) and its neighbourhood (``hazard_cluster_cells``) holds
    at least ``min_hazard_hits`` of them. Corridor parts beyond ``grid_x_max_m`` are not seen.
    With ``latency_s`` the corridor is the one of the pose the command will act at (see
    :func:`in_corridor`).

    Args:
        labels: H x W label ids, H x W = camera image size.
        camera: the camera that saw the labels.
        speed_mps: current speed [m/s], sets the corridor length.
        depth: optional H x W planar depth [m].
        confidence: optional H x W confidence in [0, 1], see ``hazard_min_confidence``.
        config: grid, limits and the corridor.
        yaw_rate_rps: measured yaw rate [rad/s], positive = left (only with ``latency_s``: the arc
            driven before the command acts).
    """
    flat_labels = as_label_map(labels).ravel()
    ray_x, ray_y, ray_z, ground_x, ground_y = _pixel_geometry(camera)
    if depth is None:
        x, y = ground_x, ground_y
        valid = flat_labels != SKY
    else:
        d = depth.ravel().astype(np.float32, copy=False)
        x = camera.forward_m + ray_x * d
        y = ray_y * d
        z = camera.height_m + ray_z * d
        # Points above the vehicle's clearance (tree canopies over the trail) block nothing.
        valid = (flat_labels != SKY) & (d > 0.0) & (d < config.far_limit_m) & (z < config.clearance_height_m)
        shape = np.shape(labels)[:2]
        min_rise = run_slack = None
        if config.depth_sigma_per_m2 > 0.0:  # a rise must clear the height noise of two points at this range
            with np.errstate(invalid="ignore"):
                sigma_pair = np.float32(math.sqrt(2.0) * config.depth_sigma_per_m2) * d * d
                min_rise = np.maximum(
                    np.float32(config.obstacle_min_rise_m),
                    np.float32(config.rise_sigmas) * sigma_pair * np.abs(ray_z),
                )
                run_sigmas = np.float32(config.run_sigmas)
                if config.trail_run_sigmas > config.run_sigmas:  # more on the trail-labelled pixels
                    run_sigmas = np.where(
                        TRAIL_LUT[flat_labels], np.float32(config.trail_run_sigmas), run_sigmas
                    )
                if np.any(run_sigmas > 0.0):  # and the slope test the run noise of the pair
                    run_slack = (run_sigmas * sigma_pair * np.hypot(ray_x, ray_y)).reshape(shape)
            min_rise = min_rise.reshape(shape)
        # With hazard_needs_rise the test also decides on the pixels labelled non-traversable.
        raised = raised_pixels(
            labels,
            np.stack([x, y, z], axis=-1).reshape(*shape, 3),
            valid.reshape(shape),
            config,
            lut=_TRAIL_OR_BLOCKED_LUT if config.hazard_needs_rise else TRAIL_LUT,
            min_rise_m=min_rise,
            run_slack_m=run_slack,
        )

    nx = math.ceil(config.grid_x_max_m / config.grid_cell_m - 1e-9)
    ny = math.ceil(2.0 * config.grid_y_half_m / config.grid_cell_m - 1e-9)
    with np.errstate(invalid="ignore"):
        grid_x = x * (1.0 / config.grid_cell_m)
        grid_y = (y + config.grid_y_half_m) * (1.0 / config.grid_cell_m)
        on_grid = np.flatnonzero(valid & (grid_x >= 0.0) & (grid_x < nx) & (grid_y >= 0.0) & (grid_y < ny))
    cell = grid_x[on_grid].astype(np.intp) * ny + grid_y[on_grid].astype(np.intp)
    x, y, point_labels = x[on_grid], y[on_grid], flat_labels[on_grid]

    blocked = hazard_pixels(labels, config).ravel()[on_grid]
    unconfident = np.zeros_like(blocked)
    if confidence is not None and config.hazard_min_confidence > 0.0:
        unconfident = blocked & (confidence.ravel()[on_grid] < config.hazard_min_confidence)
        blocked &= ~unconfident
    rises = None
    if depth is not None:
        raised_here = raised.ravel()[on_grid]
        if config.hazard_needs_rise:  # a flat region labelled obstacle brakes for nothing
            blocked &= raised_here
            raised_here &= class_mask(point_labels, TRAIL_LUT)
        rises = raised_here & ~blocked
        blocked |= rises
    free = class_mask(point_labels, TRAVERSABLE_LUT) & ~blocked
    grid = GroundGrid(
        cell_m=config.grid_cell_m,
        x_min_m=0.0,
        y_min_m=-config.grid_y_half_m,
        non_traversable=np.bincount(cell[blocked], minlength=nx * ny).reshape(nx, ny),
        traversable=np.bincount(cell[free], minlength=nx * ny).reshape(nx, ny),
        unconfident=np.bincount(cell[unconfident], minlength=nx * ny).reshape(nx, ny),
        raised=None if rises is None else np.bincount(cell[rises], minlength=nx * ny).reshape(nx, ny),
    )

    length = config.corridor.length_m(speed_mps)
    inside, x_acting = in_corridor(x, y, length, config, speed_mps, yaw_rate_rps)
    inside &= blocked
    corridor_cells = cell[inside]
    hits = np.bincount(corridor_cells, minlength=nx * ny).reshape(nx, ny)
    hazard_cells = clustered_cells(hits, config).ravel()
    in_hazard = hazard_cells[corridor_cells]
    if not np.any(in_hazard):
        return NearFieldHazard(detected=False, distance_m=math.inf, corridor_length_m=length, grid=grid)
    nearest = float(np.min(x_acting[inside][in_hazard]))
    return NearFieldHazard(
        detected=True, distance_m=max(0.0, nearest - config.corridor.front_offset_m), corridor_length_m=length,
        grid=grid,
    )  # fmt: skip


def acting_pose(speed_mps: float, yaw_rate_rps: float, latency_s: float) -> tuple[float, float, float]:
    """Where the vehicle will be when a command computed now acts: (x, y, yaw) in the current
    vehicle frame [m, m, rad], driving on at ``speed_mps`` and ``yaw_rate_rps`` for ``latency_s``
    (a circular arc)."""
    v, yaw = max(0.0, speed_mps) * latency_s, yaw_rate_rps * latency_s
    if abs(yaw) < 1e-9:
        return v, 0.0, 0.0
    radius = v / yaw
    return radius * math.sin(yaw), radius * (1.0 - math.cos(yaw)), yaw


def in_corridor(
    x: np.ndarray,
    y: np.ndarray,
    length_m: float,
    config: TraversabilityConfig,
    speed_mps: float = 0.0,
    yaw_rate_rps: float = 0.0,
    near_slack_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Which points (vehicle frame [m]) the stopping corridor holds, and their forward coordinate in
    the frame the corridor is tested in [m] (less ``corridor.front_offset_m``: the distance ahead of
    the bumper).

    The corridor is ``length_m`` long ahead of the bumper, ``hazard_margin_m`` short of its end and
    ``hazard_side_margin_m`` inside its sides. With ``latency_s``, it is the corridor of the pose the
    vehicle will have when this frame's command acts (:func:`acting_pose`: on its current arc, so
    on a bend it follows the bend instead of running straight off it), reaching back to the
    current bumper (what lies in between is driven over before any command acts) and ending
    where the current pose's corridor ends (its reaction time budgets the latency); distances are
    from the bumper at the acting pose. ``near_slack_m`` lets points that far behind the bumper in.
    """
    corridor = config.corridor
    front = corridor.front_offset_m
    half_width = corridor.half_width_m - config.hazard_side_margin_m
    back = 0.0
    if config.latency_s > 0.0:
        dx, dy, yaw = acting_pose(speed_mps, yaw_rate_rps, config.latency_s)
        c, s = math.cos(yaw), math.sin(yaw)
        x, y = c * (x - dx) + s * (y - dy), c * (y - dy) - s * (x - dx)
        back = max(0.0, speed_mps) * config.latency_s
    far_end = front + max(length_m - config.hazard_margin_m - back, 0.0)
    inside = (np.abs(y) <= half_width) & (x >= front - back - near_slack_m) & (x <= far_end)
    return inside, x
