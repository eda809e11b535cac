"""Evaluation of a segmentation checkpoint on a data split (``offroad-sim eval-seg``).

The model runs through the pilot's own code path (:class:`offroad_sim.perception.runtime.torch_runtime.TorchSegmenter`,
batch 1, at the checkpoint's input size) over every frame of the split; ground truth is converted to
the checkpoint's class set and pixels labelled 255 are left out. ``metrics.json`` holds:

* ``miou``, ``per_class`` (``{class: {accuracy, iou, f1}}``, the augmentation paper's eq. 1-3) and
  ``confusion`` (rows true, columns predicted), from :mod:`offroad_sim.perception.metrics`;
* ``ece`` (15 equal-width bins), ``temperature`` (fitted on a fixed random subsample of the
  validation split's pixel logits, never on the evaluated split) and ``ece_after_temperature``;
* ``path_confidence_above_99_7``: per image, the share of true path pixels (rough and smooth trail)
  whose maximum SoftMax output exceeds 99.7 %, and its median (the paper's Table 3), from the raw
  SoftMax as in the paper; ``path_confidence_above_99_7_after_temperature`` the same after scaling;
* ``latency_ms_median``: median wall time of one ``predict`` call (ms) after a warm-up, a measurement
  on whatever machine runs the evaluation;
* the class set, image and pixel counts and the checkpoint path.

Figures (PNG, next to ``metrics.json``): confusion matrix, per-class bar chart, confidence bands of
the first frames beside their RGB, ground truth and prediction, box plot of per-image path-confidence
shares, reliability diagrams before and after temperature scaling.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from offroad_sim.io import save_figure, write_json
from offroad_sim.perception.data.datasets import convert_labels, load_split, path_class_ids
from offroad_sim.perception.data.palettes import IGNORE_INDEX
from offroad_sim.perception.metrics import (
    CONFIDENCE_BAND_COLORS,
    CONFIDENCE_BAND_NAMES,
    ReliabilityBins,
    SegmentationMetrics,
    apply_temperature,
    confidence_bands,
    confusion_matrix,
    fit_temperature,
    path_confidence_share,
    plot_confusion_matrix,
    plot_path_confidence_boxplot,
    plot_reliability_diagram,
    reliability_bins,
    softmax,
    summarize_path_confidence,
)
from offroad_sim.perception.runtime.load import load_segmenter
from offroad_sim.perception.runtime.torch_runtime import TorchSegmenter

METRICS_FILE = "metrics.json"
TEMPERATURE_PIXELS = 200_000  # validation pixels the temperature is fitted on (fixed random subsample)
LATENCY_WARMUP = 3  # predict calls before timing


def _pool_bins(bins: list[ReliabilityBins]) -> ReliabilityBins:
    """Reliability bins of the union of the samples behind ``bins`` (same edges)."""
    counts = np.sum([b.counts for b in bins], axis=0)
    hits = np.sum([np.nan_to_num(b.accuracy) * b.counts for b in bins], axis=0)
    conf = np.sum([np.nan_to_num(b.confidence) * b.counts for b in bins], axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        accuracy = np.where(counts > 0, hits / counts, np.nan)
        confidence = np.where(counts > 0, conf / counts, np.nan)
    return ReliabilityBins(bins[0].edges, counts, accuracy, confidence)


def _fit_temperature(
    segmenter: TorchSegmenter, images: np.ndarray, labels: np.ndarray, progress: bool
) -> tuple[float, int]:
    """Temperature fitted on up to :data:`TEMPERATURE_PIXELS` labelled pixels; returns (T, pixels used)."""
    rng = np.random.default_rng(0)
    quota = math.ceil(TEMPERATURE_PIXELS / len(images))
    rows, targets = [], []
    for rgb, lab in tqdm(
        zip(images, labels, strict=True), total=len(images), desc="val logits", disable=not progress
    ):
        z = segmenter.logits(rgb).reshape(segmenter.class_set.num_classes, -1).T
        flat = lab.reshape(-1)
        keep = np.flatnonzero(flat != IGNORE_INDEX)
        if keep.size > quota:
            keep = np.sort(rng.choice(keep, quota, replace=False))
        rows.append(z[keep])
        targets.append(flat[keep])
    return fit_temperature(np.concatenate(rows), np.concatenate(targets), axis=1), int(
        sum(t.size for t in targets)
    )


def _latency_ms(segmenter: TorchSegmenter, images: np.ndarray, frames: int) -> float:
    """Median wall time of one ``predict`` call (ms) over ``frames`` calls, frames cycled."""
    for i in range(LATENCY_WARMUP):
        segmenter.predict(images[i % len(images)])
    times = []
    for i in range(frames):
        t = time.perf_counter()
        segmenter.predict(images[i % len(images)])
        times.append(1000.0 * (time.perf_counter() - t))
    return float(np.median(times))


def _colour_lut(palette: tuple[tuple[int, int, int], ...]) -> np.ndarray:
    lut = np.zeros((256, 3), dtype=np.uint8)  # ignored pixels black
    lut[: len(palette)] = palette
    return lut


def _plot_per_class(per_class: dict[str, dict[str, float | None]], path: Path) -> None:
    from matplotlib.figure import Figure

    names = list(per_class)
    x = np.arange(len(names))
    fig = Figure(figsize=(1.5 + 1.1 * len(names), 4.0))
    ax = fig.subplots()
    for k, key in enumerate(("accuracy", "iou", "f1")):
        values = [per_class[n][key] for n in names]
        ax.bar(x + (k - 1) * 0.27, [np.nan if v is None else v for v in values], width=0.27, label=key)
    ax.set_xticks(x, labels=names, rotation=30, ha="right")
    ax.set(ylim=(0.0, 1.0), ylabel="score", title="Per-class accuracy, IoU and F1 (absent classes omitted)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend()
    save_figure(path, fig)


def _plot_bands(
    panels: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], lut: np.ndarray, path: Path
) -> None:
    """One row per frame: RGB, ground truth, prediction, confidence band map."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    fig = Figure(figsize=(10.0, 2.5 * len(panels) + 0.6))
    axes = fig.subplots(len(panels), 4, squeeze=False)
    cmap = ListedColormap(list(CONFIDENCE_BAND_COLORS))
    norm = BoundaryNorm(np.arange(-0.5, len(CONFIDENCE_BAND_COLORS)), cmap.N)
    for row, (rgb, truth, pred, bands) in zip(axes, panels, strict=True):
        row[0].imshow(rgb)
        row[1].imshow(lut[truth])
        row[2].imshow(lut[pred])
        row[3].imshow(bands, cmap=cmap, norm=norm, interpolation="nearest")
        for ax in row:
            ax.set_axis_off()
    for ax, title in zip(
        axes[0], ("RGB", "ground truth", "prediction", "confidence (max SoftMax)"), strict=True
    ):
        ax.set_title(title)
    handles = [
        Patch(color=c, label=n) for c, n in zip(CONFIDENCE_BAND_COLORS, CONFIDENCE_BAND_NAMES, strict=True)
    ]
    fig.legend(handles=handles, loc="lower center", ncol=4)
    save_figure(path, fig)


