"""ONNX Runtime inference for segmentation checkpoints (the pilot's default runtime).

A checkpoint folder's torch model is exported once to an ONNX graph that does the whole of
``predict`` for one frame at the checkpoint's input size: ``(1, H, W, 3)`` uint8 RGB in, the
normalisation ``(rgb / 255 - mean) / std``, the network, and then three outputs:

* ``logits`` (1, C, H, W) float32, checkpoint class order;
* ``probabilities`` (1, H, W, C) float32, the softmax over classes, already channels-last;
* ``labels`` (1, H, W) uint8 YCOR ids (arg-max class mapped by :func:`~.torch_runtime.ycor_ids`);
* ``confidence`` (1, H, W) float32, the largest probability (what ``Segmentation.confidence`` would
  compute from the probabilities, bit for bit, at a twentieth of numpy's cost).

Only a frame of another size needs numpy work: a bilinear resize to the input size before the graph
and the same nearest-exact resize back as the torch path (index maps taken from
``torch.nn.functional.interpolate``, so the pixels picked are the same).

Where the graph comes from (:func:`onnx_model`), first match wins:

1. ``model.onnx`` in the checkpoint folder (:data:`ONNX_FILE`, written by :func:`export_onnx`), if it
   was exported from these very ``model.json`` + weights (its metadata records a key of both);
2. ``<cache>/<key>.onnx`` in the user cache (:func:`cache_dir`), written by an earlier load;
3. a fresh export (the legacy TorchScript exporter, about 2 s), checked against torch on a fixed
   random frame (:func:`check_graph`), then written to the cache if it can be written (a read-only
   or missing home only costs the export at every load).

The key is the SHA-256 of :data:`EXPORT_VERSION` and ``model.json`` (which records the SHA-256 of the
weights, checked when the checkpoint loads), so a retrained checkpoint never picks up a stale graph;
and every graph, found or exported, must pass :func:`check_graph` against the torch model at load
(one frame each, some 20 ms), so a graph made by older model code is exported afresh too.

The session runs float32 with ONNX Runtime's full graph optimisation, sequential execution, and
``threads`` intra-op threads (default: torch's thread count). Its worker threads do not spin between
calls, so they leave the cores to the simulator in a closed loop. Outputs for one input are the same
on every call.

``offroad-sim export-seg --onnx`` writes ``model.onnx`` beside a checkpoint;
``python -m offroad_sim.eval.bench_segmenter latency`` times torch and ONNX Runtime in one process;
``python -m offroad_sim.eval.bench_segmenter miou --data DATA`` scores both runtimes' ``predict``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
from functools import cache
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from offroad_sim.io import atomic_write
from offroad_sim.perception.data.datasets import Normalization, resize_image
from offroad_sim.perception.runtime.checkpoint import CheckpointError
from offroad_sim.perception.runtime.segmenter import RuntimeSegmentation, Segmentation
from offroad_sim.perception.runtime.torch_runtime import (
    TorchSegmenter,
    _check_frame,
    _CheckpointSegmenter,
    load_torch_segmenter,
)

ONNX_FILE = "model.onnx"
EXPORT_VERSION = 3  # bump when the exported graph changes (invalidates cached and shipped graphs)
OPSET = 17
KEY_PROP = "offroad_sim.source_key"  # ONNX metadata: the key the graph was exported for
CACHE_ENV = "OFFROAD_SIM_CACHE"  # overrides the cache folder
INPUT_NAME = "rgb"
OUTPUT_NAMES = ("logits", "probabilities", "labels", "confidence")
EXPORT_PROB_ATOL = 1e-3  # largest probability difference from torch allowed on the probe frame
EXPORT_TIE_MARGIN = 1e-4  # labels may differ from torch's only where its top-2 probabilities are this close


def onnx_available() -> bool:
    """Whether ONNX Runtime can be imported."""
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def source_key(meta: dict) -> str:
    """Hex SHA-256 naming the graph of a checkpoint (``model.json`` incl. its weights hash, export version)."""
    text = json.dumps({"export_version": EXPORT_VERSION, "meta": meta}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def cache_dir() -> Path:
    """Folder of cached graphs: ``$OFFROAD_SIM_CACHE``, else ``$XDG_CACHE_HOME/offroad_sim/onnx``, else
    ``~/.cache/offroad_sim/onnx``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "offroad_sim" / "onnx"


