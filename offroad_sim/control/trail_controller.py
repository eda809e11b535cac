"""A deterministic, stateless trail follower: pure pursuit on the path, a gentle speed loop, hard brakes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.classes import GRASS, PUDDLE, ROUGH_TRAIL
from offroad_sim.traversability import TraversabilityEstimate
from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD, CORRIDOR, VEHICLE, VehicleSpec


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of ``TrailController``."""

    # Look-ahead L = clip(k * v + L0, L_min, L_max), measured from the rear axle.
    lookahead_gain_s: float = 0.6  # k: look-ahead growth with speed [s]
    lookahead_base_m: float = 3.0  # L0: look-ahead at standstill before clipping [m]
    lookahead_min_m: float = 4.0  # L_min: shortest look-ahead [m]
    lookahead_max_m: float = 10.0  # L_max: longest look-ahead [m]
    # Fallback without a path: front-wheel angle per image heading angle (image-right = steer right).
    heading_steer_gain: float = 0.8  # [rad/rad]
    # Target speed.
    cruise_speed_mps: float = 5.0  # target on straight smooth trail [m/s]
    lateral_accel_mps2: float = 2.0  # a_lat: curve limit v <= sqrt(a_lat / |kappa|) [m/s^2]
    rough_speed_factor: float = 0.75  # target scale when the near path is all rough trail [-]
    puddle_speed_factor: float = 0.5  # target scale when the near path is all puddle [-]
    grass_speed_factor: float = 0.6  # target scale when the near path is all grass [-]
    no_path_speed_factor: float = 0.5  # target scale when steering on the heading or blind [-]
    # Speed loop: throttle = ff * target + kp * (target - v) below the target.
    speed_gain_per_mps: float = 0.3  # kp: throttle per m/s of speed deficit [1/(m/s)]
    throttle_ff_per_mps: float = 1.0 / VEHICLE.max_speed_mps  # ff: throttle per m/s of target [1/(m/s)]
    # Above the target: coast (0) up to the margin, then brake lightly, never a braking onset.
    coast_margin_mps: float = 0.5  # overspeed that is only coasted off [m/s]
    light_brake_gain_per_mps: float = 0.05  # brake per m/s of overspeed beyond the margin [1/(m/s)]
    light_brake_max: float = 0.08  # largest light brake, below -BRAKE_COMMAND_THRESHOLD [-]
    # Hard braking.
    hazard_min_brake: float = 0.6  # brake on a hazard even at low urgency [-]
    hazard_decel_mps2: float = CORRIDOR.brake_decel_mps2  # deceleration that full brake stands for [m/s^2]
    no_ground_occupancy: float = (
        0.05  # below this ground occupancy and without trail: nothing to drive on [-]
    )
    no_ground_brake: float = 1.0  # brake when nothing traversable is in view [-]
    vehicle: VehicleSpec = VEHICLE  # wheelbase and steering limit

    def __post_init__(self) -> None:
        if not 0.0 <= self.light_brake_max < -BRAKE_COMMAND_THRESHOLD:
            raise ValueError(
                f"light_brake_max must lie in [0, {-BRAKE_COMMAND_THRESHOLD}), got {self.light_brake_max}"
            )
        if not self.lookahead_min_m <= self.lookahead_max_m:
            raise ValueError("lookahead_min_m must not exceed lookahead_max_m")


@dataclass(frozen=True)
class ControlDecision:
    """One command and why it was chosen.

    Attributes:
        steer: steering command in [-1, 1], positive = left, 1 = ``max_steer_rad``.
        throttle_brake: throttle fraction (> 0) or brake strength (< 0), in [-1, 1].
        steer_source: "path" (pure pursuit), "heading" (centroid fallback) or "none".
        brake_reason: "hazard", "no_ground", "overspeed" (light brake) or "" (none).
        target_speed_mps: speed target [m/s] (0 when braking hard).
        curvature_per_m: signed curvature steered for, positive = left [1/m].
        lookahead_point_m: pure-pursuit goal (x forward, y left) [m], or None.
    """

    steer: float
    throttle_brake: float
    steer_source: str
    brake_reason: str
    target_speed_mps: float
    curvature_per_m: float
    lookahead_point_m: tuple[float, float] | None

    def action(self) -> np.ndarray:
        """The command as ``np.array([steer, throttle_brake], float32)``."""
        return np.array([self.steer, self.throttle_brake], dtype=np.float32)


