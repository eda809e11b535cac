"""Tests of the segmentation training data, training loop, resume and the studies (tiny synthetic data)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

import offroad_sim
from offroad_sim.classes import (
    GRASS,
    HIGH_VEGETATION,
    LOW_VEGETATION,
    OBSTACLE,
    PUDDLE,
    ROUGH_TRAIL,
    SKY,
    SMOOTH_TRAIL,
)
from offroad_sim.eval.studies.papers import study_attention, study_augmentation
from offroad_sim.io import write_json, write_png
from offroad_sim.perception.data.datasets import (
    Normalization,
    SegmentationDataset,
    load_split,
    manifest_hash,
    sample_geometry,
)
from offroad_sim.perception.data.palettes import IGNORE_INDEX, load_palette, write_label_png
from offroad_sim.perception.runtime.checkpoint import CheckpointError, load_checkpoint
from offroad_sim.perception.training.train import HISTORY_FILE, STATE_FILE, TrainConfig, train_segmenter

SPLITS = {"train": 6, "val": 2, "test": 2}
# A small, fast model for the loop tests (1 thread: the test machine is shared).
TINY = {"model": "psp_fcn", "width": 0.0625, "threads": 1, "progress": False}

# Mean RGB of each YCOR class in the synthetic frames.
_APPEARANCE = {
    SKY: (120, 170, 230),
    ROUGH_TRAIL: (125, 90, 60),
    SMOOTH_TRAIL: (175, 165, 145),
    PUDDLE: (60, 70, 95),
    GRASS: (110, 165, 60),
    HIGH_VEGETATION: (35, 75, 30),
    LOW_VEGETATION: (70, 125, 45),
    OBSTACLE: (140, 140, 140),
}


def synthetic_frame(rng: np.random.Generator, size: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """A trail scene: sky above a horizon, trees at the horizon, grass with a trail, a rock, a bush."""
    labels = np.full((size, size), GRASS, dtype=np.uint8)
    rows, cols = np.mgrid[0:size, 0:size]
    horizon = int(rng.integers(int(0.3 * size), int(0.45 * size)))
    labels[rows < horizon] = SKY
    labels[
        (rows >= horizon) & (rows < horizon + size // 16) & ((cols < size // 4) | (cols > 3 * size // 4))
    ] = HIGH_VEGETATION
    centre = size / 2 + rng.uniform(-size / 8, size / 8)
    depth = (rows - horizon) / (size - horizon)
    half_width = 1 + depth * size * 0.25
    trail = (rows >= horizon) & (np.abs(cols - centre) < half_width)
    labels[trail & (depth < 0.5)] = SMOOTH_TRAIL
    labels[trail & (depth >= 0.5)] = ROUGH_TRAIL
    labels[trail & ((rows - size * 0.8) ** 2 / 9 + (cols - centre) ** 2 / 16 < 1)] = PUDDLE
    side = size // 10
    top, left = int(rng.integers(horizon + 2, size - side)), int(rng.integers(0, size // 5))
    labels[top : top + side, left : left + side] = OBSTACLE
    labels[top : top + side, size - left - side : size - left] = LOW_VEGETATION
    colours = np.array([_APPEARANCE[c] for c in range(8)], dtype=np.float64)
    rgb = colours[labels] + rng.normal(0.0, 8.0, (size, size, 3))
    return np.clip(rgb, 0, 255).astype(np.uint8), labels


def write_dataset(root: Path, splits: dict[str, int] = SPLITS, size: int = 64, seed: int = 0) -> Path:
    """Writes a tiny data folder in the simulator's layout (``<split>/iid000000/rgb.png + labels.png``)."""
    palette = load_palette("ycor")
    rng = np.random.default_rng(seed)
    for split, count in splits.items():
        for i in range(count):
            rgb, labels = synthetic_frame(rng, size)
            sample = root / split / f"iid{i:06d}"
            write_png(sample / "rgb.png", rgb)
            write_label_png(sample / "labels.png", labels, palette)
    write_json(
        root / "manifest.json",
        {
            "scenario": "synthetic",
            "seeds": {s: [0, n] for s, n in splits.items()},
            "camera": {"size": size},
            "class_set": "ycor8",
            "counts": splits,
        },
    )
    return root


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data"))


