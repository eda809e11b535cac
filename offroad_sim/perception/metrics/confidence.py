"""Prediction confidence, calibration and the metric plots.

The confidence analysis follows the augmentation paper: the confidence of a pixel is the maximum
SoftMax output, split into the four bands < 68.3 %, 68.3-95.4 %, 95.4-99.7 % and > 99.7 %, and the
per-image share of path pixels above 99.7 % is summarised by its median (the paper's Table 3 and box
plot). Calibration uses the expected calibration error with 15 equal-width bins and temperature
scaling of Guo et al. (2017), "On Calibration of Modern Neural Networks".

Array layouts: per-image functions take class probabilities as (C, H, W) (class axis 0); dataset-level
calibration functions take (N, C) rows or (N, C, H, W) batches (class axis 1). Both accept ``axis``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from offroad_sim.classes import TRAIL_CLASSES
from offroad_sim.io import atomic_write
from offroad_sim.perception.metrics.segmentation import _CHUNK_ROWS, _json_float

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# Upper edges of the paper's confidence bands (fractions): red < 68.3 %, orange 68.3-95.4 %,
# yellow 95.4-99.7 %, green > 99.7 %.
CONFIDENCE_EDGES: tuple[float, float, float] = (0.683, 0.954, 0.997)
CONFIDENCE_BAND_NAMES: tuple[str, ...] = ("< 68.3 %", "68.3-95.4 %", "95.4-99.7 %", "> 99.7 %")
CONFIDENCE_BAND_COLORS: tuple[str, ...] = ("red", "orange", "yellow", "green")
HIGH_CONFIDENCE = CONFIDENCE_EDGES[-1]
ECE_BINS = 15
TEMPERATURE_BOUNDS: tuple[float, float] = (0.01, 100.0)


# --------------------------------------------------------------------------------------------------
# Prediction confidence (maximum SoftMax output)
# --------------------------------------------------------------------------------------------------


def softmax(logits: np.ndarray, axis: int = 1) -> np.ndarray:
    """Numerically stable SoftMax (paper eq. 4) along the class axis."""
    z = np.asarray(logits)
    z = z - z.max(axis=axis, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=axis, keepdims=True)


def max_confidence(probs: np.ndarray, axis: int = 0) -> np.ndarray:
    """Confidence of each pixel: the maximum SoftMax output over the classes (fraction 0..1)."""
    return np.asarray(probs).max(axis=axis)


def confidence_bands(confidence: np.ndarray) -> np.ndarray:
    """Band index of each confidence value (uint8, same shape).

    0: c <= 68.3 %, 1: 68.3 % < c <= 95.4 %, 2: 95.4 % < c <= 99.7 %, 3: c > 99.7 %. Values exactly
    on an edge go to the lower band so that band 3 is exactly the paper's "> 99.7 %".
    """
    c = np.asarray(confidence, dtype=np.float64)
    return np.digitize(c, CONFIDENCE_EDGES, right=True).astype(np.uint8)


def band_shares(bands: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Fraction of pixels in each of the four bands (float64, sums to 1; NaN if no pixel).

    Args:
        bands: band map from :func:`confidence_bands`.
        mask: optional boolean map of the pixels to count.
    """
    b = np.asarray(bands)
    if mask is not None:
        b = b[np.asarray(mask, dtype=bool)]
    counts = np.bincount(b.ravel(), minlength=len(CONFIDENCE_EDGES) + 1).astype(np.float64)
    total = counts.sum()
    return counts / total if total > 0 else np.full(counts.shape, np.nan)


def path_confidence_share(
    confidence: np.ndarray,
    labels: np.ndarray,
    path_classes: Sequence[int] = TRAIL_CLASSES,
    threshold: float = HIGH_CONFIDENCE,
) -> float:
    """Share of one image's path pixels whose confidence exceeds ``threshold`` (paper Fig. 7/8, Table 3).

    Args:
        confidence: (H, W) maximum SoftMax output.
        labels: (H, W) class ids selecting the path pixels: the true labels (default use; pass the
            predicted ids for the paper's literal "pixels classified as path").
        path_classes: ids counted as path (default rough_trail and smooth_trail).
        threshold: confidence threshold, strict (default 0.997).

    Returns:
        Fraction in [0, 1], or NaN when the image has no path pixel.
    """
    conf = np.asarray(confidence)
    lab = np.asarray(labels)
    if conf.shape != lab.shape:
        raise ValueError(f"confidence and labels shapes differ: {conf.shape} vs {lab.shape}")
    path = np.isin(lab, np.asarray(path_classes))
    n = int(path.sum())
    return float((conf[path] > threshold).sum() / n) if n else math.nan