def lookahead_point(path_xy: np.ndarray, distance_m: float) -> np.ndarray:
    """Point of a near-to-far ground path at ``distance_m`` from the rear axle (vehicle-frame origin).

    Interpolates linearly in the first segment that crosses that distance; returns the first point
    when the whole path is farther and the far end when the whole path is nearer.
    """
    reach = np.hypot(path_xy[:, 0], path_xy[:, 1])
    beyond = np.flatnonzero(reach >= distance_m)
    if beyond.size == 0:
        return path_xy[-1]
    k = int(beyond[0])
    if k == 0:
        return path_xy[0]
    t = (distance_m - reach[k - 1]) / (reach[k] - reach[k - 1])
    return path_xy[k - 1] + t * (path_xy[k] - path_xy[k - 1])


def pure_pursuit_curvature(point_xy: np.ndarray) -> float:
    """Curvature [1/m] of the arc from the rear axle, tangent to x, through a point; positive = left."""
    x, y = float(point_xy[0]), float(point_xy[1])
    reach_sq = x * x + y * y
    return 0.0 if reach_sq < 1e-9 else 2.0 * y / reach_sq


class TrailController:
    """Follows the traversability estimate's path; stateless, so equal inputs give equal outputs."""

    def __init__(self, config: ControllerConfig = ControllerConfig()) -> None:
        self.config = config

    def act(self, estimate: TraversabilityEstimate, speed_mps: float) -> np.ndarray:
        """Command ``[steer, throttle_brake]`` (float32, each in [-1, 1]) for the current speed [m/s]."""
        return self.decide(estimate, speed_mps).action()

    def decide(self, estimate: TraversabilityEstimate, speed_mps: float) -> ControlDecision:
        """The command for the current speed [m/s], with the quantities that led to it."""
        cfg = self.config
        wheelbase = cfg.vehicle.wheelbase_m
        max_steer = cfg.vehicle.max_steer_rad
        speed = max(0.0, float(speed_mps))

        goal = None
        preview = 0.0
        if len(estimate.path_ground_m) > 0:
            source = "path"
            reach = float(
                np.clip(
                    cfg.lookahead_gain_s * speed + cfg.lookahead_base_m,
                    cfg.lookahead_min_m,
                    cfg.lookahead_max_m,
                )
            )
            goal = lookahead_point(estimate.path_ground_m, reach)
            curvature = pure_pursuit_curvature(goal)
            preview = pure_pursuit_curvature(estimate.path_ground_m[-1])
            angle = math.atan(wheelbase * curvature)
        elif estimate.heading is not None:
            source = "heading"
            angle = -cfg.heading_steer_gain * math.radians(estimate.heading.angle_deg)
            curvature = math.tan(float(np.clip(angle, -max_steer, max_steer))) / wheelbase
        else:
            source = "none"
            angle = curvature = 0.0
        steer = float(np.clip(angle / max_steer, -1.0, 1.0))
        goal_xy = None if goal is None else (float(goal[0]), float(goal[1]))

        brakes = []
        if estimate.hazard.detected:
            urgency = speed * speed / (2.0 * max(estimate.hazard.distance_m, 0.1) * cfg.hazard_decel_mps2)
            brakes.append((float(np.clip(max(cfg.hazard_min_brake, urgency), 0.0, 1.0)), "hazard"))
        if not estimate.presence and estimate.occupancy_ground < cfg.no_ground_occupancy:
            brakes.append((cfg.no_ground_brake, "no_ground"))
        if brakes:
            brake, reason = max(brakes)
            return ControlDecision(steer, -brake, source, reason, 0.0, curvature, goal_xy)

        target = self._target_speed(estimate, max(abs(curvature), abs(preview)), source)
        error = target - speed
        reason = ""
        if error >= 0.0:
            command = min(1.0, cfg.throttle_ff_per_mps * target + cfg.speed_gain_per_mps * error)
        elif -error <= cfg.coast_margin_mps:
            command = 0.0
        else:
            reason = "overspeed"
            command = -min(
                cfg.light_brake_max, cfg.light_brake_gain_per_mps * (-error - cfg.coast_margin_mps)
            )
        return ControlDecision(steer, command, source, reason, target, curvature, goal_xy)

    def _target_speed(self, estimate: TraversabilityEstimate, curvature: float, source: str) -> float:
        """Cruise speed lowered for curvature [1/m], slow surfaces near the path and a missing path [m/s]."""
        cfg = self.config
        target = cfg.cruise_speed_mps
        if curvature > 1e-6:
            target = min(target, math.sqrt(cfg.lateral_accel_mps2 / curvature))
        share = estimate.near_class_share
        slowdown = (
            share[ROUGH_TRAIL] * (1.0 - cfg.rough_speed_factor)
            + share[PUDDLE] * (1.0 - cfg.puddle_speed_factor)
            + share[GRASS] * (1.0 - cfg.grass_speed_factor)
        )
        target *= 1.0 - float(slowdown)
        if source != "path":
            target *= cfg.no_path_speed_factor
        return max(0.0, target)