class _FramePipeline(nn.Module):
    """uint8 NHWC frame -> (logits NCHW, probabilities NHWC, YCOR labels uint8, max probability): what
    gets exported."""

    def __init__(self, model: nn.Module, normalization: Normalization, to_ycor: np.ndarray) -> None:
        super().__init__()
        self.model = model
        self.register_buffer("mean", torch.tensor(normalization.mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(normalization.std, dtype=torch.float32))
        to_ycor = np.asarray(to_ycor, dtype=np.uint8)
        self.identity_ids = bool(np.array_equal(to_ycor, np.arange(len(to_ycor))))
        self.register_buffer("to_ycor", torch.from_numpy(to_ycor))

    def forward(self, rgb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        x = ((rgb.to(torch.float32) / 255.0 - self.mean) / self.std).permute(0, 3, 1, 2)  # as torch does
        logits = self.model(x).float()
        z = logits.permute(0, 2, 3, 1)
        probs = torch.softmax(z, dim=-1)
        best = torch.argmax(z, dim=-1)
        labels = best.to(torch.uint8) if self.identity_ids else self.to_ycor[best]  # a Cast beats a Gather
        return logits, probs, labels, torch.amax(probs, dim=-1)


def export_graph(segmenter: TorchSegmenter) -> bytes:
    """The serialised ONNX graph of a :class:`~.inference.TorchSegmenter` (see the module docstring),
    with :data:`KEY_PROP` in its metadata; not yet checked against torch (see :func:`check_graph`)."""
    import onnx  # needed by torch.onnx's TorchScript exporter, and to add the metadata

    pipeline = _FramePipeline(segmenter.model, segmenter.normalization, segmenter._to_ycor).eval()
    probe = torch.zeros((1, *segmenter.input_size, 3), dtype=torch.uint8)
    buffer = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            pipeline,
            (probe,),
            buffer,
            dynamo=False,
            opset_version=OPSET,
            input_names=[INPUT_NAME],
            output_names=list(OUTPUT_NAMES),
            do_constant_folding=True,
        )
    proto = onnx.load_model_from_string(buffer.getvalue())
    entry = proto.metadata_props.add()
    entry.key, entry.value = KEY_PROP, source_key(segmenter.meta)
    proto.doc_string = (
        f"offroad_sim segmenter {segmenter.name}: uint8 (1, H, W, 3) RGB -> {', '.join(OUTPUT_NAMES)}"
    )
    return proto.SerializeToString()


def check_graph(session: OnnxSession, segmenter: TorchSegmenter) -> dict[str, float]:
    """Runs the graph and torch on a fixed random frame at the input size; returns the share of equal
    labels and the largest probability difference.

    Raises:
        CheckpointError: a probability more than :data:`EXPORT_PROB_ATOL` from torch's, or a label that
            differs from torch's where torch's two most probable classes are more than
            :data:`EXPORT_TIE_MARGIN` apart (a near-tie may go either way in float rounding).
    """
    rgb = np.random.default_rng(0).integers(0, 256, (*segmenter.input_size, 3), dtype=np.uint8)
    want = segmenter.predict(rgb)
    _, probs, labels, _ = session.run(rgb)
    differ = labels != want.labels
    top2 = np.sort(want.probabilities, axis=-1)[..., -2:]
    clear_misses = int((differ & (top2[..., 1] - top2[..., 0] > EXPORT_TIE_MARGIN)).sum())
    diff = float(np.abs(probs - want.probabilities).max())
    if clear_misses or not diff <= EXPORT_PROB_ATOL:
        raise CheckpointError(
            f"{segmenter.path}: the ONNX graph disagrees with torch ({int(differ.sum())} labels differ, "
            f"{clear_misses} of them not near-ties; probabilities up to {diff:.2e} apart); use runtime='torch'"
        )
    return {"labels_equal": float(1.0 - differ.mean()), "max_prob_diff": diff}


class OnnxSession:
    """An ONNX Runtime session of an exported graph (see the module docstring); one frame per call.

    Args:
        model: serialised graph (bytes) or the path of an ``.onnx`` file.
        threads: intra-op threads.
        spin: let idle worker threads spin-wait for the next call (slightly faster calls, but a
            busy-waiting core is taken from the rest of the process, e.g. the renderer).
    """

    def __init__(self, model: bytes | str | Path, threads: int, *, spin: bool = False) -> None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        options.log_severity_level = 3  # errors only
        source = model if isinstance(model, bytes) else str(model)
        self.session = ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])
        self.threads = threads
        self.key = self.session.get_modelmeta().custom_metadata_map.get(KEY_PROP)
        shape = self.session.get_inputs()[0].shape
        self.input_size = (int(shape[1]), int(shape[2]))

    def run(self, rgb: np.ndarray, outputs: tuple[str, ...] = OUTPUT_NAMES) -> list[np.ndarray]:
        """The named outputs, batch axis dropped, for an (H, W, 3) uint8 frame at the input size."""
        feed = {INPUT_NAME: np.ascontiguousarray(rgb)[None]}
        return [out[0] for out in self.session.run(list(outputs), feed)]


def _open_if_current(path: Path, key: str, threads: int) -> OnnxSession | None:
    """A session of ``path`` if it is a readable graph exported for ``key``, else None."""
    if not path.is_file():
        return None
    try:
        session = OnnxSession(path, threads)
    except Exception:  # noqa: BLE001 - a corrupt or foreign file is re-exported, not fatal
        return None
    return session if session.key == key else None


