"""A user's own driver (``--driver package.module:factory``) through the one episode runner: in
``drive``, in a campaign's spawned workers, with its code in the stack key, and bad entry points
exiting 2 with the entry point named."""

from __future__ import annotations

import json
import sys

import pytest

from offroad_sim.cli import main

DRIVER = '''
import numpy as np


class Straight:
    """Drives straight at a fixed throttle."""

    def __init__(self, throttle):
        self.name, self.throttle, self.resets = "straight", throttle, 0

    def reset(self, env):
        self.resets += 1

    def act(self, env, obs, info):
        return np.array([0.0, self.throttle], np.float32)


def make(stack):
    return Straight(0.4 if stack.perception == "oracle" else 0.2)


def broken(stack):
    return object()
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_planner.py").write_text(DRIVER)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # spawned campaign workers import it by name
    yield tmp_path
    sys.modules.pop("my_planner", None)


def test_drive_with_a_user_driver_writes_its_score_and_video(user_module, tmp_path):
    out = tmp_path / "d"
    args = [
        "drive",
        "--scenario",
        "trail_easy",
        "--max-steps",
        "15",
        "--driver",
        "my_planner:make",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    score = json.loads((out / "score.json").read_text())
    assert score["driver"] == "straight" and score["steps"] == 15 and score["distance_m"] > 1.0
    assert "drive.mp4" in score["files"]


def test_a_campaign_drives_a_user_driver_in_spawned_workers_and_keys_its_code(user_module, tmp_path):
    from offroad_sim.eval.campaign import run_campaign_dir
    from offroad_sim.eval.campaign.runner import read_run
    from offroad_sim.eval.campaign.spec import campaign_from_dict
    from offroad_sim.rollout.stack import stack_from_dict

    raw = {"campaign": "mine", "scenarios": ["trail_easy"], "seeds": "0:2", "max_steps": 10,
           "stacks": [{"name": "mine", "perception": "oracle", "driver": "my_planner:make", "camera_px": 64}]}  # fmt: skip
    result = run_campaign_dir(campaign_from_dict(raw), tmp_path / "run", workers=2, progress=False)
    assert result["errors"] == 0 and result["episodes"] == 2
    rows = read_run(tmp_path / "run")[0].to_pylist()
    assert all(r["steps"] == 10 and r["distance_m"] > 0.5 for r in rows)
    key = stack_from_dict(raw["stacks"][0]).key
    (user_module / "my_planner.py").write_text(DRIVER + "\n# edited\n")
    assert stack_from_dict(raw["stacks"][0]).key != key  # the code changed: another stack
    assert (
        stack_from_dict({"name": "p", "perception": "oracle"}).key
        == stack_from_dict({"name": "p", "perception": "oracle", "driver": None}).key
    )


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ("my_planner:broken", "my_planner:broken returned object with no reset, act method"),
        ("my_planner:nothing", "'my_planner' has no 'nothing'"),
        ("no_such_module_xyz:make", "cannot import 'no_such_module_xyz'"),
        ("my_planner", "expected package.module:factory"),
    ],
)
def test_bad_user_drivers_exit_2_naming_the_entry_point(user_module, tmp_path, capsys, entry, message):
    out = tmp_path / "bad"
    assert main(["drive", "--max-steps", "3", "--no-video", "--driver", entry, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()
