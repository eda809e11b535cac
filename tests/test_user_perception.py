"""A user's own segmenter (``--perception FILE.onnx|FILE.pt|package.module:factory``) with its own
class set: class maps applied exactly, input/output layouts and colour orders, driving and a
two-case suite through the CLI, entry points in spawned campaign workers, stack keys that follow
the file, and bad configs exiting 2 with the field named and nothing written."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from torch import nn

from offroad_sim.classes import CLASS_NAMES
from offroad_sim.cli import main
from offroad_sim.errors import InputError
from offroad_sim.perception.data.class_maps import UNKNOWN, list_class_maps, load_class_map
from offroad_sim.perception.runtime.external import (
    FileSegmenter,
    PerceptionError,
    config_for,
    parse_perception_config,
)
from offroad_sim.perception.runtime.resolve import make_segmenter, perception_kind
from offroad_sim.rollout.stack import Stack

RUGD = load_class_map("rugd")
SIZE = 32


class ClassByRed(nn.Module):
    """Class ``floor(R / 10)`` (clamped to the classes) at each pixel, as logits of height 10: a
    model whose output is known exactly. Variants read NHWC input, the R of a BGR frame, or give
    NHWC, probability or label outputs."""

    def __init__(self, classes: int, nhwc_in=False, bgr=False, out="logits", nhwc_out=False):
        super().__init__()
        self.classes, self.nhwc_in, self.bgr, self.out, self.nhwc_out = classes, nhwc_in, bgr, out, nhwc_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.nhwc_in:
            x = x.permute(0, 3, 1, 2)
        red = x[:, 2:3] if self.bgr else x[:, 0:1]
        k = torch.clamp(torch.floor(red / 10.0), 0, self.classes - 1)
        if self.out == "labels":
            return k[:, 0].to(torch.int64)
        ids = torch.arange(self.classes, dtype=x.dtype).view(1, -1, 1, 1)
        logits = (k == ids).to(x.dtype) * 10.0
        y = torch.softmax(logits, dim=1) if self.out == "probabilities" else logits
        return y.permute(0, 2, 3, 1) if self.nhwc_out else y


def red_frame(values) -> np.ndarray:
    """A SIZE x SIZE frame whose column j has red ``values[j % len]`` (green, blue random)."""
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)
    frame[..., 0] = np.array(values, np.uint8)[np.arange(SIZE) % len(values)][None, :]
    return frame


def write_model(folder: Path, model: nn.Module, kind: str = "onnx", nhwc_in=False, config=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    example = torch.zeros(1, SIZE, SIZE, 3) if nhwc_in else torch.zeros(1, 3, SIZE, SIZE)
    if kind == "onnx":
        path = folder / "model.onnx"
        torch.onnx.export(model, example, path, input_names=["image"], output_names=["out"], opset_version=17,
                          dynamo=False)  # fmt: skip
    else:
        path = folder / "model.pt"
        torch.jit.trace(model, example).save(str(path))
    if config is not None:
        (folder / "perception.yaml").write_text(yaml.safe_dump(config))
    return path


def raw_config(classes="rugd", **output) -> dict:
    """A config feeding raw 0..255 values (scale 1), NCHW, logits."""
    return {"input": {"size": [SIZE, SIZE], "scale": 1.0, "layout": "nchw"},
            "output": {"kind": "logits", "layout": "nchw", **output}, "classes": classes}  # fmt: skip


@pytest.mark.parametrize("kind", ["onnx", "torchscript"])
def test_a_model_giving_each_rugd_class_in_turn_gives_the_mapped_ycor_ids(tmp_path, kind):
    path = write_model(tmp_path, ClassByRed(25), kind, config=raw_config())
    seg = FileSegmenter(path, config_for(path, None))
    values = [10 * k + 5 for k in range(25)]
    labels = seg.predict(red_frame(values)).labels
    expected = RUGD.lut[np.arange(SIZE) % 25]
    assert labels.dtype == np.uint8 and labels.shape == (SIZE, SIZE)
    np.testing.assert_array_equal(labels, np.broadcast_to(expected, (SIZE, SIZE)))
    assert (labels[:, 0] == UNKNOWN).all()  # void -> ignore -> unknown
    assert (labels[:, 1] == CLASS_NAMES.index("smooth_trail")).all()  # dirt
    assert (labels[:, 21] == CLASS_NAMES.index("obstacle")).all()  # rock
    conf = seg.predict(red_frame(values)).confidence
    assert conf.shape == (SIZE, SIZE) and conf.min() > 0.99  # one class at logit 10 against 24 at 0


def test_input_layouts_colour_orders_and_output_kinds_give_the_reference_labels(tmp_path):
    values = [10 * k + 5 for k in range(25)]
    frame = red_frame(values)
    ref_path = write_model(tmp_path / "ref", ClassByRed(25), config=raw_config())
    reference = FileSegmenter(ref_path, config_for(ref_path, None)).predict(frame)
    variants = {
        "nhwc_in": (ClassByRed(25, nhwc_in=True), {"input": {"layout": "nhwc"}}, True),
        "bgr": (ClassByRed(25, bgr=True), {"input": {"color_order": "bgr"}}, False),
        "nhwc_out": (ClassByRed(25, nhwc_out=True), {"output": {"layout": "nhwc"}}, False),
        "probabilities": (ClassByRed(25, out="probabilities"), {"output": {"kind": "probabilities"}}, False),
        "labels": (ClassByRed(25, out="labels"), {"output": {"kind": "labels"}}, False),
    }
    for name, (model, change, nhwc_in) in variants.items():
        cfg = raw_config()
        for section, values_ in change.items():
            cfg[section].update(values_)
        for kind in ("onnx", "torchscript"):
            path = write_model(tmp_path / f"{name}_{kind}", model, kind, nhwc_in=nhwc_in, config=cfg)
            seg = FileSegmenter(path, config_for(path, None)).predict(frame)
            np.testing.assert_array_equal(seg.labels, reference.labels, err_msg=f"{name} {kind}")
            if name == "labels":
                assert seg.probabilities is None and seg.confidence is None  # no confidence to gate on
            else:
                np.testing.assert_allclose(seg.confidence, reference.confidence, atol=1e-5)


def test_a_frame_of_another_size_is_resized_in_and_out(tmp_path):
    path = write_model(tmp_path, ClassByRed(25), config=raw_config())
    seg = FileSegmenter(path, config_for(path, None))
    big = np.full((2 * SIZE, 3 * SIZE, 3), 215, np.uint8)  # red 215 -> class 21, rock
    labels = seg.predict(big).labels
    assert labels.shape == (2 * SIZE, 3 * SIZE) and (labels == CLASS_NAMES.index("obstacle")).all()


def test_shipped_class_maps_map_every_class_and_rugd_round_trips():
    assert set(list_class_maps()) >= {"ycor", "rugd", "rellis3d", "fcn6", "cityscapes"}
    sizes = {"ycor": 8, "rugd": 25, "rellis3d": 20, "fcn6": 6, "cityscapes": 19}
    for name, n in sizes.items():
        cmap = load_class_map(name)
        assert cmap.num_classes == n and len(cmap.to_ycor) == n
        assert all(y == UNKNOWN or 0 <= y < 8 for y in cmap.to_ycor)
    assert load_class_map("ycor").is_identity
    back = RUGD.lut[list(RUGD.from_ycor)]
    np.testing.assert_array_equal(back, np.arange(8))  # dataset --layout rugd, read back, is YCOR again


def test_bad_configs_name_the_file_and_field(tmp_path):
    def error(raw) -> str:
        with pytest.raises(PerceptionError) as exc:
            parse_perception_config(raw, "p.yaml", "m")
        return str(exc.value)

    assert "p.yaml: colour_order: unknown key" in error({**raw_config(), "colour_order": "rgb"})
    assert "input.layout: expected one of nchw, nhwc" in error({**raw_config(), "input": {"layout": "chw"}})
    assert "output.kind" in error({**raw_config(), "output": {"kind": "scores"}})
    assert "class_map.road: class 'road' is not mapped" in error(
        {**raw_config(classes=["trail", "road"]), "class_map": {"trail": "smooth_trail"}}
    )
    assert "class_map.road: unknown YCOR class 'street'" in error(
        {**raw_config(classes=["road"]), "class_map": {"road": "street"}}
    )
    assert "class_map.tarmac: not a class of 'rugd'" in error(
        {**raw_config(), "class_map": {"tarmac": "sky"}}
    )
    assert "input.dtype: uint8 input takes raw" in error(
        {**raw_config(), "input": {"dtype": "uint8", "scale": 1.0}}
    )


def test_a_model_that_does_not_fit_its_config_is_refused_at_load(tmp_path):
    path = write_model(tmp_path / "a", ClassByRed(25), config={**raw_config(), "input": {"size": [16, 16]}})
    with pytest.raises(PerceptionError, match=r"input.size: the model takes \(32, 32\)"):
        FileSegmenter(path, config_for(path, None))
    path = write_model(
        tmp_path / "b", ClassByRed(25), config={**raw_config(), "output": {"kind": "probabilities"}}
    )
    with pytest.raises(PerceptionError, match="output.kind: probabilities must lie in"):
        FileSegmenter(path, config_for(path, None))
    path = write_model(tmp_path / "c", ClassByRed(20), config=raw_config())  # 20 channels, rugd has 25
    with pytest.raises(PerceptionError, match="output.layout/classes: the model gives 20 channels"):
        FileSegmenter(path, config_for(path, None))
    conv = nn.Conv2d(3, 25, 1)  # needs channels first: fed NHWC, it fails
    path = write_model(
        tmp_path / "d", conv, "torchscript", config={**raw_config(), "input": {"layout": "nhwc"}}
    )
    with pytest.raises(PerceptionError, match="the model failed on the config's input"):
        FileSegmenter(path, config_for(path, None))
    lone = write_model(tmp_path / "e", ClassByRed(25))
    with pytest.raises(PerceptionError, match="no perception.yaml beside it"):
        config_for(lone, None)


def test_perception_values_are_told_apart_without_loading():
    assert perception_kind("oracle") == "oracle" and perception_kind("default") == "default"
    assert perception_kind("my_pkg.seg:make") == "entry_point"
    for bad in ("missing.onnx", "no_such_folder", "a:b:c"):
        with pytest.raises(InputError, match="--perception"):
            perception_kind(bad)


def test_a_model_files_stack_key_follows_its_bytes_and_config(tmp_path):
    path = write_model(tmp_path, ClassByRed(25), config=raw_config())
    stack = Stack("s", perception=str(path))
    first = stack.key
    assert Stack("s", perception="default").key == Stack("t", perception="default").key  # keys as they were
    assert "perception_source" not in Stack("s", perception="default").settings()
    write_model(tmp_path, ClassByRed(25, out="probabilities"), config=raw_config())  # retrained in place
    second = Stack("s", perception=str(path)).key
    assert second != first
    (tmp_path / "perception.yaml").write_text(yaml.safe_dump(raw_config(classes="rellis3d")))
    assert Stack("s", perception=str(path)).key not in (first, second)


# --------------------------------------------------------------------------------------------------
# Through the CLI: drive, a two-case suite, a campaign's spawned workers
# --------------------------------------------------------------------------------------------------

ENTRY_POINT = '''
import numpy as np
from offroad_sim.perception.runtime.segmenter import Segmentation


class GreenIsGrass:
    """RUGD ids from colour alone: green-dominant pixels grass, blue sky, the rest dirt."""

    name = "green_is_grass"

    def predict(self, rgb):
        r, g, b = (rgb[..., i].astype(int) for i in range(3))
        labels = np.full(rgb.shape[:2], 1, np.uint8)  # dirt
        labels[g > r + 20] = 3  # grass
        labels[b > r + 40] = 7  # sky
        return Segmentation(labels=labels)


def make():
    return GreenIsGrass()


class NoPredict:
    name = "broken"


def broken():
    return NoPredict()
'''

SUITE = """suite: two
defaults: {scenario: trail_easy, window_after_m: 5.0}
cases:
  - {id: shadow, expect: no_brake, seed: 8, speed_mps: 5.0, place: {kind: shadow, at_m: 12.0, width_m: 3.0}}
  - {id: rock, expect: stop, seed: 31, speed_mps: 5.0, place: {kind: rock, at_m: 12.0, size_m: 0.5}}
