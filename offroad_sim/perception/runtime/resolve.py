"""THE perception resolver: a ``--perception`` value to a segmenter, for every command, campaign
stack, suite, wrapper and training run.

Values (:func:`perception_kind`):

* ``oracle``: the simulator's ground truth;
* ``default``: the shipped model;
* a checkpoint folder (this project's format);
* a model file, ``FILE.onnx`` or TorchScript ``FILE.pt``/``FILE.ts``, with its ``perception.yaml``
  (beside it, or ``perception_config``), see :mod:`.external`;
* a Python entry point ``package.module:factory`` returning a Segmenter (with an optional
  ``perception_config`` mapping its classes);
* ``oracle+errors``: the ground truth corrupted by the shipped segmenter's fitted error model, or a
  fitted error model file ``FILE.json`` (``offroad-sim fit-errors``), see :mod:`.error_model`: for
  training at the cost of the oracle.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable
from importlib.util import find_spec
from pathlib import Path
from typing import Any

import numpy as np

from offroad_sim.errors import InputError
from offroad_sim.perception.runtime.error_model import (
    DRIVING_FIELDS,
    ERROR_MODEL_FILE,
    ErrorModelSegmenter,
    load_error_model,
)
from offroad_sim.perception.runtime.external import (
    MODEL_SUFFIXES,
    EntryPointSegmenter,
    FileSegmenter,
    PerceptionError,
    config_for,
    load_perception_config,
)
from offroad_sim.perception.runtime.load import load_segmenter
from offroad_sim.perception.runtime.segmenter import OracleSegmenter, Segmenter
from offroad_sim.resources import data_dir

KINDS = ("oracle", "default", "checkpoint", "file", "entry_point", "error_model")
ALLOWED = (
    "oracle, default, oracle+errors, a checkpoint folder, FILE.onnx, FILE.pt (TorchScript), "
    "an error model FILE.json or package.module:factory"
)
TRUTH_KINDS = ("oracle", "error_model")  # kinds that segment from the ground truth, not the colour
SHIPPED_ERRORS = "oracle+errors"  # the ground truth through the shipped segmenter's error model
ERROR_MODEL_SUFFIX = ".json"


def error_model_path(perception: str) -> Path:
    """The error model file of an ``error_model`` perception value."""
    if perception == SHIPPED_ERRORS:
        return data_dir("policies") / "default" / ERROR_MODEL_FILE
    return Path(perception)


def perception_kind(perception: str) -> str:
    """Which of :data:`KINDS` a ``--perception`` value is (without loading anything).

    Raises:
        InputError: none of them (a missing folder or file, an unknown file type).
    """
    if perception in ("oracle", "default"):
        return perception
    if perception == SHIPPED_ERRORS:
        return "error_model"
    path = Path(perception)
    if path.is_dir():
        return "checkpoint"
    if path.suffix == ERROR_MODEL_SUFFIX:
        if not path.is_file():
            raise InputError(f"--perception: error model file {perception!r} not found")
        return "error_model"
    if path.suffix in MODEL_SUFFIXES:
        if not path.is_file():
            raise InputError(f"--perception: model file {perception!r} not found")
        return "file"
    module, sep, attr = perception.partition(":")
    if sep and module and attr and all(p.isidentifier() for p in (*module.split("."), attr)):
        return "entry_point"
    raise InputError(f"--perception: {perception!r} is not {ALLOWED}")


def check_perception(perception: str, config: str | None = None) -> str:
    """``perception`` if it is a valid value (see :func:`perception_kind`) and ``config`` (a
    ``--perception-config`` file) fits it; a model file's config is read and validated.

    Raises:
        InputError: a bad value, a config for a source that takes none, or a bad config (naming the
            file and field).
    """
    kind = perception_kind(perception)
    if config is not None and kind not in ("file", "entry_point"):
        raise InputError(
            f"--perception-config: only model files and entry points take a perception config, not {perception!r}"
        )
    if kind == "file":
        config_for(perception, config)
    elif kind == "error_model":
        load_error_model(error_model_path(perception))
    elif config is not None:
        load_perception_config(config)
    return perception


def make_segmenter(perception: str, truth: Callable[[], np.ndarray], config: str | None = None) -> Segmenter:
    """The segmenter named by a ``--perception`` value (``oracle`` reads ``truth()``, the current
    frame's ground truth) and its ``--perception-config``.

    Raises:
        InputError: a bad value, a checkpoint that does not load (CheckpointError), a model file,
            config or entry point that does not (PerceptionError).
    """
    kind = perception_kind(perception)
    if kind != "error_model" or config is not None:  # an error model is checked by loading it, once, below
        check_perception(perception, config)
    if kind == "oracle":
        return OracleSegmenter(truth)
    if kind == "error_model":
        return ErrorModelSegmenter(load_error_model(error_model_path(perception)), truth, perception)
    if kind == "file":
        return FileSegmenter(perception, config_for(perception, config))
    if kind == "entry_point":
        return EntryPointSegmenter(perception, None if config is None else load_perception_config(config))
    return load_segmenter(perception)


def resolve_segmenter(perception: str | Segmenter, config: str | None = None) -> Segmenter | None:
    """For observations that carry the ground truth (a ``dict`` observation's ``labels``): None for
    ``oracle`` (the labels are read from the observation), else the segmenter (a given one as is;
    an error model reads the observation's labels, see :func:`reads_truth`)."""
    if not isinstance(perception, str):
        return perception
    return None if perception == "oracle" else make_segmenter(perception, lambda: None, config)


def reads_truth(segmenter: Segmenter | None) -> bool:
    """Whether ``segmenter`` segments from the ground truth (``predict_truth(labels)``), not colour:
    the oracle (None) and error models."""
    return segmenter is None or bool(getattr(segmenter, "reads_truth", False))


def perception_identity(perception: str, config: str | None = None) -> dict[str, Any] | None:
    """What a stack key adds for a user's perception: the model file's (or entry point module's)
    SHA-256 and the config's settings, so a model retrained or re-configured in place is another
    stack. None for ``oracle``, ``default`` and checkpoint folders (keys as they were).

    Raises:
        InputError: a bad value or config.
    """
    kind = perception_kind(perception)
    if kind == "error_model":  # what drives: the tables and fields, not the fit's record
        return {"kind": kind, "sha256": error_model_digest(error_model_path(perception))}
    if kind not in ("file", "entry_point"):
        return None
    if kind == "file":
        cfg = config_for(perception, config)
        digest = file_digest(perception)
    else:
        cfg = None if config is None else load_perception_config(config)
        digest = module_digest(perception)
    return {"kind": kind, "sha256": digest, "config": None if cfg is None else cfg.settings()}


def file_digest(path: str | Path) -> str:
    """SHA-256 (16 hex digits) of a file, cached per version of it (path, mtime, size)."""
    stat = Path(path).stat()
    return _digest(str(path), stat.st_mtime_ns, stat.st_size)


def error_model_digest(path: str | Path) -> str:
    """SHA-256 (16 hex digits) of what an error model file drives with (the :data:`DRIVING_FIELDS`
    it has): a file whose fit or held-out record is rewritten keeps its digest."""
    stat = Path(path).stat()
    return _model_digest(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=16)
def _model_digest(path: str, _mtime_ns: int, _size: int) -> str:
    raw = json.loads(Path(path).read_text())
    fields = {k: raw[k] for k in DRIVING_FIELDS if k in raw}  # a version-1 file has no edge_px
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def module_digest(entry_point: str) -> str | None:
    """SHA-256 (16 hex digits) of the source file of an entry point's module, None if not found."""
    module = entry_point.partition(":")[0]
    try:
        spec = find_spec(module)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or not Path(spec.origin).is_file():
        return None
    return file_digest(spec.origin)


@functools.lru_cache(maxsize=64)
def _digest(path: str, _mtime_ns: int, _size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


__all__ = [
    "PerceptionError",
    "check_perception",
    "make_segmenter",
    "perception_identity",
    "reads_truth",
    "resolve_segmenter",
]