# --------------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------------


def test_load_split_and_manifest_hash(data: Path) -> None:
    split = load_split(data, "train")
    assert split.images.shape == (6, 64, 64, 3) and split.labels.shape == (6, 64, 64)
    assert split.sample_ids[0] == "iid000000"
    assert set(np.unique(split.labels)) <= set(range(8))
    assert manifest_hash(data) == hashlib.sha256((data / "manifest.json").read_bytes()).hexdigest()
    assert manifest_hash(data / "train") is None


def test_normalization_matches_channel_statistics(data: Path) -> None:
    images = load_split(data, "train").images
    norm = Normalization.of_images(images)
    pixels = images.reshape(-1, 3) / 255.0
    np.testing.assert_allclose(norm.mean, pixels.mean(axis=0), rtol=1e-9)
    np.testing.assert_allclose(norm.std, pixels.std(axis=0), rtol=1e-9)
    x = norm.to_tensor(images[:2])
    assert x.shape == (2, 3, 64, 64) and x.dtype == torch.float32
    expected = (images[1, 5, 7, 2] / 255.0 - norm.mean[2]) / norm.std[2]
    assert float(x[1, 2, 5, 7]) == pytest.approx(expected, rel=1e-5)
    assert Normalization.from_meta(norm.to_meta()) == norm


def test_geometry_of_crops_and_resized_frames() -> None:
    # 64 x 64 frames: six 32 x 32 squares; training crops resized to 48 see objects 1.5 x larger.
    assert sample_geometry((64, 64), "crop", None).sample_size == (32, 32)
    assert sample_geometry((64, 64), "crop", None).input_size == (64, 64)
    assert sample_geometry((64, 64), "crop", 48).input_size == (96, 96)
    assert sample_geometry((64, 96), "none", 32).sample_size == (32, 48)
    with pytest.raises(ValueError, match="size"):
        sample_geometry((64, 64), "none", 0)


def test_augmented_dataset_is_deterministic_and_converts_classes(data: Path) -> None:
    split = load_split(data, "train")
    split.labels[0, :2, :] = IGNORE_INDEX  # void pixels must stay void after conversion and cropping
    ds = SegmentationDataset(split, class_set="fcn6", augment="crop_mirror_hsv", seed=3)
    assert len(ds) == 6 * 24 and ds.samples_per_image == 24
    image, labels = ds[0]
    assert image.shape == (3, 32, 32) and labels.shape == (32, 32) and labels.dtype == torch.int64
    assert set(torch.unique(labels).tolist()) <= {0, 1, 2, 3, 4, 5, IGNORE_INDEX}
    assert (labels[:2] == IGNORE_INDEX).all()
    again = SegmentationDataset(split, class_set="fcn6", augment="crop_mirror_hsv", seed=3)
    other = SegmentationDataset(split, class_set="fcn6", augment="crop_mirror_hsv", seed=4)
    hsv = 2 * 6 + 1  # first HSV variant, second crop: depends on the seed
    assert torch.equal(again[hsv][0], ds[hsv][0])
    assert not torch.equal(other[hsv][0], ds[hsv][0])
    # Crop 0 is the top-left 32 px square; fcn6 "vegetation" (5) merges YCOR ids 5, 6 and 7.
    vegetation = np.isin(split.labels[0], (HIGH_VEGETATION, LOW_VEGETATION, OBSTACLE))
    assert (ds.sample(0)[1][2:] == 5).sum() == vegetation[2:32, :32].sum()


def test_whole_frame_mirror_hsv_preset_keeps_frames_and_aligns_labels(data: Path) -> None:
    split = load_split(data, "train")
    ds = SegmentationDataset(split, augment="mirror_hsv", seed=0)
    assert ds.samples_per_image == 4 and len(ds) == 4 * len(split)
    assert ds.geometry.sample_size == ds.geometry.input_size == split.frame_size  # no crop, no resize
    (rgb, labels), (m_rgb, m_labels), (h_rgb, h_labels), (mh_rgb, mh_labels) = (
        ds.sample(k) for k in range(4)
    )
    assert np.array_equal(rgb, split.images[0]) and np.array_equal(labels, split.labels[0])
    assert np.array_equal(m_rgb, rgb[:, ::-1]) and np.array_equal(m_labels, labels[:, ::-1])
    assert np.array_equal(h_labels, labels) and not np.array_equal(h_rgb, rgb)  # photometric only
    assert np.array_equal(mh_labels, labels[:, ::-1]) and not np.array_equal(mh_rgb, m_rgb)
    assert np.array_equal(SegmentationDataset(split, augment="mirror_hsv", seed=0).sample(2)[0], h_rgb)