@dataclass(frozen=True)
class PathConfidenceSummary:
    """Per-image shares of high-confidence path pixels over a test set.

    Attributes:
        median: median share over the images that contain path pixels (fraction; NaN if none).
        per_image: share per image in input order (NaN for images without path pixels).
        images_without_path: number of images left out of the median.
    """

    median: float
    per_image: tuple[float, ...]
    images_without_path: int

    def to_dict(self) -> dict:
        """JSON-ready dict; NaN shares become None."""
        return {
            "median": _json_float(self.median),
            "per_image": [_json_float(v) for v in self.per_image],
            "images_without_path": self.images_without_path,
        }


def summarize_path_confidence(shares: Sequence[float]) -> PathConfidenceSummary:
    """Median and list of per-image shares from :func:`path_confidence_share` (NaN entries skipped)."""
    values = np.asarray(shares, dtype=np.float64)
    valid = values[~np.isnan(values)]
    median = float(np.median(valid)) if valid.size else math.nan
    return PathConfidenceSummary(
        median=median,
        per_image=tuple(float(v) for v in values),
        images_without_path=int(values.size - valid.size),
    )


# --------------------------------------------------------------------------------------------------
# Calibration: expected calibration error and temperature scaling (Guo et al. 2017)
# --------------------------------------------------------------------------------------------------


