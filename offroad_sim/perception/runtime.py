"""ONNX Runtime inference for segmentation checkpoints (the pilot's default runtime).

A checkpoint folder's torch model is exported once to an ONNX graph that does the whole of
``predict`` for one frame at the checkpoint's input size: ``(1, H, W, 3)`` uint8 RGB in, the
normalisation ``(rgb / 255 - mean) / std``, the network, and then three outputs:

* ``logits`` (1, C, H, W) float32, checkpoint class order;
* ``probabilities`` (1, H, W, C) float32, the softmax over classes, already channels-last;
* ``labels`` (1, H, W) uint8 YCOR ids (arg-max class mapped by :func:`~.inference.ycor_ids`);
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

``python -m offroad_sim.perception.runtime export --checkpoint DIR`` writes ``DIR/model.onnx``;
``python -m offroad_sim.perception.runtime latency`` times torch and ONNX Runtime in one process;
``python -m offroad_sim.perception.runtime miou --data DATA`` scores both runtimes' ``predict``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from offroad_sim.io import atomic_write
from offroad_sim.perception.checkpoint import CheckpointError
from offroad_sim.perception.torch_data import Normalization

if TYPE_CHECKING:
    from offroad_sim.perception.inference import TorchSegmenter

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
    from offroad_sim.perception.inference import load_segmenter

    segmenter = load_segmenter(checkpoint, runtime="torch")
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


def rendered_frame(scenario: str = "trail_easy", seed: int = 0, size: int = 128) -> np.ndarray:
    """The frame ``offroad-sim bench`` segments: a (size x size) camera view, baked shadows, 20 m along
    the trail of the scenario's world ``seed`` (rendered; set ``MUJOCO_GL``)."""
    from offroad_sim.sim.simulation import Simulation, camera_spec_for
    from offroad_sim.world import Pose2, generate_world

    world = generate_world(scenario, seed)
    sim = Simulation(world, camera_spec_for(world, size, size))
    try:
        sim.reset(Pose2(*world.trail.point_at(20.0)))
        return np.array(sim.render_front(depth=False, labels=False).rgb)
    finally:
        sim.close()


