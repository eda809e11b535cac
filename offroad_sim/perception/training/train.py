"""Training of a segmentation model on a YCOR-layout data folder (``offroad-sim train-seg``).

Loss: weighted cross-entropy with the FCN paper's class weights by default (section 3.4: sky 1.0, rough
trail 1.5, smooth trail 1.5, every other class 1.0), pixels labelled 255 ignored. Optimiser: AdamW, at a
constant learning rate by default (then ``--resume`` to more epochs continues the same run) or on a
per-epoch cosine schedule from ``lr`` down to ``lr / 100`` at the last epoch. ``init`` starts from the
weights (and input normalisation) of an earlier checkpoint of the same architecture: fine-tuning.

Every epoch writes, each file atomically, into the output folder:

* ``model.safetensors`` + ``model.json``: the checkpoint (:func:`offroad_sim.perception.runtime.checkpoint.save_checkpoint`)
  with the training configuration, data manifest hash and measured metrics (per-epoch history, final
  validation metrics);
* ``train_state.pt``: weights, optimiser state, RNG state, epoch and history, for ``--resume``;
* ``history.json`` and ``history.png``: loss and mIoU per epoch;
* TensorBoard scalars under ``tb/``.

Metrics per epoch: the train loss and mIoU are accumulated over the (augmented) training samples of
the epoch as the model saw them (train mode); validation (and any ``monitor_splits``) runs the model in
eval mode on whole frames at the checkpoint's input size, exactly as the pilot does
(:func:`offroad_sim.perception.runtime.torch_runtime.forward_frames`), scored at the labels' resolution.

Determinism: the model initialisation and dropout draw from ``torch.manual_seed(seed)``, the sample
order of epoch ``e`` from a generator seeded with ``(seed, e)``, the augmentation from ``(seed, frame)``,
and data loading runs in the main process, so a seed fixes the run and a resumed run repeats the
uninterrupted one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader, RandomSampler
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from offroad_sim.io import atomic_write, save_figure, write_json
from offroad_sim.perception.data.augment import get_preset
from offroad_sim.perception.data.datasets import (
    NO_AUGMENTATION,
    Normalization,
    SegmentationDataset,
    SplitImages,
    convert_labels,
    get_class_set,
    load_split,
    manifest_hash,
)
from offroad_sim.perception.data.palettes import IGNORE_INDEX
from offroad_sim.perception.metrics import SegmentationMetrics, confusion_matrix
from offroad_sim.perception.models import MODEL_NAMES, build, count_parameters
from offroad_sim.perception.runtime.checkpoint import check_state_dict, load_checkpoint, save_checkpoint
from offroad_sim.perception.runtime.torch_runtime import forward_frames

# FCN paper, section 3.4: up-weight the two trail classes; classes not listed weigh 1.0.
DEFAULT_CLASS_WEIGHTS: tuple[tuple[str, float], ...] = (
    ("sky", 1.0),
    ("rough_trail", 1.5),
    ("smooth_trail", 1.5),
)
STATE_FILE = "train_state.pt"
HISTORY_FILE = "history.json"
HISTORY_PLOT = "history.png"
TENSORBOARD_DIR = "tb"
EVAL_BATCH = 16  # frames per forward pass in validation
LR_SCHEDULES = ("constant", "cosine")
EPOCHS_DIR = "epochs"  # with keep_epochs: one checkpoint folder per epoch in here
COSINE_FINAL_FRACTION = 0.01  # cosine schedule: last epoch's rate as a fraction of ``lr``


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on.

    Attributes:
        model: architecture, one of :data:`offroad_sim.perception.models.MODEL_NAMES`.
        data: data folder with ``train`` and ``val`` splits (YCOR layout).
        out: output folder (checkpoint, state, history, TensorBoard).
        epochs: total number of epochs (with ``resume``: including the ones already done).
        augment: augmentation preset (``none``, or a key of ``augment.PRESETS``).
        resume: continue from ``<out>/train_state.pt`` (which must exist); ``epochs``, ``lr`` and
            ``weight_decay`` may change, the sample-defining settings (model, augmentation, batch, size,
            class set, seed, loss weights) may not.
        width: channel-width multiplier of the model; None: the model's default.
        options: further model build options (e.g. ``{"aspp_channels": 64}``).
        batch_size: samples per optimisation step.
        lr: AdamW learning rate.
        weight_decay: AdamW weight decay.
        size: training sample side (px), see :func:`offroad_sim.perception.data.datasets.sample_geometry`.
        class_set: ``ycor8`` or ``fcn6``.
        seed: seed of initialisation, sample order, dropout and augmentation.
        class_weights: (class name, weight) pairs of the loss; unlisted classes weigh 1.0.
        steps_per_epoch: optimisation steps per epoch; None: one pass over the training samples.
            Studies fix it so that every preset gets the same budget.
        val_split: split scored after every epoch (its metrics go into the checkpoint).
        monitor_splits: further splits scored after every epoch (history only), e.g. ``("test",)``.
        threads: torch intra-op threads.
        progress: show tqdm progress bars.
        lr_schedule: ``constant`` or ``cosine`` (per epoch, ``lr`` at epoch 1 down to ``lr / 100`` at
            epoch ``epochs``; a resume that changes ``epochs`` changes the rest of the schedule).
        keep_epochs: also keep every epoch's checkpoint in ``<out>/epochs/epoch_<NNN>/`` (for
            ``offroad-sim study closed-loop``); the top-level checkpoint is always the last epoch.
        init: checkpoint folder whose weights and normalisation the model starts from (same architecture
            and classes; every one of its tensors must fit the model, which may have more layers, e.g. a
            refinement the checkpoint lacks); None: random initialisation.
    """

    model: str
    data: Path
    out: Path
    epochs: int = 10
    augment: str = NO_AUGMENTATION
    resume: bool = False
    width: float | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 1e-4
    size: int | None = None
    class_set: str = "ycor8"
    seed: int = 0
    class_weights: tuple[tuple[str, float], ...] = DEFAULT_CLASS_WEIGHTS
    steps_per_epoch: int | None = None
    val_split: str = "val"
    monitor_splits: tuple[str, ...] = ()
    threads: int = 2
    progress: bool = True
    lr_schedule: str = "constant"
    init: Path | None = None
    keep_epochs: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", Path(self.data))
        object.__setattr__(self, "out", Path(self.out))
        if self.init is not None:
            object.__setattr__(self, "init", Path(self.init))
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(
                f"lr_schedule: unknown schedule {self.lr_schedule!r}; allowed: {', '.join(LR_SCHEDULES)}"
            )
        if self.model not in MODEL_NAMES:
            raise ValueError(f"model: unknown model {self.model!r}; allowed: {', '.join(MODEL_NAMES)}")
        get_preset(self.augment)
        class_set = get_class_set(self.class_set)
        for name, value in (
            ("epochs", self.epochs),
            ("batch_size", self.batch_size),
            ("threads", self.threads),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise ValueError(
                f"steps_per_epoch: expected an integer >= 1 or None, got {self.steps_per_epoch!r}"
            )
        if not self.lr > 0:
            raise ValueError(f"lr: expected a number > 0, got {self.lr!r}")
        if not self.weight_decay >= 0:
            raise ValueError(f"weight_decay: expected a number >= 0, got {self.weight_decay!r}")
        for name, weight in self.class_weights:
            if name not in class_set.names:
                raise ValueError(
                    f"class_weights: no class {name!r} in class set {class_set.name!r} "
                    f"({', '.join(class_set.names)})"
                )
            if not weight >= 0:
                raise ValueError(f"class_weights: weight of {name!r} must be >= 0, got {weight!r}")

    @property
    def build_options(self) -> dict[str, Any]:
        """Keyword options passed to :func:`offroad_sim.perception.models.build`."""
        options = dict(self.options)
        if self.width is not None:
            options["width"] = self.width
        return options

    def epoch_lr(self, epoch: int) -> float:
        """Learning rate of 1-based ``epoch`` under ``lr_schedule``."""
        if self.lr_schedule == "constant" or self.epochs == 1:
            return self.lr
        final = self.lr * COSINE_FINAL_FRACTION
        progress = (epoch - 1) / (self.epochs - 1)
        return final + 0.5 * (self.lr - final) * (1.0 + math.cos(math.pi * progress))

    def weights(self) -> dict[str, float]:
        """Loss weight per class name of the class set, in class order."""
        given = dict(self.class_weights)
        return {name: float(given.get(name, 1.0)) for name in get_class_set(self.class_set).names}


@dataclass(frozen=True)
class TrainResult:
    """Outcome of :func:`train_segmenter`.

    Attributes:
        out: the output folder (holds the checkpoint).
        epochs: epochs completed in total.
        history: one record per epoch (``epoch``, ``train_loss``, ``train_miou``, ``val_loss``,
            ``val_miou``, ``<split>_loss`` / ``<split>_miou`` of monitored splits, ``steps``, ``seconds``).
        val_metrics: final validation metrics (``SegmentationMetrics.to_dict``).
        wall_time_s: training wall time over all (resumed) sessions (s).
    """

    out: Path
    epochs: int
    history: tuple[dict[str, float], ...]
    val_metrics: dict[str, Any]
    wall_time_s: float


# Configuration fields a resumed run must share with the run it continues.
_RESUME_FIXED = (
    "model",
    "augment",
    "width",
    "options",
    "batch_size",
    "size",
    "class_set",
    "seed",
    "class_weights",
    "init",
)


def _config_record(config: TrainConfig) -> dict[str, Any]:
    record = asdict(config)
    record["data"], record["out"] = str(config.data), str(config.out)
    record["options"] = dict(config.options)
    record["class_weights"] = config.weights()
    record["monitor_splits"] = list(config.monitor_splits)
    record["init"] = None if config.init is None else str(config.init)
    return record


class _WeightedLoss:
    """Weighted cross-entropy as a (sum, weight) pair so that epoch means are exact."""

    def __init__(self, weights: torch.Tensor) -> None:
        self.weights = weights

    def __call__(self, logits: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        total = F.cross_entropy(
            logits, labels, weight=self.weights, ignore_index=IGNORE_INDEX, reduction="sum"
        )
        labelled = labels[labels != IGNORE_INDEX]
        return total, self.weights[labelled].sum()


@dataclass(frozen=True, eq=False)
class _EvalSet:
    """A split prepared for per-epoch scoring: frames and labels in the class set."""

    name: str
    images: np.ndarray
    labels: np.ndarray

    @classmethod
    def of(cls, name: str, split: SplitImages, config: TrainConfig) -> _EvalSet:
        return cls(name, split.images, convert_labels(split.labels, get_class_set(config.class_set)))


def _score(
    model: nn.Module,
    data: _EvalSet,
    loss_fn: _WeightedLoss,
    normalization: Normalization,
    input_size: tuple[int, int],
    num_classes: int,
) -> tuple[float, SegmentationMetrics]:
    """Weighted loss and metrics of ``model`` (eval mode) on whole frames of ``data``."""
    model.eval()
    cm = np.zeros((num_classes, num_classes), dtype=np.int64)
    loss_sum = weight_sum = 0.0
    for start in range(0, len(data.images), EVAL_BATCH):
        logits = forward_frames(model, data.images[start : start + EVAL_BATCH], normalization, input_size)
        labels = torch.from_numpy(data.labels[start : start + EVAL_BATCH].astype(np.int64))
        total, weight = loss_fn(logits, labels)
        loss_sum += float(total)
        weight_sum += float(weight)
        cm += confusion_matrix(labels.numpy(), logits.argmax(dim=1).numpy(), num_classes, IGNORE_INDEX)
    return loss_sum / max(weight_sum, 1e-12), SegmentationMetrics.from_confusion(cm)


def _plot_history(history: list[dict[str, float]], splits: tuple[str, ...], path: Path) -> None:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    epochs = [h["epoch"] for h in history]
    fig = Figure(figsize=(9.0, 3.6))
    ax_loss, ax_miou = fig.subplots(1, 2)
    for split in ("train", *splits):
        ax_loss.plot(epochs, [h[f"{split}_loss"] for h in history], marker="o", label=split)
        ax_miou.plot(epochs, [h[f"{split}_miou"] for h in history], marker="o", label=split)
    ax_loss.set(xlabel="epoch", ylabel="weighted cross-entropy", title="Loss")
    ax_miou.set(xlabel="epoch", ylabel="mIoU", title="Mean IoU", ylim=(0.0, 1.0))
    for ax in (ax_loss, ax_miou):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend()
    save_figure(path, fig)


def _load_init(config: TrainConfig) -> tuple[dict[str, torch.Tensor] | None, Normalization | None]:
    """Weights and normalisation of ``config.init`` after checking it fits the configured model."""
    if config.init is None:
        return None, None
    weights, meta = load_checkpoint(config.init)
    expected = {"architecture": config.model, "classes": list(get_class_set(config.class_set).names)}
    for key, value in expected.items():
        if meta[key] != value:
            raise ValueError(
                f"init: {config.init / 'model.json'} field {key!r} is {meta[key]!r}, this run needs {value!r}"
            )
    return weights, Normalization.from_meta(meta["normalization"])


def _apply_init(model: nn.Module, weights: dict[str, torch.Tensor] | None, source: Path | None) -> list[str]:
    """Loads ``weights`` into ``model``; returns the model's keys they lack (layers that start fresh).

    Every tensor of ``weights`` must fit a tensor of the model (same name, same shape); the model may
    have more, e.g. the stride-2 refinement a checkpoint without it fine-tunes into.
    """
    if weights is None:
        return []
    expected = model.state_dict()
    new_layers = [k for k in expected if k not in weights]
    check_state_dict(model, {**{k: expected[k] for k in new_layers}, **weights}, source)
    model.load_state_dict({k: v.float() for k, v in weights.items()}, strict=False)
    return new_layers


def _load_state(config: TrainConfig) -> dict[str, Any]:
    path = config.out / STATE_FILE
    if not path.is_file():
        raise ValueError(f"resume: no training state to resume from: {path} missing")
    state = torch.load(path, map_location="cpu", weights_only=True)
    current = _config_record(config)
    before = {k: state["config"].get(k) for k in _RESUME_FIXED}  # "init" is absent in older states
    changed = [k for k in _RESUME_FIXED if before[k] != current[k]]
    if changed:
        diffs = ", ".join(f"{k}: {before[k]!r} -> {current[k]!r}" for k in changed)
        raise ValueError(f"resume: {path} was trained with different settings ({diffs})")
    return state


def _train_epoch(
    model: nn.Module,
    loader: DataLoader,
    optimizer: torch.optim.Optimizer,
    loss_fn: _WeightedLoss,
    num_classes: int,
    bar: tqdm,
) -> tuple[float, float]:
    """One pass over ``loader``; returns the epoch's weighted loss and mIoU on the samples seen."""
    model.train()
    cm = np.zeros((num_classes, num_classes), dtype=np.int64)
    loss_sum = weight_sum = 0.0
    for images, labels in loader:
        logits = model(images)
        total, weight = loss_fn(logits, labels)
        loss = total / weight.clamp_min(1e-12)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        loss_sum += float(total.detach())
        weight_sum += float(weight)
        cm += confusion_matrix(
            labels.numpy(), logits.detach().argmax(dim=1).numpy(), num_classes, IGNORE_INDEX
        )
        bar.update(1)
        bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
    return loss_sum / max(weight_sum, 1e-12), SegmentationMetrics.from_confusion(cm).miou


def train_segmenter(config: TrainConfig) -> TrainResult:
    """Trains ``config.model`` on ``<data>/train``, scores ``<data>/<val_split>`` every epoch, saves to ``out``.

    Raises:
        ValueError: invalid configuration, or a ``resume`` without state or with changed settings.
        FileNotFoundError: missing data split.
    """
    torch.set_num_threads(config.threads)
    class_set = get_class_set(config.class_set)
    num_classes = class_set.num_classes
    train_split = load_split(config.data, "train")
    init_weights, init_normalization = _load_init(config)
    dataset = SegmentationDataset(
        train_split,
        class_set=class_set,
        augment=config.augment,
        size=config.size,
        seed=config.seed,
        normalization=init_normalization,
    )
    normalization, input_size = dataset.normalization, dataset.geometry.input_size
    eval_splits = (config.val_split, *config.monitor_splits)
    eval_sets = [_EvalSet.of(name, load_split(config.data, name), config) for name in eval_splits]

    torch.manual_seed(config.seed)
    model = build(config.model, num_classes, **config.build_options)
    init_new_layers = _apply_init(model, init_weights, config.init)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    loss_fn = _WeightedLoss(torch.tensor(list(config.weights().values()), dtype=torch.float32))
    history: list[dict[str, float]] = []
    val_metrics: dict[str, Any] = {}
    wall_before = 0.0
    if config.resume:
        state = _load_state(config)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        for group in optimizer.param_groups:  # the rate is set per epoch below
            group["weight_decay"] = config.weight_decay
        torch.set_rng_state(state["torch_rng"])
        history, val_metrics = list(state["history"]), dict(state["val_metrics"])
        wall_before = float(state["wall_time_s"])
    start_epoch = len(history)

    samples = len(dataset) if config.steps_per_epoch is None else config.steps_per_epoch * config.batch_size
    steps = math.ceil(samples / config.batch_size)
    data_hash = manifest_hash(config.data)
    t_start = time.perf_counter()
    writer = SummaryWriter(str(config.out / TENSORBOARD_DIR), purge_step=start_epoch + 1)
    try:
        for epoch in range(start_epoch + 1, config.epochs + 1):
            t_epoch = time.perf_counter()
            lr = config.epoch_lr(epoch)
            for group in optimizer.param_groups:
                group["lr"] = lr
            # Epoch-specific order, independent of earlier epochs: a resumed run repeats the same order.
            generator = torch.Generator().manual_seed(config.seed * 1_000_003 + epoch)
            sampler = RandomSampler(dataset, num_samples=samples, generator=generator)
            loader = DataLoader(dataset, batch_size=config.batch_size, sampler=sampler, num_workers=0)
            with tqdm(total=steps, desc=f"epoch {epoch}/{config.epochs}", disable=not config.progress) as bar:
                train_loss, train_miou = _train_epoch(model, loader, optimizer, loss_fn, num_classes, bar)
            record: dict[str, float] = {
                "epoch": epoch,
                "lr": lr,
                "train_loss": train_loss,
                "train_miou": train_miou,
            }
            for data in eval_sets:
                loss_value, metrics = _score(model, data, loss_fn, normalization, input_size, num_classes)
                record[f"{data.name}_loss"], record[f"{data.name}_miou"] = loss_value, metrics.miou
                if data.name == config.val_split:
                    val_metrics = metrics.to_dict(class_set.names)
            record["steps"] = steps
            record["seconds"] = time.perf_counter() - t_epoch
            history.append(record)
            wall = wall_before + time.perf_counter() - t_start

            training = {
                **_config_record(config),
                "epochs_done": epoch,
                "optimizer": "AdamW",
                "loss": "weighted_cross_entropy",
                "steps_per_epoch": steps,
                "samples_per_epoch": samples,
                "train_images": len(train_split),
                "init_new_layers": init_new_layers,
                "train_samples": len(dataset),
                "samples_per_image": dataset.samples_per_image,
                "sample_size": list(dataset.geometry.sample_size),
                "parameters": count_parameters(model),
                "wall_time_s": wall,
                "torch_version": torch.__version__,
            }
            meta = {
                "architecture": config.model,
                "build_options": config.build_options,
                "classes": list(class_set.names),
                "palette": [list(c) for c in class_set.palette],
                "input_size": list(input_size),
                "normalization": normalization.to_meta(),
                "training": training,
                "metrics": {"history": history, "val_split": config.val_split, "val": val_metrics},
            }
            if data_hash is not None:
                meta["data_manifest_hash"] = data_hash
            save_checkpoint(config.out, model, _finite(meta))
            if config.keep_epochs:
                save_checkpoint(config.out / EPOCHS_DIR / f"epoch_{epoch:03d}", model, _finite(meta))
            state = {
                "config": _config_record(config),
                "model": model.state_dict(),
                "optimizer": optimizer.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "history": history,
                "val_metrics": val_metrics,
                "wall_time_s": wall,
            }
            atomic_write(config.out / STATE_FILE, lambda p, state=state: torch.save(state, p))
            write_json(config.out / HISTORY_FILE, {"history": history, "val_split": config.val_split})
            _plot_history(history, eval_splits, config.out / HISTORY_PLOT)
            for key in ("loss", "miou"):
                for split in ("train", *eval_splits):
                    value = record[f"{split}_{key}"]
                    if math.isfinite(value):
                        writer.add_scalar(f"{key}/{split}", value, epoch)
            writer.flush()
    finally:
        writer.close()
    wall = wall_before + time.perf_counter() - t_start
    return TrainResult(config.out, len(history), tuple(history), val_metrics, wall)


def _finite(value: Any) -> Any:
    """Replaces NaN / inf floats (e.g. the mIoU of an empty split) by None for strict JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
