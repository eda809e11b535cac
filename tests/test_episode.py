"""The one episode runner drives any driver: scripted actions and the pilot, with per-step hooks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from offroad_sim.envs import ENV_ID
from offroad_sim.rollout import PilotDriver, ScriptedDriver, run_driver


def test_run_driver_calls_the_hook_every_step_and_scores_the_episode():
    env = gym.make(ENV_ID, obs_type="labels", camera_width=24, camera_height=24)
    try:
        views = []
        driver = ScriptedDriver(lambda k: [0.0, 1.0 if k < 10 else -1.0], name="brake_after_1s")
        rec = run_driver(env, driver, seed=2, max_steps=25, on_step=views.append)
        assert rec.steps == 25 == len(views) and [v.index for v in views] == list(range(25))
        assert all(v.step_s > 0 for v in views)
        np.testing.assert_array_equal(views[12].action, [0.0, -1.0])
        assert rec.score["driver"] == "brake_after_1s" and rec.score["termination"] == "time_limit"
        assert any(e["kind"] in ("justified_brake", "phantom_brake") for e in rec.events)  # the braking
        assert len(rec.trajectory) == 26
        again = run_driver(env, driver, seed=2, max_steps=25)
        np.testing.assert_array_equal(again.trajectory, rec.trajectory)  # deterministic per seed
    finally:
        env.close()


def test_pilot_driver_keeps_its_segmenter_and_clears_its_memory_between_episodes():
    env = gym.make(ENV_ID, obs_type="dict", camera_width=32, camera_height=32)
    try:
        driver = PilotDriver("oracle")
        first = run_driver(env, driver, seed=1, max_steps=15)
        pilot = driver.pilot
        second = run_driver(env, driver, seed=1, max_steps=15)
        assert driver.pilot is pilot and driver.last_step is not None
        np.testing.assert_array_equal(first.trajectory, second.trajectory)
        assert first.score["driver"] == "pilot/oracle"
    finally:
        env.close()
