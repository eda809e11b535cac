"""Segmentation metrics: the confusion matrix and per-class accuracy, IoU and F1.

Per-class accuracy, IoU and F1 follow equations 1-3 of the augmentation paper ("Impact of data
augmentation on labelling confidence in deep learning terrain traversability analysis for unmanned
ground vehicles"), computed one class against the rest from a confusion matrix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_CHUNK_ROWS = 1 << 20


# --------------------------------------------------------------------------------------------------
# Confusion matrix and per-class metrics
# --------------------------------------------------------------------------------------------------


def confusion_matrix(
    true: np.ndarray, pred: np.ndarray, num_classes: int, ignore_index: int | None = None
) -> np.ndarray:
    """Counts (true, predicted) label pairs.

    Args:
        true: ground-truth class ids, any shape.
        pred: predicted class ids, same shape as ``true``.
        num_classes: number of classes C; ids must lie in [0, C).
        ignore_index: ground-truth id whose pixels are left out (e.g. 255 for void), or None.

    Returns:
        (C, C) int64 matrix, rows = true class, columns = predicted class.
    """
    true = np.asarray(true)
    pred = np.asarray(pred)
    if true.shape != pred.shape:
        raise ValueError(f"true and pred shapes differ: {true.shape} vs {pred.shape}")
    t = true.ravel().astype(np.int64)
    p = pred.ravel().astype(np.int64)
    if ignore_index is not None:
        keep = t != ignore_index
        t, p = t[keep], p[keep]
    for name, ids in (("true", t), ("pred", p)):
        if ids.size and (ids.min() < 0 or ids.max() >= num_classes):
            raise ValueError(
                f"{name} ids must lie in [0, {num_classes}) (found {ids.min()}..{ids.max()}); "
                "pass ignore_index for void labels"
            )
    counts = np.bincount(t * num_classes + p, minlength=num_classes * num_classes)
    return counts.reshape(num_classes, num_classes).astype(np.int64)


def _counts(confusion: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Returns per-class TP, FP, FN, TN (float64) of a square confusion matrix."""
    cm = np.asarray(confusion, dtype=np.float64)
    if cm.ndim != 2 or cm.shape[0] != cm.shape[1]:
        raise ValueError(f"confusion matrix must be square, got shape {cm.shape}")
    tp = np.diag(cm)
    fp = cm.sum(axis=0) - tp
    fn = cm.sum(axis=1) - tp
    tn = cm.sum() - tp - fp - fn
    return tp, fp, fn, tn


def _ratio(num: np.ndarray, den: np.ndarray, present: np.ndarray) -> np.ndarray:
    out = np.full(num.shape, np.nan)
    ok = present & (den > 0)
    out[ok] = num[ok] / den[ok]
    return out


def present_classes(confusion: np.ndarray) -> np.ndarray:
    """Boolean mask of classes with at least one true or predicted pixel."""
    tp, fp, fn, _ = _counts(confusion)
    return (tp + fp + fn) > 0


def per_class_accuracy(confusion: np.ndarray) -> np.ndarray:
    """Accuracy = (TP + TN) / (TP + TN + FP + FN) per class (paper eq. 1), one class vs the rest.

    TN counts every (non-ignored) pixel that is neither true nor predicted as the class, so this value
    is close to 1 for rare classes; it is not the recall TP / (TP + FN). NaN for classes with no true
    and no predicted pixel.
    """
    tp, fp, fn, tn = _counts(confusion)
    return _ratio(tp + tn, tp + tn + fp + fn, present_classes(confusion))


def per_class_iou(confusion: np.ndarray) -> np.ndarray:
    """IoU = TP / (TP + FP + FN) per class (paper eq. 2); NaN for absent classes."""
    tp, fp, fn, _ = _counts(confusion)
    return _ratio(tp, tp + fp + fn, present_classes(confusion))


def per_class_f1(confusion: np.ndarray) -> np.ndarray:
    """F1 = 2 TP / (2 TP + FP + FN) per class (paper eq. 3); NaN for absent classes."""
    tp, fp, fn, _ = _counts(confusion)
    return _ratio(2.0 * tp, 2.0 * tp + fp + fn, present_classes(confusion))


def mean_iou(confusion: np.ndarray) -> float:
    """Mean IoU over the classes present (true or predicted pixels); NaN if none is present."""
    iou = per_class_iou(confusion)
    valid = iou[~np.isnan(iou)]
    return float(valid.mean()) if valid.size else math.nan


def _json_float(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


@dataclass(frozen=True, eq=False)
class SegmentationMetrics:
    """Per-class and mean scores of one confusion matrix.

    Attributes:
        confusion: (C, C) int64 counts, rows true, columns predicted.
        accuracy: (C,) per-class accuracy, paper eq. 1; NaN for absent classes.
        iou: (C,) per-class IoU, paper eq. 2; NaN for absent classes.
        f1: (C,) per-class F1, paper eq. 3; NaN for absent classes.
        miou: mean IoU over the classes present.
    """

    confusion: np.ndarray
    accuracy: np.ndarray
    iou: np.ndarray
    f1: np.ndarray
    miou: float

    @classmethod
    def from_confusion(cls, confusion: np.ndarray) -> SegmentationMetrics:
        """Computes every score from a (C, C) confusion matrix."""
        cm = np.asarray(confusion).astype(np.int64)
        return cls(
            confusion=cm,
            accuracy=per_class_accuracy(cm),
            iou=per_class_iou(cm),
            f1=per_class_f1(cm),
            miou=mean_iou(cm),
        )

    def to_dict(self, class_names: Sequence[str]) -> dict:
        """JSON-ready dict ``{"miou", "per_class": {name: {accuracy, iou, f1}}, "confusion"}``.

        Undefined values (absent classes) are None.
        """
        if len(class_names) != self.confusion.shape[0]:
            raise ValueError(f"{len(class_names)} class names for {self.confusion.shape[0]} classes")
        per_class = {
            name: {
                "accuracy": _json_float(self.accuracy[i]),
                "iou": _json_float(self.iou[i]),
                "f1": _json_float(self.f1[i]),
            }
            for i, name in enumerate(class_names)
        }
        return {"miou": _json_float(self.miou), "per_class": per_class, "confusion": self.confusion.tolist()}
