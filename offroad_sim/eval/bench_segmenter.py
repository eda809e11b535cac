"""Segmentation runtimes side by side, measured in one process: the median ``predict`` time of
torch and ONNX Runtime on a rendered frame (:func:`compare_latency`) and both runtimes' mIoU on a data
split (:func:`compare_miou`), and a user's ONNX file against the shipped ONNX path on the same graph,
with the cost of the class-map step (:func:`compare_user_file`).
``python -m offroad_sim.eval.bench_segmenter latency``, ``miou --data DATA`` or ``user-file`` prints
them as JSON.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch

from offroad_sim.perception.data.datasets import convert_labels, load_split
from offroad_sim.perception.data.palettes import IGNORE_INDEX
from offroad_sim.perception.metrics import confusion_matrix, mean_iou
from offroad_sim.perception.runtime.load import load_segmenter
from offroad_sim.perception.runtime.onnx_runtime import OnnxSegmenter, OnnxSession, export_graph
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.world import Pose2, generate_world


def rendered_frame(scenario: str = "trail_easy", seed: int = 0, size: int = 128) -> np.ndarray:
    """The frame ``offroad-sim bench`` segments: a (size x size) camera view, baked shadows, 20 m along
    the trail of the scenario's world ``seed`` (rendered; set ``MUJOCO_GL``)."""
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


def time_in_turns(
    options: dict, frame: np.ndarray, *, rounds: int, block: int, pause_s: float, quiet: bool
) -> tuple[dict[str, list[float]], int]:
    """Each segmenter's ``predict`` times [ms] on ``frame``, the segmenters taking turns in blocks
    of ``block`` timed calls (after 2 untimed ones), ``rounds`` times, with a pause (and with
    ``quiet`` a wait for an idle machine) before each block; and how many blocks found it idle."""
    import time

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
    return times, quiet_blocks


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

    frame = rendered_frame() if frame is None else frame
    torch_seg = load_segmenter(checkpoint, runtime="torch")
    options = {"torch": torch_seg}
    for threads in (1, 2):
        options[f"onnx_threads{threads}"] = OnnxSegmenter.from_torch(torch_seg, threads)
    spinning = OnnxSegmenter.from_torch(torch_seg, 2)
    spinning.session = OnnxSession(spinning.onnx_path or export_graph(torch_seg), 2, spin=True)
    options["onnx_threads2_spin"] = spinning

    times, quiet_blocks = time_in_turns(
        options, frame, rounds=rounds, block=block, pause_s=pause_s, quiet=quiet
    )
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


