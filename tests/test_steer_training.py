"""Steering DAgger (``train-steer``): the recorder's labels, the fit moving the steering to the
pilot's and leaving the throttle, the policy folder it writes, resume and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from offroad_sim.cli import main
from offroad_sim.envs.segmentation_obs import ObservationSpec
from offroad_sim.errors import InputError
from offroad_sim.learn.imitation import Demonstrations
from offroad_sim.learn.policy import META_FILE, PolicyDriver, load_policy
from offroad_sim.learn.steer_training import SteerRecorder, SteerTrainConfig
from offroad_sim.rollout import run_driver
from tests.test_policy import constant_policy, dict_env


class _Spy:
    """A driver that passes to another and keeps what it returned."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.out = inner, inner.name, []

    def reset(self, env) -> None:
        self.inner.reset(env)

    def act(self, env, obs, info):
        a = np.asarray(self.inner.act(env, obs, info), np.float32)
        self.out.append(a.copy())
        return a


def test_the_recorder_labels_the_pilots_steering_and_the_policys_own_throttle_while_the_policy_drives(
    tmp_path,
):
    base = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=1), steer=0.3, throttle=0.5)
    learner = PolicyDriver(str(base), "oracle")
    rec = SteerRecorder(learner, "ideal")
    rec.expert = _Spy(rec.expert)
    driven = []
    env = dict_env(px=64)
    run_driver(
        env, rec, seed=30000, max_steps=25, on_step=lambda v: driven.append(np.array(v.action, np.float32))
    )
    env.close()
    labels = np.stack(rec.labels)
    expert = np.stack(rec.expert.out)
    assert len(labels) == len(expert) == 25
    np.testing.assert_allclose(labels[:, 0], expert[:, 0])  # the pilot's steering
    np.testing.assert_allclose(labels[:, 1], 0.5, atol=1e-5)  # the policy's own throttle
    assert np.abs(expert[:, 0] - 0.3).max() > 0.05  # the pilot steers otherwise than the policy ...
    np.testing.assert_allclose(np.stack(driven)[:, 0], 0.3, atol=1e-5)  # ... and the policy drives
    assert rec.steer_gap()["mean"] == pytest.approx(float(np.mean(np.abs(expert[:, 0] - 0.3))), abs=1e-5)