def evaluate_segmenter(
    checkpoint: str | Path,
    data_dir: str | Path,
    out_dir: str | Path,
    split: str = "test",
    *,
    val_split: str = "val",
    band_images: int = 4,
    latency_frames: int = 30,
    threads: int | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Scores a checkpoint on ``<data_dir>/<split>`` and writes ``metrics.json`` and figures to ``out_dir``.

    Args:
        checkpoint: checkpoint folder, or ``default`` for the shipped model.
        data_dir: data folder (YCOR layout) with ``split`` and ``val_split``.
        out_dir: output folder (created).
        split: evaluated split.
        val_split: split the temperature is fitted on.
        band_images: frames shown in the confidence-band figure (the first ones of the split).
        latency_frames: timed ``predict`` calls for ``latency_ms_median``.
        threads: torch intra-op threads (None: leave as is).
        progress: show tqdm progress bars.

    Returns:
        The content of ``metrics.json`` (undefined values, e.g. IoU of an absent class, as None).

    Raises:
        CheckpointError: missing or unusable checkpoint (the message names the path).
        FileNotFoundError: missing split.
    """
    segmenter = load_segmenter(checkpoint, threads=threads)
    class_set = segmenter.class_set
    num_classes = class_set.num_classes
    out = Path(out_dir)
    test = load_split(data_dir, split)
    val = load_split(data_dir, val_split)
    temperature, fit_pixels = _fit_temperature(
        segmenter, val.images, convert_labels(val.labels, class_set), progress
    )

    labels = convert_labels(test.labels, class_set)
    path_ids = path_class_ids(class_set)
    cm = np.zeros((num_classes, num_classes), dtype=np.int64)
    bins_raw, bins_scaled, shares_raw, shares_scaled, panels = [], [], [], [], []
    for i, (rgb, lab) in enumerate(
        tqdm(
            zip(test.images, labels, strict=True),
            total=len(test),
            desc=f"{split} frames",
            disable=not progress,
        )
    ):
        z = segmenter.logits(rgb)[None]
        probs = softmax(z, axis=1)
        scaled = apply_temperature(z, temperature, axis=1)
        pred = probs[0].argmax(axis=0)
        cm += confusion_matrix(lab, pred, num_classes, IGNORE_INDEX)
        bins_raw.append(reliability_bins(probs, lab[None], ignore_index=IGNORE_INDEX))
        bins_scaled.append(reliability_bins(scaled, lab[None], ignore_index=IGNORE_INDEX))
        confidence = probs[0].max(axis=0)
        shares_raw.append(path_confidence_share(confidence, lab, path_ids))
        shares_scaled.append(path_confidence_share(scaled[0].max(axis=0), lab, path_ids))
        if i < band_images:
            panels.append((rgb, lab, pred, confidence_bands(confidence)))

    scores = SegmentationMetrics.from_confusion(cm).to_dict(class_set.names)
    before, after = _pool_bins(bins_raw), _pool_bins(bins_scaled)
    path_raw, path_scaled = summarize_path_confidence(shares_raw), summarize_path_confidence(shares_scaled)
    labelled = int(cm.sum())
    result: dict[str, Any] = {
        **scores,
        "pixel_accuracy": float(np.trace(cm) / labelled) if labelled else None,
        "ece": before.ece,
        "ece_after_temperature": after.ece,
        "temperature": temperature,
        "temperature_fit": {"split": val_split, "images": len(val), "pixels": fit_pixels},
        "path_confidence_above_99_7": path_raw.to_dict(),
        "path_confidence_above_99_7_after_temperature": path_scaled.to_dict(),
        "path_classes": [class_set.names[c] for c in path_ids],
        "class_set": class_set.name,
        "classes": list(class_set.names),
        "split": split,
        "num_images": len(test),
        "labelled_pixels": labelled,
        "sample_ids": list(test.sample_ids),
        "checkpoint": str(segmenter.path),
        "input_size": list(segmenter.input_size),
        "latency_ms_median": _latency_ms(segmenter, test.images, latency_frames),
        "latency_frames": latency_frames,
    }

    figures = {
        "confusion": plot_confusion_matrix(cm, class_set.names, out / "confusion.png").name,
        "reliability_before": plot_reliability_diagram(
            before, out / "reliability_before.png", title="Reliability, raw SoftMax"
        ).name,
        "reliability_after": plot_reliability_diagram(
            after, out / "reliability_after.png", title=f"Reliability, T = {temperature:.3g}"
        ).name,
    }
    _plot_per_class(scores["per_class"], out / "per_class.png")
    figures["per_class"] = "per_class.png"
    if panels:
        _plot_bands(panels, _colour_lut(class_set.palette), out / "confidence_bands.png")
        figures["confidence_bands"] = "confidence_bands.png"
    if not math.isnan(path_raw.median):
        groups = {"raw SoftMax": shares_raw, f"T = {temperature:.3g}": shares_scaled}
        figures["path_confidence_boxplot"] = plot_path_confidence_boxplot(
            groups, out / "path_confidence.png"
        ).name
    result["figures"] = figures
    path = write_json(out / METRICS_FILE, result)
    return json.loads(path.read_text())


def evaluate_perception(
    perception: str,
    data_dir: str | Path,
    out_dir: str | Path,
    split: str = "test",
    *,
    perception_config: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Scores any ``--perception`` value (a model file, an entry point, ``oracle``, a checkpoint) on
    ``<data_dir>/<split>`` in YCOR classes, through its :class:`Segmentation`, and writes
    ``metrics.json`` (and the confusion figure) to ``out_dir``.

    What :func:`evaluate_segmenter` gives for a checkpoint, minus what needs the network's own
    logits: no temperature fit (``temperature`` None). Pixels the model maps to ``ignore`` (label
    ``UNKNOWN``) count as misses of their true class. ``per_class`` holds the paper's accuracy, IoU
    and F1 (as in :func:`evaluate_segmenter`) and the class's ``recall`` (TP / true pixels). ECE and
    the path-confidence share come from the YCOR probabilities, and are None for a model that gives
    labels only.
    """
    from offroad_sim.classes import CLASS_NAMES, NUM_CLASSES, TRAIL_CLASSES
    from offroad_sim.perception.data.class_maps import UNKNOWN
    from offroad_sim.perception.runtime.resolve import make_segmenter

    current: dict[str, np.ndarray] = {}
    segmenter = make_segmenter(perception, lambda: current["labels"], perception_config)
    out = Path(out_dir)
    test = load_split(data_dir, split)
    cm = np.zeros((NUM_CLASSES + 1, NUM_CLASSES + 1), dtype=np.int64)  # the last column: ignore
    bins, shares = [], []
    for rgb, lab in tqdm(zip(test.images, test.labels, strict=True), total=len(test), desc=f"{split} frames",
                         disable=not progress):  # fmt: skip
        current["labels"] = lab
        seg = segmenter.predict(rgb)
        pred = np.where(seg.labels == UNKNOWN, NUM_CLASSES, seg.labels).astype(np.int64)
        cm += confusion_matrix(lab, pred, NUM_CLASSES + 1, IGNORE_INDEX)
        if seg.probabilities is not None:
            probs = np.moveaxis(np.asarray(seg.probabilities, np.float32), -1, 0)[None]
            bins.append(reliability_bins(probs, lab[None], ignore_index=IGNORE_INDEX))
            shares.append(path_confidence_share(np.asarray(seg.confidence), lab, TRAIL_CLASSES))
    metrics = SegmentationMetrics.from_confusion(cm)  # "ignored" (the last) is no class: rows 0..7 only
    iou = metrics.iou[:NUM_CLASSES]
    gt = cm[:NUM_CLASSES].sum(axis=1)

    def value(x: float) -> float | None:
        return None if math.isnan(x) else float(x)

    # accuracy is the paper's one-vs-rest eq. 1, as in eval-seg's metrics.json; recall is TP / true
    per_class = {name: {"accuracy": value(metrics.accuracy[c]), "iou": value(iou[c]), "f1": value(metrics.f1[c]),
                        "recall": float(cm[c, c] / gt[c]) if gt[c] else None}
                 for c, name in enumerate(CLASS_NAMES)}  # fmt: skip
    labelled = int(cm[:NUM_CLASSES].sum())
    path = summarize_path_confidence(shares) if shares else None
    result: dict[str, Any] = {
        "miou": float(np.nanmean(iou)) if np.isfinite(iou).any() else None,
        "per_class": per_class,
        "confusion": cm.tolist(),
        "pixel_accuracy": float(np.trace(cm[:NUM_CLASSES, :NUM_CLASSES]) / labelled) if labelled else None,
        "ignored_share": float(cm[:NUM_CLASSES, NUM_CLASSES].sum() / labelled) if labelled else None,
        "ece": _pool_bins(bins).ece if bins else None,
        "temperature": None,
        "path_confidence_above_99_7": path.to_dict() if path else {"median": None},
        "class_set": "ycor8",
        "classes": list(CLASS_NAMES),
        "split": split,
        "num_images": len(test),
        "labelled_pixels": labelled,
        "perception": perception,
        "segmenter": getattr(segmenter, "name", type(segmenter).__name__),
    }
    result["figures"] = {
        "confusion": plot_confusion_matrix(cm, [*CLASS_NAMES, "ignored"], out / "confusion.png").name
    }
    path_json = write_json(out / METRICS_FILE, result)
    return json.loads(path_json.read_text())
