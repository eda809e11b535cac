"""Training a policy that stops: per-reset scenario mixes, the stop-shaped reward, demonstrations on
hazard worlds."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from offroad_sim.envs.segmentation_obs import ObservationSpec
from offroad_sim.envs.trail_nav import COLLISION_PENALTY
from offroad_sim.errors import InputError
from offroad_sim.learn.imitation import demo_job
from offroad_sim.learn.mix import CASES, GO_KINDS, STOP_KINDS, ScenarioMix, ScenarioMixEnv, StopWatch
from offroad_sim.learn.reward import StopShapedReward, StopShaping, shaped
from offroad_sim.learn.train import demo_entries
from offroad_sim.world.placement import Placement, case_world

PX = 32
MIX = "trail_easy=1,rock_on_trail=1,cases=2"


def test_mix_parses_weights_and_rejects_bad_entries():
    mix = ScenarioMix.parse(MIX)
    assert mix.names == ("trail_easy", "rock_on_trail", CASES)
    assert mix.scenarios == ("trail_easy", "rock_on_trail")
    assert np.allclose(mix.probabilities(), [0.25, 0.25, 0.5])
    assert ScenarioMix.parse("trail_easy,trail_rough").to_dict() == {"trail_easy": 1.0, "trail_rough": 1.0}
    heavy = mix.hazard_weighted(3.0).to_dict()
    assert heavy == {"trail_easy": 1.0, "rock_on_trail": 3.0, CASES: 6.0}
    for bad, word in (("trail_easy=0", "weight"), ("trail_easy=x", "weight"), ("a,,b", "empty"),
                      ("trail_easy,trail_easy", "twice")):  # fmt: skip
        with pytest.raises(InputError, match=word):
            ScenarioMix.parse(bad)
    with pytest.raises(Exception, match="no_such_scenario"):
        ScenarioMix.parse("no_such_scenario=1")


def test_demonstration_entries_cover_the_mix_deterministically_with_cases_of_both_kinds():
    mix = ScenarioMix.parse(MIX)
    a = demo_entries(mix, (20000, 20100), 200, seed=3)
    assert a == demo_entries(mix, (20000, 20100), 200, seed=3)
    assert a != demo_entries(mix, (20000, 20100), 200, seed=4)
    cases = [e["case"] for e in a if e["case"]]
    assert {e["scenario"] for e in a if not e["case"]} == {"trail_easy", "rock_on_trail"}
    assert 0.35 < len(cases) / len(a) < 0.65  # weight 2 of 4
    kinds = Counter(c["place"]["kind"] for c in cases)
    assert set(kinds) == set(STOP_KINDS) | set(GO_KINDS)
    assert all(20000 <= e["seed"] < 20100 for e in a)  # never the shipped suite's seeds (1..58)
    assert all(2.0 <= c["speed_mps"] <= 7.5 and 14.0 <= c["place"]["at_m"] <= 34.0 for c in cases)


def test_every_reset_draws_from_the_mix_deterministically_per_seed():
    def entries(seed: int, n: int = 10) -> list:
        env = ScenarioMixEnv(MIX, (20000, 20004), camera_width=PX, camera_height=PX, cached_worlds=4)
        try:
            out = []
            for i in range(n):
                obs, info = env.reset(seed=seed if i == 0 else None)
                assert set(obs) == {"rgb", "labels", "depth_dm", "state"}
                assert obs["rgb"].shape == (PX, PX, 3)
                out.append(
                    (info["mix_entry"], info["world_seed"], info["case"] and info["case"]["place"]["kind"])
                )
                if info["case"]:  # a case starts moving, on a straight trail with its element
                    assert info["speed_mps"] > 1.0 and env.unwrapped.world.trail.length_m < 100
            return out
        finally:
            env.close()

    first = entries(0)
    assert first == entries(0)
    assert {e for e, _, _ in first} == {"trail_easy", "rock_on_trail", CASES}
    assert first != entries(1)


def test_stop_watch_truncates_only_after_standing_still_having_moved():
    watch = StopWatch(1.0, 0.1)
    watch.reset(0.0)
    assert not any(watch.update(0.0) for _ in range(30))  # never moved: waiting at the start is fine
    watch.update(3.0)
    hits = [watch.update(0.0) for _ in range(10)]
    assert hits == [False] * 9 + [True]
    assert not StopWatch(0.0, 0.1).update(0.0)


def test_target_speed_falls_to_zero_at_a_hazard_and_is_unbounded_without_one():
    s = StopShaping()
    assert s.target_speed(math.inf) == math.inf
    assert s.target_speed(s.slow_from_m + 0.1) == math.inf
    assert s.target_speed(s.slow_from_m) == pytest.approx(s.cruise_mps)
    assert s.target_speed(s.stop_at_m) == 0.0 and s.target_speed(0.0) == 0.0
    mid = (s.slow_from_m + s.stop_at_m) / 2
    assert s.target_speed(mid) == pytest.approx(s.cruise_mps / 2)
    with pytest.raises(InputError, match="allowed: env, shaped"):
        shaped(None, "roach")


def blank_ppo(size_px: int = 16):
    """A real SB3 PPO on a label-map observation space (no env steps are taken)."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    import offroad_sim

    class Blank(gym.Env):
        observation_space = ObservationSpec(size_px, 1).space()
        action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

    return PPO("MultiInputPolicy", Blank(), policy_kwargs=offroad_sim.policy_kwargs(), n_steps=32, batch_size=32,
               seed=0, device="cpu")  # fmt: skip


