"""A trained checkpoint run by eager torch, as a :class:`~.segmenter.Segmenter` for the pilot.

``load_segmenter("default")`` loads the shipped model (``policies/default``), any other argument is a
checkpoint folder (``model.safetensors`` + ``model.json``, see :mod:`.checkpoint`).

Class ids: the pilot and :mod:`offroad_sim.traversability` read YCOR ids (0..7), so labels of a model
trained on a consolidated class set are mapped back to YCOR ids: a class that is one YCOR class keeps
that id; the FCN paper's merged "vegetation" (obstacle + low + high vegetation, class set ``fcn6``)
becomes ``low_vegetation`` (6), which, like all three members, is non-traversable: that is what the
pilot needs from it (it is not driven on and counts as a hazard in the stopping corridor).
Probabilities stay in the checkpoint's own class order (``TorchSegmenter.classes``), since a merged
class's probability cannot be split among its members.

The ONNX Runtime twin of a loaded checkpoint is in :mod:`.onnx_runtime`; :func:`~.load.load_segmenter`
picks the runtime.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from offroad_sim.classes import LOW_VEGETATION, NUM_CLASSES, ClassSet
from offroad_sim.perception.data.datasets import Normalization, class_set_of, resize_image
from offroad_sim.perception.models import build
from offroad_sim.perception.models.layers import fold_batch_norms
from offroad_sim.perception.runtime.checkpoint import CheckpointError, check_state_dict, load_checkpoint
from offroad_sim.perception.runtime.segmenter import Segmentation
from offroad_sim.resources import data_dir

DEFAULT_CHECKPOINT = "default"


def default_checkpoint_dir() -> Path:
    """Folder of the shipped default segmentation model (``policies/default``)."""
    return data_dir("policies") / DEFAULT_CHECKPOINT


def resolve_checkpoint(path_or_default: str | Path) -> Path:
    """The checkpoint folder named by ``path_or_default`` (``default``: the shipped model).

    Raises:
        CheckpointError: the folder does not exist (the message names it).
    """
    is_default = str(path_or_default) == DEFAULT_CHECKPOINT
    folder = default_checkpoint_dir() if is_default else Path(path_or_default)
    if not folder.is_dir():
        hint = (
            " (the default model is not shipped yet; train one with `offroad-sim train-seg`)"
            if is_default
            else ""
        )
        raise CheckpointError(f"checkpoint folder not found: {folder}{hint}")
    return folder


def ycor_ids(class_set: ClassSet) -> np.ndarray:
    """(C,) uint8 YCOR id for each class of ``class_set`` (see the module docstring).

    Raises:
        ValueError: a merged class without a rule (only the FCN paper's vegetation merge has one).
    """
    out = np.zeros(class_set.num_classes, dtype=np.uint8)
    for cid, name in enumerate(class_set.names):
        members = [y for y in range(NUM_CLASSES) if class_set.mapping[y] == cid]
        if len(members) == 1:
            out[cid] = members[0]
        elif LOW_VEGETATION in members:
            out[cid] = LOW_VEGETATION
        else:
            raise ValueError(f"class set {class_set.name!r}: no YCOR id for merged class {name!r} {members}")
    return out


def forward_frames(
    model: nn.Module, images: np.ndarray, normalization: Normalization, input_size: tuple[int, int]
) -> torch.Tensor:
    """Logits (N, C, H, W) float32 at the frames' size for (N, H, W, 3) uint8 RGB frames.

    The frames are resized (bilinear) to ``input_size`` (height, width) before the model and the
    logits resized back (nearest) when the sizes differ. Runs under ``torch.inference_mode``; the
    caller puts the model in eval mode.
    """
    size = images.shape[1:3]
    x = np.stack([resize_image(im, input_size) for im in images])
    with torch.inference_mode():
        logits = model(normalization.to_tensor(x)).float()
        if tuple(logits.shape[-2:]) != tuple(size):
            logits = F.interpolate(logits, size=tuple(size), mode="nearest-exact")
    return logits


def _check_frame(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 RGB frame, got {rgb.dtype} {rgb.shape}")
    return rgb


class _CheckpointSegmenter:
    """What every runtime's segmenter knows of its checkpoint (see :class:`TorchSegmenter`)."""

    runtime: str

    def __init__(self, meta: dict, path: Path) -> None:
        self.path = path
        self.name = path.name
        self.meta = meta
        self.class_set = class_set_of(meta["classes"])
        self.classes = self.class_set.names
        self.normalization = Normalization.from_meta(meta["normalization"])
        self.input_size = (int(meta["input_size"][0]), int(meta["input_size"][1]))
        self._to_ycor = ycor_ids(self.class_set)


class TorchSegmenter(_CheckpointSegmenter):
    """A torch segmentation model behind the Segmenter protocol (batch 1, float32, CPU).

    Attributes:
        name: checkpoint folder name.
        path: checkpoint folder.
        runtime: ``"torch"``.
        model: the network, in eval mode, prepared for inference only (batch norms folded into the
            convolutions, channels-last weights): do not train it.
        meta: the checkpoint's ``model.json``.
        class_set: class set the model predicts (from ``meta["classes"]``).
        classes: class names, the order of the probability axis.
        normalization: input normalisation.
        input_size: (height, width) the model runs at (px).
    """

    runtime = "torch"

    def __init__(self, model: nn.Module, meta: dict, path: Path) -> None:
        super().__init__(meta, path)
        self.model = model.float().eval()
        # Inference only: batch norms folded into their convolutions and channels-last weights are
        # faster on the CPU and give the same logits up to float rounding.
        fold_batch_norms(self.model)
        self.model = self.model.to(memory_format=torch.channels_last)

    def logits(self, rgb: np.ndarray) -> np.ndarray:
        """(C, H, W) float32 logits, checkpoint class order, for an (H, W, 3) uint8 RGB frame."""
        rgb = _check_frame(rgb)
        return forward_frames(self.model, rgb[None], self.normalization, self.input_size)[0].numpy()

    def predict(self, rgb: np.ndarray) -> Segmentation:
        """Labels (H, W) uint8 in YCOR ids and probabilities (H, W, C) float32 in checkpoint order."""
        probs = torch.softmax(torch.from_numpy(self.logits(rgb)), dim=0)
        labels = self._to_ycor[probs.argmax(dim=0).numpy()]
        return Segmentation(labels=labels, probabilities=np.ascontiguousarray(probs.permute(1, 2, 0).numpy()))

    def predict_batch(self, frames: np.ndarray) -> list[Segmentation]:
        """:meth:`predict` for (N, H, W, 3) uint8 frames in one forward pass (same results per frame)."""
        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[3] != 3 or frames.dtype != np.uint8:
            raise ValueError(f"expected N x H x W x 3 uint8 RGB frames, got {frames.dtype} {frames.shape}")
        probs = torch.softmax(forward_frames(self.model, frames, self.normalization, self.input_size), dim=1)
        labels = self._to_ycor[probs.argmax(dim=1).numpy()]
        hwc = probs.permute(0, 2, 3, 1).numpy()
        return [
            Segmentation(labels=labels[i], probabilities=np.ascontiguousarray(hwc[i]))
            for i in range(len(hwc))
        ]


def load_torch_segmenter(path_or_default: str | Path, threads: int | None = None) -> TorchSegmenter:
    """Loads a checkpoint folder (or ``default``) as a :class:`TorchSegmenter`; ``threads``, if given,
    sets torch's intra-op thread count (process-wide).

    Raises:
        CheckpointError: see :func:`~.load.load_segmenter`.
    """
    folder = resolve_checkpoint(path_or_default)
    try:
        state, meta = load_checkpoint(folder)
    except FileNotFoundError as exc:
        raise CheckpointError(f"incomplete checkpoint {folder}: {exc}") from exc
    try:
        model = build(meta["architecture"], len(meta["classes"]), **meta["build_options"])
        class_set_of(meta["classes"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{folder}: {exc}") from exc
    check_state_dict(model, state, folder)
    model.load_state_dict(state)
    if threads is not None:
        torch.set_num_threads(threads)
    return TorchSegmenter(model, meta, folder)
