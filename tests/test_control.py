"""TrailController on estimates of synthetic ground scenes."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from offroad_sim.classes import GRASS, HIGH_VEGETATION, OBSTACLE, ROUGH_TRAIL, SKY, SMOOTH_TRAIL
from offroad_sim.control import ControllerConfig, TrailController, lookahead_point, pure_pursuit_curvature
from offroad_sim.geometry import CameraSpec
from offroad_sim.traversability import TraversabilityEstimate, estimate
from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD

CAMERA = CameraSpec()


def scene(
    centre_y: Callable[[np.ndarray], np.ndarray] = np.zeros_like,
    *,
    trail: int = SMOOTH_TRAIL,
    off_trail: int = GRASS,
    obstacle_x: tuple[float, float] | None = None,
    speed_mps: float = 0.0,
) -> TraversabilityEstimate:
    """Estimate of flat ground with a 3 m wide trail centred on y = centre_y(x) [m], sky above the horizon.

    The depth image is that of the plane z = 0: camera rays have unit camera z, so the ray parameter that
    reaches the ground from the lens is the planar depth.
    """
    dirs_z = CAMERA.rays_vehicle[..., 2]
    ground = dirs_z < -1e-6
    depth = np.full(dirs_z.shape, 1000.0)
    depth[ground] = -CAMERA.height_m / dirs_z[ground]
    depth = depth.astype(np.float32)
    points = CAMERA.backproject(depth)
    x, y = points[..., 0], points[..., 1]
    labels = np.where(ground, off_trail, SKY).astype(np.uint8)
    labels[ground & (np.abs(y - centre_y(x)) <= 1.5)] = trail
    if obstacle_x is not None:
        labels[ground & (x > obstacle_x[0]) & (x < obstacle_x[1]) & (np.abs(y) < 0.4)] = OBSTACLE
    return estimate(labels, CAMERA, speed_mps=speed_mps, depth=depth)


def test_straight_path_steers_straight_and_accelerates():
    decision = TrailController().decide(scene(), 1.0)
    assert decision.steer_source == "path"
    assert decision.steer == pytest.approx(0.0, abs=0.02)
    assert decision.throttle_brake > 0.0
    assert decision.brake_reason == ""


def test_curves_steer_towards_their_side():
    controller = TrailController()
    left = controller.decide(scene(lambda x: 0.03 * x**2), 2.0)
    right = controller.decide(scene(lambda x: -0.03 * x**2), 2.0)
    assert left.steer > 0.05
    assert right.steer < -0.05
    assert left.steer == pytest.approx(-right.steer, abs=0.02)


def test_sharp_curve_lowers_the_target_speed():
    controller = TrailController()
    straight = controller.decide(scene(), 2.0)
    sharp = controller.decide(scene(lambda x: 0.1 * x**2), 2.0)
    assert straight.target_speed_mps == pytest.approx(ControllerConfig().cruise_speed_mps)
    limit = math.sqrt(ControllerConfig().lateral_accel_mps2 / abs(sharp.curvature_per_m))
    assert sharp.target_speed_mps <= limit + 1e-9
    assert sharp.target_speed_mps < straight.target_speed_mps


def test_rough_trail_lowers_the_target_speed():
    controller = TrailController()
    smooth = controller.decide(scene(), 2.0).target_speed_mps
    rough = controller.decide(scene(trail=ROUGH_TRAIL), 2.0).target_speed_mps
    assert rough == pytest.approx(smooth * ControllerConfig().rough_speed_factor, rel=0.05)


def test_hazard_brakes_hard():
    decision = TrailController().decide(scene(obstacle_x=(4.5, 5.5), speed_mps=3.0), 3.0)
    assert decision.brake_reason == "hazard"
    assert decision.throttle_brake <= -0.5


def test_nothing_traversable_brakes():
    est = scene(trail=HIGH_VEGETATION, off_trail=HIGH_VEGETATION)
    assert not est.presence and est.occupancy_ground == 0.0
    assert TrailController().act(est, 2.0)[1] <= -0.5
    sky = estimate(np.full((CAMERA.height, CAMERA.width), SKY, dtype=np.uint8), CAMERA)
    decision = TrailController().decide(sky, 2.0)
    assert decision.brake_reason == "no_ground"
    assert decision.throttle_brake == -ControllerConfig().no_ground_brake


def test_small_overspeed_coasts_and_larger_overspeed_brakes_lightly():
    controller = TrailController()
    est = scene()
    target = controller.decide(est, 1.0).target_speed_mps
    assert target > 1.0
    coast = controller.act(est, target + 0.2)[1]
    assert BRAKE_COMMAND_THRESHOLD < coast <= 0.0
    light = controller.act(est, target + 3.0)[1]
    assert BRAKE_COMMAND_THRESHOLD < light < 0.0


def test_heading_fallback_without_a_path():
    labels = np.full((CAMERA.height, CAMERA.width), GRASS, dtype=np.uint8)
    labels[:40] = SKY
    labels[60:62, 100:120] = SMOOTH_TRAIL  # two rows: a heading to the right but no path
    est = estimate(labels, CAMERA)
    assert est.path is None and est.heading is not None and est.heading.angle_deg > 0.0
    decision = TrailController().decide(est, 1.0)
    assert decision.steer_source == "heading"
    assert decision.steer < 0.0


def test_same_input_gives_same_output():
    est = scene(lambda x: 0.02 * x**2)
    first = TrailController().act(est, 2.5)
    np.testing.assert_array_equal(first, TrailController().act(est, 2.5))
    np.testing.assert_array_equal(first, TrailController().act(scene(lambda x: 0.02 * x**2), 2.5))


@pytest.mark.parametrize("speed", [0.0, 2.0, 8.0, 20.0])
def test_output_is_float32_and_bounded(speed: float):
    controller = TrailController()
    for est in (scene(lambda x: 0.2 * x**2), scene(obstacle_x=(3.0, 4.0), speed_mps=speed), scene()):
        action = controller.act(est, speed)
        assert action.dtype == np.float32 and action.shape == (2,)
        assert np.all(np.abs(action) <= 1.0)


def test_lookahead_point_interpolates_and_clamps():
    path = np.array([[3.0, 0.0], [5.0, 0.0], [7.0, 2.0]])
    np.testing.assert_allclose(lookahead_point(path, 4.0), [4.0, 0.0])
    np.testing.assert_allclose(lookahead_point(path, 20.0), [7.0, 2.0])
    np.testing.assert_allclose(lookahead_point(path, 1.0), [3.0, 0.0])


def test_pure_pursuit_curvature_of_a_point_on_a_circle():
    radius, angle = 10.0, 0.5
    point = np.array([radius * math.sin(angle), radius * (1.0 - math.cos(angle))])
    assert pure_pursuit_curvature(point) == pytest.approx(1.0 / radius)
    assert pure_pursuit_curvature(point * [1.0, -1.0]) == pytest.approx(-1.0 / radius)


def test_light_brake_limit_must_stay_below_a_braking_onset():
    with pytest.raises(ValueError):
        ControllerConfig(light_brake_max=0.2)
