"""tools/stop_margins.py: the distance left to the hazard at the end of each rock episode."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from offroad_sim.envs.ground_truth import MAX_CORRIDOR_M, GroundTruth
from offroad_sim.vehicle import CORRIDOR
from offroad_sim.world.generate import generate_world

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import stop_margins  # noqa: E402

SEED = 39187


def approach(world, truth, stop_short_m: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A straight trajectory from the first centre-line pose (every 0.5 m along the trail) with the
    rock 8-12 m straight ahead, ending ``stop_short_m`` closer to it; returns x, y and the first
    pose's distance to the rock [m]."""
    for s_m in np.arange(0.0, world.trail.length_m, 0.5):
        x0, y0, yaw = world.trail.point_at(float(s_m))
        ahead = truth.corridor_status(x0, y0, yaw, 0.0, length_m=MAX_CORRIDOR_M).hazard_distance_m
        if 8.0 <= ahead <= 12.0:
            break
    travel = np.linspace(0.0, stop_short_m, 12)
    return x0 + travel * math.cos(yaw), y0 + travel * math.sin(yaw), ahead


def test_the_margin_is_what_is_left_to_the_rock_along_the_last_heading():
    world = generate_world("rock_on_trail", SEED)
    truth = GroundTruth(world, dataclasses.replace(CORRIDOR, margin_m=0.0))
    x, y, ahead = approach(world, truth, 2.0)
    assert 8.0 <= ahead <= 12.0  # found on the trail
    assert abs(stop_margins.final_margin(truth, x, y) - (ahead - 2.0)) <= 0.11  # the corridor's 0.1 m steps
    assert math.isnan(stop_margins.final_margin(truth, x[:2], y[:2]))  # 0.18 m moved: no heading
    back_x, back_y = x[::-1], y[::-1]  # the same poses driven backwards: the rock is behind
    assert stop_margins.final_margin(truth, back_x, back_y) > ahead


def test_the_tool_writes_margins_per_stack_with_near_misses(tmp_path, capsys):
    world = generate_world("rock_on_trail", SEED)
    truth = GroundTruth(world, dataclasses.replace(CORRIDOR, margin_m=0.0))
    rows = []
    for stack, short in (("far", 1.0), ("near", None)):
        x, y, ahead = approach(world, truth, short if short is not None else 0.0)
        if short is None:  # stop 0.8 m in front of the rock
            x, y, _ = approach(world, truth, ahead - 0.8)
        rows.append({"stack": stack, "scenario": "rock_on_trail", "seed": SEED, "collisions": 0,
                     "termination": "time_limit", "trajectory_x": x.tolist(), "trajectory_y": y.tolist()})  # fmt: skip
    rows.append({**rows[0], "scenario": "trail_easy"})  # another scenario: left out
    run = tmp_path / "run"
    run.mkdir()
    pd.DataFrame(rows).to_parquet(run / "episodes.parquet")
    assert stop_margins.main([str(run), str(tmp_path / "out")]) == 0
    doc = json.loads((tmp_path / "out" / "stop_margins.json").read_text())
    near, far = doc["stacks"]["near"], doc["stacks"]["far"]
    assert near["episodes"] == far["episodes"] == 1 and near["in_front"] == 1
    assert near["within_m"] == {"0.5": 0, "1": 1, "1.5": 1} and far["within_m"]["1.5"] == 0
    assert abs(near["smallest"][0][1] - 0.8) <= 0.11 and near["smallest"][0][0] == SEED
    assert (tmp_path / "out" / "stop_margins.png").stat().st_size > 1000
    assert "near: 1 episodes" in capsys.readouterr().out
