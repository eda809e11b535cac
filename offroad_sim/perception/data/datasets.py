"""Segmentation data for torch: YCOR-layout splits held in memory, class sets, normalisation, augmentation.

A data folder (written by ``offroad-sim dataset`` or a YCOR download) holds
``<root>/<split>/iid<6 digits>/rgb.(jpg|png) + labels.png`` for the splits ``train``, ``val`` and
``test`` and, for simulator data, ``<root>/manifest.json``. :func:`load_split` reads one split into
uint8 arrays (frames of one split must share one size); :class:`SegmentationDataset` serves training
samples from it: labels converted to a class set (255 stays "ignore"), an optional augmentation
preset of the augmentation paper (:mod:`offroad_sim.perception.data.augment`; the six-crop presets turn
each frame into several samples, expanded on demand and deterministic in the seed) and per-channel
normalisation.

Geometry: a model trained on crops sees objects at the crops' scale, so the frame size a checkpoint
should run at (its ``input_size``) is the data's frame size times the same scale factor as its
training samples (see :func:`sample_geometry`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from offroad_sim.classes import CLASS_SETS, TRAIL_CLASSES, ClassSet
from offroad_sim.perception.data.augment import Augmenter, crop_boxes, get_preset
from offroad_sim.perception.data.palettes import IGNORE_INDEX, ycor_dataset

MANIFEST_FILE = "manifest.json"
NO_AUGMENTATION = "none"


# --------------------------------------------------------------------------------------------------
# Class sets and labels
# --------------------------------------------------------------------------------------------------


def get_class_set(name: str) -> ClassSet:
    """The class set called ``name``; ValueError listing the allowed names otherwise."""
    try:
        return CLASS_SETS[name]
    except KeyError:
        raise ValueError(f"unknown class set {name!r}; allowed: {', '.join(CLASS_SETS)}") from None


def class_set_of(names: Sequence[str]) -> ClassSet:
    """The class set whose class names are ``names`` (in order), e.g. a checkpoint's ``classes``."""
    for class_set in CLASS_SETS.values():
        if tuple(names) == class_set.names:
            return class_set
    known = "; ".join(f"{c.name}: {', '.join(c.names)}" for c in CLASS_SETS.values())
    raise ValueError(f"classes {list(names)} match no known class set ({known})")


def convert_labels(labels: np.ndarray, class_set: ClassSet) -> np.ndarray:
    """Maps YCOR ids (0..7) into ``class_set`` ids, keeping :data:`IGNORE_INDEX` pixels ignored."""
    out = class_set.convert(labels)
    out[labels == IGNORE_INDEX] = IGNORE_INDEX
    return out


def path_class_ids(class_set: ClassSet) -> tuple[int, ...]:
    """Ids of the trail ("path") classes in ``class_set`` (rough and smooth trail)."""
    return tuple(sorted({class_set.mapping[c] for c in TRAIL_CLASSES}))


# --------------------------------------------------------------------------------------------------
# Splits in memory
# --------------------------------------------------------------------------------------------------


def manifest_hash(root: str | Path) -> str | None:
    """SHA-256 (hex) of ``<root>/manifest.json``'s bytes, or None when the folder has no manifest."""
    path = Path(root) / MANIFEST_FILE
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


@dataclass(frozen=True, eq=False)
class SplitImages:
    """One split of a data folder, in memory.

    Attributes:
        folder: the split folder (``<root>/<split>``).
        images: (N, H, W, 3) uint8 RGB frames.
        labels: (N, H, W) uint8 YCOR ids; :data:`IGNORE_INDEX` where the label colour matched no class.
        sample_ids: sample folder names (``iid000000``, ...), in the order of the arrays.
    """

    folder: Path
    images: np.ndarray
    labels: np.ndarray
    sample_ids: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.sample_ids)

    @property
    def frame_size(self) -> tuple[int, int]:
        """(height, width) of the frames (px)."""
        return int(self.images.shape[1]), int(self.images.shape[2])


