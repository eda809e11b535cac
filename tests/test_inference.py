"""Tests of checkpoint loading for the pilot (load_segmenter, both runtimes) and of eval-seg (evaluate_segmenter)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from offroad_sim.classes import (
    CLASS_NAMES,
    CLASS_SETS,
    NON_TRAVERSABLE_LUT,
    PALETTE,
    ROUGH_TRAIL,
    SKY,
    SMOOTH_TRAIL,
)
from offroad_sim.perception.data.datasets import (
    Normalization,
    convert_labels,
    load_split,
    resize_image,
)
from offroad_sim.perception.metrics import mean_iou, per_class_f1, per_class_iou
from offroad_sim.perception.metrics.evaluate import METRICS_FILE, evaluate_segmenter
from offroad_sim.perception.models import build
from offroad_sim.perception.runtime import load, torch_runtime
from offroad_sim.perception.runtime import onnx_runtime as runtime
from offroad_sim.perception.runtime.checkpoint import (
    META_FILE,
    WEIGHTS_FILE,
    CheckpointError,
    save_checkpoint,
)
from offroad_sim.perception.runtime.load import RUNTIME_ENV, load_segmenter
from offroad_sim.perception.runtime.onnx_runtime import OnnxSegmenter
from offroad_sim.perception.runtime.segmenter import Segmentation, Segmenter
from offroad_sim.perception.runtime.torch_runtime import DEFAULT_CHECKPOINT, TorchSegmenter, ycor_ids
from offroad_sim.perception.training.train import TrainConfig, train_segmenter
from tests.test_train import TINY, write_dataset


@pytest.fixture(scope="module", autouse=True)
def onnx_cache(tmp_path_factory: pytest.TempPathFactory):
    """ONNX graphs exported here go to a temporary cache (not the user's), and no runtime is preset."""
    with pytest.MonkeyPatch.context() as mp:
        path = tmp_path_factory.mktemp("onnx_cache")
        mp.setenv(runtime.CACHE_ENV, str(path))
        mp.delenv(RUNTIME_ENV, raising=False)
        yield path


@pytest.fixture(scope="module")
def unseen_frame() -> tuple[np.ndarray, np.ndarray]:
    """RGB and exact labels of the first 128 px frame of trail_easy seed 3 (no closed-loop or data-set seed)."""
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID

    env = gym.make(ENV_ID, scenario="trail_easy", obs_type="rgb", chase_width=64, chase_height=48)
    try:
        rgb, _ = env.reset(seed=3)
        labels = env.unwrapped.frame.labels
    finally:
        env.close()
    return rgb, labels


def tiny_checkpoint(folder: Path, seed: int = 0) -> Path:
    """A small random DeepLabv3+ (64 px, non-trivial batch-norm statistics) saved to ``folder``."""
    torch.manual_seed(seed)
    model = build("deeplabv3plus_resnet18", 8, width=0.125, aspp_channels=16, fine_channels=4).eval()
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 1.5)
    for param in model.parameters():  # the zero-initialised refinement output must matter too
        if not param.any():
            param.data.normal_(0.0, 0.05)
    meta = {
        "architecture": "deeplabv3plus_resnet18",
        "build_options": {"width": 0.125, "aspp_channels": 16, "fine_channels": 4},
        "classes": list(CLASS_NAMES),
        "palette": PALETTE.tolist(),
        "input_size": [64, 64],
        "normalization": Normalization((0.4, 0.5, 0.45), (0.2, 0.25, 0.22)).to_meta(),
    }
    return save_checkpoint(folder, model, meta)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("data"), seed=1)


