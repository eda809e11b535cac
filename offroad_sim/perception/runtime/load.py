"""Loading a checkpoint folder as a segmenter of the chosen runtime (:func:`load_segmenter`).

Runtimes (``load_segmenter(..., runtime=...)``, the segmenter's ``runtime`` attribute): ``"onnx"``
(:class:`~.onnx_runtime.OnnxSegmenter`, ONNX Runtime on a graph exported from the checkpoint, see
:mod:`.onnx_runtime`; about 2.5 x faster on the CPU) or ``"torch"``
(:class:`~.torch_runtime.TorchSegmenter`, eager torch). The default ``"auto"`` (or
``$OFFROAD_SIM_SEG_RUNTIME``) is ``"onnx"`` where ONNX Runtime is installed and the export works,
else ``"torch"`` (with a warning when the export failed). Both give the same labels (the export is
checked against torch) and probabilities within float rounding.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from offroad_sim.perception.runtime.checkpoint import CheckpointError
from offroad_sim.perception.runtime.onnx_runtime import OnnxSegmenter, onnx_available
from offroad_sim.perception.runtime.torch_runtime import TorchSegmenter, load_torch_segmenter

RUNTIMES = ("auto", "onnx", "torch")
RUNTIME_ENV = "OFFROAD_SIM_SEG_RUNTIME"  # the default runtime where ``runtime`` is not given


def resolve_runtime(runtime: str | None) -> str:
    """``runtime``, or ``$OFFROAD_SIM_SEG_RUNTIME``, or ``"auto"``, checked against :data:`RUNTIMES`.

    Raises:
        ValueError: an unknown runtime name (the message lists the known ones).
    """
    source = "runtime"
    if runtime is None:
        runtime, source = os.environ.get(RUNTIME_ENV) or "auto", RUNTIME_ENV
    if runtime not in RUNTIMES:
        raise ValueError(
            f"{source}: unknown segmenter runtime {runtime!r}; choose one of {', '.join(RUNTIMES)}"
        )
    return runtime


def load_segmenter(
    path_or_default: str | Path, *, threads: int | None = None, runtime: str | None = None
) -> TorchSegmenter | OnnxSegmenter:
    """Loads a checkpoint folder (or ``default``) as a segmenter of the chosen runtime.

    Args:
        path_or_default: checkpoint folder, or ``default`` for the shipped model.
        threads: if given, sets torch's intra-op thread count (process-wide) and ONNX Runtime's
            (default: torch's thread count).
        runtime: ``"auto"`` (ONNX Runtime where it is installed and the export works, else torch),
            ``"onnx"`` (:class:`OnnxSegmenter`, an error where it cannot be had) or ``"torch"``
            (:class:`TorchSegmenter`); None: ``$OFFROAD_SIM_SEG_RUNTIME``, else ``"auto"``.

    Raises:
        ValueError: an unknown runtime.
        ImportError: ``runtime="onnx"`` without onnxruntime installed.
        CheckpointError: missing folder or files, corrupt files, an unknown architecture or class set,
            or weights that do not fit the architecture; the message names the path. With
            ``runtime="onnx"`` also a failed export or a graph that disagrees with torch.
    """
    runtime = resolve_runtime(runtime)
    if runtime == "onnx" and not onnx_available():
        raise ImportError(
            "runtime='onnx' needs ONNX Runtime: pip install onnxruntime (or use runtime='torch')"
        )
    segmenter = load_torch_segmenter(path_or_default, threads)
    if runtime == "torch" or (runtime == "auto" and not onnx_available()):
        return segmenter
    try:
        return OnnxSegmenter.from_torch(segmenter, threads)
    except CheckpointError as exc:
        if runtime == "onnx":
            raise
        warnings.warn(f"{exc}; running it with torch instead", RuntimeWarning, stacklevel=2)
        return segmenter
