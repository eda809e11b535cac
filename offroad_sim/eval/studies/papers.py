"""The two papers' experiments, re-run on a data folder: augmentation presets and attention gates.

* :func:`study_augmentation` (augmentation paper, Tables 2 and 3 and the box plot of Fig. 8): one model
  trained under each augmentation preset with the same budget (the same number of optimisation steps
  of the same batch size for every preset, because the presets multiply the data set by different
  factors), each scored on the test split.
* :func:`study_attention` (FCN paper, Figure 3): the baseline FCN against the attention FCN on the same
  data and budget, mIoU per epoch on the training samples and on the test split, and the per-class test
  IoU, on the paper's six-class consolidation ``fcn6`` by default.

Each model is trained into its own sub-folder; a study run again resumes the trainings it finds there
(with the same settings) instead of starting over. The budget and the data folder are written into the
output JSON, the budget also under the Markdown tables; :func:`attention_table`,
:func:`augmentation_preset_table` and :func:`augmentation_class_table` build those tables from the JSON,
here and in ``offroad-sim tables``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from offroad_sim import __version__
from offroad_sim.io import atomic_write, save_figure, utc_date, write_json
from offroad_sim.perception.data.augment import PAPER_PRESETS, get_preset
from offroad_sim.perception.data.palettes import ycor_dataset
from offroad_sim.perception.metrics import plot_path_confidence_boxplot
from offroad_sim.perception.metrics.evaluate import evaluate_segmenter
from offroad_sim.perception.training.train import STATE_FILE, TrainConfig, TrainResult, train_segmenter

ATTENTION_MODELS: tuple[str, str] = ("baseline_fcn", "attention_fcn")


def _run(config: TrainConfig, split: str = "test") -> tuple[TrainResult, dict[str, Any]]:
    """Trains (resuming a run found in ``config.out``) and evaluates on ``split`` into ``<out>/eval``."""
    resume = (config.out / STATE_FILE).is_file()
    result = train_segmenter(replace(config, resume=resume))
    metrics = evaluate_segmenter(
        config.out, config.data, config.out / "eval", split, threads=config.threads, progress=config.progress
    )
    return result, metrics


def _percent(value: float | None) -> str:
    return (
        "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{100.0 * value:.1f}"
    )


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def attention_table(study: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of an ``attention_study.json``'s test IoU (%, 1 decimal): one row per class,
    one column per model, the last row **mIoU**."""
    models = study["models"]
    classes = list(next(iter(models.values()))["test_iou"])
    rows = [[cls, *(_percent(run["test_iou"][cls]) for run in models.values())] for cls in classes]
    rows.append(["**mIoU**", *(_percent(run["test_miou"]) for run in models.values())])
    return ["class", *(f"{m} IoU %" for m in models)], rows


def augmentation_preset_table(study: dict[str, Any], miou: bool) -> tuple[list[str], list[list[str]]]:
    """Header and rows of an ``augmentation_study.json``, one row per preset: its test mIoU (%, where
    ``miou``) and median share (%) of true path pixels per test image above 99.7 % confidence."""
    rows = [
        [run["label"], *([_percent(run["miou"])] if miou else []),
         _percent(run["path_confidence_above_99_7"]["median"])]
        for run in study["presets"].values()
    ]  # fmt: skip
    return ["augmentation", *(["mIoU %"] if miou else []), "median path pixels > 99.7 %"], rows


def augmentation_class_table(
    study: dict[str, Any], metrics: Sequence[str] = ("accuracy", "iou", "f1")
) -> tuple[list[str], list[list[str]]]:
    """Header and rows of an ``augmentation_study.json``'s per-class test scores (%, 1 decimal): one row
    per class and metric of ``metrics`` (the metric column only where there are several), one column
    per preset."""
    runs = study["presets"].values()
    several = len(metrics) > 1
    classes = list(next(iter(runs))["per_class"])
    rows = [
        [cls, *([metric] if several else []), *(_percent(run["per_class"][cls][metric]) for run in runs)]
        for cls in classes
        for metric in metrics
    ]
    return ["class", *(["metric"] if several else []), *(run["label"] for run in runs)], rows


def _provenance() -> dict[str, Any]:
    """When (UTC date) and with which offroad-sim a study ran, for the tables' provenance line."""
    return {"measured": utc_date(),
            "package_versions": [__version__]}  # fmt: skip


def _budget_line(budget: dict[str, Any]) -> str:
    return (
        f"Budget per model: {budget['epochs']} epoch(s) x {budget['steps_per_epoch']} optimisation steps x "
        f"batch {budget['batch_size']} = {budget['samples_seen']} training samples, the same for every model; "
        f"{budget['train_images']} training images; model {budget['model']} {budget['build_options']}, "
        f"class set {budget['class_set']}, lr {budget['lr']}, seed {budget['seed']}."
    )