@pytest.fixture(scope="module")
def fcn6_checkpoint(data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint trained for one short epoch on the FCN paper's six classes."""
    out = tmp_path_factory.mktemp("ckpt") / "fcn6_tiny"
    train_segmenter(TrainConfig(**TINY, data=data, out=out, epochs=1, batch_size=3, class_set="fcn6"))
    return out


def test_ycor_ids_of_the_class_sets() -> None:
    assert ycor_ids(CLASS_SETS["ycor8"]).tolist() == list(range(8))
    fcn6 = ycor_ids(CLASS_SETS["fcn6"])
    assert fcn6.tolist() == [0, 1, 2, 3, 4, 6]  # merged vegetation -> low_vegetation
    assert NON_TRAVERSABLE_LUT[fcn6[5]]


@pytest.mark.parametrize(("runtime_name", "atol"), [("torch", 1e-6), ("onnx", 1e-5)])
def test_round_trip_gives_the_in_memory_model_predictions(
    tmp_path: Path, runtime_name: str, atol: float
) -> None:
    torch.manual_seed(0)
    model = build("deeplabv3plus_resnet18", 8, width=0.125, aspp_channels=16).eval()
    for module in model.modules():  # non-trivial batch-norm statistics must survive the round trip
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 1.5)
    norm = Normalization((0.4, 0.5, 0.45), (0.2, 0.25, 0.22))
    meta = {
        "architecture": "deeplabv3plus_resnet18",
        "build_options": {"width": 0.125, "aspp_channels": 16},
        "classes": list(CLASS_NAMES),
        "palette": PALETTE.tolist(),
        "input_size": [64, 64],
        "normalization": norm.to_meta(),
    }
    folder = save_checkpoint(tmp_path / "tiny_deeplab", model, meta)
    segmenter = load_segmenter(folder, threads=1, runtime=runtime_name)
    assert isinstance(segmenter, Segmenter) and segmenter.name == "tiny_deeplab"
    assert segmenter.runtime == runtime_name

    rgb = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    with torch.inference_mode():
        expected = torch.softmax(model(norm.to_tensor(rgb)[None])[0], dim=0).permute(1, 2, 0).numpy()
    seg = segmenter.predict(rgb)
    assert seg.labels.dtype == np.uint8 and seg.labels.shape == (64, 64)
    assert seg.probabilities.dtype == np.float32 and seg.probabilities.shape == (64, 64, 8)
    np.testing.assert_allclose(seg.probabilities, expected, atol=atol)
    np.testing.assert_array_equal(seg.labels, expected.argmax(axis=-1))


