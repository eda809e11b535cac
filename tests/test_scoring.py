"""The scorer on scripted action sequences in hand-made worlds with known hazards and confounders."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from offroad_sim.envs import ENV_ID
from offroad_sim.envs.scoring import (
    GRAVITY_MPS2,
    PENALTY_COEFFICIENTS,
    BrakeOnsetDetector,
    DecelerationMeter,
    driving_score,
)
from offroad_sim.vehicle import ABRUPT_DECEL_MPS2
from offroad_sim.world import CONFOUNDER_BITS
from tests.worlds import make_world, rock

THROTTLE = np.array([0.0, 0.6], np.float32)
BRAKE = np.array([0.0, -1.0], np.float32)


def _env():
    return gym.make(ENV_ID, obs_type="labels", camera_width=48, camera_height=48)


def _mud_world():
    w = make_world()
    mask = w.confounder_mask.copy()
    xs = w.x0 + (np.arange(mask.shape[1]) + 0.5) * w.raster_cell_m
    ys = w.y0 + (np.arange(mask.shape[0]) + 0.5) * w.raster_cell_m
    mask[np.ix_(np.abs(ys) < 1.5, (xs > -8.0) & (xs < -6.0))] = CONFOUNDER_BITS["mud"]
    object.__setattr__(w, "confounder_mask", mask)
    return w


def _run(env, actions):
    events, info = [], None
    for a in actions:
        _, _, term, trunc, info = env.step(a)
        events += info["events"]
        if term or trunc:
            break
    return events, info


def test_forced_brake_on_a_clear_trail_is_a_phantom_brake_with_its_cause():
    env = _env()
    try:
        env.reset(seed=0, options={"world": _mud_world()})
        for _ in range(60):
            _, _, _, _, info = env.step(THROTTLE)
            assert not info["events"]
            if "mud" in info["corridor_confounders"]:
                break
        assert "mud" in info["corridor_confounders"] and not info["hazard_ahead"]
        _, _, _, _, info = env.step(BRAKE)
        assert [e["kind"] for e in info["events"]] == ["phantom_brake"] and info["events"][0][
            "cause"
        ] == "mud"
        assert info["reward_info"]["phantom_brake"] < 0  # the env's reward agrees with the scorer
        events, info = _run(env, [BRAKE] * 2)
        assert events == [] and info["reward_info"]["phantom_brake"] == 0.0  # only the onset counts
        events, info = _run(env, [np.zeros(2, np.float32)] * 590)  # coast to the time limit
        score = info["episode_score"]
        assert score["phantom_brakes"] == 1 and score["phantom_brake_causes"]["mud"] == 1
        assert score["collisions"] == 0 and score["justified_brakes"] == 0
        assert score["driving_score"] == pytest.approx(
            score["route_completion"] / (1 + PENALTY_COEFFICIENTS["phantom_brakes"])
        )
    finally:
        env.close()


def test_brake_before_a_rock_is_justified():
    env = _env()
    try:
        env.reset(seed=0, options={"world": make_world(props=(rock(0.0, 0.0),))})
        for _ in range(80):
            _, _, _, _, info = env.step(THROTTLE)
            if info["hazard_ahead"]:
                break
        assert info["hazard_ahead"] and info["hazard_distance_m"] < info["corridor_length_m"]
        _, _, _, _, info = env.step(BRAKE)
        assert [e["kind"] for e in info["events"]] == ["justified_brake"]
        assert info["reward_info"]["phantom_brake"] == 0.0
        events, info = _run(env, [BRAKE] * 30)
        assert events == []
        assert abs(info["speed_mps"]) < 0.1 and not info["collision"]
    finally:
        env.close()


def test_driving_into_a_rock_is_a_collision_and_a_missed_hazard():
    env = _env()
    try:
        env.reset(seed=0, options={"world": make_world(props=(rock(-8.0, 0.0),))})
        events, info = _run(env, [np.array([0.0, 1.0], np.float32)] * 80)
        kinds = [e["kind"] for e in events]
        assert kinds == ["collision", "missed_hazard"]
        assert info["termination"] == "collision" and info["reward_info"]["collision"] < 0
        score = info["episode_score"]
        assert score["collisions"] == 1 and score["missed_hazards"] == 1 and not score["success"]
        assert score["driving_score"] == pytest.approx(score["route_completion"] / 2.0)
    finally:
        env.close()


def test_a_clean_run_to_the_goal_scores_full_marks():
    env = _env()
    try:
        env.reset(seed=0, options={"world": make_world()})
        events, info = _run(env, [THROTTLE] * 200)
        assert events == []
        score = info["episode_score"]
        assert score["success"] and info["termination"] == "success"
        assert score["route_completion"] > 0.95
        assert score["driving_score"] == pytest.approx(score["route_completion"])
        assert score["distance_m"] == pytest.approx(info["progress_m"], rel=0.05)
    finally:
        env.close()


def test_onset_detector_rising_edges():
    d = BrakeOnsetDetector()
    assert d.update(0.5, 0.0) == (False, False)
    assert d.update(-0.05, 0.0) == (False, False)  # a light brake is no braking
    assert d.update(-0.5, 0.0) == (True, True)
    assert d.update(-0.5, 0.0) == (True, False)
    assert d.update(0.0, 0.0) == (False, False)
    assert d.update(0.0, 2.5) == (True, True)  # abrupt deceleration without a command


def test_driving_score_is_additive():
    assert driving_score(1.0, {}) == 1.0
    assert driving_score(0.8, {"collisions": 1, "phantom_brakes": 5}) == pytest.approx(0.8 / (1 + 0.5 + 0.5))


def test_impact_deceleration_is_not_braking():
    d = BrakeOnsetDetector()
    assert d.update(1.0, 30.0, impact=True) == (False, False)
    assert d.update(-0.5, 30.0, impact=True) == (True, True)


def test_deceleration_is_grade_compensated_and_windowed():
    meter = DecelerationMeter()
    pitch_up = -math.radians(12.0)  # nose up: climbing
    meter.reset(0.0, 6.0, pitch_up)
    g_share = GRAVITY_MPS2 * math.sin(math.radians(12.0))  # about 2.04 m/s^2
    # Coasting up the hill: speed falls at exactly gravity's share; no braking deceleration at all.
    for k in range(1, 6):
        assert meter.update(0.1 * k, 6.0 - g_share * 0.1 * k, pitch_up) == pytest.approx(0.0, abs=1e-9)
    # On the flat, a one-step ripple of 2.5 m/s^2 is averaged over the 0.3 s window ...
    meter.reset(0.0, 7.0, 0.0)
    speeds = [7.05, 7.1, 6.85, 6.9, 6.95]
    decels = [meter.update(0.1 * (k + 1), v, 0.0) for k, v in enumerate(speeds)]
    assert max(decels) < ABRUPT_DECEL_MPS2
    # ... while a sustained 3 m/s^2 brake crosses the threshold within the window.
    meter.reset(0.0, 7.0, 0.0)
    decels = [meter.update(0.1 * k, 7.0 - 0.3 * k, 0.0) for k in range(1, 5)]
    assert all(d == pytest.approx(3.0) for d in decels)
    assert meter.onset_decel_mps2 == pytest.approx(3.0)  # on the flat both measures agree
    # Holding speed downhill on the brakes takes 2.5 m/s^2 of braking, but the vehicle does not slow:
    # no abrupt braking (the onset rule tests the smaller of the two).
    meter.reset(0.0, 5.0, math.radians(15.0))
    assert meter.update(0.1, 5.0, math.radians(15.0)) == pytest.approx(
        GRAVITY_MPS2 * math.sin(math.radians(15.0))
    )
    assert meter.onset_decel_mps2 == pytest.approx(0.0)
    # Coasting up the 12 deg hill slows it by 2.04 m/s^2, all of it gravity's: no brake either.
    meter.reset(0.0, 6.0, pitch_up)
    meter.update(0.3, 6.0 - g_share * 0.3, pitch_up)
    assert meter.onset_decel_mps2 == pytest.approx(0.0, abs=1e-9)


def test_a_brake_soon_after_the_last_one_ended_is_a_burst():
    """Brake, release, brake again within 1 s: the second onset is a burst. After a longer pause
    the third is not."""
    env = _env()
    try:
        env.reset(seed=0, options={"world": make_world()})
        coast = np.zeros(2, np.float32)
        script = (
            [THROTTLE] * 25 + [BRAKE] + [THROTTLE] * 4 + [BRAKE] + [THROTTLE] * 30 + [BRAKE] + [coast] * 5
        )
        events, _ = _run(env, script)
        onsets = [e for e in events if e["kind"] in ("phantom_brake", "justified_brake")]
        assert len(onsets) == 3
        assert [bool(e.get("burst")) for e in onsets] == [False, True, False]
        events, info = _run(env, [coast] * 600)
        assert info["episode_score"]["brake_bursts"] == 1
    finally:
        env.close()
