"""Label-map checks and fast per-class masks."""

from __future__ import annotations

import cv2
import numpy as np


def as_label_map(labels: np.ndarray) -> np.ndarray:
    """Returns ``labels`` as a 2-D uint8 array, converting integer maps with ids in 0..255.

    Raises:
        ValueError: for maps that are not 2-D or hold ids outside 0..255.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"label maps are H x W, got shape {labels.shape}")
    if labels.dtype == np.uint8:
        return labels
    if not np.issubdtype(labels.dtype, np.integer) or labels.min() < 0 or labels.max() > 255:
        raise ValueError(f"label ids must be integers in 0..255, got dtype {labels.dtype}")
    return labels.astype(np.uint8)


def class_mask(labels: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``table[labels]`` for a uint8 label map and a 256-entry bool table (cv2.LUT, about 5x numpy)."""
    return cv2.LUT(labels, table.view(np.uint8)).view(bool)
