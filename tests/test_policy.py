"""Learned driving: segmentation observations, batched segmentation, policies as drivers, the shield,
behaviour cloning and train-policy."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv

import offroad_sim
from offroad_sim.cli import main
from offroad_sim.envs.segmentation_obs import (
    ObservationSpec,
    PolicyObservation,
    SegmentationObservation,
    VecSegmentation,
)
from offroad_sim.errors import InputError
from offroad_sim.learn.policy import (
    POLICY_FORMAT,
    LoadedPolicy,
    PolicyDriver,
    PolicyError,
    load_policy,
    save_policy,
)
from offroad_sim.learn.reward import StopShaping
from offroad_sim.perception.runtime.segmenter import Segmentation
from offroad_sim.rollout import Stack, run_driver

PX = 64  # camera size of these tests [px]


def dict_env(scenario: str = "trail_easy", px: int = PX, **kwargs) -> gym.Env:
    return gym.make(offroad_sim.ENV_ID, scenario=scenario, obs_type="dict", camera_width=px, camera_height=px,
                    **kwargs)  # fmt: skip


def constant_policy(folder, spec: ObservationSpec, steer: float, throttle: float):
    """A real SB3 PPO policy whose deterministic action is ``[steer, throttle]`` whatever it sees: its
    action layer's weights zeroed and its bias set (a policy with a known behaviour)."""
    env = SegmentationObservation(dict_env(), "oracle", spec)
    model = PPO("MultiInputPolicy", env, policy_kwargs=offroad_sim.policy_kwargs(), n_steps=16, batch_size=16,
                seed=0, device="cpu")  # fmt: skip
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.copy_(torch.tensor([steer, throttle]))
    env.close()
    meta = {
        "format": POLICY_FORMAT,
        "algorithm": "ppo",
        "observation": spec.to_dict(),
        "perception": "oracle",
    }
    return save_policy(folder, model, meta)


def test_segmentation_observation_passes_gymnasium_and_sb3_checkers():
    from gymnasium.utils.env_checker import check_env as gym_check

    spec = ObservationSpec(size_px=32, frames=3, confidence=True)
    env = SegmentationObservation(dict_env(), "oracle", spec)
    gym_check(env.unwrapped)  # the base env too
    check_env(env, warn=True)
    obs, _ = env.reset(seed=1)
    assert obs["labels"].shape == (3, 32, 32) and obs["labels"].dtype == np.uint8
    assert obs["labels"].max() < offroad_sim.classes.NUM_CLASSES
    assert obs["confidence"].shape == (1, 32, 32) and np.all(obs["confidence"] == 255)  # the oracle is sure
    assert obs["state"].shape == (4,)
    assert set(obs) == {"labels", "confidence", "state"}  # no pose, map or truth
    env.close()


def test_history_drops_the_oldest_frame():
    builder = PolicyObservation(ObservationSpec(size_px=8, frames=3), (16, 16))
    state = np.arange(6, dtype=np.float32)
    first = builder.reset(Segmentation(labels=np.full((16, 16), 1, np.uint8)), state)
    assert np.all(first["labels"] == 1)
    np.testing.assert_array_equal(first["state"], [0, 1, 4, 5])  # speed, yaw rate, last action
    nxt = builder.step(Segmentation(labels=np.full((16, 16), 6, np.uint8)), state)
    assert np.all(nxt["labels"][:2] == 1) and np.all(nxt["labels"][2] == 6)
    assert np.all(first["labels"] == 1)  # observations handed out are copies


def test_vec_frame_stack_accepts_the_observation():
    from stable_baselines3.common.vec_env import VecFrameStack

    spec = ObservationSpec(size_px=16, frames=1)
    venv = VecFrameStack(DummyVecEnv([lambda: SegmentationObservation(dict_env(), "oracle", spec)]), 3)
    obs = venv.reset()
    assert obs["labels"].shape == (1, 3, 16, 16)  # stacked on the channel axis
    venv.close()


def short_env(steps: int = 15) -> gym.Env:
    return gym.wrappers.TimeLimit(dict_env(), steps)


