"""Label palettes, colour-to-class decoding and readers of colour-coded label data sets.

Bundled palettes: ``ycor`` (Yamaha-CMU Off-Road, Maturana et al. 2018) and ``rugd`` (Wigness et al.
2019), copied from the project's ``palettes.yaml`` so that no shared data folder is needed. Other
palettes load from a YAML file of the same schema: ``classes: [{id, name, rgb: [r, g, b]}, ...]``.

Two decoders turn an RGB label image into class ids:

* exact: each pixel's RGB must equal a palette colour; other colours become ``ignore_index`` and are
  counted. Use it for lossless PNG labels at their original size.
* HSV ranges, after the FCN paper's pre-processing (section 3.2: "We created individual masks for all
  classes corresponding to a particular range of HSV values ... and checked which mask generates the
  highest value for every pixel"): for labels saved as JPEG or resized, whose colours have drifted.
  See :func:`decode_hsv` for the ranges.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import yaml

from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write
from offroad_sim.perception.data.class_maps import rugd_to_ycor

IGNORE_INDEX = 255


class PaletteError(InputError):
    """A palette file or table is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class PaletteClass:
    """One class of a colour-coded label data set.

    Attributes:
        id: class id written to label maps (0..254; 255 is reserved for ignore).
        name: class name.
        rgb: colour of the class in the label images.
    """

    id: int
    name: str
    rgb: tuple[int, int, int]


@dataclass(frozen=True)
class Palette:
    """A data set's class table; ids, names and colours are unique.

    Attributes:
        name: palette name (e.g. ``ycor``).
        classes: the classes, in file order.
    """

    name: str
    classes: tuple[PaletteClass, ...]

    def __post_init__(self) -> None:
        if not self.classes:
            raise ValueError(f"palette {self.name!r} has no class")
        for field in ("id", "name", "rgb"):
            values = [getattr(c, field) for c in self.classes]
            dupes = sorted({str(v) for v in values if values.count(v) > 1})
            if dupes:
                raise ValueError(f"palette {self.name!r}: duplicate {field}: {', '.join(dupes)}")

    @property
    def ids(self) -> np.ndarray:
        """(K,) uint8 class ids."""
        return np.array([c.id for c in self.classes], dtype=np.uint8)

    @property
    def names(self) -> tuple[str, ...]:
        """Class names, in palette order."""
        return tuple(c.name for c in self.classes)

    @property
    def colors(self) -> np.ndarray:
        """(K, 3) uint8 RGB colours, in palette order."""
        return np.array([c.rgb for c in self.classes], dtype=np.uint8)


# Generated from shared/datasets/palettes.yaml: (id, name, rgb). YCOR id 3 keeps the data set's name
# "slippery_trail"; the simulator calls the same class "puddle" (offroad_sim.classes.PUDDLE).
_YCOR_CLASSES = (
    (0, "sky", (1, 88, 255)),
    (1, "rough_trail", (156, 76, 30)),
    (2, "smooth_trail", (178, 176, 153)),
    (3, "slippery_trail", (255, 0, 128)),
    (4, "traversable_grass", (128, 255, 0)),
    (5, "high_vegetation", (40, 80, 0)),
    (6, "low_vegetation", (0, 160, 0)),
    (7, "obstacle", (255, 0, 0)),
)
_RUGD_CLASSES = (
    (0, "void", (0, 0, 0)),
    (1, "dirt", (108, 64, 20)),
    (2, "sand", (255, 229, 204)),
    (3, "grass", (0, 102, 0)),
    (4, "tree", (0, 255, 0)),
    (5, "pole", (0, 153, 153)),
    (6, "water", (0, 128, 255)),
    (7, "sky", (0, 0, 255)),
    (8, "vehicle", (255, 255, 0)),
    (9, "container_generic_object", (255, 0, 127)),
    (10, "asphalt", (64, 64, 64)),
    (11, "gravel", (255, 128, 0)),
    (12, "building", (255, 0, 0)),
    (13, "mulch", (153, 76, 0)),
    (14, "rock_bed", (102, 102, 0)),
    (15, "log", (102, 0, 0)),
    (16, "bicycle", (0, 255, 128)),
    (17, "person", (204, 153, 255)),
    (18, "fence", (102, 0, 204)),
    (19, "bush", (255, 153, 204)),
    (20, "sign", (0, 102, 102)),
    (21, "rock", (153, 204, 255)),
    (22, "bridge", (102, 255, 255)),
    (23, "concrete", (101, 101, 11)),
    (24, "picnic_table", (114, 85, 47)),
)

