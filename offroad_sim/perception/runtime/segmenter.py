"""The Segmenter protocol: RGB in, label map (and class probabilities) out.

Anything with ``predict(rgb) -> Segmentation`` plugs into the pilot: the oracle below, a shipped
model (:func:`~.load.load_segmenter`), or a user's own network; :mod:`.resolve` turns a
``--perception`` value into one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, eq=False)
class Segmentation:
    """One segmented frame.

    Attributes:
        labels: (H, W) uint8 class ids (YCOR, 0..7).
        probabilities: (H, W, C) float32 softmax probabilities, or None (e.g. the oracle).
    """

    labels: np.ndarray
    probabilities: np.ndarray | None = None

    @property
    def confidence(self) -> np.ndarray | None:
        """(H, W) max softmax probability, or None."""
        return None if self.probabilities is None else self.probabilities.max(axis=-1)


@dataclass(frozen=True, eq=False)
class RuntimeSegmentation(Segmentation):
    """A :class:`Segmentation` that comes with its confidence map (the ONNX runtime's, an error
    model's, which has no probabilities).

    Attributes:
        max_probability: (H, W) float32, the largest probability of each pixel, returned by
            ``confidence``.
    """

    max_probability: np.ndarray | None = None

    @property
    def confidence(self) -> np.ndarray | None:
        """(H, W) max softmax probability, or None."""
        return super().confidence if self.max_probability is None else self.max_probability


@runtime_checkable
class Segmenter(Protocol):
    """Labels camera frames."""

    name: str

    def predict(self, rgb: np.ndarray) -> Segmentation:
        """Segments an (H, W, 3) uint8 RGB frame."""
        ...


class OracleSegmenter:
    """The perfect segmenter: returns the simulator's ground-truth labels for the current frame.

    Args:
        truth: returns the ground-truth label map of the frame being segmented (e.g.
            ``lambda: env.unwrapped.frame.labels``); the RGB passed to ``predict`` is ignored.
    """

    name = "oracle"

    def __init__(self, truth: Callable[[], np.ndarray]) -> None:
        self._truth = truth

    def predict(self, rgb: np.ndarray) -> Segmentation:
        labels = self._truth()
        if labels.shape != rgb.shape[:2]:
            raise ValueError(f"oracle labels {labels.shape} do not match the frame {rgb.shape[:2]}")
        return Segmentation(labels=labels)


def predict_batch(segmenter: Segmenter, frames: np.ndarray) -> list[Segmentation]:
    """Segments (N, H, W, 3) uint8 frames: one batched forward pass where the segmenter has
    ``predict_batch`` (the torch runtime), else one ``predict`` per frame."""
    batched = getattr(segmenter, "predict_batch", None)
    if batched is not None:
        return batched(frames)
    return [segmenter.predict(f) for f in frames]


def start_episode(segmenter: Segmenter | None, seed: int | list[int]) -> None:
    """Tells a segmenter that a new episode starts, on ``seed`` (the world seed, or a list of ints):
    calls its optional ``start_episode(seed)`` (an error model restarts its random stream there; a
    user's segmenter may clear a temporal filter); a segmenter without one keeps no episode state."""
    hook = getattr(segmenter, "start_episode", None)
    if hook is not None:
        hook(seed)
