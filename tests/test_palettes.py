from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from offroad_sim.classes import CLASS_NAMES, GRASS, OBSTACLE, PALETTE, SMOOTH_TRAIL
from offroad_sim.perception.data import palettes as pal

SHARED_PALETTES = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "palettes.yaml"


def _blob_labels(palette: pal.Palette, height: int, width: int, seed: int) -> np.ndarray:
    """Label map of 20 Voronoi cells with random palette ids."""
    rng = np.random.default_rng(seed)
    seeds = rng.uniform([0, 0], [height, width], size=(20, 2))
    rows, cols = np.mgrid[:height, :width]
    cell = ((rows[..., None] - seeds[:, 0]) ** 2 + (cols[..., None] - seeds[:, 1]) ** 2).argmin(axis=-1)
    return palette.ids[rng.integers(0, len(palette.ids), 20)][cell]


def _write_rgb(path: Path, rgb: np.ndarray, *params: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), list(params))


def test_bundled_ycor_matches_simulator_palette():
    ycor = pal.load_palette("ycor")
    np.testing.assert_array_equal(ycor.colors, PALETTE)
    np.testing.assert_array_equal(ycor.ids, np.arange(8))
    assert ycor.names[:3] == CLASS_NAMES[:3] and ycor.names[3] == "slippery_trail"
    assert len(pal.load_palette("rugd").classes) == 25


@pytest.mark.skipif(not SHARED_PALETTES.is_file(), reason="shared palettes.yaml not present")
def test_bundled_tables_equal_shared_yaml():
    for name in ("ycor", "rugd"):
        assert pal.load_palette(SHARED_PALETTES, key=name).classes == pal.BUNDLED_PALETTES[name].classes


def test_user_palette_yaml_and_errors_name_file_and_field(tmp_path):
    good = tmp_path / "mine.yaml"
    good.write_text(yaml.safe_dump({"classes": [{"id": 0, "name": "a", "rgb": [1, 2, 3]}]}))
    loaded = pal.load_palette(good)
    assert loaded.name == "mine" and loaded.classes == (pal.PaletteClass(0, "a", (1, 2, 3)),)

    bad = tmp_path / "bad.yaml"
    bad.write_text("classes:\n  - {id: 0, name: a, rgb: [1, 2, 3]}\n  - {id: 1, name: b}\n")
    with pytest.raises(pal.PaletteError, match=r"bad\.yaml: classes\[1\]\.rgb: missing"):
        pal.load_palette(bad)
    bad.write_text("classes:\n  - {id: 0, name: a, rgb: [1, 2, 300]}\n")
    with pytest.raises(pal.PaletteError, match=r"bad\.yaml: classes\[0\]\.rgb: expected 3 integers"):
        pal.load_palette(bad)
    bad.write_text("classes:\n  - {id: 0, name: a, rgb: [1, 2, 3]}\n  - {id: 1, name: b, rgb: [1, 2, 3]}\n")
    with pytest.raises(pal.PaletteError, match=r"bad\.yaml: .*duplicate rgb"):
        pal.load_palette(bad)
    bad.write_text("palettes: []\n")
    with pytest.raises(pal.PaletteError, match=r"bad\.yaml: missing field 'classes'"):
        pal.load_palette(bad)
    with pytest.raises(pal.PaletteError, match=r"no section 'rugd'"):
        pal.load_palette(good, key="rugd")
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        pal.load_palette(tmp_path / "nowhere.yaml")


def test_exact_decoding_counts_unknown_colours():
    ycor = pal.BUNDLED_PALETTES["ycor"]
    ids = _blob_labels(ycor, 30, 40, seed=0)
    rgb = pal.colorize(ids, ycor)
    rgb[0, :5] = (7, 7, 7)
    result = pal.decode_rgb(rgb, ycor)
    assert result.unknown_pixels == 5
    assert (result.ids[0, :5] == 255).all()
    np.testing.assert_array_equal(result.ids[1:], ids[1:])
    with pytest.raises(ValueError, match="ignore_index 3"):
        pal.decode_rgb(rgb, ycor, ignore_index=3)


@pytest.mark.parametrize("name", ["ycor", "rugd"])
def test_hsv_decoding_recovers_jpeg_compressed_labels(tmp_path, name):
    palette = pal.BUNDLED_PALETTES[name]
    ids = _blob_labels(palette, 240, 320, seed=1)
    path = tmp_path / "labels.jpg"
    _write_rgb(path, pal.colorize(ids, palette), cv2.IMWRITE_JPEG_QUALITY, 90)
    jpeg = pal.read_rgb(path)
    assert (pal.decode_rgb(jpeg, palette).ids == ids).mean() < 0.5  # exact lookup fails on JPEG
    decoded = pal.decode_hsv(jpeg, palette)
    assert (decoded.ids == ids).mean() >= 0.95
    assert decoded.unknown_pixels < 0.02 * ids.size