BUNDLED_PALETTES: dict[str, Palette] = {
    name: Palette(name, tuple(PaletteClass(i, n, rgb) for i, n, rgb in table))
    for name, table in (("ycor", _YCOR_CLASSES), ("rugd", _RUGD_CLASSES))
}

# RUGD class -> YCOR/simulator class id (None: ignore), read from the shipped class map
# envs/class_maps/rugd.yaml, where the mapping choices are written down.
RUGD_TO_YCOR: dict[str, int | None] = rugd_to_ycor()


# --------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------


def _parse_class(entry: object, where: str) -> PaletteClass:
    if not isinstance(entry, Mapping):
        raise PaletteError(f"{where}: expected a mapping with id, name, rgb, got {entry!r}")
    for key in ("id", "name", "rgb"):
        if key not in entry:
            raise PaletteError(f"{where}.{key}: missing")
    cid, name, rgb = entry["id"], entry["name"], entry["rgb"]
    if isinstance(cid, bool) or not isinstance(cid, int) or not 0 <= cid < IGNORE_INDEX:
        raise PaletteError(f"{where}.id: expected an integer in 0..{IGNORE_INDEX - 1}, got {cid!r}")
    if not isinstance(name, str) or not name:
        raise PaletteError(f"{where}.name: expected a non-empty string, got {name!r}")
    if (
        not isinstance(rgb, Sequence)
        or isinstance(rgb, str)
        or len(rgb) != 3
        or any(isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 255 for v in rgb)
    ):
        raise PaletteError(f"{where}.rgb: expected 3 integers in 0..255, got {rgb!r}")
    return PaletteClass(cid, name, (int(rgb[0]), int(rgb[1]), int(rgb[2])))


def load_palette(source: str | Path, key: str | None = None) -> Palette:
    """A bundled palette by name (``ycor``, ``rugd``) or one read from a YAML file.

    Args:
        source: bundled name, or path to a YAML file whose top level (or ``key`` section) holds
            ``classes: [{id, name, rgb}]`` and optionally ``name``.
        key: top-level section of the file to read (e.g. ``rugd`` in a multi-palette file).

    Raises:
        FileNotFoundError: the file does not exist.
        PaletteError: malformed file; the message names the file and the field.
    """
    if isinstance(source, str) and key is None and source in BUNDLED_PALETTES:
        return BUNDLED_PALETTES[source]
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(
            f"palette file not found: {path} (bundled palettes: {', '.join(BUNDLED_PALETTES)})"
        )
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise PaletteError(f"{path}: invalid YAML: {exc}") from exc
    where = str(path)
    if key is not None:
        if not isinstance(data, Mapping) or key not in data:
            found = ", ".join(map(str, data)) if isinstance(data, Mapping) else "nothing"
            raise PaletteError(f"{path}: no section {key!r} (found: {found})")
        data = data[key]
        where = f"{path}: {key}"
    if not isinstance(data, Mapping) or "classes" not in data:
        raise PaletteError(f"{where}: missing field 'classes'")
    entries = data["classes"]
    if not isinstance(entries, list) or not entries:
        raise PaletteError(f"{where}: field 'classes' must be a non-empty list")
    classes = tuple(_parse_class(e, f"{where}: classes[{i}]") for i, e in enumerate(entries))
    name = data.get("name", key or path.stem)
    try:
        return Palette(str(name), classes)
    except ValueError as exc:
        raise PaletteError(f"{where}: {exc}") from exc


def class_lut(
    source: Palette, mapping: Mapping[str, int | None], ignore_index: int = IGNORE_INDEX
) -> np.ndarray:
    """Lookup table (256,) uint8 from ``source`` ids to target ids, by class name.

    Args:
        source: palette of the data set.
        mapping: every source class name -> target id, or None to ignore the class.
        ignore_index: target value for ignored classes, unknown ids and ``ignore_index`` itself.
    """
    missing = [n for n in source.names if n not in mapping]
    if missing:
        raise ValueError(f"class mapping for palette {source.name!r} lacks: {', '.join(missing)}")
    lut = np.full(256, ignore_index, dtype=np.uint8)
    for c in source.classes:
        target = mapping[c.name]
        lut[c.id] = ignore_index if target is None else target
    return lut


