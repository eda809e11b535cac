"""THE perception resolver: a ``--perception`` value (``oracle``, ``default`` or a checkpoint folder)
to a segmenter, for every command, campaign stack, suite, wrapper and training run."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from offroad_sim.errors import InputError
from offroad_sim.perception.runtime.load import load_segmenter
from offroad_sim.perception.runtime.segmenter import OracleSegmenter, Segmenter


def check_perception(perception: str) -> str:
    """``perception`` if it is ``oracle``, ``default`` or an existing folder.

    Raises:
        InputError: anything else.
    """
    if perception not in ("oracle", "default") and not Path(perception).is_dir():
        raise InputError(f"--perception: {perception!r} is not oracle, default or a checkpoint folder")
    return perception


def make_segmenter(perception: str, truth: Callable[[], np.ndarray]) -> Segmenter:
    """The segmenter named by a ``--perception`` value: ``oracle`` (``truth()``, the current frame's
    ground truth), ``default`` (the shipped model) or a checkpoint folder.

    Raises:
        InputError: anything else (CheckpointError, an InputError, for a broken folder).
    """
    if check_perception(perception) == "oracle":
        return OracleSegmenter(truth)
    return load_segmenter(perception)


def resolve_segmenter(perception: str | Segmenter) -> Segmenter | None:
    """For observations that carry the ground truth (a ``dict`` observation's ``labels``): None for
    ``oracle`` (the labels are read from the observation), else the segmenter (a given one as is)."""
    if not isinstance(perception, str):
        return perception
    return None if perception == "oracle" else make_segmenter(perception, truth=lambda: None)