def rock_ahead_env(at_m: float, speed: float):
    import gymnasium as gym

    import offroad_sim

    env = StopShapedReward(gym.make(offroad_sim.ENV_ID, scenario="trail_easy", obs_type="dict", camera_width=PX,
                                    camera_height=PX))  # fmt: skip
    world = case_world("trail_easy", 20001, Placement("rock", at_m=at_m, size_m=0.5))
    env.reset(seed=20001, options={"world": world, "speed_mps": speed})
    return env


def test_shaped_reward_is_the_env_reward_far_from_a_hazard_and_charges_overspeed_near_one():
    env = rock_ahead_env(at_m=30.0, speed=5.0)
    try:
        far, near = [], []
        for _ in range(60):
            _, reward, terminated, truncated, info = env.step(np.array([0.0, 0.4], np.float32))
            d = env.unwrapped.truth.corridor_status(info["x"], info["y"], info["yaw"], 0.0, length_m=30.0)
            (far if d.hazard_distance_m > env.shaping.slow_from_m else near).append((reward, info))
            if terminated or truncated:
                break
        assert far and near
        for reward, info in far:
            assert math.isinf(info["target_speed_mps"]) and reward == info["env_reward"]
            assert info["shaping"] == {"overspeed": 0.0, "collision": 0.0}
        fast = [(r, i) for r, i in near if i["speed_mps"] > i["target_speed_mps"] + 0.5]
        assert fast, "driving on at 0.4 throttle must exceed the falling target"
        for reward, info in fast:
            assert info["shaping"]["overspeed"] < 0 and reward < info["env_reward"]
    finally:
        env.close()


def test_a_collision_ends_a_shaped_episode_with_the_penalty():
    env = rock_ahead_env(at_m=8.0, speed=5.0)
    try:
        for _ in range(100):
            _, reward, terminated, _, info = env.step(np.array([0.0, 1.0], np.float32))
            if terminated:
                break
        assert terminated and info["termination"] == "collision"
        assert info["shaping"]["collision"] == COLLISION_PENALTY - env.shaping.collision_penalty
        assert reward <= info["env_reward"] - (env.shaping.collision_penalty - COLLISION_PENALTY)
        assert reward < -env.shaping.collision_penalty + 5.0  # no progress outweighs it
    finally:
        env.close()


def test_demonstrations_on_a_rock_case_stop_short_of_it():
    case = {"base": "trail_easy", "place": {"kind": "rock", "at_m": 18.0, "size_m": 0.5}, "speed_mps": 5.0,
            "sun": None}  # fmt: skip
    job = {"scenario": "trail_easy", "seed": 20002, "case": case, "perception": "oracle",
           "spec": ObservationSpec(16, 1).to_dict(), "learner": None, "beta": 1.0, "camera_px": PX,
           "stop_patience_s": 2.0}  # fmt: skip
    res = demo_job(job)
    assert res["score"]["collisions"] == 0
    assert (res["actions"][:, 1] < -0.5).any()  # the expert brakes hard
    assert res["obs"]["state"][-1, 0] < 0.3  # and stands still at the end
    assert len(res["actions"]) < 200  # the stop watch ended it, not the step limit