# --------------------------------------------------------------------------------------------------
# Decoding and encoding
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DecodeResult:
    """Class ids decoded from a colour label image.

    Attributes:
        ids: H x W uint8 palette ids; ``ignore_index`` where no class matched.
        unknown_pixels: number of pixels that matched no class.
    """

    ids: np.ndarray
    unknown_pixels: int


def _check_rgb(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 RGB image, got {rgb.dtype} {rgb.shape}")
    return rgb


def _check_ignore(palette: Palette, ignore_index: int) -> None:
    if ignore_index in palette.ids:
        raise ValueError(f"ignore_index {ignore_index} is a class id of palette {palette.name!r}")


def decode_rgb(rgb: np.ndarray, palette: Palette, ignore_index: int = IGNORE_INDEX) -> DecodeResult:
    """Exact colour lookup: each pixel's RGB must equal a palette colour, else ``ignore_index``."""
    rgb = _check_rgb(rgb)
    _check_ignore(palette, ignore_index)
    packed = (rgb[..., 0].astype(np.uint32) << 16) | (rgb[..., 1].astype(np.uint32) << 8) | rgb[..., 2]
    colors = palette.colors.astype(np.uint32)
    keys = (colors[:, 0] << 16) | (colors[:, 1] << 8) | colors[:, 2]
    order = np.argsort(keys)
    keys, ids = keys[order], palette.ids[order]
    pos = np.clip(np.searchsorted(keys, packed), 0, keys.size - 1)
    match = keys[pos] == packed
    out = np.where(match, ids[pos], np.uint8(ignore_index)).astype(np.uint8)
    return DecodeResult(out, int(match.size - np.count_nonzero(match)))


@dataclass(frozen=True)
class HsvTolerance:
    """Half-widths of the per-class HSV ranges of :func:`decode_hsv`.

    Attributes:
        hue_deg: hue half-width (degrees), applied to the chroma-weighted hue difference.
        saturation: saturation half-width (0..1 scale), applied to the value-weighted difference.
        value: value half-width (0..1 scale).
    """

    hue_deg: float = 20.0
    saturation: float = 0.3
    value: float = 0.3


DEFAULT_HSV_TOLERANCE = HsvTolerance()


def _hsv(rgb: np.ndarray) -> np.ndarray:
    """H (degrees 0..360), S, V (0..1) of a uint8 RGB array, float32."""
    return cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.float32) / np.float32(255.0), cv2.COLOR_RGB2HSV)


def decode_hsv(
    rgb: np.ndarray,
    palette: Palette,
    tolerance: HsvTolerance = DEFAULT_HSV_TOLERANCE,
    ignore_index: int = IGNORE_INDEX,
) -> DecodeResult:
    """HSV-range decoding with the argmax of per-class soft masks (FCN paper, section 3.2).

    For class k with palette colour (H_k, S_k, V_k) and a pixel (H, S, V), H in degrees, S and V in
    [0, 1], let

    * dH = circular hue difference * min(S V, S_k V_k) (hue counts only as far as both colours have
      chroma: it is undefined for greys such as YCOR smooth_trail or RUGD asphalt),
    * dS = |S - S_k| * max(V, V_k) (saturation is unstable near black, e.g. JPEG-compressed RUGD void),
    * dV = |V - V_k|.

    The class's range is the box dH < hue_deg, dS < saturation, dV < value (defaults 20 deg, 0.3, 0.3)
    and its soft mask is ``1 - max(dH / hue_deg, dS / saturation, dV / value)``: 1 at the palette
    colour, falling linearly to 0 at the box edge, 0 outside. Each pixel takes the class with the
    highest mask (ties: palette order); pixels inside no range become ``ignore_index``.

    Palettes with near-identical colours (RUGD rock_bed (102, 102, 0) vs concrete (101, 101, 11)) cannot
    be separated after lossy compression; decode those with :func:`decode_rgb` from lossless files.
    """
    rgb = _check_rgb(rgb)
    _check_ignore(palette, ignore_index)
    hsv = _hsv(rgb)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    best = np.zeros(h.shape, dtype=np.float32)
    out = np.full(h.shape, ignore_index, dtype=np.uint8)
    for cid, (hk, sk, vk) in zip(palette.ids, _hsv(palette.colors[None]).reshape(-1, 3), strict=True):
        dh = np.abs(h - hk)
        dh = np.minimum(dh, 360.0 - dh) * np.minimum(s * v, sk * vk)
        ds = np.abs(s - sk) * np.maximum(v, vk)
        dist = np.maximum(dh / tolerance.hue_deg, ds / tolerance.saturation)
        dist = np.maximum(dist, np.abs(v - vk) / tolerance.value)
        score = 1.0 - dist
        better = score > best
        best[better] = score[better]
        out[better] = cid
    return DecodeResult(out, int(np.count_nonzero(best <= 0.0)))


