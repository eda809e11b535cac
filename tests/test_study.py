"""`study closed-loop`: offline metrics against closed-loop driving over checkpoints."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from offroad_sim.errors import InputError
from offroad_sim.eval.studies.closed_loop import (
    CLOSED_LOOP_METRICS,
    checkpoints_of,
    correlations,
    study_closed_loop,
)
from offroad_sim.perception.training.train import TrainConfig, train_segmenter
from tests.test_train import TINY, write_dataset


def _episodes(phantoms: int, km_each: float = 0.1, n: int = 4) -> list[dict]:
    """``n`` episodes of ``km_each`` km with ``phantoms`` phantom brakes each, all goals, no collision."""
    return [{"distance_m": km_each * 1000, "phantom_brakes": phantoms, "collisions": 0, "success": True}] * n


def test_correlations_rank_and_bootstrap():
    offline = {f"c{i}": {"miou": m, "ece": 0.1} for i, m in enumerate((0.5, 0.6, 0.7, 0.8, 0.9))}
    episodes = {f"c{i}": _episodes(p) for i, p in enumerate((9, 7, 4, 2, 0))}
    corr = correlations(offline, episodes, reps=300, seed=1)
    assert set(corr) == set(CLOSED_LOOP_METRICS)
    ph = corr["phantom_brakes_per_km"]["miou"]
    assert ph["rho"] == pytest.approx(-1.0) and ph["p_value"] < 0.05
    assert -1.0 <= ph["lo"] <= ph["hi"] <= 1.0 and ph["hi"] <= 0.0
    assert math.isnan(corr["phantom_brakes_per_km"]["ece"]["rho"])  # a constant metric ranks nothing
    assert math.isnan(corr["goal_rate"]["miou"]["rho"])  # every episode reached its goal


def test_checkpoint_lists_are_checked(tmp_path):
    with pytest.raises(InputError, match="not a checkpoint folder"):
        checkpoints_of([str(tmp_path)], [])
    with pytest.raises(InputError, match="has no epochs"):
        checkpoints_of([], [str(tmp_path)])
    with pytest.raises(InputError, match="at least 3"):
        checkpoints_of(["default"], [])


@pytest.fixture(scope="module")
def run_with_epochs(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study")
    data = write_dataset(root / "data")
    cfg = TrainConfig(
        **TINY, data=data, out=root / "run", epochs=3, batch_size=4, steps_per_epoch=2, keep_epochs=True
    )
    train_segmenter(cfg)
    return root


def test_train_seg_keeps_every_epoch(run_with_epochs):
    epochs = sorted((run_with_epochs / "run" / "epochs").iterdir())
    assert [e.name for e in epochs] == ["epoch_001", "epoch_002", "epoch_003"]
    history = [json.loads((e / "model.json").read_text())["training"]["epochs_done"] for e in epochs]
    assert history == [1, 2, 3]
    assert (epochs[-1] / "model.safetensors").read_bytes() == (
        run_with_epochs / "run" / "model.safetensors"
    ).read_bytes()


def test_study_end_to_end_on_three_epochs(run_with_epochs):
    root = run_with_epochs
    ckpts = checkpoints_of([], [str(root / "run")])
    kw = dict(scenarios=("trail_easy",), seeds=(0, 2), workers=1, max_steps=6, reps=100, progress=False)
    doc = study_closed_loop(ckpts, root / "data", root / "out", **kw)
    assert [c["name"] for c in doc["checkpoints"]] == ["run/epoch_001", "run/epoch_002", "run/epoch_003"]
    for row in doc["checkpoints"]:
        assert row["episodes"] == 2 and 0.0 <= row["offline"]["miou"] <= 1.0
        gr = row["closed_loop"]["goal_rate"]
        assert gr["lo"] <= gr["value"] <= gr["hi"]
    for cname in CLOSED_LOOP_METRICS:
        for v in doc["correlations"][cname].values():
            assert math.isnan(v["rho"]) or -1.0 <= v["rho"] <= 1.0
    for name in ("study.json", "study.md", "scatter.png", "correlations.png"):
        assert (root / "out" / name).is_file()
    assert (root / "out" / "campaign" / "episodes.parquet").is_file()
    again = study_closed_loop(ckpts, root / "data", root / "out", **kw)  # resumes: nothing new to drive
    assert again["checkpoints"] == json.loads(json.dumps(doc["checkpoints"]))


ALL_TRAIL = """
import numpy as np
from offroad_sim.perception.runtime.segmenter import Segmentation


class AllTrail:
    name = "all_trail"

    def predict(self, rgb):
        return Segmentation(labels=np.full(rgb.shape[:2], 2, np.uint8))  # smooth_trail everywhere


def factory():
    return AllTrail()
"""


def test_any_perception_source_is_scored_offline_and_joins_the_study(run_with_epochs, tmp_path, monkeypatch):
    from offroad_sim.classes import CLASS_NAMES
    from offroad_sim.perception.metrics.evaluate import evaluate_perception

    (tmp_path / "all_trail_seg.py").write_text(ALL_TRAIL)
    monkeypatch.syspath_prepend(str(tmp_path))
    data = run_with_epochs / "data"
    oracle = evaluate_perception("oracle", data, tmp_path / "oracle", progress=False)
    assert oracle["miou"] == pytest.approx(1.0) and oracle["pixel_accuracy"] == pytest.approx(1.0)
    assert oracle["ece"] is None  # labels only: no probabilities, no calibration
    flat = evaluate_perception("all_trail_seg:factory", data, tmp_path / "flat", progress=False)
    smooth = flat["per_class"]["smooth_trail"]
    assert CLASS_NAMES[2] == "smooth_trail" and smooth["recall"] == pytest.approx(
        1.0
    )  # every pixel is called trail
    truth = np.asarray(flat["confusion"])[:8].sum(axis=1)  # one-vs-rest (paper eq. 1): the true trail share
    assert smooth["accuracy"] == pytest.approx(truth[2] / truth.sum())
    assert 0.0 < flat["pixel_accuracy"] < 1.0 and flat["miou"] < 0.5
    assert (tmp_path / "flat" / "metrics.json").is_file() and (tmp_path / "flat" / "confusion.png").is_file()
    ckpts = checkpoints_of(["all_trail_seg:factory"], [str(run_with_epochs / "run")])
    assert ckpts[0] == ("factory", "all_trail_seg:factory") and len(ckpts) == 4
    kw = dict(scenarios=("trail_easy",), seeds=(0, 1), workers=1, max_steps=4, reps=50, progress=False)
    doc = study_closed_loop(ckpts, data, tmp_path / "study", **kw)
    row = doc["checkpoints"][0]
    assert row["name"] == "factory" and row["episodes"] == 1
    assert row["offline"]["miou"] == pytest.approx(flat["miou"])
    with pytest.raises(InputError, match="nowhere"):
        checkpoints_of(["nowhere/x.onnx"], [])