def test_hsv_decoding_of_resized_ycor_labels():
    ycor = pal.BUNDLED_PALETTES["ycor"]
    ids = _blob_labels(ycor, 200, 300, seed=2)
    small = cv2.resize(pal.colorize(ids, ycor), (150, 100), interpolation=cv2.INTER_LINEAR)
    truth = cv2.resize(ids, (150, 100), interpolation=cv2.INTER_NEAREST_EXACT)
    assert (pal.decode_hsv(small, ycor).ids == truth).mean() >= 0.95


def test_write_label_png_round_trip(tmp_path):
    rugd = pal.BUNDLED_PALETTES["rugd"]
    ids = _blob_labels(rugd, 32, 48, seed=3)
    ids[0, 0] = 255
    out = pal.write_label_png(tmp_path / "sub" / "a.png", ids, rugd)
    assert [p.name for p in out.parent.iterdir()] == ["a.png"]
    decoded = pal.decode_rgb(pal.read_rgb(out), rugd).ids
    expected = ids.copy()
    expected[0, 0] = 0  # ignored pixels are written black, which is RUGD "void"
    np.testing.assert_array_equal(decoded, expected)
    with pytest.raises(ValueError, match=r"ids not in palette 'ycor': \[9\]"):
        pal.write_label_png(tmp_path / "b.png", np.full((2, 2), 9, np.uint8), pal.BUNDLED_PALETTES["ycor"])
    assert not (tmp_path / "b.png").exists()


def test_ycor_reader(tmp_path):
    ycor = pal.BUNDLED_PALETTES["ycor"]
    root = tmp_path / "yamaha_v0"
    expected = {}
    for k, iid in enumerate(("iid000002", "iid000010")):
        ids = _blob_labels(ycor, 24, 40, seed=10 + k)
        rgb = np.full((24, 40, 3), 30 * k, np.uint8)
        _write_rgb(root / "train" / iid / ("rgb.png" if k else "rgb.jpg"), rgb)
        _write_rgb(root / "train" / iid / "labels.png", pal.colorize(ids, ycor))
        expected[iid] = (rgb, ids)
    (root / "train" / "notes").mkdir()
    data = pal.ycor_dataset(root, "train")
    samples = list(data)
    assert [s.sample_id for s in samples] == ["iid000002", "iid000010"] and len(data) == 2
    for rgb, labels, sample_id in samples:
        assert rgb.shape == (24, 40, 3) and rgb.dtype == np.uint8 and labels.dtype == np.uint8
        np.testing.assert_array_equal(labels, expected[sample_id][1])
    np.testing.assert_array_equal(samples[1].rgb, expected["iid000010"][0])  # PNG: lossless
    (root / "train" / "iid000010" / "labels.png").unlink()
    with pytest.raises(FileNotFoundError, match=r"iid000010[/\\]labels\.png"):
        pal.ycor_dataset(root, "train")
    with pytest.raises(FileNotFoundError, match="valid"):
        pal.ycor_dataset(root, "valid")


def test_rugd_reader_maps_to_ycor_classes(tmp_path):
    rugd = pal.BUNDLED_PALETTES["rugd"]
    names = {c.name: c.id for c in rugd.classes}
    ids = np.array([[names["dirt"], names["grass"], names["rock"], names["void"]]] * 3, np.uint8)
    for scene in ("creek", "park-1"):
        _write_rgb(tmp_path / pal.RUGD_FRAMES / scene / f"{scene}_00001.png", np.zeros((3, 4, 3), np.uint8))
        _write_rgb(tmp_path / pal.RUGD_ANNOTATIONS / scene / f"{scene}_00001.png", pal.colorize(ids, rugd))
    data = pal.rugd_dataset(tmp_path)
    assert [s.sample_id for s in data] == ["creek/creek_00001", "park-1/park-1_00001"]
    np.testing.assert_array_equal(data[0].labels[0], [SMOOTH_TRAIL, GRASS, OBSTACLE, 255])
    raw = pal.rugd_dataset(tmp_path, mapping=None)
    np.testing.assert_array_equal(raw[1].labels, ids)
    with pytest.raises(ValueError, match="lacks: .*sand"):
        pal.rugd_dataset(tmp_path, mapping={"dirt": 1})
    (tmp_path / pal.RUGD_ANNOTATIONS / "creek" / "creek_00001.png").unlink()
    with pytest.raises(FileNotFoundError, match="annotation missing"):
        pal.rugd_dataset(tmp_path)


def test_rugd_mapping_covers_every_class_with_a_ycor_id():
    rugd = pal.BUNDLED_PALETTES["rugd"]
    assert set(pal.RUGD_TO_YCOR) == set(rugd.names)
    assert {v for v in pal.RUGD_TO_YCOR.values() if v is not None} <= set(range(8))
    assert [n for n, v in pal.RUGD_TO_YCOR.items() if v is None] == ["void"]