def test_train_steer_moves_the_steering_to_the_pilots_keeps_the_throttle_and_resumes(tmp_path, capsys):
    base = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=1), steer=0.4, throttle=0.5)
    out = tmp_path / "steer"
    args = ["train-steer", "--policy", str(base), "--perception", "oracle", "--rig", "ideal", "--mix", "trail_easy",
            "--seeds", "30000:30010", "--episodes", "2", "--rounds", "1", "--epochs", "4", "--lr", "0.001",
            "--workers", "1", "--camera-px", "64", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    demos = Demonstrations.load(out / "demos" / "round_0.npz")
    assert len(demos) > 20 and np.unique(demos.episode).size == 2
    tuned, before = load_policy(out), load_policy(base)
    own = lambda pol: np.stack([pol.act({k: v[i] for k, v in demos.obs.items()}) for i in range(len(demos))])  # noqa: E731
    a_before, a_after = own(before), own(tuned)
    gap_before = np.mean(np.abs(a_before[:, 0] - demos.actions[:, 0]))
    gap_after = np.mean(np.abs(a_after[:, 0] - demos.actions[:, 0]))
    assert gap_after < 0.6 * gap_before  # cloned towards the pilot's steering
    assert np.abs(a_after[:, 1] - 0.5).mean() < 0.1  # the throttle stays the policy's
    meta = json.loads((out / META_FILE).read_text())
    assert meta["stage"] == "steer_dagger" and meta["base_policy"] == str(base)
    record = meta["steer_training"]
    assert record["rounds"][0]["driven_by"] == str(base) and "train-steer" in record["command"]
    assert record["rounds"][0]["driving"]["trail_episodes"] == 2 and (out / "rounds.png").exists()
    stamp = (out / "demos" / "round_0.npz").stat().st_mtime_ns
    assert main(args) == 2 and "--resume" in capsys.readouterr().err
    assert main([*args, "--resume", "--rounds", "2"]) == 0
    assert (out / "demos" / "round_0.npz").stat().st_mtime_ns == stamp  # not recorded again
    resumed = json.loads((out / META_FILE).read_text())["steer_training"]
    assert [r["round"] for r in resumed["rounds"]] == [0, 1]
    assert resumed["rounds"][1]["driven_by"] == str(out / "rounds" / "round_0")  # round k - 1 drove round k
    assert resumed["rounds"][1]["pairs"] > resumed["rounds"][0]["pairs"]  # the data of all rounds
    assert resumed["wall_s"] > record["wall_s"]
    assert resumed["cpu_s"] > record["cpu_s"] > 0  # CPU time of both runs, the recording included


@pytest.mark.parametrize(
    ("changes", "needle"),
    [({"episodes": 0}, "--episodes"), ({"lr": 0.5}, "--lr"), ({"seeds": (5, 5)}, "--seeds")],
)
def test_bad_settings_name_the_flag(tmp_path, changes, needle):
    with pytest.raises(InputError, match=needle):
        SteerTrainConfig(out=tmp_path, policy="default", **changes)


def test_train_steer_refuses_a_missing_or_recurrent_policy_before_recording(tmp_path, capsys):
    out = tmp_path / "steer"
    assert main(["train-steer", "--policy", str(tmp_path / "absent"), "--out", str(out)]) == 2
    assert "absent" in capsys.readouterr().err and not out.exists()
    base = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.5)
    meta = json.loads((base / META_FILE).read_text())
    (base / META_FILE).write_text(json.dumps({**meta, "algorithm": "recurrent_ppo"}))
    assert main(["train-steer", "--policy", str(base), "--out", str(out)]) == 2
    assert "recurrent_ppo" in capsys.readouterr().err and not out.exists()
    assert (
        main(["train-steer", "--policy", str(base), "--rig", "zed3", "--out", str(out)]) == 2
    )  # before workers
    assert "'zed3' is neither a shipped rig" in capsys.readouterr().err and not out.exists()


def test_the_shipped_steering_policy_loads_with_its_head_and_says_what_made_it():
    from pathlib import Path

    from offroad_sim.resources import policy_dir

    folder = Path(__file__).resolve().parents[1] / "policies" / "policy_stop"
    policy = load_policy(folder)
    head = policy.brake_head.config
    assert head.on == 0.925 and head.hold_lead_steps == 2 and head.release_coast_steps == 10
    meta = json.loads((folder / META_FILE).read_text())
    record = meta["steer_training"]
    assert meta["stage"] == "steer_dagger" and record["command"].startswith("offroad-sim train-steer ")
    assert [r["round"] for r in record["rounds"]] == [0, 1, 2, 3]
    assert record["rounds"][0]["driving"]["steer_gap"] > record["rounds"][-1]["driving"]["steer_gap"]
    brake = meta["brake_training"]
    assert brake["draft_epochs"] == 3 and [r["epochs"] for r in brake["rounds"]] == [3, 3, 3, 3, 3, 6]
    assert (folder / "POLICY_CARD.md").exists()
    assert policy_dir("default") == folder  # it is the shipped policy
    sibling = load_policy(folder.parent / "policy_steer")  # the shipped policy before it, kept
    assert sibling.brake_head.config.release_coast_steps == 0 and sibling.brake_head.config.on == 0.925


def test_a_record_says_which_folder_default_named():
    from offroad_sim.resources import DEFAULT_POLICY, policy_record

    # "default" names another folder after a release changes the shipped policy
    assert policy_record("default") == f"default (policies/{DEFAULT_POLICY})"
    assert policy_record("runs/grid_r6_c1") == "runs/grid_r6_c1"