def colorize(
    ids: np.ndarray,
    palette: Palette,
    ignore_index: int = IGNORE_INDEX,
    ignore_color: tuple[int, int, int] = (0, 0, 0),
) -> np.ndarray:
    """Palette image (H x W x 3 uint8 RGB) of a label map; ``ignore_index`` pixels get ``ignore_color``.

    Raises:
        ValueError: ids that are neither palette ids nor ``ignore_index`` (listed).
    """
    ids = np.asarray(ids)
    if ids.ndim != 2 or ids.dtype != np.uint8:
        raise ValueError(f"expected an H x W uint8 label map, got {ids.dtype} {ids.shape}")
    known = np.zeros(256, dtype=bool)
    known[palette.ids] = True
    known[ignore_index] = True
    present = np.unique(ids)
    unknown = present[~known[present]]
    if unknown.size:
        raise ValueError(f"ids not in palette {palette.name!r}: {unknown[:10].tolist()}")
    lut = np.zeros((256, 3), dtype=np.uint8)
    lut[ignore_index] = ignore_color
    lut[palette.ids] = palette.colors
    return lut[ids]


def _write_atomic(path: Path, data: bytes) -> None:
    """Writes ``data`` to a temporary file next to ``path``, then renames it over ``path``."""
    atomic_write(path, lambda p: p.write_bytes(data))