def _cpu_busy_s() -> float | None:
    """CPU seconds spent busy by the whole machine so far (Linux ``/proc/stat``), or None."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    except OSError:
        return None
    ticks = [int(v) for v in fields]
    return (sum(ticks) - ticks[3] - ticks[4]) / os.sysconf("SC_CLK_TCK")  # minus idle and iowait


def wait_for_quiet(max_busy_cores: float = 0.15, window_s: float = 0.5, timeout_s: float = 120.0) -> bool:
    """Waits until the machine is nearly idle (under ``max_busy_cores`` busy over ``window_s``, this
    process included); returns False when ``timeout_s`` passed first or the load cannot be read."""
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        before = _cpu_busy_s()
        time.sleep(window_s)
        after = _cpu_busy_s()
        if before is None or after is None:
            return False
        if (after - before) / window_s < max_busy_cores:
            return True
    return False


def compare_latency(
    checkpoint: str | Path = "default",
    frame: np.ndarray | None = None,
    *,
    rounds: int = 6,
    block: int = 10,
    pause_s: float = 0.4,
    quiet: bool = True,
) -> dict:
    """Median ``predict`` time (ms) of each runtime on one frame, measured in one process.

    The runtimes take turns in blocks of ``block`` timed calls (after 2 untimed ones), ``rounds``
    times, with a pause before each block so that the previous runtime's worker threads (torch's
    OpenMP threads and a spinning ONNX Runtime pool busy-wait for a while after a call) have gone
    idle; with ``quiet`` each block also waits (up to 2 min) until the machine is idle, for
    :func:`wait_for_quiet` (a shared machine). Torch runs with its current thread count. Returns ``{"frame_px", "torch_threads", "rounds",
    "block", "runtimes": {name: {"median_ms", "p10_ms", "p90_ms", "ratio_vs_torch", "labels_equal",
    "max_prob_diff"}}}``; the last two compare the runtime's output with torch's on that frame.
    """
    import time

    from offroad_sim.perception.inference import OnnxSegmenter, load_segmenter

    frame = rendered_frame() if frame is None else frame
    torch_seg = load_segmenter(checkpoint, runtime="torch")
    options = {"torch": torch_seg}
    for threads in (1, 2):
        options[f"onnx_threads{threads}"] = OnnxSegmenter.from_torch(torch_seg, threads)
    spinning = OnnxSegmenter.from_torch(torch_seg, 2)
    spinning.session = OnnxSession(spinning.onnx_path or export_graph(torch_seg), 2, spin=True)
    options["onnx_threads2_spin"] = spinning

    times: dict[str, list[float]] = {name: [] for name in options}
    quiet_blocks = 0
    for _ in range(rounds):
        for name, segmenter in options.items():
            time.sleep(pause_s)
            quiet_blocks += bool(quiet) and wait_for_quiet()
            for _ in range(2):
                segmenter.predict(frame)
            for _ in range(block):
                start = time.perf_counter()
                segmenter.predict(frame)
                times[name].append(1000.0 * (time.perf_counter() - start))
    reference = torch_seg.predict(frame)
    base = float(np.median(times["torch"]))
    table = {}
    for name, segmenter in options.items():
        out = segmenter.predict(frame)
        median = float(np.median(times[name]))
        table[name] = {
            "median_ms": median,
            "p10_ms": float(np.percentile(times[name], 10)),
            "p90_ms": float(np.percentile(times[name], 90)),
            "ratio_vs_torch": median / base,
            "labels_equal": float((out.labels == reference.labels).mean()),
            "max_prob_diff": float(np.abs(out.probabilities - reference.probabilities).max()),
        }
    return {
        "checkpoint": str(torch_seg.path),
        "frame_px": list(frame.shape[:2]),
        "torch_threads": torch.get_num_threads(),
        "rounds": rounds,
        "block": block,
        "blocks_after_an_idle_wait": f"{quiet_blocks} of {rounds * len(options)}",
        "runtimes": table,
    }


def compare_miou(checkpoint: str | Path, data_dir: str | Path, split: str = "test") -> dict:
    """mIoU of each runtime's ``predict`` over a data split, and how far the two runtimes' outputs differ.

    Each frame goes through :meth:`~.inference.TorchSegmenter.predict` and
    :meth:`~.inference.OnnxSegmenter.predict`; the predicted class is the arg-max of the probabilities
    (checkpoint order; for a YCOR model the same as ``labels``), scored like ``eval-seg`` against the
    ground truth in the checkpoint's class set, labels 255 left out. Returns ``{"checkpoint", "split",
    "num_images", "labelled_pixels", "miou": {runtime: value}, "labels_equal", "max_prob_diff"}``.
    """
    from offroad_sim.perception.inference import load_segmenter
    from offroad_sim.perception.metrics import confusion_matrix, mean_iou
    from offroad_sim.perception.palettes import IGNORE_INDEX
    from offroad_sim.perception.torch_data import convert_labels, load_split

    segmenters = {name: load_segmenter(checkpoint, runtime=name) for name in ("torch", "onnx")}
    num_classes = segmenters["torch"].class_set.num_classes
    data = load_split(data_dir, split)
    truth = convert_labels(data.labels, segmenters["torch"].class_set)
    cm = {name: np.zeros((num_classes, num_classes), dtype=np.int64) for name in segmenters}
    equal, pixels, diff = 0, 0, 0.0
    for rgb, lab in zip(data.images, truth, strict=True):
        out = {name: seg.predict(rgb) for name, seg in segmenters.items()}
        for name, seg in out.items():
            cm[name] += confusion_matrix(lab, seg.probabilities.argmax(axis=-1), num_classes, IGNORE_INDEX)
        equal += int((out["torch"].labels == out["onnx"].labels).sum())
        pixels += lab.size
        diff = max(diff, float(np.abs(out["torch"].probabilities - out["onnx"].probabilities).max()))
    return {
        "checkpoint": str(segmenters["torch"].path),
        "split": split,
        "num_images": len(data),
        "labelled_pixels": int(cm["torch"].sum()),
        "miou": {name: mean_iou(m) for name, m in cm.items()},
        "labels_equal": equal / pixels,
        "max_prob_diff": diff,
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m offroad_sim.perception.runtime {latency,miou,export}`` (see ``--help``)."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m offroad_sim.perception.runtime",
        description="ONNX Runtime for segmentation checkpoints: export a graph, time or score both runtimes.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("latency", help="median predict ms of torch and ONNX Runtime, one process")
    p.add_argument("--checkpoint", default="default")
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--block", type=int, default=10)
    p.add_argument(
        "--no-quiet", action="store_true", help="do not wait for an idle machine before each block"
    )
    p = sub.add_parser("miou", help="mIoU of torch's and ONNX Runtime's predict on a data split")
    p.add_argument("--checkpoint", default="default")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="test")
    p = sub.add_parser(
        "export", help="write a checkpoint's checked ONNX graph (default: CHECKPOINT/model.onnx)"
    )
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    if args.command == "export":
        print(f"wrote {export_onnx(args.checkpoint, args.out)}")
        return 0
    if args.command == "miou":
        result = compare_miou(args.checkpoint, args.data, args.split)
    else:
        result = compare_latency(
            args.checkpoint, rounds=args.rounds, block=args.block, quiet=not args.no_quiet
        )
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