def _rows(
    values: np.ndarray, labels: np.ndarray, axis: int, ignore_index: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """Flattens (N, C, ...) scores and (N, ...) labels into (M, C) rows and (M,) labels."""
    v = np.moveaxis(np.asarray(values), axis, -1)
    lab = np.asarray(labels)
    if v.shape[:-1] != lab.shape:
        raise ValueError(f"labels shape {lab.shape} does not match scores {np.asarray(values).shape}")
    v = v.reshape(-1, v.shape[-1])
    lab = lab.reshape(-1).astype(np.int64)
    if ignore_index is not None:
        keep = lab != ignore_index
        v, lab = v[keep], lab[keep]
    if lab.size and (lab.min() < 0 or lab.max() >= v.shape[1]):
        raise ValueError(f"labels must lie in [0, {v.shape[1]}); pass ignore_index for void labels")
    return v, lab


@dataclass(frozen=True, eq=False)
class ReliabilityBins:
    """Equal-width confidence bins for the ECE and the reliability diagram.

    Attributes:
        edges: (B + 1,) bin edges on [0, 1]; bin m covers (edges[m], edges[m + 1]].
        counts: (B,) int64 samples per bin.
        accuracy: (B,) fraction of correct predictions per bin (NaN when empty).
        confidence: (B,) mean confidence per bin (NaN when empty).
    """

    edges: np.ndarray
    counts: np.ndarray
    accuracy: np.ndarray
    confidence: np.ndarray

    @property
    def ece(self) -> float:
        """ECE = sum_m |B_m| / n * |acc(B_m) - conf(B_m)|; NaN when there is no sample."""
        n = self.counts.sum()
        if n == 0:
            return math.nan
        full = self.counts > 0
        gap = np.abs(self.accuracy[full] - self.confidence[full])
        return float((self.counts[full] * gap).sum() / n)


def reliability_bins(
    probs: np.ndarray,
    labels: np.ndarray,
    n_bins: int = ECE_BINS,
    axis: int = 1,
    ignore_index: int | None = None,
) -> ReliabilityBins:
    """Bins predictions by confidence (maximum probability) into ``n_bins`` equal-width bins.

    Args:
        probs: (N, C) or (N, C, H, W) class probabilities.
        labels: (N,) or (N, H, W) true class ids.
        n_bins: number of bins on (0, 1] (Guo et al. use 15).
        axis: class axis of ``probs``.
        ignore_index: label id left out, or None.
    """
    p, lab = _rows(probs, labels, axis, ignore_index)
    conf = p.max(axis=1).astype(np.float64)
    correct = (p.argmax(axis=1) == lab).astype(np.float64)
    idx = np.clip(np.ceil(conf * n_bins).astype(np.int64) - 1, 0, n_bins - 1)
    counts = np.bincount(idx, minlength=n_bins).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        accuracy = np.bincount(idx, weights=correct, minlength=n_bins) / counts
        confidence = np.bincount(idx, weights=conf, minlength=n_bins) / counts
    empty = counts == 0
    accuracy[empty] = np.nan
    confidence[empty] = np.nan
    return ReliabilityBins(np.linspace(0.0, 1.0, n_bins + 1), counts, accuracy, confidence)


def expected_calibration_error(
    probs: np.ndarray,
    labels: np.ndarray,
    n_bins: int = ECE_BINS,
    axis: int = 1,
    ignore_index: int | None = None,
) -> float:
    """Expected calibration error (fraction) with ``n_bins`` equal-width bins (Guo et al. 2017)."""
    return reliability_bins(probs, labels, n_bins, axis, ignore_index).ece


def _nll_derivatives(z: np.ndarray, lab: np.ndarray, beta: float) -> tuple[float, float]:
    """First and second derivative in beta of the mean NLL of softmax(beta * z).

    d/d beta = mean(E_p[z] - z_label) and d2/d beta2 = mean(Var_p[z]) >= 0 (the NLL is convex in beta).
    """
    slope = curvature = 0.0
    for start in range(0, z.shape[0], _CHUNK_ROWS):
        zc = z[start : start + _CHUNK_ROWS].astype(np.float64)
        lc = lab[start : start + _CHUNK_ROWS]
        p = softmax(beta * zc, axis=1)
        mean_z = (p * zc).sum(axis=1)
        slope += float((mean_z - zc[np.arange(zc.shape[0]), lc]).sum())
        curvature += float(((p * zc * zc).sum(axis=1) - mean_z * mean_z).sum())
    return slope / z.shape[0], curvature / z.shape[0]


def fit_temperature(
    logits: np.ndarray,
    labels: np.ndarray,
    axis: int = 1,
    ignore_index: int | None = None,
) -> float:
    """Fits the scalar temperature T > 0 minimising the NLL of softmax(logits / T) (Guo et al. 2017).

    The NLL is convex in beta = 1 / T; its minimiser is found by Newton steps on beta safeguarded by a
    bracket (bisection when a step leaves it) within T in [0.01, 100]. Deterministic, no random
    restarts; converges to a relative precision of 1e-10 in about ten passes over the data. Use
    validation logits; for very large per-pixel sets a fixed subsample of pixels is enough.

    Args:
        logits: (N, C) or (N, C, H, W) raw network outputs.
        labels: (N,) or (N, H, W) true class ids.
        axis: class axis of ``logits``.
        ignore_index: label id left out, or None.

    Returns:
        The fitted temperature; a bound of [0.01, 100] if the optimum lies outside.
    """
    z, lab = _rows(logits, labels, axis, ignore_index)
    if lab.size == 0:
        raise ValueError("no labelled sample to fit a temperature on")
    lo, hi = 1.0 / TEMPERATURE_BOUNDS[1], 1.0 / TEMPERATURE_BOUNDS[0]
    if _nll_derivatives(z, lab, lo)[0] >= 0.0:
        return TEMPERATURE_BOUNDS[1]
    if _nll_derivatives(z, lab, hi)[0] <= 0.0:
        return TEMPERATURE_BOUNDS[0]
    beta = 1.0
    for _ in range(200):
        slope, curvature = _nll_derivatives(z, lab, beta)
        if slope < 0.0:
            lo = beta
        else:
            hi = beta
        step = beta - slope / curvature if curvature > 0.0 else math.nan
        new = step if lo < step < hi else math.sqrt(lo * hi)
        done = abs(new - beta) <= 1e-10 * beta
        beta = new
        if done:
            break
    return float(1.0 / beta)


def apply_temperature(logits: np.ndarray, temperature: float, axis: int = 1) -> np.ndarray:
    """Calibrated probabilities softmax(logits / T) along the class axis."""
    if not temperature > 0.0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    return softmax(np.asarray(logits) / temperature, axis=axis)


# --------------------------------------------------------------------------------------------------
# Plots (matplotlib Agg via Figure, no pyplot state; PNG written atomically)
# --------------------------------------------------------------------------------------------------


def _save_png(fig: Figure, path: str | Path) -> Path:
    """Writes ``fig`` to ``path`` as PNG via a temporary file in the same folder and os.replace."""
    return atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=120, bbox_inches="tight"))


def _figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height))


