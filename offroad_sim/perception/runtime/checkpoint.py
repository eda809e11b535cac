"""Model checkpoints: ``model.safetensors`` (state dict) + ``model.json`` (model card / metadata).

The module takes a model object and a plain metadata dict; it never imports a model registry, so the
caller rebuilds the architecture from ``meta["architecture"]`` and ``meta["build_options"]`` and then
checks the weights with :func:`check_state_dict`.

Metadata schema (format version 1), keys of ``model.json``:

============================  ========  ====================================================
key                           required  value
============================  ========  ====================================================
``architecture``              yes       non-empty string (registry name)
``build_options``             yes       object: keyword arguments of the model constructor
``classes``                   yes       non-empty list of class names
``palette``                   yes       list of [r, g, b] (0..255), one per class
``input_size``                yes       [height, width] (px), positive integers
``normalization``             yes       {"mean": [...], "std": [...]} per channel, std > 0
``training``                  no        object: training configuration
``data_manifest_hash``        no        string: hash of the training data manifest
``metrics``                   no        object: measured metrics
``format_version``            written   integer, :data:`FORMAT_VERSION`
``weights_sha256``            written   hex SHA-256 of ``model.safetensors``
============================  ========  ====================================================

Both files are written to temporary files in the target folder and renamed into place, weights
first; the weights hash in the JSON detects a pair left mismatched by a crash between the renames.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from offroad_sim.errors import InputError
from offroad_sim.io import temp_sibling

FORMAT_VERSION = 1
WEIGHTS_FILE = "model.safetensors"
META_FILE = "model.json"

REQUIRED_KEYS: tuple[str, ...] = (
    "architecture",
    "build_options",
    "classes",
    "palette",
    "input_size",
    "normalization",
)
OPTIONAL_KEYS: tuple[str, ...] = ("training", "data_manifest_hash", "metrics")
WRITTEN_KEYS: tuple[str, ...] = ("format_version", "weights_sha256")

_SHOWN = 5


class CheckpointError(InputError):
    """A checkpoint is corrupt, incomplete or does not fit; the message names the file and field."""


# --------------------------------------------------------------------------------------------------
# Metadata validation
# --------------------------------------------------------------------------------------------------


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return (_is_int(value) or isinstance(value, float)) and math.isfinite(value)


def _check_field(key: str, value: object, meta: Mapping[str, object]) -> str | None:
    """Returns why ``value`` is invalid for ``key``, or None."""
    if key == "architecture":
        return None if isinstance(value, str) and value else "expected a non-empty string"
    if key in ("build_options", "training", "metrics"):
        return None if isinstance(value, Mapping) else "expected an object"
    if key == "data_manifest_hash":
        return None if isinstance(value, str) else "expected a string"
    if key == "classes":
        ok = isinstance(value, list) and value and all(isinstance(v, str) and v for v in value)
        return None if ok else "expected a non-empty list of class names"
    if key == "palette":
        ok = isinstance(value, list) and all(
            isinstance(c, list) and len(c) == 3 and all(_is_int(v) and 0 <= v <= 255 for v in c)
            for c in value
        )
        if not ok:
            return "expected a list of [r, g, b] integers in 0..255"
        classes = meta.get("classes")
        if isinstance(classes, list) and len(value) != len(classes):
            return f"{len(value)} colours for {len(classes)} classes"
        return None
    if key == "input_size":
        ok = isinstance(value, list) and len(value) == 2 and all(_is_int(v) and v > 0 for v in value)
        return None if ok else "expected [height, width] as positive integers"
    if key == "normalization":
        if not isinstance(value, Mapping) or set(value) != {"mean", "std"}:
            return 'expected {"mean": [...], "std": [...]}'
        mean, std = value["mean"], value["std"]
        ok = (
            isinstance(mean, list)
            and isinstance(std, list)
            and len(mean) == len(std) > 0
            and all(_is_number(v) for v in mean)
            and all(_is_number(v) and v > 0 for v in std)
        )
        return None if ok else "expected equal-length lists of numbers for mean and std, std > 0"
    if key == "format_version":
        return None if _is_int(value) else "expected an integer"
    if key == "weights_sha256":
        return None if isinstance(value, str) and len(value) == 64 else "expected a hex SHA-256 string"
    return "unknown key"


def _validate(meta: Mapping[str, object], source: str, keys_required: tuple[str, ...]) -> None:
    if not isinstance(meta, Mapping):
        raise CheckpointError(f"{source}: metadata must be a JSON object, got {type(meta).__name__}")
    allowed = REQUIRED_KEYS + OPTIONAL_KEYS + WRITTEN_KEYS
    unknown = [k for k in meta if k not in allowed]
    if unknown:
        raise CheckpointError(f"{source}: unknown key(s) {unknown}; allowed keys: {', '.join(allowed)}")
    missing = [k for k in keys_required if k not in meta]
    if missing:
        raise CheckpointError(f"{source}: missing key(s) {missing}")
    for key, value in meta.items():
        problem = _check_field(key, value, meta)
        if problem:
            raise CheckpointError(f"{source}: field {key!r}: {problem} (got {value!r:.200})")


# --------------------------------------------------------------------------------------------------
# Saving and loading
# --------------------------------------------------------------------------------------------------


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _temp_path(folder: Path, name: str) -> Path:
    return temp_sibling(folder / name)


def _fsync(path: Path) -> None:
    with path.open("rb+") as f:
        os.fsync(f.fileno())


def save_checkpoint(directory: str | Path, model: torch.nn.Module, meta: Mapping[str, object]) -> Path:
    """Writes ``model.safetensors`` and ``model.json`` into ``directory`` atomically.

    Args:
        directory: output folder (created if missing); existing checkpoint files are replaced.
        model: the model whose ``state_dict()`` is saved (tensors copied to CPU).
        meta: metadata following the module's schema; ``format_version`` and ``weights_sha256`` are
            written by this function (a ``format_version`` in ``meta`` must equal :data:`FORMAT_VERSION`).

    Returns:
        The checkpoint folder.

    Raises:
        CheckpointError: invalid metadata or state dict; nothing is written then.
    """
    folder = Path(directory)
    source = f"metadata for {folder / META_FILE}"
    _validate(meta, source, REQUIRED_KEYS)
    if meta.get("format_version", FORMAT_VERSION) != FORMAT_VERSION:
        raise CheckpointError(f"{source}: format_version {meta['format_version']} != {FORMAT_VERSION}")
    record = {k: v for k, v in meta.items() if k not in WRITTEN_KEYS}
    try:
        json.dumps(record, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{source}: not strict-JSON serialisable: {exc}") from exc

    tensors = {}
    for key, value in model.state_dict().items():
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"state dict entry {key!r} is a {type(value).__name__}, not a tensor")
        tensors[key] = value.detach().to("cpu").contiguous().clone()

    folder.mkdir(parents=True, exist_ok=True)
    tmp_weights = _temp_path(folder, WEIGHTS_FILE)
    tmp_meta = _temp_path(folder, META_FILE)
    try:
        save_file(tensors, str(tmp_weights), metadata={"format": "pt"})
        _fsync(tmp_weights)
        record = {"format_version": FORMAT_VERSION, **record, "weights_sha256": _sha256(tmp_weights)}
        with tmp_meta.open("w", encoding="utf-8") as f:
            json.dump(record, f, indent=2, allow_nan=False)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp_weights, folder / WEIGHTS_FILE)
        os.replace(tmp_meta, folder / META_FILE)
    finally:
        tmp_weights.unlink(missing_ok=True)
        tmp_meta.unlink(missing_ok=True)
    return folder


def load_checkpoint(directory: str | Path) -> tuple[dict[str, torch.Tensor], dict]:
    """Reads and verifies a checkpoint folder.

    Returns:
        (state_dict with CPU tensors, metadata dict as stored, including ``format_version``).

    Raises:
        FileNotFoundError: the folder or one of its two files is missing.
        CheckpointError: unreadable JSON, missing or invalid keys, unsupported format version,
            corrupt or truncated safetensors file, or weights that do not match the recorded hash.
    """
    folder = Path(directory)
    weights_path = folder / WEIGHTS_FILE
    meta_path = folder / META_FILE
    for path in (meta_path, weights_path):
        if not path.is_file():
            raise FileNotFoundError(f"checkpoint file missing: {path}")

    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{meta_path}: not valid JSON: {exc}") from exc
    if not isinstance(meta, dict):
        raise CheckpointError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
    if "format_version" not in meta:
        raise CheckpointError(f"{meta_path}: missing key 'format_version'")
    if meta["format_version"] != FORMAT_VERSION:
        raise CheckpointError(
            f"{meta_path}: field 'format_version' is {meta['format_version']!r}; "
            f"this code reads format version {FORMAT_VERSION}"
        )
    _validate(meta, str(meta_path), REQUIRED_KEYS + WRITTEN_KEYS)

    try:
        state_dict = load_file(str(weights_path), device="cpu")
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(f"{weights_path}: corrupt or truncated safetensors file: {exc}") from exc
    digest = _sha256(weights_path)
    if digest != meta["weights_sha256"]:
        raise CheckpointError(
            f"{weights_path}: SHA-256 {digest} does not match field 'weights_sha256' of {meta_path} "
            "(files from different saves?)"
        )
    return state_dict, meta


def _listing(items: list[str]) -> str:
    shown = ", ".join(items[:_SHOWN])
    return shown + (f", ... (+{len(items) - _SHOWN} more)" if len(items) > _SHOWN else "")


def check_state_dict(
    model: torch.nn.Module, state_dict: Mapping[str, torch.Tensor], path: str | Path
) -> None:
    """Checks that ``state_dict`` has exactly the model's keys and shapes.

    Args:
        model: the freshly built model.
        state_dict: weights from :func:`load_checkpoint`.
        path: checkpoint folder or file, named in the error.

    Raises:
        CheckpointError: listing (the first few) missing keys, unexpected keys and shape mismatches.
    """
    expected = model.state_dict()
    missing = [k for k in expected if k not in state_dict]
    unexpected = [k for k in state_dict if k not in expected]
    mismatched = [
        f"{k}: checkpoint {tuple(state_dict[k].shape)} vs model {tuple(v.shape)}"
        for k, v in expected.items()
        if k in state_dict and tuple(state_dict[k].shape) != tuple(v.shape)
    ]
    if not (missing or unexpected or mismatched):
        return
    parts = []
    if missing:
        parts.append(f"{len(missing)} missing key(s): {_listing(missing)}")
    if unexpected:
        parts.append(f"{len(unexpected)} unexpected key(s): {_listing(unexpected)}")
    if mismatched:
        parts.append(f"{len(mismatched)} shape mismatch(es): {_listing(mismatched)}")
    raise CheckpointError(
        f"{path}: checkpoint does not match model {type(model).__name__}: " + "; ".join(parts)
    )


class _StateDictOnly(torch.nn.Module):
    """Lets ``save_checkpoint`` write a state dict that belongs to no live module."""

    def __init__(self, state: dict[str, torch.Tensor]) -> None:
        super().__init__()
        self._state = state

    def state_dict(self, *args: object, **kwargs: object) -> dict[str, torch.Tensor]:  # type: ignore[override]
        return self._state


def export_half(source: str | Path, destination: str | Path) -> Path:
    """Copies a checkpoint with its floating-point weights stored as float16 (half the size).

    Loading casts them back into the float32 model; ``training.exported_weights_dtype`` records it.
    """
    state, meta = load_checkpoint(source)
    half = {k: (v.half() if v.is_floating_point() else v) for k, v in state.items()}
    meta = {k: v for k, v in meta.items() if k not in WRITTEN_KEYS}
    meta["training"] = {
        **meta.get("training", {}),
        "exported_weights_dtype": "float16",
        "exported_from": str(source),
    }
    return save_checkpoint(destination, _StateDictOnly(half), meta)