def write_label_png(
    path: str | Path,
    ids: np.ndarray,
    palette: Palette,
    ignore_index: int = IGNORE_INDEX,
    ignore_color: tuple[int, int, int] = (0, 0, 0),
) -> Path:
    """Writes a label map as a colour-coded PNG atomically (temporary file + rename).

    Args:
        path: output ``.png`` file.
        ids: H x W uint8 palette ids.
        palette: colours to use.
        ignore_index: id written as ``ignore_color``.
        ignore_color: RGB of ignored pixels.
    """
    out = Path(path)
    bgr = cv2.cvtColor(colorize(ids, palette, ignore_index, ignore_color), cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise OSError(f"PNG encoding failed for {out}")
    _write_atomic(out, buf.tobytes())
    return out


# --------------------------------------------------------------------------------------------------
# Data set readers
# --------------------------------------------------------------------------------------------------


class LabeledSample(NamedTuple):
    """One decoded sample: ``rgb`` H x W x 3 uint8, ``labels`` H x W uint8 ids, ``sample_id``."""

    rgb: np.ndarray
    labels: np.ndarray
    sample_id: str


@dataclass(frozen=True)
class SampleFiles:
    """Files of one sample.

    Attributes:
        sample_id: identifier, unique in the data set (YCOR ``iid000123``, RUGD ``<scene>/<name>``).
        image: camera image file.
        labels: colour-coded label file.
    """

    sample_id: str
    image: Path
    labels: Path


def read_rgb(path: str | Path) -> np.ndarray:
    """Reads an image file as H x W x 3 uint8 RGB (alpha dropped)."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise OSError(f"cannot read image {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


@dataclass(frozen=True, eq=False)
class ColourLabelDataset:
    """A colour-coded label data set, read lazily; items are :class:`LabeledSample`.

    Attributes:
        files: the samples' files, in a stable (sorted) order.
        palette: colours of the label files.
        lut: (256,) uint8 map from palette ids to output ids (see :func:`class_lut`), or None to
            return palette ids.
        decode: ``exact`` (:func:`decode_rgb`) or ``hsv`` (:func:`decode_hsv`).
        tolerance: HSV ranges for ``hsv`` decoding.
        ignore_index: id of pixels matching no class (and of classes the lut ignores).
    """

    files: tuple[SampleFiles, ...]
    palette: Palette
    lut: np.ndarray | None = None
    decode: str = "exact"
    tolerance: HsvTolerance = DEFAULT_HSV_TOLERANCE
    ignore_index: int = IGNORE_INDEX

    def __post_init__(self) -> None:
        if self.decode not in ("exact", "hsv"):
            raise ValueError(f"decode must be 'exact' or 'hsv', got {self.decode!r}")

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, index: int) -> LabeledSample:
        files = self.files[index]
        rgb = read_rgb(files.image)
        colour = read_rgb(files.labels)
        if colour.shape != rgb.shape:
            raise ValueError(
                f"label size {colour.shape[:2]} of {files.labels} differs from image {rgb.shape[:2]} "
                f"of {files.image}"
            )
        if self.decode == "exact":
            ids = decode_rgb(colour, self.palette, self.ignore_index).ids
        else:
            ids = decode_hsv(colour, self.palette, self.tolerance, self.ignore_index).ids
        if self.lut is not None:
            ids = self.lut[ids]
        return LabeledSample(rgb, ids, files.sample_id)

    def __iter__(self) -> Iterator[LabeledSample]:
        for i in range(len(self.files)):
            yield self[i]


_YCOR_DIR = re.compile(r"iid\d{6}")


def ycor_dataset(root: str | Path, split: str, decode: str = "exact") -> ColourLabelDataset:
    """YCOR layout ``<root>/<split>/iid<6 digits>/{rgb.jpg | rgb.png, labels.png}``; YCOR ids 0..7.

    Args:
        root: data set folder (e.g. ``yamaha_v0``).
        split: ``train`` or ``valid`` (any sub-folder name).
        decode: ``exact`` or ``hsv`` (see :class:`ColourLabelDataset`).
    """
    split_dir = Path(root) / split
    if not split_dir.is_dir():
        raise FileNotFoundError(f"YCOR split folder not found: {split_dir}")
    files = []
    for sample_dir in sorted(p for p in split_dir.iterdir() if p.is_dir() and _YCOR_DIR.fullmatch(p.name)):
        image = next((sample_dir / n for n in ("rgb.jpg", "rgb.png") if (sample_dir / n).is_file()), None)
        labels = sample_dir / "labels.png"
        if image is None:
            raise FileNotFoundError(f"no rgb.jpg or rgb.png in {sample_dir}")
        if not labels.is_file():
            raise FileNotFoundError(f"label file missing: {labels}")
        files.append(SampleFiles(sample_dir.name, image, labels))
    if not files:
        raise FileNotFoundError(f"no iid<6 digits> sample folder in {split_dir}")
    return ColourLabelDataset(tuple(files), BUNDLED_PALETTES["ycor"], decode=decode)


RUGD_FRAMES = "RUGD_frames-with-annotations"
RUGD_ANNOTATIONS = "RUGD_annotations"


def rugd_dataset(
    root: str | Path,
    mapping: Mapping[str, int | None] | None = RUGD_TO_YCOR,
    decode: str = "exact",
) -> ColourLabelDataset:
    """RUGD layout ``RUGD_frames-with-annotations/<scene>/<name>.png`` + ``RUGD_annotations/<scene>/<name>.png``.

    Args:
        root: folder holding the two RUGD folders.
        mapping: RUGD class name -> output id (default: the 8 YCOR classes, :data:`RUGD_TO_YCOR`), or
            None to return RUGD ids 0..24.
        decode: ``exact`` or ``hsv`` (see :class:`ColourLabelDataset`).
    """
    frames_dir = Path(root) / RUGD_FRAMES
    labels_dir = Path(root) / RUGD_ANNOTATIONS
    for folder in (frames_dir, labels_dir):
        if not folder.is_dir():
            raise FileNotFoundError(f"RUGD folder not found: {folder}")
    files = []
    for scene in sorted(p for p in frames_dir.iterdir() if p.is_dir()):
        for frame in sorted(scene.glob("*.png")):
            labels = labels_dir / scene.name / frame.name
            if not labels.is_file():
                raise FileNotFoundError(f"annotation missing for {frame}: {labels}")
            files.append(SampleFiles(f"{scene.name}/{frame.stem}", frame, labels))
    if not files:
        raise FileNotFoundError(f"no <scene>/<name>.png frame in {frames_dir}")
    palette = BUNDLED_PALETTES["rugd"]
    lut = None if mapping is None else class_lut(palette, mapping)
    return ColourLabelDataset(tuple(files), palette, lut=lut, decode=decode)
