from __future__ import annotations

import json
import math

import numpy as np
import pytest

from offroad_sim.perception import metrics as m

# Hand-made 3-class case: rows true, columns predicted (11 pixels).
#   true 0: 4 -> 0, 1 -> 1          TP0 = 4, FN0 = 1, FP0 = 2, TN0 = 4
#   true 1: 2 -> 1, 1 -> 2          TP1 = 2, FN1 = 1, FP1 = 1, TN1 = 7
#   true 2: 2 -> 0, 1 -> 2          TP2 = 1, FN2 = 2, FP2 = 1, TN2 = 7
CM3 = np.array([[4, 1, 0], [0, 2, 1], [2, 0, 1]])
TRUE3 = np.array([0, 0, 0, 0, 0, 1, 1, 1, 2, 2, 2])
PRED3 = np.array([0, 0, 0, 0, 1, 1, 1, 2, 0, 0, 2])


def test_confusion_matrix_matches_hand_count():
    cm = m.confusion_matrix(TRUE3.reshape(1, -1), PRED3.reshape(1, -1), 3)
    assert cm.dtype == np.int64
    np.testing.assert_array_equal(cm, CM3)


def test_confusion_matrix_ignores_void_and_rejects_out_of_range():
    true = np.append(TRUE3, [255, 255])
    pred = np.append(PRED3, [1, 2])
    np.testing.assert_array_equal(m.confusion_matrix(true, pred, 3, ignore_index=255), CM3)
    with pytest.raises(ValueError, match="true ids"):
        m.confusion_matrix(true, pred, 3)
    with pytest.raises(ValueError, match="pred ids"):
        m.confusion_matrix(TRUE3, np.where(PRED3 == 2, 3, PRED3), 3)


def test_per_class_metrics_match_paper_equations_by_hand():
    acc = m.per_class_accuracy(CM3)
    iou = m.per_class_iou(CM3)
    f1 = m.per_class_f1(CM3)
    # eq. 1 (TP + TN) / (TP + TN + FP + FN)
    np.testing.assert_allclose(acc, [8 / 11, 9 / 11, 8 / 11])
    # eq. 2 TP / (TP + FP + FN)
    np.testing.assert_allclose(iou, [4 / 7, 2 / 4, 1 / 4])
    # eq. 3 2TP / (2TP + FP + FN)
    np.testing.assert_allclose(f1, [8 / 11, 4 / 6, 2 / 5])
    assert m.mean_iou(CM3) == pytest.approx((4 / 7 + 1 / 2 + 1 / 4) / 3)


def test_absent_class_is_nan_and_left_out_of_miou():
    cm = np.zeros((4, 4), dtype=np.int64)
    cm[:3, :3] = CM3
    result = m.SegmentationMetrics.from_confusion(cm)
    assert np.isnan(result.iou[3]) and np.isnan(result.accuracy[3]) and np.isnan(result.f1[3])
    assert result.miou == pytest.approx(m.mean_iou(CM3))
    # A class that is predicted but never true is present (IoU 0) and counts in the mean.
    cm[3, 3] = 0
    cm[0, 3] = 1
    assert m.per_class_iou(cm)[3] == 0.0
    assert not math.isnan(m.mean_iou(cm))
    assert math.isnan(m.mean_iou(np.zeros((2, 2))))


def test_to_dict_is_json_ready():
    cm = np.zeros((4, 4), dtype=np.int64)
    cm[:3, :3] = CM3
    d = m.SegmentationMetrics.from_confusion(cm).to_dict(["a", "b", "c", "d"])
    assert d["per_class"]["b"] == pytest.approx({"accuracy": 9 / 11, "iou": 0.5, "f1": 4 / 6})
    assert d["per_class"]["d"] == {"accuracy": None, "iou": None, "f1": None}
    assert d["confusion"][0] == [4, 1, 0, 0]
    json.dumps(d, allow_nan=False)
    with pytest.raises(ValueError, match="class names"):
        m.SegmentationMetrics.from_confusion(cm).to_dict(["a"])


def test_confidence_bands_on_hand_made_probabilities():
    # Three classes, one 1 x 6 image; maxima 0.5, 0.8, 0.96, 0.998, 0.683 (edge), 0.997 (edge).
    probs = np.array(
        [
            [[0.5, 0.1, 0.96, 0.001, 0.683, 0.0015]],
            [[0.3, 0.8, 0.02, 0.998, 0.217, 0.997]],
            [[0.2, 0.1, 0.02, 0.001, 0.1, 0.0015]],
        ]
    )
    conf = m.max_confidence(probs, axis=0)
    np.testing.assert_allclose(conf, [[0.5, 0.8, 0.96, 0.998, 0.683, 0.997]])
    bands = m.confidence_bands(conf)
    np.testing.assert_array_equal(bands, [[0, 1, 2, 3, 0, 2]])
    np.testing.assert_allclose(m.band_shares(bands), [2 / 6, 1 / 6, 2 / 6, 1 / 6])
    np.testing.assert_allclose(m.band_shares(bands, mask=bands > 0), [0, 0.25, 0.5, 0.25])