"""


@pytest.fixture
def user_segmenters(tmp_path, monkeypatch):
    """An ONNX and a TorchScript RUGD model (RUGD-coloured logits from a 1 x 1 conv), an entry point
    with RUGD labels and its config, and a two-case suite."""
    torch.manual_seed(0)
    net = nn.Sequential(nn.Conv2d(3, 8, 1), nn.ReLU(), nn.Conv2d(8, 25, 1))
    cfg = {"input": {"size": [64, 64], "mean": [0.5, 0.5, 0.5], "std": [0.25, 0.25, 0.25]}, "classes": "rugd"}
    global SIZE
    old, SIZE = SIZE, 64
    try:
        onnx = write_model(tmp_path / "onnx", net, "onnx", config=cfg)
        ts = write_model(tmp_path / "ts", net, "torchscript", config=cfg)
    finally:
        SIZE = old
    (tmp_path / "user_seg.py").write_text(ENTRY_POINT)
    (tmp_path / "labels.yaml").write_text(yaml.safe_dump({"output": {"kind": "labels"}, "classes": "rugd"}))
    (tmp_path / "two.yaml").write_text(SUITE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # spawned workers import the entry point by name
    yield {"onnx": str(onnx), "ts": str(ts), "entry": "user_seg:make", "config": str(tmp_path / "labels.yaml"),
           "suite": str(tmp_path / "two.yaml"), "dir": tmp_path}  # fmt: skip
    sys.modules.pop("user_seg", None)


@pytest.mark.parametrize("which", ["onnx", "ts", "entry"])
def test_user_segmenters_drive_and_run_a_two_case_suite(user_segmenters, which, capsys):
    u = user_segmenters
    source = ["--perception", u[which]] + (["--perception-config", u["config"]] if which == "entry" else [])
    out = u["dir"] / f"drive_{which}"
    assert (
        main(
            [
                "drive",
                "--scenario",
                "trail_easy",
                "--max-steps",
                "30",
                "--no-video",
                "--out",
                str(out),
                *source,
            ]
        )
        == 0
    )
    score = json.loads((out / "score.json").read_text())
    assert score["perception"] == u[which] and score["distance_m"] > 0
    assert len(score["perception_source"]["sha256"]) == 16
    suite_out = u["dir"] / f"suite_{which}"
    code = main(["regress", "--suite", u["suite"], "--workers", "1", "--out", str(suite_out), *source])
    assert code in (0, 1)  # a model this small may fail a case; the suite must run both
    results = json.loads((suite_out / "results.json").read_text())
    assert [c["id"] for c in results["cases"]] == ["shadow", "rock"]
    assert results["stack"]["perception"] == u[which]


def test_an_entry_point_runs_in_spawned_campaign_workers(user_segmenters, tmp_path):
    u = user_segmenters
    campaign = tmp_path / "c.yaml"
    campaign.write_text(yaml.safe_dump({"campaign": "user_seg", "scenarios": ["trail_easy"], "seeds": "0:2",
                                        "max_steps": 20, "stacks": [{"name": "mine", "perception": u["entry"],
                                        "perception_config": u["config"]}]}))  # fmt: skip
    run = tmp_path / "run"
    assert main(["evaluate", "--campaign", str(campaign), "--out", str(run), "--workers", "2"]) == 0
    import pyarrow.parquet as pq

    rows = pq.read_table(run / "episodes.parquet").to_pylist()
    assert len(rows) == 2 and all(not r.get("error") for r in rows)


def test_bad_user_perception_exits_2_naming_it_and_writes_nothing(user_segmenters, tmp_path, capsys):
    u = user_segmenters
    out = tmp_path / "never"
    cases = {
        "user_seg:broken": "user_seg:broken returned NoPredict, not a Segmenter",
        "no_such_module:make": "cannot import 'no_such_module'",
        str(tmp_path / "missing.onnx"): "not found",
    }
    for source, message in cases.items():
        assert main(["drive", "--perception", source, "--max-steps", "5", "--out", str(out)]) == 2
        assert message in capsys.readouterr().err
        assert not out.exists()
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"classes": "rugd", "output": {"kind": "labels", "colour": 1}}))
    assert (
        main(["drive", "--perception", u["entry"], "--perception-config", str(bad), "--out", str(out)]) == 2
    )
    assert f"{bad}: output.colour: unknown key" in capsys.readouterr().err
    assert main(["drive", "--perception", "default", "--perception-config", str(bad), "--out", str(out)]) == 2
    assert "only model files and entry points take a perception config" in capsys.readouterr().err
    assert not out.exists()


def test_make_segmenter_gives_each_kind(user_segmenters):
    u = user_segmenters
    assert make_segmenter(u["onnx"], lambda: None).name == "model"  # the model file's stem by default
    seg = make_segmenter(u["entry"], lambda: None, u["config"])
    labels = seg.predict(np.zeros((16, 16, 3), np.uint8)).labels
    assert (labels == CLASS_NAMES.index("smooth_trail")).all()  # RUGD dirt, through the rugd map


def test_without_confidence_the_gate_lets_every_hazard_pixel_count_and_the_observation_is_full():
    from offroad_sim.envs.segmentation_obs import ObservationSpec, PolicyObservation
    from offroad_sim.perception.runtime.segmenter import Segmentation
    from offroad_sim.traversability import TraversabilityConfig, near_field_hazard
    from tests.test_traversability import CAMERA, scene_with_box

    labels, depth, _ = scene_with_box((4.5, 5.5), (-0.3, 0.3))
    strict = TraversabilityConfig(hazard_min_confidence=1.0)
    assert near_field_hazard(labels, CAMERA, depth=depth, confidence=None, config=strict).detected
    low = np.full(labels.shape, 0.5, np.float32)
    assert not near_field_hazard(labels, CAMERA, depth=depth, confidence=low, config=strict).detected
    builder = PolicyObservation(ObservationSpec(size_px=16, frames=1, confidence=True), labels.shape)
    obs = builder.reset(Segmentation(labels=labels), np.zeros(8, np.float32))
    assert (obs["confidence"] == 255).all()


class RandomNet(nn.Module):
    """A small conv net with seeded random weights: outputs with ties and near-ties everywhere."""

    def __init__(self, classes: int, out: str = "logits", nhwc_out: bool = False):
        super().__init__()
        torch.manual_seed(0)
        self.conv = nn.Sequential(
            nn.Conv2d(3, 8, 3, padding=1), nn.ReLU(), nn.Conv2d(8, classes, 3, padding=1)
        )
        self.out, self.nhwc_out = out, nhwc_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv(x / 255.0)
        y = torch.softmax(y, dim=1) if self.out == "probabilities" else y
        return y.permute(0, 2, 3, 1) if self.nhwc_out else y


@pytest.mark.parametrize(
    ("out", "nhwc_out", "classes", "opset"),
    [("logits", False, "rugd", 17), ("probabilities", True, "rugd", 18), ("logits", False, "ycor", 18)],
)
def test_the_class_map_in_the_onnx_graph_gives_what_the_numpy_path_gives(
    tmp_path, out, nhwc_out, classes, opset
):
    n = 25 if classes == "rugd" else 8
    folder = tmp_path / "m"
    folder.mkdir()
    path = folder / "model.onnx"
    example = torch.zeros(1, 3, SIZE, SIZE)
    torch.onnx.export(RandomNet(n, out, nhwc_out), example, path, input_names=["image"], output_names=["out"],
                      opset_version=opset, dynamo=False)  # fmt: skip
    config = raw_config(classes, kind=out, layout="nhwc" if nhwc_out else "nchw")
    (folder / "perception.yaml").write_text(yaml.safe_dump(config))
    seg = FileSegmenter(path, config_for(path, None))
    assert seg._head is not None  # the appended graph is what runs
    rng = np.random.default_rng(1)
    for _ in range(3):
        frame = rng.integers(0, 256, (48, 40, 3), dtype=np.uint8)  # resized to the model and back
        fast = seg.predict(frame)
        slow = seg.config.segmentation(seg._run(seg.config.model_input(frame)), frame.shape[:2], check=False)
        assert fast.labels.shape == (48, 40) and fast.labels.dtype == np.uint8
        assert np.mean(fast.labels == slow.labels) > 0.999  # float32 near-ties may flip a pixel
        np.testing.assert_allclose(fast.confidence, slow.confidence, atol=1e-5)
        np.testing.assert_allclose(fast.probabilities, slow.probabilities, atol=1e-5)
