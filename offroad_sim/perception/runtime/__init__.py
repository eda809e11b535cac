"""Running segmenters: the :class:`Segmenter` protocol and :class:`Segmentation`, the checkpoint
format (:mod:`.checkpoint`), the eager torch and ONNX Runtime runtimes, :func:`load_segmenter`, a
user's own ONNX, TorchScript or Python segmenter (:mod:`.external`), and the one resolver of
``--perception`` values (:func:`make_segmenter`).

The names below are imported on first use, so that ``import offroad_sim.perception.runtime.segmenter``
(numpy only, what the pilot needs) does not load torch.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "segmenter": ("OracleSegmenter", "Segmentation", "Segmenter", "predict_batch"),
    "checkpoint": ("CheckpointError", "export_half", "load_checkpoint", "save_checkpoint"),
    "torch_runtime": ("TorchSegmenter", "forward_frames", "load_torch_segmenter"),
    "onnx_runtime": (
        "ONNX_FILE",
        "OnnxSegmenter",
        "OnnxSession",
        "cache_dir",
        "export_onnx",
        "onnx_available",
        "onnx_model",
    ),  # fmt: skip
    "load": ("RUNTIMES", "RUNTIME_ENV", "load_segmenter", "resolve_runtime"),
    "external": (
        "EntryPointSegmenter",
        "FileSegmenter",
        "PerceptionConfig",
        "PerceptionError",
        "load_perception_config",
    ),
    "error_model": ("ErrorModel", "ErrorModelSegmenter", "fit_error_model", "load_error_model"),
    "resolve": (
        "check_perception",
        "make_segmenter",
        "perception_identity",
        "perception_kind",
        "reads_truth",
        "resolve_segmenter",
    ),
}
_MODULE_OF = {name: module for module, names in _NAMES.items() for name in names}
__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    if name in _MODULE_OF:
        return getattr(importlib.import_module(f"{__name__}.{_MODULE_OF[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
