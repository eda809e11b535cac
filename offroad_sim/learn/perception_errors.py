"""Fitting a segmenter's error model in closed loop (``offroad-sim fit-errors``).

The oracle pilot drives each fit world under the rig, as a policy in training would be driven; at
every step the segmenter labels the rig's colour frame and its mistakes against the ground truth
are counted (:class:`~offroad_sim.perception.runtime.error_model.ErrorStats`), then the model is
fitted (:func:`~offroad_sim.perception.runtime.error_model.fit_error_model`). Worlds held out from
the fit check it: the model applied to their ground-truth frames against the segmenter on the same
frames (``held_out`` in the file: per-class total variation distance of the confusion rows, pixel
accuracy, mIoU, the share of confident pixels, the persistence of errors), with a figure of both
confusion matrices.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from offroad_sim import __version__
from offroad_sim.classes import CLASS_NAMES
from offroad_sim.errors import InputError
from offroad_sim.io import save_figure
from offroad_sim.perception.runtime.error_model import (
    CELL_LAYOUTS,
    RHO_GRID,
    ErrorModel,
    ErrorStats,
    compare,
    fit_error_model,
    save_error_model,
    segment_episode,
    spatial_candidates,
)
from offroad_sim.rollout import Stack, run_episode, run_jobs

FIT_SCENARIOS = ("trail_easy", "trail_rough", "shadow_trail", "rock_on_trail")
FIT_MAX_STEPS = 400  # steps of a fit episode [10 Hz]: 40 s of driving
EXAMPLE_STEP = 120  # the held-out frame each scenario shows in the figure (12 s in)
TOLERANCE_TV = 0.05  # the largest per-class total variation distance a model passes its check with


@dataclass(frozen=True)
class FitConfig:
    """A ``fit-errors`` run (the CLI's flags)."""

    out: Path
    perception: str = "default"
    rig: str = "zed2i"
    scenarios: tuple[str, ...] = FIT_SCENARIOS
    seeds: tuple[int, int] = (28000, 28006)
    held_out: tuple[int, int] = (28100, 28103)
    max_steps: int = FIT_MAX_STEPS
    workers: int = 2
    cells: str = "neighbour"  # a CELL_LAYOUTS name: the fitted model's cells
    command: str = ""

    def __post_init__(self) -> None:
        if self.out.suffix != ".json":
            raise InputError(f"--out: {self.out} must be a .json file (an error model)")
        a, b = self.seeds
        c, d = self.held_out
        if not (a < b and c < d):
            raise InputError(f"--seeds {a}:{b} / --held-out {c}:{d}: expected A:B with A < B")
        if max(a, c) < min(b, d):
            raise InputError(f"--held-out {c}:{d} overlaps the fit --seeds {a}:{b}")
        if not self.scenarios:
            raise InputError("--scenarios: at least one scenario")
        if self.cells not in CELL_LAYOUTS:
            raise InputError(f"--cells: {self.cells!r} is not allowed; allowed: {', '.join(CELL_LAYOUTS)}")


def _episode(job: dict[str, Any]) -> tuple[ErrorStats, list[np.ndarray] | None, dict[str, np.ndarray] | None]:
    """One oracle-pilot episode; the segmenter's mistakes on every frame and, when ``keep_frames``,
    the ground-truth frames and the example frame (:data:`EXAMPLE_STEP`'s colour and labels)."""
    from offroad_sim.perception.runtime.resolve import make_segmenter

    current: dict[str, np.ndarray] = {}
    segmenter = make_segmenter(job["perception"], lambda: current["labels"])
    stats = ErrorStats()
    frames: list[np.ndarray] | None = [] if job["keep_frames"] else None
    example: dict[str, np.ndarray] = {}

    def on_step(view) -> None:
        labels = current["labels"] = view.obs["labels"][..., 0]
        seg = segmenter.predict(view.obs["rgb"])
        conf = seg.confidence
        stats.add(labels, seg.labels, np.ones(labels.shape, np.float32) if conf is None else conf)
        if frames is not None:
            frames.append(labels.copy())
            if job["example"] and len(frames) - 1 <= EXAMPLE_STEP:  # the example step, or the last before it
                example.update(step=np.array(len(frames) - 1), rgb=view.obs["rgb"].copy(), truth=frames[-1],
                               segmenter=seg.labels)  # fmt: skip

    run_episode(job["scenario"], job["seed"], Stack("pilot_oracle", rig=job["rig"]), max_steps=job["max_steps"],
                progress=False, on_step=on_step)  # fmt: skip
    return stats, frames, example or None


def _record(cfg: FitConfig, seeds: tuple[int, int], keep_frames: bool, desc: str):
    jobs = [{"perception": cfg.perception, "rig": cfg.rig, "scenario": s, "seed": seed,
             "max_steps": cfg.max_steps, "keep_frames": keep_frames, "example": keep_frames and seed == seeds[0]}
            for seed in range(*seeds) for s in cfg.scenarios]  # fmt: skip
    results: list[Any] = [None] * len(jobs)
    for i, result in run_jobs(_episode, jobs, workers=cfg.workers, desc=desc):
        results[i] = result
    stats = ErrorStats.combined(s for s, _, _ in results)
    return stats, [f for _, f, _ in results], [s for s, _, _ in results], [e for _, _, e in results]


def fit_errors(cfg: FitConfig, progress: bool = True) -> ErrorModel:
    """Records, fits, checks on the held-out worlds and writes the model (``cfg.out``) with its
    figure (``<out stem>_confusion.png``)."""
    from tqdm import tqdm

    stats, _, _, _ = _record(cfg, cfg.seeds, False, "fit episodes")
    source = {
        "perception": cfg.perception,
        "rig": cfg.rig,
        "scenarios": list(cfg.scenarios),
        "seeds": f"{cfg.seeds[0]}:{cfg.seeds[1]}",
        "max_steps": cfg.max_steps,
        "driver": "pilot_oracle",
        "cells": cfg.cells,
        "offroad_sim": __version__,
        "measured": datetime.now(timezone.utc).strftime("%Y-%m-%d"),
        "command": cfg.command,
    }
    with tqdm(
        total=len(spatial_candidates()) + len(RHO_GRID), desc="fit sigma, rho", disable=not progress
    ) as bar:
        model = fit_error_model(stats.coarsened(CELL_LAYOUTS[cfg.cells]), source, progress=bar.update)
    real, frames, episodes, examples = _record(cfg, cfg.held_out, True, "held-out episodes")
    modelled, rows = [], []  # each episode's statistics under the model; the example frames
    for i, (truth, example) in enumerate(zip(frames, examples, strict=True)):
        stats = ErrorStats()
        for t, seg in enumerate(segment_episode(model, truth, [i, 0])):
            stats.add(truth[t], seg.labels, seg.confidence)
            if example is not None and t == int(example["step"]):
                rows.append((cfg.scenarios[i % len(cfg.scenarios)], example, seg.labels))
        modelled.append(stats)
    merged = ErrorStats.combined(modelled)
    check = compare(real, merged)
    check["episode_pixel_error"] = {
        "real": spread([error_rate(e) for e in episodes]),
        "model": spread([error_rate(m) for m in modelled]),
    }
    check["seeds"] = f"{cfg.held_out[0]}:{cfg.held_out[1]}"
    check["tolerance_total_variation"] = TOLERANCE_TV
    check["passed"] = bool(check["max_total_variation"] <= TOLERANCE_TV)
    model = model.with_held_out(check)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    save_error_model(model, cfg.out)
    plot_check(real, merged, cfg.out.with_name(cfg.out.stem + "_confusion.png"))
    plot_frames(rows, cfg.out.with_name(cfg.out.stem + "_frames.png"))
    return model


def plot_frames(rows, path: Path) -> Path:
    """One held-out frame per scenario: the sensed colour, the ground truth, the segmenter's labels
    and the error model's on the same frame (its stream run along the episode up to it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from offroad_sim.classes import colorize

    fig, axes = plt.subplots(len(rows), 4, figsize=(10, 2.6 * len(rows)), squeeze=False)
    for r, (name, ex, modelled) in enumerate(rows):
        images = (ex["rgb"], colorize(ex["truth"]), colorize(ex["segmenter"]), colorize(modelled))
        titles = ("sensed colour", "ground truth", "segmenter", "error model")
        for c, (img, title) in enumerate(zip(images, titles, strict=True)):
            ax = axes[r, c]
            ax.imshow(img, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(title, fontsize=9)
        axes[r, 0].set_ylabel(f"{name}\nstep {int(ex['step'])}", fontsize=8)
    fig.tight_layout()
    return save_figure(path, fig)


def error_rate(stats: ErrorStats) -> float:
    """The share of an episode's pixels labelled wrong."""
    cm = stats.class_confusion()
    return float(1.0 - np.trace(cm) / max(cm.sum(), 1))


def spread(values: list[float]) -> dict[str, float]:
    """Mean, standard deviation and 10th / 50th / 90th percentiles of per-episode values."""
    v = np.asarray(values, np.float64)
    p10, p50, p90 = np.percentile(v, [10, 50, 90])
    return {"episodes": len(v), "mean": float(v.mean()), "std": float(v.std()), "p10": float(p10),
            "median": float(p50), "p90": float(p90)}  # fmt: skip


def plot_check(real: ErrorStats, modelled: ErrorStats, path: Path) -> Path:
    """The segmenter's and the model's row-normalised confusion on the same held-out frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from offroad_sim.perception.runtime.error_model import confusion_rows

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, (title, s) in zip(axes, (("segmenter", real), ("error model", modelled)), strict=True):
        cm = confusion_rows(s.class_confusion())
        ax.imshow(cm, vmin=0, vmax=1, cmap="Blues")
        for i in range(cm.shape[0]):
            for j in range(cm.shape[1]):
                if cm[i, j] >= 0.005:
                    ax.text(j, i, f"{cm[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="white" if cm[i, j] > 0.5 else "black")  # fmt: skip
        ax.set_xticks(range(len(CLASS_NAMES)), CLASS_NAMES, rotation=60, ha="right", fontsize=8)
        ax.set_yticks(range(len(CLASS_NAMES)), CLASS_NAMES, fontsize=8)
        ax.set_xlabel("predicted")
        ax.set_title(f"{title} (held-out frames, rows: true class)", fontsize=9)
    axes[0].set_ylabel("true")
    fig.tight_layout()
    return save_figure(path, fig)
