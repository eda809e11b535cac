"""Simulated datasets: YCOR and RUGD layouts, seed-disjoint splits, manifest, atomic output, readable back."""

from __future__ import annotations

import json

import pytest

from offroad_sim.errors import InputError
from offroad_sim.perception.data.layout import merge_datasets, split_seeds
from offroad_sim.perception.data.palettes import rugd_dataset, ycor_dataset
from offroad_sim.rollout.dataset import write_dataset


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


def test_rugd_layout_reads_back_as_the_same_frames_and_ycor_labels(tmp_path):
    write_dataset(["rock_on_trail"], range(0, 3), tmp_path / "y", frames_per_world=2, size=(40, 32))
    m = write_dataset(
        ["rock_on_trail"], range(0, 3), tmp_path / "r", frames_per_world=2, size=(40, 32), layout="rugd"
    )
    assert m["format"] == "rugd" and m["class_set"] == "rugd" and len(m["palette"]) == 25
    colormap = (tmp_path / "r" / "RUGD_annotations" / "RUGD_annotation-colormap.txt").read_text().splitlines()
    assert colormap[21] == "21 rock 153 204 255"
    ycor = [x for split in ("train", "val", "test") for x in ycor_dataset(tmp_path / "y", split)]
    rugd = {x.sample_id: x for x in rugd_dataset(tmp_path / "r")}  # RUGD ids mapped to YCOR by the rugd map
    assert sorted(rugd) == sorted(f"{w['scene']}/{w['scene']}_{k:05d}" for w in m["worlds"] for k in range(2))
    order = [f"{w['scene']}/{w['scene']}_{k:05d}" for w in m["worlds"] for k in range(w["frames"])]
    for y, sample_id in zip(ycor, order, strict=True):
        assert (rugd[sample_id].rgb == y.rgb).all() and (rugd[sample_id].labels == y.labels).all()
    raw = next(iter(rugd_dataset(tmp_path / "r", mapping=None)))
    assert set(raw.labels.ravel()) <= {7, 11, 1, 6, 3, 4, 19, 21}  # RUGD ids: sky, gravel, dirt, ... rock
    with pytest.raises(InputError, match="--layout: expected one of ycor, rugd"):
        write_dataset(["trail_easy"], range(0, 3), tmp_path / "x", layout="cityscapes")


def test_same_seeds_same_dataset(tmp_path):
    for name in ("a", "b"):
        write_dataset(["shadow_trail"], range(5, 8), tmp_path / name, frames_per_world=2, size=(32, 32))
    a = sorted((tmp_path / "a").rglob("*.png"))
    b = sorted((tmp_path / "b").rglob("*.png"))
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]


def test_merged_data_sets_keep_every_sample_in_its_split(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    write_dataset(["trail_easy"], range(0, 3), a, frames_per_world=2, size=(32, 32))
    write_dataset(["rock_on_trail"], range(0, 3), b, frames_per_world=1, size=(32, 32))
    m = merge_datasets([a, b], tmp_path / "ab")
    assert m["counts"] == {"train": 3, "val": 3, "test": 3}
    assert [s["first_index"]["train"] for s in m["merged_from"]] == [0, 2]
    assert m["scenarios"] == ["trail_easy", "rock_on_trail"]
    for split in ("train", "val", "test"):  # the sources' samples, in order, byte for byte
        merged = sorted((tmp_path / "ab" / split).iterdir())
        sources = [*sorted((a / split).iterdir()), *sorted((b / split).iterdir())]
        assert [p.name for p in merged] == [f"iid{k:06d}" for k in range(len(sources))]
        assert [(p / "rgb.png").read_bytes() for p in merged] == [
            (p / "rgb.png").read_bytes() for p in sources
        ]
    assert len(list(ycor_dataset(tmp_path / "ab", "train"))) == 3
    assert sum(m["class_pixel_share"]) == pytest.approx(1.0)
    # A world in two splits (the same seeds cut differently), a lone source, a folder without manifest.
    c = tmp_path / "c"
    write_dataset(
        ["trail_easy"],
        range(0, 4),
        c,
        frames_per_world=1,
        size=(32, 32),
        val_fraction=0.25,
        test_fraction=0.25,
    )
    with pytest.raises(InputError, match="trail_easy seed 1 is in"):
        merge_datasets([a, c], tmp_path / "ac")
    with pytest.raises(InputError, match="at least two"):
        merge_datasets([a], tmp_path / "x")
    (tmp_path / "bare").mkdir()
    with pytest.raises(InputError, match="bare/manifest.json"):
        merge_datasets([a, tmp_path / "bare"], tmp_path / "x")
    with pytest.raises(InputError, match="exists"):
        merge_datasets([a, b], tmp_path / "ab")
    assert not (tmp_path / "ac").exists() and not (tmp_path / "x").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