def test_train_policy_rejects_a_bad_mix_before_any_worker_starts(tmp_path, capsys):
    from offroad_sim.cli import main

    base = ["train-policy", "--perception", "oracle", "--out", str(tmp_path / "run")]
    assert main([*base, "--mix", "trail_easy=0"]) == 2
    assert "--mix: trail_easy: weight" in capsys.readouterr().err
    assert main([*base, "--mix", "trail_easy,nowhere"]) == 2
    assert "nowhere" in capsys.readouterr().err
    assert main([*base, "--rig", "no_rig"]) == 2
    assert "no_rig" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_the_path_hazard_distance_follows_the_trail_to_the_element():
    from offroad_sim.learn.reward import path_hazard_distance

    rock = case_world("trail_easy", 20003, Placement("rock", at_m=16.0, size_m=0.5))
    x, y = rock.start.x, rock.start.y
    assert 15.0 <= path_hazard_distance(rock, x, y, 30.0) <= 16.6  # the rock's near edge, 16 m ahead
    assert math.isinf(path_hazard_distance(rock, x, y, 12.0))  # beyond the look-ahead
    shadow = case_world("trail_easy", 20003, Placement("shadow", at_m=16.0, width_m=2.0))
    assert math.isinf(path_hazard_distance(shadow, shadow.start.x, shadow.start.y, 30.0))  # flat: no hazard


def test_a_frozen_actor_keeps_the_policy_while_the_critic_learns():
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    import offroad_sim
    from offroad_sim.envs.segmentation_obs import SegmentationObservation
    from offroad_sim.learn.train import frozen_actor

    env = SegmentationObservation(gym.make(offroad_sim.ENV_ID, obs_type="dict", camera_width=PX, camera_height=PX,
                                           world_seeds=(0, 2)), "oracle", ObservationSpec(16, 1))  # fmt: skip
    model = PPO("MultiInputPolicy", env, policy_kwargs=offroad_sim.policy_kwargs(), n_steps=32, batch_size=32,
                n_epochs=2, seed=0, device="cpu")  # fmt: skip
    before = {n: p.detach().clone() for n, p in model.policy.named_parameters()}
    with frozen_actor(model):
        model.learn(32)
    after = dict(model.policy.named_parameters())
    critic = [n for n in before if n.startswith(("value_net", "mlp_extractor.value_net"))]
    assert critic and all(not torch.equal(before[n], after[n]) for n in critic)
    assert all(torch.equal(before[n], after[n]) for n in before if n not in critic)
    assert all(p.requires_grad for p in model.policy.parameters())  # unfrozen again
    env.close()


def test_the_depth_observation_is_the_rigs_sensed_depth_and_reaches_the_cnn():
    import gymnasium as gym
    import torch

    import offroad_sim
    from offroad_sim.envs.segmentation_obs import SegmentationObservation, nearest_index
    from offroad_sim.learn.features import ClassIdExtractor

    def make():
        return gym.make(offroad_sim.ENV_ID, scenario="rock_on_trail", obs_type="dict", camera_width=PX,
                        camera_height=PX, rig="zed2i")  # fmt: skip

    spec = ObservationSpec(16, 2, confidence=True, depth=True)
    env = SegmentationObservation(make(), "oracle", spec)
    obs, _ = env.reset(seed=3)
    raw_env = make()
    depth_dm = raw_env.reset(seed=3)[0]["depth_dm"][..., 0]  # the same world and frame (deterministic)
    raw_env.close()
    assert obs["depth"].shape == (1, 16, 16) and obs["depth"].dtype == np.uint8
    assert env.observation_space.contains(obs)
    idx = nearest_index(PX, 16)  # nearest-neighbour pixels of the env's own depth_dm
    np.testing.assert_array_equal(obs["depth"][0], depth_dm[idx[:, None], idx[None, :]])
    assert 0 < obs["depth"].max() <= 255 and obs["depth"][0, -1].mean() > 0  # the ground near by is seen
    extractor = ClassIdExtractor(env.observation_space)
    batch = {k: torch.as_tensor(v[None]).float() for k, v in obs.items()}
    flat = {**batch, "depth": torch.zeros_like(batch["depth"])}
    assert not torch.allclose(extractor(batch), extractor(flat))  # depth changes the features
    env.close()


