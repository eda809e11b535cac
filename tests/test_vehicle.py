"""The vehicle drives straight, turns both ways, reaches 5 m/s, stops, and climbs our slopes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad_sim.geometry import CameraSpec
from offroad_sim.sim.simulation import Simulation
from offroad_sim.world import Pose2, generate_world, list_scenarios
from tests.worlds import make_world

CAM = CameraSpec(width=32, height=32)


def _drive(sim: Simulation, steer: float, throttle: float, seconds: float) -> None:
    sim.apply_action(steer, throttle)
    for _ in range(int(round(seconds / 0.1))):
        sim.step(0.1)


@pytest.fixture()
def flat():
    sim = Simulation(make_world(size_m=128.0, start=Pose2(-50.0, 0.0, 0.0)), CAM, shadows="off")
    yield sim
    sim.close()


def test_spawns_upright_at_rest_on_the_ground(flat):
    st = flat.state()
    assert st.up_z > 0.99 and abs(st.speed_mps) < 0.05
    assert st.x == pytest.approx(-50.0, abs=0.05) and st.y == pytest.approx(0.0, abs=0.05)
    assert 0.2 < st.z < 0.4  # axle height above flat ground (wheel radius minus suspension sag)


def test_drives_straight_and_reaches_5_mps(flat):
    _drive(flat, 0.0, 1.0, 6.0)
    st = flat.state()
    assert st.speed_mps >= 5.0
    assert abs(math.degrees(st.yaw)) < 2.0
    assert abs(st.y) < 0.3
    assert st.x > -50.0 + 15.0


@pytest.mark.parametrize("steer,sign", [(0.6, 1.0), (-0.6, -1.0)])
def test_turns_both_ways(flat, steer, sign):
    _drive(flat, 0.0, 0.5, 2.0)
    yaw0 = flat.state().yaw
    _drive(flat, steer, 0.5, 2.0)
    st = flat.state()
    assert sign * (st.yaw - yaw0) > math.radians(30)
    assert sign * st.y > 0.5
    assert st.up_z > 0.95


def test_stops_when_braking(flat):
    _drive(flat, 0.0, 1.0, 5.0)
    assert flat.state().speed_mps > 4.5
    _drive(flat, 0.0, -1.0, 3.0)
    assert abs(flat.state().speed_mps) < 0.2
    x = flat.state().x
    _drive(flat, 0.0, -1.0, 1.0)
    assert abs(flat.state().x - x) < 0.1  # stays stopped


def test_coasts_without_throttle(flat):
    _drive(flat, 0.0, 1.0, 4.0)
    v = flat.state().speed_mps
    _drive(flat, 0.0, 0.0, 1.0)
    assert 0.6 * v < flat.state().speed_mps < v  # rolls on, slowly losing speed


def _steepest_trail_grade() -> float:
    steepest = 0.0
    for name in list_scenarios():
        for seed in range(4):
            w = generate_world(name, seed)
            pts = w.trail.points[::20]
            h = w.height_at(pts[:, 0], pts[:, 1])
            steepest = max(steepest, float(np.max(np.abs(np.diff(h)) / np.diff(w.trail.s[::20]))))
    return steepest


def test_climbs_the_steepest_slope_our_scenarios_contain():
    grade = max(0.2, 1.25 * _steepest_trail_grade())
    sim = Simulation(make_world(size_m=96.0, grade=grade, start=Pose2(-40.0, 0.0, 0.0)), CAM, shadows="off")
    try:
        _drive(sim, 0.0, 1.0, 8.0)
        st = sim.state()
        assert st.x > -40.0 + 20.0, f"stalled on a {grade:.0%} grade"
        assert st.speed_mps > 2.0
        _drive(sim, 0.0, -1.0, 3.0)  # and holds on it with the brakes
        x = sim.state().x
        _drive(sim, 0.0, -1.0, 2.0)
        assert abs(sim.state().x - x) < 0.3
    finally:
        sim.close()


def test_physics_is_deterministic():
    out = []
    for _ in range(2):
        sim = Simulation(generate_world("trail_rough", 1), CAM)
        _drive(sim, 0.2, 0.8, 3.0)
        out.append(sim.data.qpos.copy())
        sim.close()
    assert np.array_equal(out[0], out[1])


def test_the_stopping_corridor_is_the_same_length_for_a_number_an_array_and_a_tensor():
    import torch

    from offroad_sim.vehicle import CORRIDOR

    speeds = np.array([-1.0, 0.0, 2.0, 3.9, 4.0, 7.0, 12.0])  # m/s; below 0 counts as standing
    one_by_one = [CORRIDOR.length_m(float(v)) for v in speeds]
    assert (
        one_by_one[0] == one_by_one[1] == CORRIDOR.min_length_m and one_by_one[-1] == 12.0 * 0.5 + 144.0 / 8.0
    )
    np.testing.assert_array_equal(CORRIDOR.length_m(speeds), one_by_one)
    np.testing.assert_allclose(
        CORRIDOR.length_m(torch.tensor(speeds)).numpy(), one_by_one, rtol=0, atol=1e-12
    )