def load_split(root: str | Path, split: str) -> SplitImages:
    """Reads ``<root>/<split>`` (YCOR layout, exact palette decoding) into memory.

    Raises:
        FileNotFoundError: missing split folder or sample files.
        ValueError: frames of different sizes in the split (the message names both samples).
    """
    data = ycor_dataset(root, split)
    images, labels, ids = [], [], []
    for sample in data:
        if images and sample.rgb.shape != images[0].shape:
            raise ValueError(
                f"{data.files[len(ids)].image}: frame size {sample.rgb.shape[:2]} differs from "
                f"{images[0].shape[:2]} of {data.files[0].image}; frames of a split must share one size"
            )
        images.append(sample.rgb)
        labels.append(sample.labels)
        ids.append(sample.sample_id)
    return SplitImages(Path(root) / split, np.stack(images), np.stack(labels), tuple(ids))


# --------------------------------------------------------------------------------------------------
# Normalisation and resizing
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Normalization:
    """Per-channel input normalisation ``(rgb / 255 - mean) / std``.

    Attributes:
        mean: RGB channel means of [0, 1] images.
        std: RGB channel standard deviations of [0, 1] images (> 0).
    """

    mean: tuple[float, float, float]
    std: tuple[float, float, float]

    @classmethod
    def of_images(cls, images: np.ndarray) -> Normalization:
        """Channel statistics of (N, H, W, 3) uint8 frames (std floored at 1e-3)."""
        pixels = np.asarray(images).reshape(-1, 3).astype(np.float64) / 255.0
        mean = pixels.mean(axis=0)
        std = np.maximum(pixels.std(axis=0), 1e-3)
        return cls(tuple(float(v) for v in mean), tuple(float(v) for v in std))

    @classmethod
    def from_meta(cls, meta: Mapping[str, Sequence[float]]) -> Normalization:
        """From a checkpoint's ``normalization`` field ``{"mean": [...], "std": [...]}``."""
        mean, std = tuple(float(v) for v in meta["mean"]), tuple(float(v) for v in meta["std"])
        if len(mean) != 3 or len(std) != 3:
            raise ValueError(f"normalization needs 3 channel means and stds, got {len(mean)} and {len(std)}")
        return cls((mean[0], mean[1], mean[2]), (std[0], std[1], std[2]))

    def to_meta(self) -> dict[str, list[float]]:
        """The checkpoint field ``{"mean": [...], "std": [...]}``."""
        return {"mean": list(self.mean), "std": list(self.std)}

    def to_tensor(self, rgb: np.ndarray) -> torch.Tensor:
        """(H, W, 3) or (N, H, W, 3) uint8 RGB -> normalised float32 (3, H, W) or (N, 3, H, W)."""
        x = torch.from_numpy(np.ascontiguousarray(rgb)).to(torch.float32).div_(255.0)
        mean = torch.tensor(self.mean, dtype=torch.float32)
        std = torch.tensor(self.std, dtype=torch.float32)
        x = (x - mean) / std
        return x.movedim(-1, -3).contiguous()


