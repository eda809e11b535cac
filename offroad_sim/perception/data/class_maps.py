"""Class maps: a model's own classes, in its output order, to offroad-sim's eight YCOR classes.

A class map is a YAML file with a ``name`` and ``classes``, a mapping from each model class (in the
model's output order) to a YCOR class name (:data:`offroad_sim.classes.CLASS_NAMES`) or ``ignore``,
and optionally ``from_ycor``, the class written for each YCOR class when simulator data is recorded in
that layout (``offroad-sim dataset --layout rugd``); it must map back to the same YCOR class.
Shipped maps live in ``envs/class_maps/`` (``ycor``, ``rugd``, ``rellis3d``, ``fcn6``,
``cityscapes``), each with its mapping choices written down in the file. An ``ignore`` class becomes
:data:`UNKNOWN` (255): a pixel that is neither trail nor hazard to the pilot.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from offroad_sim.classes import CLASS_NAMES, NUM_CLASSES
from offroad_sim.errors import InputError
from offroad_sim.resources import data_dir

UNKNOWN = 255  # the YCOR id of a pixel whose class maps to ``ignore``
IGNORE = "ignore"
MAP_KEYS = ("name", "classes", "from_ycor")


class ClassMapError(InputError):
    """A class map that cannot be used; the message names the file and field."""


@dataclass(frozen=True)
class ClassMap:
    """A model's classes and the YCOR id of each.

    Attributes:
        name: the map's name (a shipped map's file stem).
        classes: the model's class names, index = the model's class id.
        to_ycor: for each model class its YCOR id 0..7, or :data:`UNKNOWN` for ``ignore``.
        from_ycor: for each YCOR id, the class id recorded data uses in this layout (None: none).
    """

    name: str
    classes: tuple[str, ...]
    to_ycor: tuple[int, ...]
    from_ycor: tuple[int, ...] | None = None

    @property
    def num_classes(self) -> int:
        return len(self.classes)

    @functools.cached_property
    def lut(self) -> np.ndarray:
        """(256,) uint8: model class id -> YCOR id (:data:`UNKNOWN` for ignored and out-of-range ids)."""
        lut = np.full(256, UNKNOWN, np.uint8)
        lut[: self.num_classes] = self.to_ycor
        return lut

    @functools.cached_property
    def matrix(self) -> np.ndarray:
        """(C, 8) float32 0/1: sums model-class probabilities into YCOR-class probabilities (an
        ignored class adds to none)."""
        out = np.zeros((self.num_classes, NUM_CLASSES), np.float32)
        for i, y in enumerate(self.to_ycor):
            if y != UNKNOWN:
                out[i, y] = 1.0
        return out

    @property
    def is_identity(self) -> bool:
        return self.to_ycor == tuple(range(NUM_CLASSES))

    def settings(self) -> dict[str, object]:
        """What identifies the map in a stack key."""
        return {"name": self.name, "classes": list(self.classes), "to_ycor": list(self.to_ycor)}


def list_class_maps() -> list[str]:
    """Names of the shipped class maps."""
    return sorted(p.stem for p in class_map_dir().glob("*.yaml"))


def class_map_dir() -> Path:
    """The folder of the shipped class maps (``envs/class_maps``)."""
    return data_dir("envs") / "class_maps"


def parse_class_map(raw: object, source: str, field: str = "classes", name: str = "custom") -> ClassMap:
    """A class map from its ``classes`` mapping (model class -> YCOR class name or ``ignore``).

    Raises:
        ClassMapError: not a mapping, an empty one, or a target that is no YCOR class (naming
            ``source``, the field and the class).
    """
    if not isinstance(raw, dict) or not raw:
        raise ClassMapError(
            f"{source}: {field}: expected a mapping from each model class, in output order, to a YCOR "
            f"class or {IGNORE}, got {raw!r}"
        )
    allowed = (*CLASS_NAMES, IGNORE)
    ids = []
    for cls, target in raw.items():
        if not isinstance(cls, str) or not cls:
            raise ClassMapError(f"{source}: {field}: class names must be strings, got {cls!r}")
        if target not in allowed:
            raise ClassMapError(
                f"{source}: {field}.{cls}: unknown YCOR class {target!r}; allowed: {', '.join(allowed)}"
            )
        ids.append(UNKNOWN if target == IGNORE else CLASS_NAMES.index(target))
    return ClassMap(name, tuple(raw), tuple(ids))


@functools.lru_cache(maxsize=32)
def _read(path: str, _mtime_ns: int, _size: int) -> ClassMap:
    try:
        raw = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ClassMapError(f"{path}: cannot read the class map ({exc})") from None
    if not isinstance(raw, dict):
        raise ClassMapError(f"{path}: expected a mapping with keys {', '.join(MAP_KEYS)}")
    unknown = sorted(set(raw) - set(MAP_KEYS))
    if unknown:
        raise ClassMapError(f"{path}: {unknown[0]}: unknown key; allowed: {', '.join(MAP_KEYS)}")
    name = raw.get("name", Path(path).stem)
    if not isinstance(name, str) or not name:
        raise ClassMapError(f"{path}: name: expected a non-empty string, got {name!r}")
    cmap = parse_class_map(raw.get("classes"), path, "classes", name)
    back = raw.get("from_ycor")
    if back is None:
        return cmap
    if not isinstance(back, dict) or set(back) != set(CLASS_NAMES):
        raise ClassMapError(
            f"{path}: from_ycor: expected a class of {name!r} for each of {', '.join(CLASS_NAMES)}"
        )
    ids = []
    for ycor, cls in back.items():
        if cls not in cmap.classes or cmap.to_ycor[cmap.classes.index(cls)] != CLASS_NAMES.index(ycor):
            raise ClassMapError(
                f"{path}: from_ycor.{ycor}: {cls!r} is not a class of {name!r} that maps back to {ycor}"
            )
        ids.append(cmap.classes.index(cls))
    by_ycor = dict(zip([CLASS_NAMES.index(y) for y in back], ids, strict=True))
    return dataclasses.replace(cmap, from_ycor=tuple(by_ycor[i] for i in range(NUM_CLASSES)))


def load_class_map(name_or_file: str | Path) -> ClassMap:
    """A shipped class map by name (:func:`list_class_maps`) or a class-map YAML file.

    Raises:
        ClassMapError: an unknown name, an unreadable or invalid file (naming the file and field).
    """
    text = str(name_or_file)
    path = Path(text) if text.endswith((".yaml", ".yml")) or "/" in text else class_map_dir() / f"{text}.yaml"
    if not path.is_file():
        raise ClassMapError(
            f"class map {text!r} is neither a shipped one ({', '.join(list_class_maps())}) nor a file"
        )
    stat = path.stat()
    return _read(str(path), stat.st_mtime_ns, stat.st_size)


def rugd_to_ycor() -> dict[str, int | None]:
    """RUGD class name -> YCOR id (None: ignore), from the shipped ``rugd`` map."""
    cmap = load_class_map("rugd")
    return {c: (None if y == UNKNOWN else y) for c, y in zip(cmap.classes, cmap.to_ycor, strict=True)}