def test_a_spec_without_depth_reads_and_writes_as_before():
    old = {"size_px": 64, "frames": 2, "confidence": True, "state": ["speed_mps", "yaw_rate_rps", "last_steer",
                                                                     "last_throttle_brake"]}  # fmt: skip
    spec = ObservationSpec.from_dict(old)
    assert spec.depth is False and spec.to_dict() == old and "depth" not in spec.space().spaces
    assert ObservationSpec.from_dict({**old, "depth": True}).to_dict()["depth"] is True
    with pytest.raises(InputError, match="observation.depth: expected true or false"):
        ObservationSpec.from_dict({**old, "depth": "yes"}, "p/policy.json")


def test_brake_weights_cover_the_second_before_an_expert_brake_within_its_episode():
    from offroad_sim.learn.imitation import BRAKE_HORIZON_STEPS, Demonstrations, brake_weights

    n = 40
    actions = np.zeros((n, 2), np.float32)
    actions[:, 1] = 0.5
    actions[15, 1] = -1.0  # episode 0 brakes at step 15
    actions[22, 1] = -1.0  # episode 1 (from 20) brakes at its step 2
    episode = np.r_[np.zeros(20), np.ones(20)].astype(np.int32)
    demos = Demonstrations({"state": np.zeros((n, 4), np.float32)}, actions, np.zeros(n, np.float32), episode)
    w = brake_weights(demos, 4.0)
    heavy = set(np.flatnonzero(w == 4.0))
    assert heavy == set(range(15 - BRAKE_HORIZON_STEPS, 16)) | {20, 21, 22}  # never across episodes
    assert np.all(w[[i for i in range(n) if i not in heavy]] == 1.0)


