"""The Gymnasium contract: registration, checkers, info keys, determinism, pickling, vector envs."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import offroad_sim
from offroad_sim.envs import ENV_ID

SMALL = {"camera_width": 48, "camera_height": 48, "chase_width": 64, "chase_height": 48}
INFO_KEYS = {
    "speed_mps", "progress_m", "route_completion", "cross_track_m", "on_trail", "collision", "braking",
    "hazard_ahead", "confounders_in_view", "reward_info", "events",
}  # fmt: skip


def test_make_without_prior_import_and_wrapped_in_traversal_score():
    env = gym.make("offroad_sim:OffroadSim/TrailNav-v0", **SMALL)
    try:
        assert isinstance(env, offroad_sim.TraversalScore)
        assert (
            env.unwrapped.max_episode_steps == 600
        )  # the env truncates itself (budget grows with the trail)
        assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    finally:
        env.close()


@pytest.mark.parametrize("obs_type", ["rgb", "labels", "dict"])
def test_checkers_pass_without_warnings(obs_type):
    env = gym.make(ENV_ID, obs_type=obs_type, render_mode="rgb_array", **SMALL)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            gym_check_env(env.unwrapped, skip_render_check=False)
            sb3_check_env(env, warn=True)
    finally:
        env.close()


def test_step_info_carries_the_contract_keys():
    env = gym.make(ENV_ID, obs_type="dict", **SMALL)
    try:
        obs, info = env.reset(seed=1)
        assert {"rgb", "labels", "depth_dm", "state"} == set(obs)
        assert obs["labels"].max() < 8
        obs, reward, term, trunc, info = env.step(np.array([0.0, 0.6], np.float32))
        assert set(info) >= INFO_KEYS
        assert reward == pytest.approx(sum(info["reward_info"].values()))
        assert 0.0 <= info["route_completion"] <= 1.0
        assert isinstance(info["confounders_in_view"], list)
        for _ in range(10):
            obs, reward, term, trunc, info = env.step(np.array([0.0, 0.6], np.float32))
        assert info["speed_mps"] > 1.0 and info["progress_m"] > 1.0
        assert info["reward_info"]["progress"] > 0
    finally:
        env.close()


def _rollout(seed: int, steps: int = 25):
    env = gym.make(ENV_ID, obs_type="rgb", **SMALL)
    try:
        obs, _ = env.reset(seed=seed)
        observations, rewards = [obs], []
        for i in range(steps):
            obs, r, term, trunc, info = env.step(np.array([0.3 * np.sin(i / 5), 0.7], np.float32))
            observations.append(obs)
            rewards.append(r)
        return np.stack(observations), np.array(rewards), info
    finally:
        env.close()


def test_same_seed_same_episode():
    a, b = _rollout(7), _rollout(7)
    assert np.array_equal(a[0], b[0])
    assert np.array_equal(a[1], b[1])
    assert a[2]["x"] == b[2]["x"]
    c = _rollout(8, steps=2)
    assert not np.array_equal(a[0][0], c[0][0])


def test_same_seed_same_episode_score():
    from offroad_sim.rollout import run_episode

    a = run_episode("shadow_trail", 4, max_steps=40, progress=False).score
    b = run_episode("shadow_trail", 4, max_steps=40, progress=False).score
    assert a == b and a["distance_m"] > 10.0


def test_pickles_and_unpickles_into_a_working_env():
    env = gym.make(ENV_ID, scenario="shadow_trail", obs_type="labels", **SMALL)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    try:
        obs, _ = clone.reset(seed=0)
        assert obs.shape == (48, 48, 1) and clone.scenario.name == "shadow_trail"
    finally:
        clone.close()
        env.close()


VEC_SCRIPT = """
import gymnasium as gym, numpy as np
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv
SMALL = dict(camera_width=48, camera_height=48, chase_width=64, chase_height=48)
if __name__ == "__main__":
    envs = gym.make_vec("offroad_sim:OffroadSim/TrailNav-v0", num_envs=2, vectorization_mode="async", **SMALL)
    obs, _ = envs.reset(seed=[0, 1])
    obs, rew, term, trunc, info = envs.step(np.tile(np.array([0.0, 0.5], np.float32), (2, 1)))
    assert obs.shape == (2, 48, 48, 3) and rew.shape == (2,), obs.shape
    envs.close()
    vec = make_vec_env("offroad_sim:OffroadSim/TrailNav-v0", n_envs=2, vec_env_cls=SubprocVecEnv, env_kwargs=SMALL)
    vec.seed(3)
    vec.reset()
    obs, rew, done, infos = vec.step(np.zeros((2, 2), np.float32))
    assert obs.shape == (2, 48, 48, 3) and "hazard_ahead" in infos[0]
    vec.close()
    print("VEC OK")