def plot_confusion_matrix(
    confusion: np.ndarray,
    class_names: Sequence[str],
    path: str | Path,
    title: str = "Confusion matrix (row-normalised)",
) -> Path:
    """Heat map of the row-normalised confusion matrix (each true class sums to 1)."""
    cm = np.asarray(confusion, dtype=np.float64)
    n = cm.shape[0]
    if len(class_names) != n:
        raise ValueError(f"{len(class_names)} class names for {n} classes")
    rows = cm.sum(axis=1, keepdims=True)
    norm = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
    fig = _figure(1.0 + 0.7 * n, 0.8 + 0.6 * n)
    ax = fig.subplots()
    im = ax.imshow(norm, cmap="Blues", vmin=0.0, vmax=1.0)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    ax.set_xticks(range(n), labels=list(class_names), rotation=45, ha="right")
    ax.set_yticks(range(n), labels=list(class_names))
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    for i in range(n):
        for j in range(n):
            color = "white" if norm[i, j] > 0.5 else "black"
            ax.text(j, i, f"{norm[i, j]:.2f}", ha="center", va="center", fontsize=7, color=color)
    return _save_png(fig, path)


def plot_confidence_bands(
    bands: np.ndarray, path: str | Path, title: str = "Prediction confidence (max SoftMax)"
) -> Path:
    """Heat map of one image's band map (red < 68.3 %, orange, yellow, green > 99.7 %)."""
    from matplotlib.colors import BoundaryNorm, ListedColormap

    b = np.asarray(bands)
    h, w = b.shape
    fig = _figure(2.0 + 6.0 * w / max(h, w), 0.8 + 6.0 * h / max(h, w))
    ax = fig.subplots()
    cmap = ListedColormap(list(CONFIDENCE_BAND_COLORS))
    norm = BoundaryNorm(np.arange(-0.5, len(CONFIDENCE_BAND_COLORS)), cmap.N)
    im = ax.imshow(b, cmap=cmap, norm=norm, interpolation="nearest")
    bar = fig.colorbar(im, ax=ax, ticks=range(len(CONFIDENCE_BAND_NAMES)), fraction=0.046, pad=0.04)
    bar.ax.set_yticklabels(list(CONFIDENCE_BAND_NAMES))
    ax.set_axis_off()
    ax.set_title(title)
    return _save_png(fig, path)


def plot_path_confidence_boxplot(
    groups: Mapping[str, Sequence[float]],
    path: str | Path,
    title: str = "Path pixels with confidence > 99.7 % per image",
) -> Path:
    """Box plots (side by side, one per named group) of per-image high-confidence path shares.

    Args:
        groups: group name (e.g. augmentation preset) -> per-image shares as fractions; NaN skipped.
        path: output PNG.
        title: figure title.
    """
    names = list(groups)
    data = []
    for name in names:
        values = np.asarray(groups[name], dtype=np.float64)
        values = values[~np.isnan(values)]
        if values.size == 0:
            raise ValueError(f"group {name!r} has no finite share to plot")
        data.append(100.0 * values)
    if not data:
        raise ValueError("no group to plot")
    fig = _figure(1.5 + 1.6 * len(names), 4.5)
    ax = fig.subplots()
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(names) + 1), labels=names, rotation=20, ha="right")
    for i, values in enumerate(data, start=1):
        median = float(np.median(values))
        ax.annotate(f"{median:.0f} %", (i, median), xytext=(12, 0), textcoords="offset points", fontsize=8)
    ax.set_ylabel("share of path pixels (%)")
    ax.set_ylim(0.0, 100.0)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title)
    return _save_png(fig, path)


def plot_reliability_diagram(
    bins: ReliabilityBins, path: str | Path, title: str = "Reliability diagram"
) -> Path:
    """Accuracy per confidence bin against the diagonal of perfect calibration, with the ECE."""
    width = np.diff(bins.edges)
    left = bins.edges[:-1]
    acc = np.nan_to_num(bins.accuracy)
    conf = np.nan_to_num(bins.confidence)
    full = bins.counts > 0
    fig = _figure(4.5, 4.5)
    ax = fig.subplots()
    ax.bar(left, acc, width=width, align="edge", color="tab:blue", edgecolor="black", label="accuracy")
    ax.bar(
        left[full],
        (conf - acc)[full],
        bottom=acc[full],
        width=width[full],
        align="edge",
        color="tab:red",
        alpha=0.3,
        edgecolor="tab:red",
        label="gap",
    )
    ax.plot([0.0, 1.0], [0.0, 1.0], "k--", linewidth=1.0, label="perfect calibration")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("confidence")
    ax.set_ylabel("accuracy")
    ax.set_title(f"{title} (ECE {100.0 * bins.ece:.2f} %)")
    ax.legend(loc="upper left")
    return _save_png(fig, path)