def same(a: dict, b: dict, exact: bool) -> None:
    """Equal observations; a model's labels and confidence up to the float rounding of a batch."""
    assert set(a) == set(b)
    for k in a:
        if k == "confidence" and not exact:  # within 1/255
            assert np.abs(a[k].astype(int) - b[k].astype(int)).max() <= 1
        elif k == "labels" and not exact:
            assert np.mean(a[k] == b[k]) > 0.999
        else:
            np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize("perception", ["oracle", "default"])
def test_batched_and_per_env_segmentation_give_the_same_observations(perception):
    from offroad_sim.perception.runtime import load_segmenter

    segmenter = None if perception == "oracle" else load_segmenter("default", runtime="torch")
    use = "oracle" if segmenter is None else segmenter
    spec = ObservationSpec(size_px=32, frames=2, confidence=True)
    seeds = [3, 4]
    # Episodes cut at 15 steps: the 40 steps below cross resets and terminal observations.
    per_env = DummyVecEnv([lambda: SegmentationObservation(short_env(), use, spec) for _ in seeds])
    batched = VecSegmentation(DummyVecEnv([lambda: short_env() for _ in seeds]), use, spec)
    for venv in (per_env, batched):
        venv.seed(5)
    a, b = per_env.reset(), batched.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        for k in a:
            if k == "confidence":  # float rounding of a batched forward pass: within 1/255
                assert np.abs(a[k].astype(int) - b[k].astype(int)).max() <= 1
            elif k == "labels" and segmenter is not None:
                assert np.mean(a[k] == b[k]) > 0.999
            else:
                np.testing.assert_array_equal(a[k], b[k])
        actions = np.stack([[rng.uniform(-1, 1), 1.0] for _ in seeds]).astype(np.float32)
        a, _, da, ia = per_env.step(actions)
        b, _, db, ib = batched.step(actions)
        np.testing.assert_array_equal(da, db)
        for i in np.flatnonzero(da):
            np.testing.assert_array_equal(
                ia[i]["terminal_observation"]["state"], ib[i]["terminal_observation"]["state"]
            )
    per_env.close()
    batched.close()


def test_terminal_observation_is_the_finished_episodes_last_frame():
    spec = ObservationSpec(size_px=16, frames=2)
    venv = VecSegmentation(DummyVecEnv([lambda: short_env(5)]), "oracle", spec)
    venv.reset()
    last = None
    for k in range(5):
        obs, _, dones, infos = venv.step(np.array([[0.0, 1.0]], np.float32))
        if k < 4:
            assert not dones[0]
            last = obs
    assert dones[0]
    term = infos[0]["terminal_observation"]
    assert term["labels"].shape == (2, 16, 16) and term["state"].shape == (4,)
    np.testing.assert_array_equal(term["labels"][0], last["labels"][0, 1])  # the history went on
    assert term["state"][0] > last["state"][0, 0]  # faster than the step before: full throttle
    np.testing.assert_array_equal(obs["labels"][0, 0], obs["labels"][0, 1])  # a new episode's history
    venv.close()