"""


def test_async_vector_env_and_subproc_vec_env(tmp_path):
    """Default (fork) start method, from a fresh process as a user would run it.

    A process that has already rendered must not fork workers (Mesa's threads do not survive a
    fork): use ``vector_kwargs={"context": "spawn"}`` / ``SubprocVecEnv(start_method="spawn")`` there.
    """
    script = tmp_path / "vec.py"
    script.write_text(VEC_SCRIPT)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "VEC OK" in out.stdout


def test_spawned_workers_after_rendering_in_the_parent():
    parent = gym.make(ENV_ID, **SMALL)
    parent.reset(seed=0)  # this process now holds a GL context
    envs = gym.make_vec(
        ENV_ID, num_envs=2, vectorization_mode="async", vector_kwargs={"context": "spawn"}, **SMALL
    )
    try:
        obs, _ = envs.reset(seed=[0, 1])
        assert obs.shape == (2, 48, 48, 3)
    finally:
        envs.close()
        parent.close()


def test_bad_keywords_are_clear_errors():
    with pytest.raises(ValueError, match="obs_type: 'depth' is not allowed; allowed: rgb, labels, dict"):
        gym.make(ENV_ID, obs_type="depth")
    from offroad_sim.envs.trail_nav import TrailNavEnv

    with pytest.raises(ValueError, match="render_mode: 'human' is not allowed"):
        TrailNavEnv(render_mode="human")
    with pytest.raises(ValueError, match="camera_width/camera_height"):
        TrailNavEnv(camera_width=4)


def test_world_cache_gives_the_same_episode_as_a_fresh_build():
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID

    def episode(env, seed):
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        for k in range(15):
            obs, reward, *_ = env.step([0.2 * np.sin(k), 0.6])
            frames.append(obs)
        return np.stack(frames), reward

    fresh = gym.make(ENV_ID, obs_type="labels", camera_width=32, camera_height=32)
    cached = gym.make(ENV_ID, obs_type="labels", camera_width=32, camera_height=32, cached_worlds=2)
    try:
        want = episode(fresh, 4)
        episode(cached, 4)
        sim = cached.unwrapped.sim
        episode(cached, 5)
        got = episode(cached, 4)  # world 4 again, from the cache
        assert cached.unwrapped.sim is sim
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1] == want[1]
        episode(cached, 6)
        episode(cached, 7)  # world 4 evicted (two kept): closed, rebuilt on demand
        assert 4 not in cached.unwrapped._worlds and sim._renderer is None
    finally:
        fresh.close()
        cached.close()


def test_world_seeds_draw_from_the_training_range():
    import gymnasium as gym
    import pytest

    from offroad_sim.envs import ENV_ID
    from offroad_sim.errors import InputError

    env = gym.make(ENV_ID, obs_type="labels", camera_width=16, camera_height=16, world_seeds="3:5")
    try:
        env.reset(seed=0)
        seeds = {env.reset()[1]["world_seed"] for _ in range(6)}
        assert seeds <= {3, 4} and len(seeds) == 2
    finally:
        env.close()
    for bad in ("5:3", "a:b", (1,), -1):
        with pytest.raises(InputError, match="world_seeds"):
            gym.make(ENV_ID, world_seeds=bad)


def test_the_env_truncates_itself_after_its_step_budget():
    env = gym.make(ENV_ID, obs_type="labels", camera_width=16, camera_height=16)
    try:
        long_budget = gym.make(ENV_ID, scenario="trail_long").unwrapped.max_episode_steps
        assert long_budget * 0.1 * 3.0 >= 1000.0  # 1 km at 3 m/s fits
        env.reset(seed=0)
        env.unwrapped.max_episode_steps = 3
        flags = [env.step([0.0, -1.0])[3] for _ in range(3)]
        assert flags == [False, False, True]
        assert env.get_wrapper_attr("episode_score")["truncated"] is True
    finally:
        env.close()
