from __future__ import annotations

import numpy as np
import pytest

from offroad_sim.perception.data import augment as aug


def _coordinate_sample(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """uint8 image with R = row, G = column; labels a function of (row, column)."""
    rows, cols = np.mgrid[:height, :width]
    image = np.stack([rows, cols, np.full_like(rows, 128)], axis=-1).astype(np.uint8)
    return image, _label_of(rows, cols)


def _label_of(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    return ((3 * rows + cols) % 7).astype(np.uint8)


def test_six_crops_of_paper_size_are_224_squares_covering_the_image():
    boxes = aug.crop_boxes(376, 672)
    assert [(b.top, b.left, b.size) for b in boxes] == [
        (0, 0, 224),
        (0, 224, 224),
        (0, 448, 224),
        (152, 0, 224),
        (152, 224, 224),
        (152, 448, 224),
    ]


@pytest.mark.parametrize("shape", [(376, 672), (544, 1024), (550, 688), (300, 300), (701, 333), (100, 299)])
def test_six_crops_cover_any_supported_aspect_ratio(shape):
    height, width = shape
    covered = np.zeros(shape, dtype=int)
    boxes = aug.crop_boxes(height, width)
    assert len(boxes) == aug.CROPS_PER_IMAGE
    for box in boxes:
        assert box.top >= 0 and box.left >= 0
        assert box.top + box.size <= height and box.left + box.size <= width
        covered[box.top : box.top + box.size, box.left : box.left + box.size] += 1
    assert covered.min() >= 1


def test_too_wide_image_is_rejected():
    with pytest.raises(ValueError, match="six squares"):
        aug.crop_boxes(100, 400)


def test_preset_sizes_match_paper_table_1():
    # 169 original images -> 1014, 4056, 5070, 5070 and 6084 training images.
    counts = [169 * aug.PRESETS[name].samples_per_image for name in aug.PAPER_PRESETS]
    assert counts == [1014, 4056, 5070, 5070, 6084]
    assert [v.name for v in aug.PRESETS["crop_mirror_hsv_gn001_gn01"].variants] == [
        "original",
        "mirror",
        "hsv",
        "mirror_hsv",
        "gn0.01",
        "gn0.1",
    ]


def test_unknown_preset_lists_allowed_names():
    with pytest.raises(ValueError, match="allowed: none, crop, crop_mirror_hsv"):
        aug.Augmenter("mirror_only")
    with pytest.raises(ValueError, match="unknown augmentation preset"):
        aug.augment(np.zeros((4, 6, 3), np.uint8), np.zeros((4, 6), np.uint8), "x", np.random.default_rng())


def test_labels_follow_crop_and_mirror_exactly():
    image, labels = _coordinate_sample(112, 200)  # crop side max(67, 56) = 67
    samples = aug.augment(image, labels, "crop_mirror_hsv", np.random.default_rng(0), size=67)
    assert len(samples) == 24
    boxes = aug.crop_boxes(112, 200)
    for s in samples:
        box = boxes[s.crop]
        assert s.image.dtype == np.uint8 and s.image.shape == (67, 67, 3)
        rows, cols = np.mgrid[box.top : box.top + 67, box.left : box.left + 67]
        if "mirror" in s.variant:
            cols = 199 - cols
        np.testing.assert_array_equal(s.labels, _label_of(rows, cols))
        if s.variant in ("original", "mirror"):
            # Geometric variants keep pixel values: the image encodes where each pixel came from.
            np.testing.assert_array_equal(s.image[..., 0], rows)
            np.testing.assert_array_equal(s.image[..., 1], cols)


def test_resized_crops_keep_labels_aligned():
    image, _ = _coordinate_sample(112, 200)
    rows, cols = np.mgrid[:112, :200]
    blocks = ((rows // 16) * 2 + cols // 25).astype(np.uint8) % 8
    samples = aug.augment(image.astype(np.float32) / 255.0, blocks, "crop", np.random.default_rng(0), size=40)
    for s in samples:
        assert s.image.dtype == np.float32 and s.image.shape == (40, 40, 3) and s.labels.shape == (40, 40)
        src_rows = np.rint(s.image[..., 0] * 255.0).astype(int)
        src_cols = np.rint(s.image[..., 1] * 255.0).astype(int)
        expected = ((src_rows // 16) * 2 + src_cols // 25) % 8
        assert (s.labels == expected).mean() > 0.9


def test_photometric_variants_leave_labels_unchanged_and_values_in_range():
    rng = np.random.default_rng(3)
    image = rng.random((60, 90, 3), dtype=np.float32)
    labels = rng.integers(0, 8, (60, 90)).astype(np.uint8)
    samples = aug.augment(image, labels, "crop_mirror_hsv_gn001_gn01", np.random.default_rng(1), size=30)
    by_key = {(s.variant, s.crop): s for s in samples}
    for s in samples:
        assert s.image.dtype == np.float32
        assert s.image.min() >= 0.0 and s.image.max() <= 1.0
        geometric = "mirror" if "mirror" in s.variant else "original"
        np.testing.assert_array_equal(s.labels, by_key[(geometric, s.crop)].labels)
    for variant in ("hsv", "mirror_hsv", "gn0.01", "gn0.1"):
        changed = by_key[(variant, 0)].image
        base = by_key[("mirror" if "mirror" in variant else "original", 0)].image
        assert not np.allclose(changed, base)
    noise = [by_key[(f"gn{sigma:g}", 0)].image - by_key[("original", 0)].image for sigma in (0.01, 0.1)]
    assert np.std(noise[0]) == pytest.approx(0.01, rel=0.2)
    assert 0.05 < np.std(noise[1]) < 0.1  # clipping at 0 and 1 shrinks it a little


def test_hsv_jitter_operations():
    grey = np.full((4, 4, 3), 0.5, dtype=np.float32)
    grey[0, 0] = 0.7
    brighter = aug.HsvJitter(brightness=0.2, contrast=1.0, saturation=0.0).apply(grey)
    np.testing.assert_allclose(brighter, np.clip(grey + 0.2, 0.0, 1.0), atol=1e-6)
    flatter = aug.HsvJitter(brightness=0.0, contrast=0.0, saturation=0.0).apply(grey)
    np.testing.assert_allclose(flatter, grey.mean(), atol=1e-6)
    red = np.zeros((2, 2, 3), dtype=np.float32)
    red[..., 0] = 1.0
    red[..., 1:] = 0.5  # S = 0.5, V = 1
    paler = aug.HsvJitter(brightness=0.0, contrast=1.0, saturation=-0.2).apply(red)
    np.testing.assert_allclose(paler[0, 0], [1.0, 0.7, 0.7], atol=1e-6)


def test_draws_stay_in_paper_ranges():
    rng = np.random.default_rng(0)
    draws = [aug.HsvJitter.sample(rng) for _ in range(500)]
    assert all(-0.3 <= d.brightness <= 0.3 and 0.6 <= d.contrast <= 1.4 for d in draws)
    assert all(-0.2 <= d.saturation <= 0.2 for d in draws)
    assert max(d.contrast for d in draws) > 1.3 and min(d.brightness for d in draws) < -0.25


def test_augmenter_is_deterministic_per_seed_and_index():
    rng = np.random.default_rng(5)
    image = (rng.random((50, 80, 3)) * 255).astype(np.uint8)
    labels = rng.integers(0, 8, (50, 80)).astype(np.uint8)
    a = aug.Augmenter("crop_mirror_hsv_gn01", seed=7, size=32)
    first = a.expand(image, labels, index=3)
    again = aug.Augmenter("crop_mirror_hsv_gn01", seed=7, size=32).expand(image, labels, index=3)
    other = a.expand(image, labels, index=4)
    assert len(first) == a.samples_per_image == 30
    for x, y in zip(first, again, strict=True):
        np.testing.assert_array_equal(x.image, y.image)
        np.testing.assert_array_equal(x.labels, y.labels)
    assert not np.array_equal(first[12].image, other[12].image)  # "hsv" variant, crop 0


def test_none_preset_returns_sample_unchanged():
    image, labels = _coordinate_sample(20, 90)  # 4.5:1, too wide to crop: never cropped by "none"
    (sample,) = aug.augment(image, labels, "none", np.random.default_rng(0))
    assert sample.variant == "original" and sample.crop is None
    np.testing.assert_array_equal(sample.image, image)
    np.testing.assert_array_equal(sample.labels, labels)


def test_bad_inputs_are_rejected():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        aug.augment(np.full((8, 8, 3), 2.0, np.float32), np.zeros((8, 8), np.uint8), "crop", rng)
    with pytest.raises(ValueError, match="labels must be uint8"):
        aug.augment(np.zeros((8, 8, 3), np.uint8), np.zeros((8, 9), np.uint8), "crop", rng)


def test_cast_shadows_darken_the_ground_only_and_keep_the_labels():
    rng = np.random.default_rng(3)
    h, w = 64, 96
    labels = np.full((h, w), 2, np.uint8)  # smooth trail
    labels[:20] = 0  # sky
    image = np.full((h, w, 3), 0.6, np.float32)
    shaded = aug.cast_shadows(image, labels, rng)
    assert shaded.dtype == np.float32 and shaded.shape == image.shape
    assert np.array_equal(shaded[:20], image[:20])  # the sky stays lit
    darker = shaded[20:, :, 0] < 0.6 - 1e-6
    assert darker.any() and not darker.all()  # some ground is in shade, some not
    lo, hi = aug.SHADOW_DARKNESS_RANGE
    assert shaded[20:, :, 0].min() >= 0.6 * (1.0 - hi) - 1e-6  # never darker than the darkest shade
    assert (shaded <= image * 1.08 + 1e-6).all()
    out = aug.augment(image, labels, "mirror_hsv_shadow", np.random.default_rng(0), size=64)
    assert [s.variant for s in out] == ["original", "mirror", "hsv", "mirror_hsv", "shadow", "mirror_shadow"]
    assert all(np.array_equal(s.labels, labels) for s in out)  # symmetric labels: mirroring keeps them
    assert aug.get_preset("mirror_hsv_shadow").samples_per_image == 6
    # Presets without shadows draw exactly what they drew before (old training runs reproduce).
    assert [v.name for v in aug.get_preset("mirror_hsv").variants] == [
        "original",
        "mirror",
        "hsv",
        "mirror_hsv",
    ]