def test_config_rejects_bad_fields(data: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="class_weights"):
        TrainConfig(
            model="psp_fcn", data=data, out=tmp_path, class_set="fcn6", class_weights=(("obstacle", 2.0),)
        )
    with pytest.raises(ValueError, match="model"):
        TrainConfig(model="unet", data=data, out=tmp_path)
    with pytest.raises(ValueError, match="epochs"):
        TrainConfig(model="psp_fcn", data=data, out=tmp_path, epochs=0)
    with pytest.raises(ValueError, match="augmentation preset"):
        TrainConfig(model="psp_fcn", data=data, out=tmp_path, augment="flip")
    weights = TrainConfig(model="psp_fcn", data=data, out=tmp_path, class_set="fcn6").weights()
    assert weights == {
        "sky": 1.0,
        "rough_trail": 1.5,
        "smooth_trail": 1.5,
        "puddle": 1.0,
        "traversable_grass": 1.0,
        "vegetation": 1.0,
    }


# --------------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------------


def test_training_writes_checkpoint_history_and_resumes_exactly(data: Path, tmp_path: Path) -> None:
    base = dict(TINY, data=data, batch_size=4, augment="crop", steps_per_epoch=3)
    straight = train_segmenter(TrainConfig(**base, out=tmp_path / "straight", epochs=2))
    first = train_segmenter(TrainConfig(**base, out=tmp_path / "resumed", epochs=1))
    out = first.out
    for name in ("model.safetensors", "model.json", HISTORY_FILE, STATE_FILE, "history.png"):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())
    assert first.epochs == 1 and [h["epoch"] for h in first.history] == [1]

    resumed = train_segmenter(TrainConfig(**base, out=out, epochs=2, resume=True))
    assert [h["epoch"] for h in resumed.history] == [1, 2]
    assert resumed.history[0] == first.history[0]
    history = json.loads((out / HISTORY_FILE).read_text())["history"]
    assert [h["epoch"] for h in history] == [1, 2]
    for record in history:
        assert 0.0 <= record["val_miou"] <= 1.0 and 0.0 <= record["train_miou"] <= 1.0
        assert record["steps"] == 3

    # Resuming repeats the uninterrupted run: same sample order, same RNG, same optimiser state.
    assert [h["train_loss"] for h in resumed.history] == [h["train_loss"] for h in straight.history]
    a, meta = load_checkpoint(out)
    b, _ = load_checkpoint(straight.out)
    assert all(torch.equal(a[k], b[k]) for k in a)

    assert meta["architecture"] == "psp_fcn" and meta["build_options"] == {"width": 0.0625}
    assert meta["classes"][0] == "sky" and len(meta["palette"]) == 8
    assert meta["input_size"] == [64, 64]  # native 32 px crops: the model runs on whole 64 px frames
    assert meta["data_manifest_hash"] == manifest_hash(data)
    training = meta["training"]
    assert training["epochs_done"] == 2 and training["augment"] == "crop" and training["seed"] == 0
    assert training["class_weights"]["rough_trail"] == 1.5 and training["wall_time_s"] > 0
    assert training["samples_per_epoch"] == 12 and training["train_samples"] == 36
    assert [h["epoch"] for h in meta["metrics"]["history"]] == [1, 2]
    assert meta["metrics"]["val"]["miou"] == pytest.approx(history[-1]["val_miou"])
    assert set(meta["metrics"]["val"]["per_class"]) == set(meta["classes"])

    # Resuming to an epoch already reached trains nothing; changed settings are refused.
    again = train_segmenter(TrainConfig(**base, out=out, epochs=2, resume=True))
    assert again.history == resumed.history
    with pytest.raises(ValueError, match="batch_size"):
        train_segmenter(TrainConfig(**{**base, "batch_size": 2}, out=out, epochs=3, resume=True))
    with pytest.raises(ValueError, match="no training state"):
        train_segmenter(TrainConfig(**base, out=tmp_path / "empty", epochs=1, resume=True))


