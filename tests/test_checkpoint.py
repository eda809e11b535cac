from __future__ import annotations

import json

import pytest
import torch
from torch import nn

from offroad_sim.classes import CLASS_NAMES, PALETTE
from offroad_sim.perception.runtime import checkpoint as ck


class TinyNet(nn.Module):
    def __init__(self, width: int = 4, classes: int = 8) -> None:
        super().__init__()
        self.conv = nn.Conv2d(3, width, 3, padding=1)
        self.bn = nn.BatchNorm2d(width)
        self.head = nn.Conv2d(width, classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(torch.relu(self.bn(self.conv(x))))


def _meta() -> dict:
    return {
        "architecture": "tiny",
        "build_options": {"width": 4},
        "classes": list(CLASS_NAMES),
        "palette": PALETTE.tolist(),
        "input_size": [64, 96],
        "normalization": {"mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225]},
        "training": {"epochs": 1, "lr": 0.01},
        "data_manifest_hash": "abc123",
        "metrics": {"miou": 0.5},
    }


def _saved(tmp_path):
    torch.manual_seed(0)
    model = TinyNet()
    model.bn.running_mean += 1.5  # a buffer that is not at its initial value
    return model, ck.save_checkpoint(tmp_path / "ckpt", model, _meta())


def test_round_trip_restores_weights_and_meta(tmp_path):
    model, folder = _saved(tmp_path)
    assert sorted(p.name for p in folder.iterdir()) == sorted([ck.WEIGHTS_FILE, ck.META_FILE])
    state, meta = ck.load_checkpoint(folder)
    assert meta["format_version"] == ck.FORMAT_VERSION
    assert {k: meta[k] for k in _meta()} == _meta()
    fresh = TinyNet(**meta["build_options"])
    ck.check_state_dict(fresh, state, folder)
    fresh.load_state_dict(state)
    for key, value in model.state_dict().items():
        assert torch.equal(fresh.state_dict()[key], value), key
    x = torch.rand(1, 3, 8, 8)
    assert torch.equal(model.eval()(x), fresh.eval()(x))
    # Loaded metadata can be saved again unchanged.
    ck.save_checkpoint(folder, fresh, meta)
    assert ck.load_checkpoint(folder)[1] == meta


def test_truncated_safetensors_names_the_file(tmp_path):
    _, folder = _saved(tmp_path)
    weights = folder / ck.WEIGHTS_FILE
    weights.write_bytes(weights.read_bytes()[:-100])
    with pytest.raises(ck.CheckpointError, match=r"model\.safetensors: corrupt or truncated"):
        ck.load_checkpoint(folder)


def test_weights_from_another_save_are_detected(tmp_path):
    _, folder = _saved(tmp_path)
    other = ck.save_checkpoint(tmp_path / "other", TinyNet(width=4), _meta())
    (folder / ck.WEIGHTS_FILE).write_bytes((other / ck.WEIGHTS_FILE).read_bytes())
    with pytest.raises(ck.CheckpointError, match="does not match field 'weights_sha256'"):
        ck.load_checkpoint(folder)


def test_json_with_wrong_key_names_file_and_key(tmp_path):
    _, folder = _saved(tmp_path)
    path = folder / ck.META_FILE
    meta = json.loads(path.read_text())
    meta["architectur"] = meta.pop("architecture")
    path.write_text(json.dumps(meta))
    with pytest.raises(ck.CheckpointError, match=r"model\.json: unknown key\(s\) \['architectur'\]"):
        ck.load_checkpoint(folder)
    del meta["architectur"]
    path.write_text(json.dumps(meta))
    with pytest.raises(ck.CheckpointError, match=r"model\.json: missing key\(s\) \['architecture'\]"):
        ck.load_checkpoint(folder)


def test_invalid_fields_and_versions_are_reported(tmp_path):
    _, folder = _saved(tmp_path)
    path = folder / ck.META_FILE
    good = json.loads(path.read_text())
    path.write_text(json.dumps({**good, "input_size": [64]}))
    with pytest.raises(ck.CheckpointError, match=r"model\.json: field 'input_size'"):
        ck.load_checkpoint(folder)
    path.write_text(json.dumps({**good, "palette": good["palette"][:3]}))
    with pytest.raises(ck.CheckpointError, match="field 'palette': 3 colours for 8 classes"):
        ck.load_checkpoint(folder)
    path.write_text(json.dumps({**good, "format_version": 2}))
    with pytest.raises(ck.CheckpointError, match="'format_version' is 2; this code reads format version 1"):
        ck.load_checkpoint(folder)
    path.write_text('{"architecture": ')
    with pytest.raises(ck.CheckpointError, match=r"model\.json: not valid JSON"):
        ck.load_checkpoint(folder)
    path.unlink()
    with pytest.raises(FileNotFoundError, match=r"checkpoint file missing: .*model\.json"):
        ck.load_checkpoint(folder)


def test_invalid_meta_writes_nothing(tmp_path):
    folder = tmp_path / "ckpt"
    with pytest.raises(ck.CheckpointError, match="missing key"):
        ck.save_checkpoint(folder, TinyNet(), {"architecture": "tiny"})
    with pytest.raises(ck.CheckpointError, match="field 'normalization'"):
        ck.save_checkpoint(folder, TinyNet(), {**_meta(), "normalization": {"mean": [0.5], "std": [0.0]}})
    with pytest.raises(ck.CheckpointError, match="not strict-JSON"):
        ck.save_checkpoint(folder, TinyNet(), {**_meta(), "metrics": {"miou": float("nan")}})
    assert not folder.exists() or not any(folder.iterdir())


def test_mismatched_architecture_lists_keys(tmp_path):
    _, folder = _saved(tmp_path)
    state, _ = ck.load_checkpoint(folder)
    wider = TinyNet(width=6)
    with pytest.raises(ck.CheckpointError) as info:
        ck.check_state_dict(wider, state, folder)
    message = str(info.value)
    assert str(folder) in message and "TinyNet" in message
    assert "conv.weight: checkpoint (4, 3, 3, 3) vs model (6, 3, 3, 3)" in message

    class Other(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.conv = nn.Conv2d(3, 4, 3, padding=1)
            self.extra = nn.Linear(2, 2)

    with pytest.raises(ck.CheckpointError) as info:
        ck.check_state_dict(Other(), state, folder)
    message = str(info.value)
    assert "2 missing key(s): extra.weight, extra.bias" in message
    assert "7 unexpected key(s): bn." in message and "(+2 more)" in message
    assert "conv.weight" not in message


def test_export_half_halves_the_weights_and_still_loads(tmp_path):
    from offroad_sim.perception.runtime.checkpoint import export_half, load_checkpoint, save_checkpoint

    model = torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3), torch.nn.BatchNorm2d(8))
    src = save_checkpoint(tmp_path / "src", model, _meta())
    dst = export_half(src, tmp_path / "half")
    state, meta = load_checkpoint(dst)
    assert state["0.weight"].dtype == torch.float16 and state["1.num_batches_tracked"].dtype == torch.int64
    assert meta["training"]["exported_weights_dtype"] == "float16"
    fresh = torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3), torch.nn.BatchNorm2d(8))
    fresh.load_state_dict(state)
    assert fresh[0].weight.dtype == torch.float32
    assert torch.allclose(fresh[0].weight, model[0].weight, atol=1e-3)
