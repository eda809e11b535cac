"""Simulated datasets: YCOR layout, seed-disjoint splits, manifest, atomic output, readable back."""

from __future__ import annotations

import json

import pytest

from offroad_sim.eval.dataset import split_seeds, write_dataset
from offroad_sim.perception.palettes import ycor_dataset


def test_split_seeds_are_disjoint_blocks():
    s = split_seeds(range(10, 30), 0.15, 0.15)
    assert s == {"train": list(range(10, 24)), "val": list(range(24, 27)), "test": list(range(27, 30))}
    with pytest.raises(ValueError, match="at least 3"):
        split_seeds([1, 2], 0.1, 0.1)


def test_write_dataset_round_trip(tmp_path):
    out = tmp_path / "ds"
    m = write_dataset(["trail_easy"], range(0, 3), out, frames_per_world=3, size=(48, 40))
    assert m["counts"] == {"train": 3, "val": 3, "test": 3}
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["seeds"]["train"]).isdisjoint(manifest["seeds"]["test"])
    assert len({w["appearance"]["sun_azimuth_deg"] for w in manifest["worlds"]}) == 3  # looks vary per world
    samples = list(ycor_dataset(out, "train"))
    assert len(samples) == 3
    rgb, labels, _ = samples[0]
    assert rgb.shape == (40, 48, 3) and labels.shape == (40, 48)
    assert labels.max() < 8 and (labels == 0).any()  # exact palette decoding, sky present
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    with pytest.raises(ValueError, match="exists"):
        write_dataset(["trail_easy"], range(0, 3), out, frames_per_world=1)


def test_same_seeds_same_dataset(tmp_path):
    for name in ("a", "b"):
        write_dataset(["shadow_trail"], range(5, 8), tmp_path / name, frames_per_world=2, size=(32, 32))
    a = sorted((tmp_path / "a").rglob("*.png"))
    b = sorted((tmp_path / "b").rglob("*.png"))
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