def test_path_confidence_share_and_summary():
    conf = np.array([[0.999, 0.998, 0.5], [0.9999, 0.2, 0.999]])
    labels = np.array([[1, 2, 1], [0, 2, 7]])  # path (1, 2) pixels: 0.999, 0.998, 0.5, 0.2
    assert m.path_confidence_share(conf, labels) == pytest.approx(0.5)
    assert m.path_confidence_share(conf, labels, path_classes=(0,)) == 1.0
    assert math.isnan(m.path_confidence_share(conf, np.full((2, 3), 4)))
    summary = m.summarize_path_confidence([0.5, math.nan, 0.9, 0.7])
    assert summary.median == pytest.approx(0.7)
    assert summary.images_without_path == 1
    assert summary.to_dict()["per_image"] == [0.5, None, 0.9, 0.7]


def test_ece_hand_made_case():
    # Confidences 0.9 (correct), 0.92 (wrong) share bin 13 of 15; 0.7 (correct) is alone in bin 10.
    probs = np.array([[0.9, 0.1], [0.92, 0.08], [0.3, 0.7]])
    labels = np.array([0, 1, 1])
    expected = (2 / 3) * abs(0.5 - 0.91) + (1 / 3) * abs(1.0 - 0.7)
    assert m.expected_calibration_error(probs, labels) == pytest.approx(expected)
    bins = m.reliability_bins(probs, labels)
    assert bins.counts.sum() == 3 and bins.counts[13] == 2 and bins.counts[10] == 1
    assert bins.accuracy[13] == pytest.approx(0.5) and bins.confidence[13] == pytest.approx(0.91)
    assert np.isnan(bins.accuracy[0])


def test_ece_of_per_pixel_batch_with_ignore():
    probs = np.zeros((1, 2, 1, 3))
    probs[0, 0] = [[0.9, 0.92, 0.3]]
    probs[0, 1] = 1.0 - probs[0, 0]
    labels = np.array([[[0, 1, 1]]])
    flat = m.expected_calibration_error(probs[0, :, 0].T, labels[0, 0])
    assert m.expected_calibration_error(probs, labels) == pytest.approx(flat)
    labels_void = np.array([[[0, 1, 255]]])
    only_two = m.expected_calibration_error(probs[0, :, 0, :2].T, labels[0, 0, :2])
    assert m.expected_calibration_error(probs, labels_void, ignore_index=255) == pytest.approx(only_two)


def test_fit_temperature_recovers_known_temperature():
    rng = np.random.default_rng(0)
    t_true = 2.5
    logits = rng.normal(0.0, 4.0, size=(20000, 5))
    p = m.softmax(logits / t_true, axis=1)
    labels = (rng.random((20000, 1)) < p.cumsum(axis=1)).argmax(axis=1)
    t_fit = m.fit_temperature(logits, labels)
    assert t_fit == pytest.approx(t_true, rel=0.05)
    # Calibrating lowers the ECE of the over-confident raw softmax.
    raw = m.expected_calibration_error(m.softmax(logits, axis=1), labels)
    calibrated = m.expected_calibration_error(m.apply_temperature(logits, t_fit), labels)
    assert calibrated < 0.5 * raw
    assert m.fit_temperature(logits, labels) == t_fit  # deterministic


def test_fit_temperature_on_segmentation_layout():
    rng = np.random.default_rng(1)
    logits = rng.normal(0.0, 3.0, size=(4, 3, 16, 16))
    p = m.softmax(logits / 0.5, axis=1)
    labels = (rng.random((4, 1, 16, 16)) < p.cumsum(axis=1)).argmax(axis=1)
    assert m.fit_temperature(logits, labels) == pytest.approx(0.5, rel=0.1)
    with pytest.raises(ValueError, match="temperature"):
        m.apply_temperature(logits, 0.0)


def _is_png(path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plots_write_png_files_atomically(tmp_path):
    out = [
        m.plot_confusion_matrix(CM3, ["sky", "trail", "grass"], tmp_path / "cm.png"),
        m.plot_confidence_bands(np.arange(12).reshape(3, 4) % 4, tmp_path / "bands.png"),
        m.plot_path_confidence_boxplot(
            {"crop": [0.7, 0.75, 0.8, math.nan], "crop_mirror_hsv": [0.8, 0.85, 0.9]}, tmp_path / "box.png"
        ),
        m.plot_reliability_diagram(
            m.reliability_bins(np.array([[0.9, 0.1], [0.6, 0.4]]), np.array([0, 1])), tmp_path / "rel.png"
        ),
    ]
    assert all(_is_png(p) for p in out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bands.png", "box.png", "cm.png", "rel.png"]
    with pytest.raises(ValueError, match="no finite"):
        m.plot_path_confidence_boxplot({"empty": [math.nan]}, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_fit_temperature_returns_bound_when_labels_carry_no_signal():
    rng = np.random.default_rng(2)
    logits = rng.normal(0.0, 3.0, size=(5000, 4))
    labels = rng.integers(0, 4, 5000)
    assert m.fit_temperature(logits, labels) == m.TEMPERATURE_BOUNDS[1]