def test_ppo_on_segmentation_observations_save_load_round_trip(tmp_path):
    spec = ObservationSpec(size_px=32, frames=2)
    env = SegmentationObservation(dict_env(), "oracle", spec)
    model = PPO("MultiInputPolicy", env, policy_kwargs=offroad_sim.policy_kwargs(), n_steps=128, batch_size=64,
                n_epochs=1, seed=0, device="cpu")  # fmt: skip
    model.learn(256)
    assert model.num_timesteps >= 256
    folder = save_policy(tmp_path / "p", model, {"format": POLICY_FORMAT, "algorithm": "ppo",
                                                  "observation": spec.to_dict()})  # fmt: skip
    loaded = load_policy(folder)
    obs, _ = env.reset(seed=2)
    np.testing.assert_allclose(loaded.act(obs), np.clip(model.predict(obs, deterministic=True)[0], -1, 1))
    env.close()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_behaviour_cloning_lowers_its_loss_on_a_fixed_batch(algo):
    from offroad_sim.learn.imitation import Demonstrations, action_mse, behaviour_clone
    from offroad_sim.learn.policy import algorithm_class

    spec = ObservationSpec(size_px=16, frames=1)
    env = SegmentationObservation(dict_env(), "oracle", spec)
    extra = {"buffer_size": 100} if algo == "sac" else {}
    model = algorithm_class(algo)("MultiInputPolicy", env, policy_kwargs=offroad_sim.policy_kwargs(), seed=0,
                                  device="cpu", **extra)  # fmt: skip
    rng = np.random.default_rng(0)
    n = 256
    labels = rng.integers(0, 8, (n, 1, 16, 16)).astype(np.uint8)
    # The expert steers by the share of smooth trail (class 2) in the left half: learnable from labels.
    steer = (labels[:, 0, :, :8] == 2).mean(axis=(1, 2)) * 4 - 0.5
    demos = Demonstrations(
        obs={"labels": labels, "state": rng.normal(size=(n, 4)).astype(np.float32)},
        actions=np.stack([steer, np.full(n, 0.5)], axis=1).astype(np.float32),
        returns=np.zeros(n, np.float32),
        episode=np.zeros(n, np.int32),
    )
    idx = np.arange(n)
    before = action_mse(model, demos, idx)
    history = behaviour_clone(model, demos, epochs=30, batch_size=64, lr=1e-3, progress=False)
    after = action_mse(model, demos, idx)
    assert after < 0.3 * before
    assert history[-1]["train_action_mse"] < history[0]["train_action_mse"]
    env.close()


def _rock_case():
    from offroad_sim.world.placement import Placement, case_world

    return case_world("trail_easy", 0, Placement("rock", at_m=18.0))


def test_the_shield_brakes_for_a_rock_and_its_brakes_are_counted(tmp_path):
    folder = constant_policy(tmp_path / "gas", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    world = _rock_case()
    env = dict_env(px=128)
    plain = run_driver(env, PolicyDriver(folder, "oracle"), options={"world": world}, max_steps=150)
    assert plain.score["collisions"] == 1 and plain.score["shield_brakes"] == 0
    shielded = run_driver(
        env, PolicyDriver(folder, "oracle", shield=True), options={"world": world}, max_steps=150
    )
    assert shielded.score["collisions"] == 0
    assert shielded.score["shield_brakes"] >= 1
    kinds = [e["kind"] for e in shielded.events]
    assert "shield_brake" in kinds and kinds.count("shield_brake") == shielded.score["shield_brakes"]
    assert [e for e in shielded.score["events"] if e["kind"] == "shield_brake"]  # in the score's events too
    assert shielded.score["driver"].endswith("+shield")
    env.close()


def test_driving_a_saved_policy_is_deterministic_per_seed(tmp_path):
    from offroad_sim.rollout import run_episode

    folder = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=2), steer=0.1, throttle=0.4)
    stack = Stack("p", "oracle", camera_px=PX, policy=str(folder))
    runs = [run_episode("trail_easy", 7, stack, max_steps=40, progress=False) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].trajectory, runs[1].trajectory)
    assert runs[0].score == runs[1].score
    assert runs[0].score["policy"] == str(folder) and runs[0].score["distance_m"] > 1.0


def test_drive_with_a_policy_writes_score_and_video(tmp_path, capsys):
    folder = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=2), steer=0.0, throttle=0.5)
    out = tmp_path / "drive"
    code = main(["drive", "--policy", str(folder), "--shield", "--perception", "oracle", "--camera-px", "64",
                 "--max-steps", "12", "--out", str(out)])  # fmt: skip
    assert code == 0
    score = json.loads((out / "score.json").read_text())
    assert score["policy"] == str(folder) and score["shield"] is True and "shield_brakes" in score
    assert any(f.startswith("drive.") for f in score["files"])