def compare_user_file(checkpoint: str | Path = "default", *, rounds: int = 8, block: int = 20,
                      quiet: bool = True) -> dict:  # fmt: skip
    """The shipped ONNX path against the same graph loaded as a user's ``--perception FILE.onnx``
    (uint8 NHWC in, ``probabilities`` out, through :class:`~offroad_sim.perception.runtime.external.FileSegmenter`),
    taking turns in blocks in one process, both with torch's thread count; and the median cost of
    mapping a 25-class (RUGD) output to YCOR at the frame's size: the label lookup alone, and the
    whole step from probabilities (summing classes, arg-max, confidence). Returns
    ``{"frame_px", "rounds", "block", "runtimes": {name: {"median_ms", "p10_ms", "p90_ms"}},
    "ratio_file_vs_shipped", "labels_equal", "class_map": {"lookup_ms", "probabilities_ms"}}``.
    """
    import tempfile
    import time

    from offroad_sim.perception.data.class_maps import load_class_map
    from offroad_sim.perception.runtime.external import FileSegmenter, _to_ycor, parse_perception_config

    frame = rendered_frame()
    shipped = load_segmenter(checkpoint, runtime="onnx")
    torch_seg = load_segmenter(checkpoint, runtime="torch")
    classes = {"ycor8": "ycor", "fcn6": "fcn6"}[shipped.class_set.name]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.onnx"
        path.write_bytes(export_graph(torch_seg))
        raw = {"input": {"size": list(shipped.session.input_size), "dtype": "uint8", "layout": "nhwc"},
               "output": {"kind": "probabilities", "layout": "nhwc", "name": "probabilities"}, "classes": classes}  # fmt: skip
        user = FileSegmenter(path, parse_perception_config(raw, "bench", "user_file"))
        options = {"shipped_onnx": shipped, "user_file": user}
        times, _ = time_in_turns(options, frame, rounds=rounds, block=block, pause_s=0.2, quiet=quiet)
        equal = float((user.predict(frame).labels == shipped.predict(frame).labels).mean())
    rugd = load_class_map("rugd")
    rng = np.random.default_rng(0)
    ids = rng.integers(0, rugd.num_classes, frame.shape[:2]).astype(np.intp)
    probs = rng.random((*frame.shape[:2], rugd.num_classes), dtype=np.float32)
    probs /= probs.sum(axis=-1, keepdims=True)

    def median_ms(fn, n: int = 200) -> float:
        out = []
        for _ in range(n):
            start = time.perf_counter()
            fn()
            out.append(1000.0 * (time.perf_counter() - start))
        return float(np.median(out))

    table = {name: {"median_ms": float(np.median(t)), "p10_ms": float(np.percentile(t, 10)),
                    "p90_ms": float(np.percentile(t, 90))} for name, t in times.items()}  # fmt: skip
    return {
        "checkpoint": str(torch_seg.path),
        "frame_px": list(frame.shape[:2]),
        "threads": torch.get_num_threads(),
        "rounds": rounds,
        "block": block,
        "runtimes": table,
        "ratio_file_vs_shipped": table["user_file"]["median_ms"] / table["shipped_onnx"]["median_ms"],
        "labels_equal": equal,
        "class_map": {
            "classes": rugd.name,
            "lookup_ms": median_ms(lambda: rugd.lut[ids]),
            "probabilities_ms": median_ms(lambda: _to_ycor(probs, rugd, frame.shape[:2])),
        },
    }


def compare_miou(checkpoint: str | Path, data_dir: str | Path, split: str = "test") -> dict:
    """mIoU of each runtime's ``predict`` over a data split, and how far the two runtimes' outputs differ.

    Each frame goes through :meth:`~offroad_sim.perception.runtime.torch_runtime.TorchSegmenter.predict` and
    :meth:`~offroad_sim.perception.runtime.onnx_runtime.OnnxSegmenter.predict`; the predicted class is the arg-max of the probabilities
    (checkpoint order; for a YCOR model the same as ``labels``), scored like ``eval-seg`` against the
    ground truth in the checkpoint's class set, labels 255 left out. Returns ``{"checkpoint", "split",
    "num_images", "labelled_pixels", "miou": {runtime: value}, "labels_equal", "max_prob_diff"}``.
    """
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
    """``python -m offroad_sim.eval.bench_segmenter {latency,miou,user-file}`` (see ``--help``)."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m offroad_sim.eval.bench_segmenter",
        description="Segmentation runtimes side by side: time or score torch and ONNX Runtime.",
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
        "user-file", help="the shipped ONNX path against the same graph as a --perception FILE.onnx"
    )
    p.add_argument("--checkpoint", default="default")
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--block", type=int, default=20)
    p.add_argument(
        "--no-quiet", action="store_true", help="do not wait for an idle machine before each block"
    )
    args = parser.parse_args(argv)
    if args.command == "user-file":
        result = compare_user_file(
            args.checkpoint, rounds=args.rounds, block=args.block, quiet=not args.no_quiet
        )
    elif args.command == "miou":
        result = compare_miou(args.checkpoint, args.data, args.split)
    else:
        result = compare_latency(
            args.checkpoint, rounds=args.rounds, block=args.block, quiet=not args.no_quiet
        )
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