def test_weighted_cloning_leans_to_the_heavier_action_on_the_same_observation():
    """Two experts' actions on one observation: plain cloning fits their mean, weighted cloning the
    weighted mean, so a rare brake is not averaged away."""
    from offroad_sim.learn.imitation import Demonstrations, _predict, _tensors, behaviour_clone

    n = 256
    obs = {"labels": np.full((n, 1, 16, 16), 2, np.uint8), "state": np.zeros((n, 4), np.float32)}
    actions = np.zeros((n, 2), np.float32)
    actions[:, 1] = np.where(np.arange(n) % 4 == 0, -1.0, 1.0)  # a brake in 1 of 4 pairs
    demos = Demonstrations(obs, actions, np.zeros(n, np.float32), np.arange(n, dtype=np.int32) // 8)
    fitted = {}
    for name, weights in (
        ("plain", None),
        ("weighted", np.where(actions[:, 1] < 0, 9.0, 1.0).astype(np.float32)),
    ):
        model = blank_ppo()
        behaviour_clone(
            model, demos, epochs=40, batch_size=64, lr=3e-3, seed=0, progress=False, weights=weights
        )
        mean, _ = _predict(model, _tensors(demos.obs, np.arange(1)))
        fitted[name] = float(mean[0, 1].detach())
    assert fitted["plain"] == pytest.approx(0.5, abs=0.15)  # (3 x 1 + 1 x -1) / 4
    assert fitted["weighted"] == pytest.approx(-0.5, abs=0.15)  # (3 x 1 + 9 x -1) / 12


def test_the_cloning_anchor_pulls_the_policy_towards_the_demonstrations(tmp_path):
    from offroad_sim.learn.imitation import Demonstrations, action_mse
    from offroad_sim.learn.train import CloningAnchor, TrainConfig

    n = 64
    obs = {"labels": np.full((n, 1, 16, 16), 2, np.uint8), "state": np.zeros((n, 4), np.float32)}
    actions = np.tile(np.array([[0.0, -1.0]], np.float32), (n, 1))  # the expert brakes
    (tmp_path / "demos").mkdir()
    Demonstrations(obs, actions, np.zeros(n, np.float32), np.zeros(n, np.int32)).save(
        tmp_path / "demos" / "round_0.npz"
    )
    cfg = TrainConfig(out=tmp_path, bc_episodes=1, bc_anchor_batches=20, spec=ObservationSpec(16, 1))
    model = blank_ppo()
    anchor = CloningAnchor(cfg, model)
    demos = anchor.cloner.demos
    before = action_mse(model, demos, np.arange(n))
    value_before = model.policy.value_net.weight.detach().clone()
    for _ in range(5):
        anchor.step()
    assert action_mse(model, demos, np.arange(n)) < 0.5 * before
    assert torch_equal(value_before, model.policy.value_net.weight)  # the value head is left to RL
    with pytest.raises(InputError, match="--bc-anchor-batches: needs --bc-episodes"):
        TrainConfig(out=tmp_path, bc_anchor_batches=2)


def torch_equal(a, b) -> bool:
    import torch

    return bool(torch.equal(a, b))


def test_light_brakes_are_cloned_as_coasting_and_real_brakes_kept():
    from offroad_sim.learn.imitation import coast_light_brakes
    from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD

    actions = np.array([[0.1, -0.05], [0.0, -0.099], [0.0, BRAKE_COMMAND_THRESHOLD], [0.2, -0.8], [0.0, 0.6]],
                       np.float32)  # fmt: skip
    out = coast_light_brakes(actions)
    np.testing.assert_array_equal(
        out[:, 1], np.array([0.0, 0.0, BRAKE_COMMAND_THRESHOLD, -0.8, 0.6], np.float32)
    )
    np.testing.assert_array_equal(out[:, 0], actions[:, 0])  # steering untouched
    assert actions[0, 1] == np.float32(-0.05)  # a copy


def test_a_brake_deadband_turns_shallow_brakes_into_coasting_in_driving_and_training(tmp_path):
    import json

    import gymnasium as gym

    import offroad_sim
    from offroad_sim.learn.policy import (
        BrakeDeadband,
        PolicyError,
        apply_brake_deadband,
        load_policy,
        save_policy,
    )

    assert list(apply_brake_deadband(np.array([0.2, -0.25], np.float32), 0.3)) == [np.float32(0.2), 0.0]
    assert list(apply_brake_deadband(np.array([0.0, -0.5], np.float32), 0.3)) == [0.0, np.float32(-0.5)]
    assert list(apply_brake_deadband(np.array([0.0, -0.05], np.float32), 0.0)) == [0.0, np.float32(-0.05)]
    model = blank_ppo()
    spec = ObservationSpec(16, 1)
    meta = {"format": 1, "algorithm": "ppo", "observation": spec.to_dict(), "perception": "oracle",
            "action": {"brake_deadband": 0.3}}  # fmt: skip
    folder = save_policy(tmp_path / "p", model, meta)
    policy = load_policy(folder)
    assert policy.deadband == 0.3
    obs = {"labels": np.full((1, 16, 16), 2, np.uint8), "state": np.zeros(4, np.float32)}
    assert not -0.3 < policy.act(obs)[1] < 0.0  # whatever the net says, never a shallow brake
    for bad in ({"brake_deadband": 1.5}, {"brake_deadband": "x"}, {"deadband": 0.1}, [0.3]):
        (folder / "policy.json").write_text(json.dumps({**meta, "action": bad}))
        with pytest.raises(PolicyError, match="policy.json: action"):
            load_policy(folder)
    env = BrakeDeadband(gym.make(offroad_sim.ENV_ID, obs_type="dict", camera_width=PX, camera_height=PX), 0.3)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.0, 1.0], np.float32))
    obs, *_ = env.step(np.array([0.0, -0.2], np.float32))  # a shallow brake reaches the env as coasting
    assert obs["state"][5] == 0.0  # the env's last throttle_brake
    obs, *_ = env.step(np.array([0.0, -0.6], np.float32))
    assert obs["state"][5] == np.float32(-0.6)
    env.close()