def resize_image(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Bilinear resize of an (H, W, 3) image to ``size`` = (height, width) px; unchanged if equal."""
    if rgb.shape[:2] == tuple(size):
        return rgb
    return cv2.resize(np.ascontiguousarray(rgb), (size[1], size[0]), interpolation=cv2.INTER_LINEAR)


def resize_labels(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resize of an (H, W) label map to ``size`` = (height, width) px."""
    if labels.shape == tuple(size):
        return labels
    return cv2.resize(np.ascontiguousarray(labels), (size[1], size[0]), interpolation=cv2.INTER_NEAREST_EXACT)


@dataclass(frozen=True)
class SampleGeometry:
    """Sizes (height, width in px) of training samples and of the frames a trained model should see.

    Attributes:
        sample_size: size of one training sample (a crop, or the possibly resized frame).
        input_size: data frame size scaled like the samples (the checkpoint's ``input_size``).
    """

    sample_size: tuple[int, int]
    input_size: tuple[int, int]


def sample_geometry(frame_size: tuple[int, int], augment: str, size: int | None) -> SampleGeometry:
    """Sample and inference sizes for frames of ``frame_size`` under an augmentation preset.

    Args:
        frame_size: (height, width) of the data frames (px).
        augment: a preset of :data:`offroad_sim.perception.data.augment.PRESETS` (``none`` and ``mirror_hsv``:
            whole frames).
        size: cropping presets: side of the square crops after resizing (default: their native side,
            no resizing); ``none``: height the frames are resized to, keeping the aspect ratio (default:
            native).
    """
    h, w = frame_size
    if size is not None and size < 1:
        raise ValueError(f"size must be a positive number of pixels, got {size}")
    if get_preset(augment).crop:
        side = crop_boxes(h, w)[0].size
        out = side if size is None else size
        scale = out / side
        return SampleGeometry((out, out), (round(h * scale), round(w * scale)))
    if size is None:
        return SampleGeometry((h, w), (h, w))
    resized = (size, round(w * size / h))
    return SampleGeometry(resized, resized)


# --------------------------------------------------------------------------------------------------
# Dataset
# --------------------------------------------------------------------------------------------------


class SegmentationDataset(Dataset):
    """Training samples of one split: ``(image (3, h, w) float32 normalised, labels (h, w) int64)``.

    Sample ``k`` is augmented variant ``k % samples_per_image`` of frame ``k // samples_per_image``;
    the augmenter is seeded by ``(seed, frame index)`` (:class:`~offroad_sim.perception.data.augment.Augmenter`),
    so samples are fixed across epochs and runs, as for the paper's offline augmentation. Variants are
    expanded on demand (a few ms per frame), so memory holds only the frames.

    Args:
        split: the frames (from :func:`load_split`).
        class_set: class set of the labels (name or object).
        normalization: input normalisation; default: the statistics of ``split``'s frames.
        augment: augmentation preset name (``none``: whole frames).
        size: see :func:`sample_geometry`.
        seed: augmentation seed.
    """

    def __init__(
        self,
        split: SplitImages,
        *,
        class_set: ClassSet | str = "ycor8",
        normalization: Normalization | None = None,
        augment: str = NO_AUGMENTATION,
        size: int | None = None,
        seed: int = 0,
    ) -> None:
        self.split = split
        self.class_set = get_class_set(class_set) if isinstance(class_set, str) else class_set
        self.normalization = normalization or Normalization.of_images(split.images)
        self.augment = augment
        self.geometry = sample_geometry(split.frame_size, augment, size)
        labels = convert_labels(split.labels, self.class_set)
        preset = get_preset(augment)
        self._augmenter = (
            Augmenter(augment, seed=seed, size=self.geometry.sample_size[0])
            if preset.samples_per_image > 1
            else None
        )
        if preset.crop:
            self._images, self._labels = split.images, labels
        else:
            # Whole frames: resized first; the variants (if any) are made from the resized frame.
            target = self.geometry.sample_size
            self._images = np.stack([resize_image(im, target) for im in split.images])
            self._labels = np.stack([resize_labels(lab, target) for lab in labels])

    @property
    def samples_per_image(self) -> int:
        """Training samples produced from one frame."""
        return get_preset(self.augment).samples_per_image

    def __len__(self) -> int:
        return len(self.split) * self.samples_per_image

    def sample(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Sample ``index`` as (h, w, 3) uint8 RGB and (h, w) uint8 class ids (255: ignore)."""
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} out of range 0..{len(self) - 1}")
        frame, variant = divmod(index, self.samples_per_image)
        if self._augmenter is None:
            return self._images[frame], self._labels[frame]
        out = self._augmenter.expand(self._images[frame], self._labels[frame], frame)[variant]
        return out.image, out.labels

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        image, labels = self.sample(index)
        return self.normalization.to_tensor(image), torch.from_numpy(labels.astype(np.int64))