def study_augmentation(
    data_dir: str | Path,
    out_dir: str | Path,
    *,
    model: str = "deeplabv3plus_resnet18",
    width: float = 0.5,
    epochs: int = 10,
    presets: Sequence[str] = PAPER_PRESETS,
    steps_per_epoch: int | None = None,
    batch_size: int = 16,
    lr: float = 1e-3,
    size: int | None = None,
    class_set: str = "ycor8",
    seed: int = 0,
    threads: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Trains ``model`` under each preset with the same budget and writes the paper's Tables 2 and 3.

    Args:
        data_dir: data folder with ``train``, ``val`` and ``test`` splits.
        out_dir: output folder: one sub-folder per preset (checkpoint and ``eval/``), plus
            ``augmentation_study.json``, ``table2.md``, ``table3.md`` and ``path_confidence_boxplot.png``.
        model: architecture.
        width: channel-width multiplier of the model.
        epochs: epochs per preset.
        presets: augmentation presets (default: the paper's five combinations).
        steps_per_epoch: optimisation steps per epoch for every preset; default: one pass over the
            training samples of the preset with the fewest samples per image (``crop``: 6).
        batch_size: samples per step.
        lr: learning rate.
        size: training crop side (px), see :func:`offroad_sim.perception.data.datasets.sample_geometry`.
        class_set: class set trained and scored.
        seed: seed of every run.
        threads: torch intra-op threads.
        progress: show progress bars.

    Returns:
        The content of ``augmentation_study.json``.
    """
    data, out = Path(data_dir), Path(out_dir)
    if not presets:
        raise ValueError("presets: expected at least one augmentation preset")
    specs = [get_preset(p) for p in presets]
    train_images = len(ycor_dataset(data, "train"))
    if steps_per_epoch is None:
        steps_per_epoch = math.ceil(train_images * min(s.samples_per_image for s in specs) / batch_size)
    budget = {
        "model": model,
        "build_options": {"width": width},
        "class_set": class_set,
        "epochs": epochs,
        "steps_per_epoch": steps_per_epoch,
        "batch_size": batch_size,
        "samples_seen": epochs * steps_per_epoch * batch_size,
        "train_images": train_images,
        "lr": lr,
        "size": size,
        "seed": seed,
        "same_steps_for_every_preset": True,
    }
    runs: dict[str, dict[str, Any]] = {}
    for i, spec in enumerate(specs, start=1):
        tqdm.write(f"[{i}/{len(specs)}] augmentation preset {spec.name} ({spec.label})")
        config = TrainConfig(
            model=model,
            data=data,
            out=out / spec.name,
            epochs=epochs,
            augment=spec.name,
            width=width,
            batch_size=batch_size,
            lr=lr,
            size=size,
            class_set=class_set,
            seed=seed,
            steps_per_epoch=steps_per_epoch,
            threads=threads,
            progress=progress,
        )
        result, metrics = _run(config)
        runs[spec.name] = {
            "label": spec.label,
            "samples_per_image": spec.samples_per_image,
            "train_samples": train_images * spec.samples_per_image,
            "epochs_over_samples": epochs
            * steps_per_epoch
            * batch_size
            / (train_images * spec.samples_per_image),
            "checkpoint": str(config.out),
            "wall_time_s": result.wall_time_s,
            "miou": metrics["miou"],
            "per_class": metrics["per_class"],
            "path_confidence_above_99_7": metrics["path_confidence_above_99_7"],
        }
    table2 = {name: run["per_class"] for name, run in runs.items()}
    table3 = {name: run["path_confidence_above_99_7"]["median"] for name, run in runs.items()}
    study = {"budget": budget, "data": str(data), "test_split": "test", "presets": runs, "table2": table2,
             "table3": table3, "provenance": _provenance()}  # fmt: skip

    _write_text(
        out / "table2.md",
        "Table 2: per-class accuracy, IoU and F1 (%) on the test split per augmentation preset.\n\n"
        + _markdown(*augmentation_class_table(study))
        + "\n"
        + _budget_line(budget)
        + "\n",
    )
    _write_text(
        out / "table3.md",
        "Table 3: median share (%) of true path pixels (rough and smooth trail) per test image whose "
        "confidence (max SoftMax) exceeds 99.7 %.\n\n"
        + _markdown(*augmentation_preset_table(study, miou=False))
        + "\n"
        + _budget_line(budget)
        + "\n",
    )
    groups = {
        p: [v for v in run["path_confidence_above_99_7"]["per_image"] if v is not None]
        for p, run in runs.items()
    }
    if all(groups.values()):
        plot_path_confidence_boxplot(groups, out / "path_confidence_boxplot.png")
        study["boxplot"] = "path_confidence_boxplot.png"
    write_json(out / "augmentation_study.json", study)
    return study


def _plot_figure3(histories: dict[str, Sequence[dict[str, float]]], path: Path) -> None:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(6.5, 4.2))
    ax = fig.subplots()
    for (name, history), colour in zip(histories.items(), ("tab:blue", "tab:red"), strict=False):
        epochs = [h["epoch"] for h in history]
        ax.plot(epochs, [h["train_miou"] for h in history], color=colour, label=f"{name} train")
        ax.plot(epochs, [h["test_miou"] for h in history], color=colour, linestyle="--", label=f"{name} test")
    ax.set(xlabel="epoch", ylabel="mIoU", ylim=(0.0, 1.0), title="Mean IoU while training and testing")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(path, fig)


def study_attention(
    data_dir: str | Path,
    out_dir: str | Path,
    *,
    epochs: int = 10,
    width: float = 0.125,
    class_set: str = "fcn6",
    augment: str = "none",
    steps_per_epoch: int | None = None,
    batch_size: int = 16,
    lr: float = 1e-3,
    size: int | None = None,
    seed: int = 0,
    threads: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Baseline FCN vs attention FCN on the same data and budget (FCN paper, Figure 3).

    Args:
        data_dir: data folder with ``train``, ``val`` and ``test`` splits.
        out_dir: output folder: ``baseline_fcn/`` and ``attention_fcn/`` (checkpoint and ``eval/``),
            ``attention_study.json``, ``attention_table.md`` and ``figure3_miou.png``.
        epochs: epochs per model.
        width: channel-width multiplier of both models.
        class_set: class set (default: the paper's ``fcn6`` consolidation).
        augment: augmentation preset of both models.
        steps_per_epoch: optimisation steps per epoch; default: one pass over the training samples.
        batch_size: samples per step.
        lr: learning rate.
        size: training sample side (px).
        seed: seed of both runs.
        threads: torch intra-op threads.
        progress: show progress bars.

    Returns:
        The content of ``attention_study.json``.
    """
    data, out = Path(data_dir), Path(out_dir)
    runs: dict[str, dict[str, Any]] = {}
    steps: set[int] = set()
    for i, model in enumerate(ATTENTION_MODELS, start=1):
        tqdm.write(f"[{i}/{len(ATTENTION_MODELS)}] {model}")
        config = TrainConfig(
            model=model,
            data=data,
            out=out / model,
            epochs=epochs,
            augment=augment,
            width=width,
            batch_size=batch_size,
            lr=lr,
            size=size,
            class_set=class_set,
            seed=seed,
            steps_per_epoch=steps_per_epoch,
            monitor_splits=("test",),
            threads=threads,
            progress=progress,
        )
        result, metrics = _run(config)
        steps.update(int(h["steps"]) for h in result.history)
        runs[model] = {
            "checkpoint": str(config.out),
            "wall_time_s": result.wall_time_s,
            "history": [
                {k: h[k] for k in ("epoch", "train_loss", "train_miou", "test_loss", "test_miou")}
                for h in result.history
            ],
            "test_miou": metrics["miou"],
            "test_iou": {name: scores["iou"] for name, scores in metrics["per_class"].items()},
        }
    (steps_done,) = steps  # same data, preset and batch: the same steps for both models
    budget = {
        "model": " vs ".join(ATTENTION_MODELS),
        "build_options": {"width": width},
        "class_set": class_set,
        "augment": augment,
        "epochs": epochs,
        "steps_per_epoch": steps_done,
        "batch_size": batch_size,
        "samples_seen": epochs * steps_done * batch_size,
        "train_images": len(ycor_dataset(data, "train")),
        "lr": lr,
        "size": size,
        "seed": seed,
    }
    _plot_figure3({m: r["history"] for m, r in runs.items()}, out / "figure3_miou.png")
    study = {"budget": budget, "data": str(data), "test_split": "test", "models": runs,
             "figure": "figure3_miou.png", "provenance": _provenance()}  # fmt: skip
    _write_text(
        out / "attention_table.md",
        "Per-class IoU (%) on the test split, baseline FCN vs attention FCN.\n\n"
        + _markdown(*attention_table(study))
        + "\n"
        + _budget_line(budget)
        + "\n",
    )
    write_json(out / "attention_study.json", study)
    return study