def onnx_model(segmenter: TorchSegmenter, threads: int) -> tuple[OnnxSession, Path | None]:
    """The ONNX session of a checkpoint, and the file it was read from (None: exported in memory only).

    Raises:
        CheckpointError: the export failed or the graph disagrees with torch.
    """
    key = source_key(segmenter.meta)
    for path in (segmenter.path / ONNX_FILE, cache_dir() / f"{key}.onnx"):
        session = _open_if_current(path, key, threads)
        if session is None:
            continue
        try:
            check_graph(session, segmenter)  # also catches a graph made by older model code
        except Exception:  # noqa: BLE001 - a wrong or foreign graph is exported afresh
            continue
        return session, path
    try:
        graph = export_graph(segmenter)
        session = OnnxSession(graph, threads)
    except CheckpointError:
        raise
    except Exception as exc:
        raise CheckpointError(f"{segmenter.path}: ONNX export failed: {exc}") from exc
    check_graph(session, segmenter)
    target = cache_dir() / f"{key}.onnx"
    try:
        atomic_write(target, lambda tmp: tmp.write_bytes(graph))
    except OSError:
        return session, None  # read-only or missing cache: keep the graph in memory
    return session, target


def export_onnx(checkpoint: str | Path, out: str | Path | None = None) -> Path:
    """Writes the checkpoint's checked ONNX graph to ``out`` (default: ``model.onnx`` in the checkpoint
    folder, where :func:`onnx_model` finds it first); returns the path.

    Raises:
        CheckpointError: unusable checkpoint, failed export, or a graph that disagrees with torch.
    """
    segmenter = load_torch_segmenter(checkpoint)
    graph = export_graph(segmenter)
    check_graph(OnnxSession(graph, torch.get_num_threads()), segmenter)
    target = Path(out) if out is not None else segmenter.path / ONNX_FILE
    return atomic_write(target, lambda tmp: tmp.write_bytes(graph))


@cache
def nearest_exact_index(source: int, size: int) -> np.ndarray:
    """Source index of each of ``size`` output pixels for a 1-D nearest-exact resize of ``source`` pixels,
    as ``F.interpolate(..., mode="nearest-exact")`` picks them."""
    grid = torch.arange(source, dtype=torch.float32).view(1, 1, source, 1)
    picked = F.interpolate(grid, size=(size, 1), mode="nearest-exact").view(size).to(torch.int64).numpy()
    picked.setflags(write=False)  # shared by every caller (cached)
    return picked


class OnnxSegmenter(_CheckpointSegmenter):
    """A checkpoint run by ONNX Runtime , batch 1, float32, CPU.

    The same attributes, ``logits`` and ``predict`` as :class:`TorchSegmenter` (no ``model``), plus:

    Attributes:
        runtime: ``"onnx"``.
        session: the :class:`OnnxSession`.
        onnx_path: the ``.onnx`` file the graph was read from or cached to (None: in memory only).
        threads: ONNX Runtime intra-op threads.
    """

    runtime = "onnx"

    def __init__(self, session: OnnxSession, meta: dict, path: Path, onnx_path: Path | None = None) -> None:
        super().__init__(meta, path)
        if session.input_size != self.input_size:
            raise CheckpointError(
                f"{path}: ONNX graph input {session.input_size} != input_size {self.input_size}"
            )
        self.session = session
        self.onnx_path = onnx_path
        self.threads = session.threads

    @classmethod
    def from_torch(cls, segmenter: TorchSegmenter, threads: int | None = None) -> OnnxSegmenter:
        """The ONNX twin of a loaded checkpoint (graph from the folder, the cache or a fresh, checked export).

        Raises:
            CheckpointError: the export failed or its graph disagrees with torch.
        """
        session, onnx_path = onnx_model(segmenter, torch.get_num_threads() if threads is None else threads)
        return cls(session, segmenter.meta, segmenter.path, onnx_path)

    def _run(self, rgb: np.ndarray, outputs: tuple[str, ...]) -> list[np.ndarray]:
        """Outputs at the frame's own size (nearest-exact, as the torch path resizes its logits)."""
        rgb = _check_frame(rgb)
        size = rgb.shape[:2]
        values = self.session.run(resize_image(rgb, self.input_size), outputs)
        if size == self.input_size:
            return values
        rows = nearest_exact_index(self.input_size[0], size[0])[:, None]
        cols = nearest_exact_index(self.input_size[1], size[1])[None, :]
        return [
            v[:, rows, cols] if name == "logits" else v[rows, cols]
            for name, v in zip(outputs, values, strict=True)
        ]

    def logits(self, rgb: np.ndarray) -> np.ndarray:
        """(C, H, W) float32 logits, checkpoint class order, for an (H, W, 3) uint8 RGB frame."""
        return self._run(rgb, ("logits",))[0]

    def predict(self, rgb: np.ndarray) -> Segmentation:
        """Labels (H, W) uint8 in YCOR ids and probabilities (H, W, C) float32 in checkpoint order (and
        their maximum, the ``confidence``, from the graph)."""
        probs, labels, confidence = self._run(rgb, ("probabilities", "labels", "confidence"))
        return RuntimeSegmentation(labels=labels, probabilities=probs, max_probability=confidence)