@pytest.mark.parametrize("runtime_name", ["torch", "onnx"])
def test_fcn6_checkpoint_returns_ycor_ids_and_resizes(
    data: Path, fcn6_checkpoint: Path, runtime_name: str
) -> None:
    segmenter = load_segmenter(fcn6_checkpoint, threads=1, runtime=runtime_name)
    assert segmenter.classes == CLASS_SETS["fcn6"].names
    rgb = load_split(data, "test").images[0]
    seg = segmenter.predict(rgb)
    assert seg.probabilities.shape == (64, 64, 6)
    np.testing.assert_allclose(seg.probabilities.sum(axis=-1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(seg.labels, ycor_ids(CLASS_SETS["fcn6"])[seg.probabilities.argmax(axis=-1)])
    assert set(np.unique(seg.labels)) <= {0, 1, 2, 3, 4, 6}

    # A frame of another size runs at the checkpoint's 64 x 64 and comes back at its own size.
    small = resize_image(rgb, (48, 80))
    seg_small = segmenter.predict(small)
    assert seg_small.labels.shape == (48, 80) and seg_small.probabilities.shape == (48, 80, 6)
    at_input = segmenter.predict(resize_image(small, (64, 64))).labels
    rows = np.floor((np.arange(48) + 0.5) * 64 / 48).astype(int)  # nearest: centre of each output pixel
    cols = np.floor((np.arange(80) + 0.5) * 64 / 80).astype(int)
    np.testing.assert_array_equal(seg_small.labels, at_input[np.ix_(rows, cols)])
    with pytest.raises(ValueError, match="uint8"):
        segmenter.predict(rgb.astype(np.float32))


def test_evaluate_writes_consistent_metrics(data: Path, fcn6_checkpoint: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    result = evaluate_segmenter(fcn6_checkpoint, data, out, latency_frames=5, threads=1, progress=False)
    assert json.loads((out / METRICS_FILE).read_text()) == result
    for key in (
        "miou",
        "per_class",
        "confusion",
        "ece",
        "ece_after_temperature",
        "temperature",
        "path_confidence_above_99_7",
        "class_set",
        "num_images",
        "checkpoint",
        "latency_ms_median",
    ):
        assert key in result, key
    assert result["class_set"] == "fcn6" and result["num_images"] == 2
    assert result["checkpoint"] == str(fcn6_checkpoint)

    cm = np.array(result["confusion"])
    truth = convert_labels(load_split(data, "test").labels, CLASS_SETS["fcn6"])
    assert cm.shape == (6, 6) and cm.sum() == truth.size == result["labelled_pixels"]
    np.testing.assert_array_equal(cm.sum(axis=1), np.bincount(truth.ravel(), minlength=6))  # rows: true
    iou, f1 = per_class_iou(cm), per_class_f1(cm)
    for i, name in enumerate(CLASS_SETS["fcn6"].names):
        scores = result["per_class"][name]
        assert scores["iou"] == (None if np.isnan(iou[i]) else pytest.approx(iou[i]))
        assert scores["f1"] == (None if np.isnan(f1[i]) else pytest.approx(f1[i]))
    assert result["miou"] == pytest.approx(mean_iou(cm))

    assert 0.0 <= result["ece"] <= 1.0 and 0.0 <= result["ece_after_temperature"] <= 1.0
    assert result["temperature"] > 0.0 and result["temperature_fit"]["split"] == "val"
    path = result["path_confidence_above_99_7"]
    assert len(path["per_image"]) == 2 and all(0.0 <= v <= 1.0 for v in path["per_image"])
    assert path["median"] == pytest.approx(float(np.median(path["per_image"])))
    assert result["latency_ms_median"] > 0.0
    for name in result["figures"].values():
        assert (out / name).stat().st_size > 0, name
    assert set(result["figures"]) >= {
        "confusion",
        "per_class",
        "confidence_bands",
        "reliability_before",
        "reliability_after",
        "path_confidence_boxplot",
    }


def test_corrupt_or_mismatched_checkpoints_name_the_path(fcn6_checkpoint: Path, tmp_path: Path) -> None:
    truncated = Path(shutil.copytree(fcn6_checkpoint, tmp_path / "truncated"))
    weights = truncated / WEIGHTS_FILE
    weights.write_bytes(weights.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match=str(weights)):
        load_segmenter(truncated)

    wider = Path(shutil.copytree(fcn6_checkpoint, tmp_path / "wider"))
    meta = json.loads((wider / META_FILE).read_text())
    meta["build_options"]["width"] = 0.125
    (wider / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=f"{wider}.*does not match model"):
        load_segmenter(wider)

    meta["architecture"] = "unet"
    (wider / META_FILE).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=f"{wider}.*unknown model 'unet'"):
        load_segmenter(wider)

    (truncated / META_FILE).unlink()
    with pytest.raises(CheckpointError, match=str(truncated / META_FILE)):
        load_segmenter(truncated)
    with pytest.raises(CheckpointError, match=str(tmp_path / "absent")):
        load_segmenter(tmp_path / "absent")


def test_missing_default_model_names_its_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    missing = tmp_path / "policies" / "default"
    monkeypatch.setattr(torch_runtime, "default_checkpoint_dir", lambda: missing)
    with pytest.raises(CheckpointError, match=str(missing)):
        load_segmenter(DEFAULT_CHECKPOINT)


def test_the_shipped_default_model_loads_and_segments() -> None:
    seg = load_segmenter(DEFAULT_CHECKPOINT, threads=1)
    out = seg.predict(np.zeros((128, 128, 3), np.uint8))
    assert out.labels.shape == (128, 128) and out.labels.max() < 8
    assert out.probabilities.shape[:2] == (128, 128)
    assert np.allclose(out.probabilities.sum(axis=-1), 1.0, atol=1e-4)


def test_the_shipped_default_model_segments_a_rendered_frame_of_an_unseen_world(
    unseen_frame: tuple[np.ndarray, np.ndarray],
) -> None:
    """On the first 128 px frame of trail_easy seed 3 (no closed-loop or data-set seed), against exact labels."""
    from offroad_sim.perception.metrics import confusion_matrix

    rgb, labels = unseen_frame
    assert rgb.shape == (128, 128, 3)
    pred = load_segmenter(DEFAULT_CHECKPOINT, threads=1).predict(rgb).labels
    cm = confusion_matrix(labels, pred, 8, 255)
    trail = np.isin(labels, (ROUGH_TRAIL, SMOOTH_TRAIL))
    assert trail.mean() > 0.1  # the spawn view looks down the trail
    assert np.isin(pred[trail], (ROUGH_TRAIL, SMOOTH_TRAIL)).mean() > 0.95
    assert (pred[labels == SKY] == SKY).mean() > 0.95
    assert np.trace(cm) / cm.sum() > 0.9  # pixel accuracy


# Tolerances of the ONNX runtime against torch on a real frame: labels of >= 99.9 % of the pixels equal
# (measured: all of them), probabilities and logits within 1e-3 (measured: about 2e-6 and 1e-5).
LABELS_EQUAL_MIN = 0.999
PROB_ATOL = 1e-3


def test_onnx_runtime_gives_torchs_labels_on_a_rendered_frame(
    unseen_frame: tuple[np.ndarray, np.ndarray],
) -> None:
    rgb, _ = unseen_frame
    fast = load_segmenter(DEFAULT_CHECKPOINT, threads=2, runtime="onnx")
    ref = load_segmenter(DEFAULT_CHECKPOINT, threads=2, runtime="torch")
    assert isinstance(fast, OnnxSegmenter) and isinstance(ref, TorchSegmenter)
    for attr in ("name", "path", "meta", "classes", "class_set", "normalization", "input_size"):
        assert getattr(fast, attr) == getattr(ref, attr), attr

    got, want = fast.predict(rgb), ref.predict(rgb)
    assert got.labels.dtype == np.uint8 and got.labels.shape == (128, 128)
    assert got.probabilities.dtype == np.float32 and got.probabilities.shape == (128, 128, 8)
    assert got.probabilities.flags.c_contiguous
    assert (got.labels == want.labels).mean() >= LABELS_EQUAL_MIN
    np.testing.assert_allclose(got.probabilities, want.probabilities, atol=PROB_ATOL)
    np.testing.assert_allclose(fast.logits(rgb), ref.logits(rgb), atol=PROB_ATOL)
    assert isinstance(got, Segmentation)
    np.testing.assert_array_equal(got.confidence, got.probabilities.max(axis=-1))  # from the graph
    np.testing.assert_allclose(got.confidence, want.confidence, atol=PROB_ATOL)

    again = fast.predict(rgb)  # deterministic
    np.testing.assert_array_equal(again.labels, got.labels)
    np.testing.assert_array_equal(again.probabilities, got.probabilities)

    other = resize_image(rgb, (96, 160))  # runs at 128 x 128, comes back at the frame's size
    got, want = fast.predict(other), ref.predict(other)
    assert got.labels.shape == (96, 160) and got.probabilities.shape == (96, 160, 8)
    assert fast.logits(other).shape == (8, 96, 160)
    np.testing.assert_array_equal(got.confidence, got.probabilities.max(axis=-1))
    assert (got.labels == want.labels).mean() >= LABELS_EQUAL_MIN
    np.testing.assert_allclose(got.probabilities, want.probabilities, atol=PROB_ATOL)


def test_runtime_selection(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tiny_checkpoint(tmp_path / "tiny")
    assert load_segmenter(folder).runtime == "onnx"  # the default where ONNX Runtime is installed
    assert isinstance(load_segmenter(folder, runtime="auto"), OnnxSegmenter)
    assert isinstance(load_segmenter(folder, runtime="onnx"), OnnxSegmenter)
    torch_seg = load_segmenter(folder, runtime="torch")
    assert isinstance(torch_seg, TorchSegmenter) and torch_seg.runtime == "torch"

    monkeypatch.setenv(RUNTIME_ENV, "torch")
    assert load_segmenter(folder).runtime == "torch"
    assert load_segmenter(folder, runtime="onnx").runtime == "onnx"  # the argument wins
    monkeypatch.delenv(RUNTIME_ENV)

    monkeypatch.setattr(load, "onnx_available", lambda: False)
    assert load_segmenter(folder).runtime == "torch"
    with pytest.raises(ImportError, match="onnxruntime"):
        load_segmenter(folder, runtime="onnx")


def test_unknown_runtime_names_the_choices(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tiny_checkpoint(tmp_path / "tiny")
    with pytest.raises(
        ValueError, match=r"unknown segmenter runtime 'tensorrt'; choose one of auto, onnx, torch"
    ):
        load_segmenter(folder, runtime="tensorrt")
    monkeypatch.setenv(RUNTIME_ENV, "gpu")
    with pytest.raises(ValueError, match=f"{RUNTIME_ENV}: unknown segmenter runtime 'gpu'"):
        load_segmenter(folder)


def test_a_failed_export_falls_back_to_torch_only_under_auto(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tiny_checkpoint(tmp_path / "tiny", seed=5)  # not in the cache yet
    monkeypatch.setenv(runtime.CACHE_ENV, str(tmp_path / "cache"))

    def broken(segmenter):
        raise RuntimeError("unsupported operator")

    monkeypatch.setattr(runtime, "export_graph", broken)
    with pytest.warns(RuntimeWarning, match="unsupported operator.*torch instead"):
        assert load_segmenter(folder).runtime == "torch"
    with pytest.raises(CheckpointError, match=f"{folder}: ONNX export failed: unsupported operator"):
        load_segmenter(folder, runtime="onnx")


def test_graphs_are_cached_checked_and_read_from_the_checkpoint_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv(runtime.CACHE_ENV, str(cache))
    exports = []
    export_graph = runtime.export_graph
    monkeypatch.setattr(runtime, "export_graph", lambda seg: exports.append(seg.path) or export_graph(seg))
    folder = tiny_checkpoint(tmp_path / "tiny", seed=1)
    rgb = np.random.default_rng(1).integers(0, 256, (64, 64, 3), dtype=np.uint8)

    first = load_segmenter(folder, runtime="onnx")
    key = runtime.source_key(first.meta)
    assert first.onnx_path == cache / f"{key}.onnx" and first.onnx_path.is_file() and len(exports) == 1
    second = load_segmenter(folder, runtime="onnx")  # from the cache, no export
    assert second.onnx_path == first.onnx_path and len(exports) == 1
    np.testing.assert_array_equal(second.predict(rgb).probabilities, first.predict(rgb).probabilities)

    first.onnx_path.write_bytes(b"not a graph")  # a corrupt cache entry is exported again
    assert load_segmenter(folder, runtime="onnx").onnx_path == first.onnx_path and len(exports) == 2

    shipped = runtime.export_onnx(folder)  # what `export` writes: found first, before the cache
    assert shipped == folder / runtime.ONNX_FILE
    assert load_segmenter(folder, runtime="onnx").onnx_path == shipped and len(exports) == 3

    tiny_checkpoint(folder, seed=2)  # retrained: model.onnx is stale and must not be used
    retrained = load_segmenter(folder, runtime="onnx")
    assert retrained.onnx_path == cache / f"{runtime.source_key(retrained.meta)}.onnx" and len(exports) == 4
    want = load_segmenter(folder, runtime="torch").predict(rgb)
    np.testing.assert_allclose(retrained.predict(rgb).probabilities, want.probabilities, atol=PROB_ATOL)

    blocker = tmp_path / "file"  # a cache that cannot be created: the graph stays in memory
    blocker.write_text("")
    monkeypatch.setenv(runtime.CACHE_ENV, str(blocker / "cache"))
    in_memory = load_segmenter(folder, runtime="onnx")
    assert in_memory.onnx_path is None and len(exports) == 5
    np.testing.assert_allclose(in_memory.predict(rgb).probabilities, want.probabilities, atol=PROB_ATOL)


def test_a_graph_that_disagrees_with_torch_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tiny_checkpoint(tmp_path / "tiny", seed=3)
    monkeypatch.setenv(runtime.CACHE_ENV, str(tmp_path / "cache"))
    segmenter = load_segmenter(folder, runtime="torch")
    wrong = load_segmenter(tiny_checkpoint(tmp_path / "other", seed=4), runtime="torch")
    wrong.meta = segmenter.meta  # the other model's graph, under this checkpoint's key
    runtime.atomic_write(folder / runtime.ONNX_FILE, lambda tmp: tmp.write_bytes(runtime.export_graph(wrong)))
    with pytest.raises(CheckpointError, match="disagrees with torch"):
        runtime.check_graph(runtime.OnnxSession(folder / runtime.ONNX_FILE, 1), segmenter)
    loaded = load_segmenter(folder, runtime="onnx")  # so the folder's graph is skipped and re-exported
    assert loaded.onnx_path != folder / runtime.ONNX_FILE


def test_onnx_and_torch_segmenters_drive_the_same_closed_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """The shipped model on both runtimes, 80 closed-loop steps of trail_easy seed 5: same drive."""
    from offroad_sim.rollout import Stack, run_episode

    records = {}
    for name in ("torch", "onnx"):
        monkeypatch.setenv("OFFROAD_SIM_SEG_RUNTIME", name)
        records[name] = run_episode(
            "trail_easy", 5, Stack("default", "default"), max_steps=80, progress=False
        )
    torch_rec, onnx_rec = records["torch"], records["onnx"]
    assert [e["kind"] for e in onnx_rec.events] == [e["kind"] for e in torch_rec.events]
    np.testing.assert_allclose(onnx_rec.trajectory, torch_rec.trajectory, atol=0.02)
    for key in ("success", "phantom_brakes", "justified_brakes", "collisions", "missed_hazards"):
        assert onnx_rec.score[key] == torch_rec.score[key], key
    assert onnx_rec.score["distance_m"] == pytest.approx(torch_rec.score["distance_m"], abs=0.05)