@pytest.mark.parametrize(
    ("break_it", "needle"),
    [
        (lambda f: (f / "policy.json").unlink(), "policy.json is missing"),
        (lambda f: (f / "policy.json").write_text("{nope"), "not valid JSON"),
        (
            lambda f: (f / "policy.json").write_text(json.dumps({"format": 1, "algorithm": "dqn"})),
            "algorithm",
        ),
        (lambda f: (f / "model.zip").write_bytes(b"not a zip"), "cannot load"),
        (
            lambda f: (f / "policy.json").write_text(
                json.dumps({"format": 1, "algorithm": "ppo", "observation": {"size_px": 32, "frames": 2}})
            ),
            "does not match",
        ),
        (
            lambda f: (f / "policy.json").write_text(
                json.dumps({"format": 1, "algorithm": "ppo", "observation": {"size_px": 16, "frames": 99}})
            ),
            "frames",
        ),
    ],
)
def test_bad_policy_folders_exit_2_naming_the_problem(tmp_path, capsys, break_it, needle):
    folder = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=2), steer=0.0, throttle=0.5)
    break_it(folder)
    with pytest.raises(PolicyError, match=needle):
        load_policy(folder)
    code = main(["drive", "--policy", str(folder), "--max-steps", "2", "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err and str(folder) in err
    assert not (tmp_path / "o" / "score.json").exists()


def test_policy_flags_are_checked(tmp_path, capsys):
    assert main(["drive", "--policy", str(tmp_path / "absent"), "--out", str(tmp_path / "o")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["drive", "--shield", "--out", str(tmp_path / "o")]) == 2
    assert "--shield" in capsys.readouterr().err
    assert (
        main(
            [
                "regress",
                "--suite",
                "braking",
                "--perception",
                "oracle",
                "--shield",
                "--out",
                str(tmp_path / "r"),
            ]
        )
        == 2
    )


def test_a_campaign_stack_takes_a_policy_and_keeps_pilot_keys(tmp_path):
    from offroad_sim.rollout.stack import stack_from_dict

    folder = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.5)
    stack = stack_from_dict({"name": "pol", "perception": "oracle", "policy": str(folder), "shield": True})
    assert stack.policy == str(folder) and stack.shield
    assert stack.key != stack_from_dict({"name": "pol", "perception": "oracle", "policy": str(folder)}).key
    # Retrained in place (new weights, same path): another stack.
    before = stack.key
    constant_policy(folder, ObservationSpec(size_px=16, frames=1), steer=0.2, throttle=0.5)
    assert (
        stack_from_dict({"name": "pol", "perception": "oracle", "policy": str(folder), "shield": True}).key
        != before
    )
    # A pilot stack's key is what it was before policies existed (runs on disk stay resumable).
    assert "policy" not in Stack("d", "default").settings()
    with pytest.raises(InputError, match="shield"):
        stack_from_dict({"name": "x", "shield": True})
    with pytest.raises(InputError, match="policy"):
        stack_from_dict({"name": "x", "policy": str(tmp_path / "absent")})


def test_loaded_policy_is_a_driver_without_a_folder():
    spec = ObservationSpec(size_px=16, frames=1)
    env = SegmentationObservation(dict_env(), "oracle", spec)
    model = PPO("MultiInputPolicy", env, policy_kwargs=offroad_sim.policy_kwargs(), seed=0, device="cpu")
    env.close()
    driver = PolicyDriver(LoadedPolicy(model, spec, {}, "in_memory"), "oracle")
    base = dict_env()
    rec = run_driver(base, driver, seed=1, max_steps=5)
    assert rec.steps == 5 and driver.last_step.observation["labels"].shape == (1, 16, 16)
    base.close()


def test_train_policy_cli_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train-policy", "--perception", "oracle", "--mix", "trail_easy=1,cases=1", "--reward", "shaped",
            "--dagger-hazard-weight", "2", "--seeds", "0:4",
            "--eval-seeds", "10:11", "--bc-episodes", "1", "--bc-epochs", "1", "--timesteps", "256",
            "--n-envs", "1", "--eval-every", "0", "--checkpoint-every", "128", "--size-px", "16",
            "--workers", "1", "--depth", "--bc-brake-weight", "3", "--bc-anchor-batches", "2",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["algorithm"] == "ppo" and meta["observation"]["size_px"] == 16
    assert meta["observation"]["depth"] is True and "depth" in load_policy(out).spec.space().spaces
    assert meta["bc_brake_weight"] == 3 and meta["bc_anchor_batches"] == 2
    assert meta["mix"] == {"trail_easy": 1.0, "cases": 1.0} and meta["scenarios"] == ["trail_easy"]
    assert meta["reward"] == "shaped" and meta["shaping"] == StopShaping().to_dict()
    assert meta["training"]["env_steps"] >= 256 and meta["training"]["demo_steps"] > 0
    assert (out / "bc" / "model.zip").exists() and (out / "curves.png").exists()
    assert (out / "checkpoints" / "latest.zip").exists()
    assert main(args) == 2  # the folder holds a run: no silent overwrite
    assert "--resume" in capsys.readouterr().err
    longer = [a if a != "256" else "512" for a in args] + ["--resume"]
    assert main(longer) == 0
    meta2 = json.loads((out / "policy.json").read_text())
    assert meta2["training"]["env_steps"] >= 512
    assert meta2["training"]["demo_steps"] == meta["training"]["demo_steps"]  # demonstrations not redone
    load_policy(out)


def test_rl_zoo3_trains_with_the_shipped_hyperparameter_file(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("rl_zoo3")
    conf = Path(__file__).resolve().parent.parent / "envs" / "rl_zoo3" / "ppo.yml"
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", offroad_sim.ENV_ID, "--gym-packages",
           "offroad_sim", "-conf", str(conf), "-n", "64", "--eval-freq", "-1", "--log-folder", str(tmp_path),
           "-params", "n_steps:32", "batch_size:32", "n_envs:1", "--seed", "0"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    saved = list(tmp_path.glob("ppo/*/OffroadSim-TrailNav-v0.zip"))
    assert saved, list(tmp_path.rglob("*"))
    model = PPO.load(saved[0], device="cpu")
    assert set(model.observation_space.spaces) == {"labels", "state"}


def test_a_campaign_drives_a_policy_with_the_shield_and_records_its_columns(tmp_path):
    from offroad_sim.eval.campaign import run_campaign_dir
    from offroad_sim.eval.campaign.runner import read_run
    from offroad_sim.eval.campaign.spec import campaign_from_dict

    folder = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.5)
    spec = campaign_from_dict({"campaign": "pol", "scenarios": ["trail_easy"], "seeds": "0:1", "max_steps": 8,
                               "stacks": [{"name": "pol", "perception": "oracle", "policy": str(folder),
                                           "shield": True, "camera_px": 64}]})  # fmt: skip
    result = run_campaign_dir(spec, tmp_path / "run", workers=1, progress=False)
    assert result["errors"] == 0 and result["episodes"] == 1
    row = read_run(tmp_path / "run")[0].to_pylist()[0]
    assert row["policy"] == str(folder) and row["shield"] is True and row["shield_brakes"] == 0
    assert row["steps"] == 8


def test_recurrent_ppo_trains_resumes_and_carries_its_state_through_an_episode(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train-policy", "--algo", "recurrent_ppo", "--perception", "oracle", "--mix", "trail_easy=1,rock_on_trail=1",
            "--reward", "shaped", "--seeds", "0:4", "--eval-seeds", "10:11", "--timesteps", "256", "--n-envs", "2",
            "--eval-every", "0", "--checkpoint-every", "128", "--size-px", "16", "--frames", "1",
            "--workers", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["algorithm"] == "recurrent_ppo" and meta["hyperparameters"]["n_steps"] == 512
    assert main([*[a if a != "256" else "512" for a in args], "--resume"]) == 0
    policy = load_policy(out)
    assert policy.recurrent and json.loads((out / "policy.json").read_text())["training"]["env_steps"] >= 512
    # the same observation twice: the state it carries changes the second action; reset restores it
    obs = {k: np.zeros(v.shape, v.dtype) for k, v in policy.spec.space().spaces.items()}
    first, second = policy.act(obs), policy.act(obs)
    policy.reset()
    np.testing.assert_array_equal(policy.act(obs), first)
    assert not np.array_equal(first, second)
    stack = Stack("r", "oracle", camera_px=PX, policy=str(out))
    from offroad_sim.rollout import run_episode

    runs = [run_episode("trail_easy", 3, stack, max_steps=30, progress=False) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].trajectory, runs[1].trajectory)
    # cloning needs single-step targets: a recurrent run refuses it, naming the flags
    assert main([*args[:-1], str(tmp_path / "bc"), "--bc-episodes", "1"]) == 2
    assert "--bc-episodes 0" in capsys.readouterr().err
