"""Label classes shared by every layer: the Yamaha-CMU (YCOR) ids, names, palette and consolidations.

The simulator labels pixels with these ids, so simulator data and YCOR data are interchangeable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SKY = 0
ROUGH_TRAIL = 1
SMOOTH_TRAIL = 2
PUDDLE = 3
GRASS = 4
HIGH_VEGETATION = 5
LOW_VEGETATION = 6
OBSTACLE = 7

NUM_CLASSES = 8

CLASS_NAMES: tuple[str, ...] = (
    "sky",
    "rough_trail",
    "smooth_trail",
    "puddle",
    "traversable_grass",
    "high_vegetation",
    "low_vegetation",
    "obstacle",
)

# YCOR label colours (RGB), index = class id. Source: shared/datasets/palettes.yaml (ycor).
PALETTE = np.array(
    [
        (1, 88, 255),
        (156, 76, 30),
        (178, 176, 153),
        (255, 0, 128),
        (128, 255, 0),
        (40, 80, 0),
        (0, 160, 0),
        (255, 0, 0),
    ],
    dtype=np.uint8,
)

TRAIL_CLASSES = (ROUGH_TRAIL, SMOOTH_TRAIL)
# Ground a vehicle may drive on (puddle and grass are slow but allowed).
TRAVERSABLE_CLASSES = (ROUGH_TRAIL, SMOOTH_TRAIL, PUDDLE, GRASS)
# Ground or props a vehicle must not enter.
NON_TRAVERSABLE_CLASSES = (HIGH_VEGETATION, LOW_VEGETATION, OBSTACLE)

TRAVERSABLE_LUT = np.zeros(256, dtype=bool)
TRAVERSABLE_LUT[list(TRAVERSABLE_CLASSES)] = True
NON_TRAVERSABLE_LUT = np.zeros(256, dtype=bool)
NON_TRAVERSABLE_LUT[list(NON_TRAVERSABLE_CLASSES)] = True


@dataclass(frozen=True)
class ClassSet:
    """A named set of training classes and the map from the eight sim/YCOR ids into it.

    Attributes:
        name: identifier recorded in datasets and model cards.
        names: class names of this set, index = new id.
        mapping: for each of the eight YCOR ids, its id in this set.
        palette: RGB colour per class of this set.
    """

    name: str
    names: tuple[str, ...]
    mapping: tuple[int, ...]
    palette: tuple[tuple[int, int, int], ...]

    @property
    def num_classes(self) -> int:
        return len(self.names)

    def convert(self, labels: np.ndarray) -> np.ndarray:
        """Maps a YCOR label map (uint8 ids 0..7) into this set's ids."""
        lut = np.zeros(256, dtype=np.uint8)
        lut[:NUM_CLASSES] = self.mapping
        return lut[labels]


CLASS_SETS: dict[str, ClassSet] = {
    "ycor8": ClassSet(
        name="ycor8",
        names=CLASS_NAMES,
        mapping=tuple(range(NUM_CLASSES)),
        palette=tuple(tuple(int(v) for v in c) for c in PALETTE),
    ),
    # The FCN paper (section 3.5) merges obstacle, low and high vegetation into "vegetation".
    "fcn6": ClassSet(
        name="fcn6",
        names=("sky", "rough_trail", "smooth_trail", "puddle", "traversable_grass", "vegetation"),
        mapping=(0, 1, 2, 3, 4, 5, 5, 5),
        palette=((1, 88, 255), (156, 76, 30), (178, 176, 153), (255, 0, 128), (128, 255, 0), (40, 80, 0)),
    ),
}


def colorize(labels: np.ndarray) -> np.ndarray:
    """Turns a label map (H x W uint8 ids) into its YCOR palette image (H x W x 3 uint8)."""
    return PALETTE[np.clip(labels, 0, NUM_CLASSES - 1)]