def test_loss_decreases_on_a_fixed_tiny_set(data: Path, tmp_path: Path) -> None:
    result = train_segmenter(TrainConfig(**TINY, data=data, out=tmp_path / "fit", epochs=4, batch_size=2))
    losses = [h["train_loss"] for h in result.history]
    assert losses[-1] < 0.8 * losses[0] and max(losses[1:]) < losses[0], losses
    assert 0.0 <= result.val_metrics["miou"] <= 1.0


def test_cosine_schedule_runs_from_lr_to_one_percent(data: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(model="psp_fcn", data=data, out=tmp_path, epochs=5, lr=1e-3, lr_schedule="cosine")
    rates = [cfg.epoch_lr(e) for e in range(1, 6)]
    assert rates[0] == pytest.approx(1e-3) and rates[-1] == pytest.approx(1e-5)
    assert all(a > b for a, b in zip(rates, rates[1:], strict=False))
    assert rates[2] == pytest.approx(0.5 * (1e-3 + 1e-5))  # half way: the mean of both ends
    assert TrainConfig(model="psp_fcn", data=data, out=tmp_path, epochs=5).epoch_lr(5) == 1e-3
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(model="psp_fcn", data=data, out=tmp_path, lr_schedule="step")


def test_init_fine_tunes_from_a_checkpoint_and_refuses_a_mismatch(data: Path, tmp_path: Path) -> None:
    base = dict(TINY, data=data, batch_size=2, steps_per_epoch=2)
    first = train_segmenter(TrainConfig(**base, out=tmp_path / "first", epochs=2, lr_schedule="cosine"))
    assert [h["lr"] for h in first.history] == pytest.approx([1e-3, 1e-5])
    start, start_meta = load_checkpoint(first.out)

    # One step at a tiny rate: the weights stay next to the initial ones, far from a fresh model's.
    other = write_dataset(tmp_path / "other", seed=1)  # other frames, other channel statistics
    tuned = train_segmenter(
        TrainConfig(**{**base, "data": other}, out=tmp_path / "tuned", epochs=1, lr=1e-7, init=first.out)
    )
    weights, meta = load_checkpoint(tuned.out)
    fresh = train_segmenter(TrainConfig(**base, out=tmp_path / "fresh", epochs=1, lr=1e-7))
    fresh_weights, _ = load_checkpoint(fresh.out)
    key = next(k for k in weights if weights[k].dtype.is_floating_point and weights[k].numel() > 100)
    assert torch.allclose(weights[key], start[key], atol=1e-4)
    assert not torch.allclose(fresh_weights[key], start[key], atol=1e-4)
    # The inputs the weights were trained on, not the new data's statistics:
    assert meta["normalization"] == start_meta["normalization"]
    assert meta["normalization"] != Normalization.of_images(load_split(other, "train").images).to_meta()
    assert meta["training"]["init"] == str(first.out)

    with pytest.raises(CheckpointError, match="shape mismatch"):
        train_segmenter(
            TrainConfig(**{**base, "width": 0.125}, out=tmp_path / "wide", epochs=1, init=first.out)
        )
    with pytest.raises(ValueError, match="init: .*'architecture' is 'psp_fcn'"):
        train_segmenter(
            TrainConfig(**{**base, "model": "baseline_fcn"}, out=tmp_path / "fcn", epochs=1, init=first.out)
        )
    with pytest.raises(FileNotFoundError, match="checkpoint file missing"):
        train_segmenter(TrainConfig(**base, out=tmp_path / "none", epochs=1, init=tmp_path / "missing"))


def test_init_grows_a_plain_deeplab_into_one_with_the_fine_refinement(data: Path, tmp_path: Path) -> None:
    base = dict(TINY, model="deeplabv3plus_resnet18", data=data, batch_size=2, steps_per_epoch=2)
    plain = train_segmenter(TrainConfig(**base, out=tmp_path / "plain", epochs=1))
    grown = train_segmenter(
        TrainConfig(
            **base, out=tmp_path / "grown", epochs=1, lr=1e-9, init=plain.out, options={"fine_channels": 4}
        )
    )
    training = load_checkpoint(grown.out)[1]["training"]
    assert training["init_new_layers"] and all(k.startswith("fine_") for k in training["init_new_layers"])
    # The refinement starts as "no correction": at a negligible rate it scores as the plain model did.
    assert grown.val_metrics["miou"] == pytest.approx(plain.val_metrics["miou"], abs=1e-3)


# --------------------------------------------------------------------------------------------------
# Studies (the slowest tests of this module: several tiny trainings and evaluations each)
# --------------------------------------------------------------------------------------------------


def _table_rows(markdown: str) -> list[list[str]]:
    """The cells of the rows under the header of the Markdown table in ``markdown``."""
    lines = [line for line in markdown.splitlines() if line.startswith("| ")]
    return [line[2:-2].split(" | ") for line in lines[1:]]


def _rendered_rows(out: Path, name: str, options: str = "") -> list[list[str]]:
    """The table rows that ``offroad-sim tables`` renders from the study's JSON ``name`` in ``out``."""
    from offroad_sim.eval.report.tables import update

    page = out / "page.md"
    page.write_text(f"<!-- results: {name}{options} -->\n<!-- /results -->\n")
    update([page])
    return _table_rows(page.read_text())


def test_mini_augmentation_study_writes_tables(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "aug"
    study = study_augmentation(
        data,
        out,
        model="psp_fcn",
        width=0.0625,
        epochs=1,
        presets=("crop", "crop_mirror_hsv"),
        batch_size=8,
        threads=1,
        progress=False,
    )
    for name in ("augmentation_study.json", "table2.md", "table3.md", "path_confidence_boxplot.png"):
        assert (out / name).is_file(), name
    budget = study["budget"]
    assert budget["steps_per_epoch"] == 5 and budget["samples_seen"] == 40  # ceil(6 images x 6 crops / 8)
    for preset in ("crop", "crop_mirror_hsv"):
        history = json.loads((out / preset / HISTORY_FILE).read_text())["history"]
        assert [h["steps"] for h in history] == [5]  # the same budget for both presets
        metrics = json.loads((out / preset / "eval" / "metrics.json").read_text())
        assert study["table3"][preset] == metrics["path_confidence_above_99_7"]["median"]
        assert study["table2"][preset]["rough_trail"] == metrics["per_class"]["rough_trail"]
    assert study["presets"]["crop_mirror_hsv"]["train_samples"] == 6 * 24
    assert study["provenance"]["package_versions"] == [offroad_sim.__version__]
    table2 = (out / "table2.md").read_text()
    assert (
        "Cropping + Mirroring + HSV" in table2
        and "smooth_trail" in table2
        and "5 optimisation steps" in table2
    )
    presets = _rendered_rows(out, "augmentation_study.json")
    assert [[label, median] for label, _, median in presets] == _table_rows((out / "table3.md").read_text())
    assert [miou for _, miou, _ in presets] == [
        f"{100 * run['miou']:.1f}" for run in study["presets"].values()
    ]
    classes = _rendered_rows(out, "augmentation_study.json", " table=classes")
    assert classes == [[cls, *cells] for cls, metric, *cells in _table_rows(table2) if metric == "iou"]


def test_mini_attention_study_writes_figure_and_table(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "att"
    study = study_attention(data, out, epochs=1, width=0.03125, batch_size=6, threads=1, progress=False)
    assert (out / "figure3_miou.png").is_file() and (out / "attention_table.md").is_file()
    assert set(study["models"]) == {"baseline_fcn", "attention_fcn"}
    assert (
        study["provenance"]["package_versions"] == [offroad_sim.__version__]
        and study["provenance"]["measured"]
    )
    for run in study["models"].values():
        assert 0.0 <= run["history"][0]["test_miou"] <= 1.0
        assert set(run["test_iou"]) == {
            "sky",
            "rough_trail",
            "smooth_trail",
            "puddle",
            "traversable_grass",
            "vegetation",
        }
    assert study["budget"]["class_set"] == "fcn6" and study["budget"]["steps_per_epoch"] == 1
    rows = _rendered_rows(out, "attention_study.json")
    assert rows == _table_rows((out / "attention_table.md").read_text())
    assert rows[-1] == ["**mIoU**", *(f"{100 * run['test_miou']:.1f}" for run in study["models"].values())]
