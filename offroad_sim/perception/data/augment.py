"""Offline training-set augmentation after the augmentation paper (its Table 1 and section 2.2).

The paper ("Impact of data augmentation on labelling confidence in deep learning terrain
traversability analysis for UGVs") expands each of its 169 images (376 x 672) into square 224 x 224
training crops:

* cropping: "partition the image into six squares in a deterministic manner" (169 -> 1,014 images);
* mirroring: a horizontally flipped copy of the original, cropped again (+1,014);
* HSV change: a colour-jittered copy, "adding a random amount of brightness, selected from a uniform
  distribution in the range [-0.3, 0.3], a random contrast scaling factor chosen from the uniform
  distribution [0.6, 1.4], and adding a random amount of saturation picked from the uniform
  distribution [-0.2, 0.2]", cropped again; with mirroring also a mirrored + jittered copy, so
  "cropping without mirroring, cropping with mirroring, cropping with HSV change, and cropping with
  mirroring and HSV change" give 4,056 images;
* Gaussian noise: "two different standard deviation levels: sigma = 0.01 and sigma = 0.1", each added
  "to the initial image" and cropped (+1,014 each: 5,070, or 6,084 with both).

So a preset multiplies the data set: every *variant* of the full image (original, mirror, hsv,
mirror_hsv, gn<sigma>) is cut into the six crops, and every crop is a training sample. Labels follow
the geometric changes (crop, mirror) only, never the photometric ones (HSV, noise).

Six squares: a 2 x 3 grid (rows x columns) for landscape images, 3 x 2 for portrait ones, of the
smallest square side that covers the image, ``s = max(ceil(W / 3), ceil(H / 2))`` (landscape), with
the outer squares flush with the borders and the others evenly spaced (neighbours overlap when the
image is not exactly 2 s x 3 s). For the paper's 376 x 672 images this gives s = 224: columns at
x = 0, 224, 448 and rows at y = 0, 152, i.e. 224 x 224 crops without resizing. Images with an aspect
ratio beyond 3:1 cannot be covered this way and are rejected. Each crop is resized to the target size
(bilinear for images, nearest for labels) when its side differs.

HSV change: the same operations, in the same order, as MATLAB's ``jitterColorHSV`` whose arguments the
paper's wording mirrors (hue is not jittered): convert to HSV (S, V in [0, 1]); S += saturation offset,
clip; V += brightness offset, clip; contrast: V = clip(mean(V) + (V - mean(V)) * factor), mean over
the whole image; back to RGB. Gaussian noise: x + N(0, sigma^2) per pixel and channel on the [0, 1]
image, clipped to [0, 1].

Cast shadows (ours, not the paper's; preset ``mirror_hsv_shadow``): the FCN paper's phantom brakes
come from shadows, and a segmenter trained on worlds whose shadows always come with their trees in
view learns "dark patch on the trail = obstacle" when a shadow's tree is out of view. The
``shadow`` variants darken 1-3 random shapes on the ground (bands across the image, as a canopy out
of view casts them, or blobs) by 35-75 %, a little bluer (shade is lit by the sky), with soft
edges; sky pixels stay lit. Labels do not change: a shadow changes no class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from offroad_sim.classes import SKY

CROPS_PER_IMAGE = 6
CROP_SIZE = 224
BRIGHTNESS_RANGE: tuple[float, float] = (-0.3, 0.3)
CONTRAST_RANGE: tuple[float, float] = (0.6, 1.4)
SATURATION_RANGE: tuple[float, float] = (-0.2, 0.2)


# --------------------------------------------------------------------------------------------------
# Single operations
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CropBox:
    """A square crop window.

    Attributes:
        top: first row (px).
        left: first column (px).
        size: side length (px).
    """

    top: int
    left: int
    size: int

    def cut(self, array: np.ndarray) -> np.ndarray:
        """The window of an H x W (x C) array (a view)."""
        return array[self.top : self.top + self.size, self.left : self.left + self.size]


def crop_boxes(height: int, width: int) -> tuple[CropBox, ...]:
    """The six deterministic squares covering an image, row-major (see the module docstring)."""
    rows, cols = (2, 3) if width >= height else (3, 2)
    side = max(math.ceil(width / cols), math.ceil(height / rows))
    if side > min(height, width):
        raise ValueError(f"a {height} x {width} image (aspect ratio > 3:1) cannot be covered by six squares")
    tops = [i * (height - side) // (rows - 1) for i in range(rows)]
    lefts = [j * (width - side) // (cols - 1) for j in range(cols)]
    return tuple(CropBox(top, left, side) for top in tops for left in lefts)


def mirror(array: np.ndarray) -> np.ndarray:
    """Horizontal mirror (left-right flip) of an H x W (x C) array, as a contiguous copy."""
    return np.ascontiguousarray(array[:, ::-1])


@dataclass(frozen=True)
class HsvJitter:
    """One draw of the paper's HSV change.

    Attributes:
        brightness: offset added to V (range [-0.3, 0.3]).
        contrast: factor scaling V about its image mean (range [0.6, 1.4]).
        saturation: offset added to S (range [-0.2, 0.2]).
    """

    brightness: float
    contrast: float
    saturation: float

    @classmethod
    def sample(cls, rng: np.random.Generator) -> HsvJitter:
        """Draws the three parameters uniformly from the paper's ranges."""
        return cls(
            brightness=float(rng.uniform(*BRIGHTNESS_RANGE)),
            contrast=float(rng.uniform(*CONTRAST_RANGE)),
            saturation=float(rng.uniform(*SATURATION_RANGE)),
        )

    def apply(self, image: np.ndarray) -> np.ndarray:
        """Jitters a float32 RGB image in [0, 1]; returns float32 in [0, 1]."""
        hsv = cv2.cvtColor(np.ascontiguousarray(image, dtype=np.float32), cv2.COLOR_RGB2HSV)
        s = np.clip(hsv[..., 1] + self.saturation, 0.0, 1.0)
        v = np.clip(hsv[..., 2] + self.brightness, 0.0, 1.0)
        mean_v = float(v.mean())
        v = np.clip(mean_v + (v - mean_v) * self.contrast, 0.0, 1.0)
        hsv[..., 1] = s
        hsv[..., 2] = v
        return np.clip(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), 0.0, 1.0)


def gaussian_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Adds N(0, sigma^2) noise to a float32 image in [0, 1]; result clipped to [0, 1]."""
    noise = rng.standard_normal(image.shape, dtype=np.float32) * np.float32(sigma)
    return np.clip(image + noise, 0.0, 1.0)


SHADOW_DARKNESS_RANGE: tuple[float, float] = (0.35, 0.75)  # share of the light a shadow takes away
SHADOW_SHAPES_RANGE: tuple[int, int] = (1, 3)  # shapes per image


def cast_shadows(image: np.ndarray, labels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Darkens 1-3 random bands or blobs on the ground of a float32 RGB image in [0, 1] (see the
    module notes); ``labels`` (class ids) keep the sky lit. Returns float32 in [0, 1]."""
    h, w = labels.shape
    ground_rows = np.flatnonzero((labels != SKY).any(axis=1))
    top = int(ground_rows[0]) if len(ground_rows) else h // 2
    mask = np.zeros((h, w), np.float32)
    for _ in range(int(rng.integers(SHADOW_SHAPES_RANGE[0], SHADOW_SHAPES_RANGE[1] + 1))):
        shape = np.zeros((h, w), np.uint8)
        if rng.random() < 0.6:  # a band across the image, thicker lower down (nearer)
            y = float(rng.uniform(top, h))
            depth = max(1.0, (y - top) / max(h - top, 1) * rng.uniform(0.08, 0.3) * h)
            tilt = float(rng.uniform(-0.15, 0.15)) * w
            pts = np.array([[0, y - tilt], [w, y + tilt], [w, y + tilt + depth], [0, y - tilt + depth]])
            cv2.fillPoly(shape, [np.round(pts).astype(np.int32)], 1)
        else:  # a blob (a tree's or bush's shadow whose caster is out of view)
            centre = (int(rng.uniform(0, w)), int(rng.uniform(top, h)))
            axes = (int(rng.uniform(0.04, 0.3) * w), int(rng.uniform(0.02, 0.12) * h) + 1)
            cv2.ellipse(shape, centre, axes, float(rng.uniform(-30, 30)), 0, 360, 1, -1)
        mask = np.maximum(mask, shape.astype(np.float32) * float(rng.uniform(*SHADOW_DARKNESS_RANGE)))
    blur = float(rng.uniform(0.0, 1.5))
    if blur > 0.3:
        mask = cv2.GaussianBlur(mask, (0, 0), blur)
    mask[labels == SKY] = 0.0
    tint = np.where(mask[..., None] > 0, np.array([1.0, 1.0, 1.08], np.float32), 1.0)  # shade: sky-lit
    return np.clip(image * (1.0 - mask[..., None]) * tint, 0.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------------------------------
# Presets (paper Table 1)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Variant:
    """One full-image variant that is then cut into the six squares.

    Attributes:
        name: ``original``, ``mirror``, ``hsv``, ``mirror_hsv`` or ``gn<sigma>``.
        mirrored: horizontally mirrored (labels mirrored too).
        hsv: HSV-changed (photometric: labels unchanged).
        sigma: Gaussian-noise standard deviation on [0, 1] images, or None (photometric).
        shadow: random cast shadows (:func:`cast_shadows`; photometric).
    """

    name: str
    mirrored: bool
    hsv: bool
    sigma: float | None
    shadow: bool = False


@dataclass(frozen=True)
class Preset:
    """One augmentation combination.

    Attributes:
        name: key in :data:`PRESETS`.
        label: the paper's column heading (Table 1).
        crop: cut every variant into the six squares (False only for ``none``).
        mirror: add the mirrored variant.
        hsv: add the HSV-changed variant (and, with ``mirror``, the mirrored + HSV-changed one).
        noise_sigmas: standard deviations of the Gaussian-noise variants (on [0, 1] images).
        shadow: add a cast-shadow variant (and, with ``mirror``, a mirrored one).
    """

    name: str
    label: str
    crop: bool
    mirror: bool
    hsv: bool
    noise_sigmas: tuple[float, ...]
    shadow: bool = False

    @property
    def variants(self) -> tuple[Variant, ...]:
        """The full-image variants, in generation order."""
        out = [Variant("original", mirrored=False, hsv=False, sigma=None)]
        if self.mirror:
            out.append(Variant("mirror", mirrored=True, hsv=False, sigma=None))
        if self.hsv:
            out.append(Variant("hsv", mirrored=False, hsv=True, sigma=None))
        if self.mirror and self.hsv:
            out.append(Variant("mirror_hsv", mirrored=True, hsv=True, sigma=None))
        out.extend(
            Variant(f"gn{sigma:g}", mirrored=False, hsv=False, sigma=sigma) for sigma in self.noise_sigmas
        )
        if self.shadow:
            out.append(Variant("shadow", mirrored=False, hsv=False, sigma=None, shadow=True))
        if self.shadow and self.mirror:
            out.append(Variant("mirror_shadow", mirrored=True, hsv=False, sigma=None, shadow=True))
        return tuple(out)

    @property
    def samples_per_image(self) -> int:
        """Training samples produced from one input image."""
        return len(self.variants) * (CROPS_PER_IMAGE if self.crop else 1)


PRESETS: dict[str, Preset] = {
    # Not a Table 1 column: the un-augmented data set ("Original dataset", Fig. 7 (a)); returns the
    # sample unchanged (no crop, no resize).
    "none": Preset("none", "Original dataset", crop=False, mirror=False, hsv=False, noise_sigmas=()),
    "crop": Preset("crop", "Cropping", crop=True, mirror=False, hsv=False, noise_sigmas=()),
    "crop_mirror_hsv": Preset(
        "crop_mirror_hsv", "Cropping + Mirroring + HSV", crop=True, mirror=True, hsv=True, noise_sigmas=()
    ),
    "crop_mirror_hsv_gn001": Preset(
        "crop_mirror_hsv_gn001",
        "Cropping + Mirroring + HSV + GN σ = 0.01",
        crop=True,
        mirror=True,
        hsv=True,
        noise_sigmas=(0.01,),
    ),
    "crop_mirror_hsv_gn01": Preset(
        "crop_mirror_hsv_gn01",
        "Cropping + Mirroring + HSV + GN σ = 0.1",
        crop=True,
        mirror=True,
        hsv=True,
        noise_sigmas=(0.1,),
    ),
    "crop_mirror_hsv_gn001_gn01": Preset(
        "crop_mirror_hsv_gn001_gn01",
        "Cropping + Mirroring + HSV + GN σ = 0.01 + GN σ = 0.1",
        crop=True,
        mirror=True,
        hsv=True,
        noise_sigmas=(0.01, 0.1),
    ),
    # Not a Table 1 column either: whole frames (no crop, so the model keeps the full view's context)
    # with the mirrored, HSV-changed and mirrored + HSV-changed variants (4 samples per frame).
    "mirror_hsv": Preset(
        "mirror_hsv", "Mirroring + HSV (whole frames)", crop=False, mirror=True, hsv=True, noise_sigmas=()
    ),
    "mirror_hsv_shadow": Preset(
        "mirror_hsv_shadow",
        "Mirroring + HSV + cast shadows (whole frames)",
        crop=False,
        mirror=True,
        hsv=True,
        noise_sigmas=(),
        shadow=True,
    ),  # fmt: skip
}

# The paper's five combinations, Table 1 columns 1-5 (6, 24, 30, 30 and 36 samples per image).
PAPER_PRESETS: tuple[str, ...] = (
    "crop",
    "crop_mirror_hsv",
    "crop_mirror_hsv_gn001",
    "crop_mirror_hsv_gn01",
    "crop_mirror_hsv_gn001_gn01",
)


def get_preset(name: str) -> Preset:
    """The preset called ``name``; ValueError listing the allowed names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown augmentation preset {name!r}; allowed: {', '.join(PRESETS)}") from None


# --------------------------------------------------------------------------------------------------
# Expansion of one sample
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class AugmentedSample:
    """One training sample produced by :func:`augment`.

    Attributes:
        image: H x W x 3, same dtype as the input image.
        labels: H x W uint8 class ids.
        variant: full-image variant it was cut from (``original``, ``mirror``, ``hsv``, ...).
        crop: index 0..5 of the square (row-major, see :func:`crop_boxes`), None when not cropped.
    """

    image: np.ndarray
    labels: np.ndarray
    variant: str
    crop: int | None


def _as_float(image: np.ndarray) -> np.ndarray:
    if image.dtype == np.uint8:
        return image.astype(np.float32) / np.float32(255.0)
    if image.dtype != np.float32:
        raise ValueError(f"image dtype must be uint8 or float32, got {image.dtype}")
    if image.size and (float(image.min()) < 0.0 or float(image.max()) > 1.0):
        raise ValueError("float32 images must lie in [0, 1]")
    return image


def _restore(image: np.ndarray, dtype: np.dtype) -> np.ndarray:
    if dtype == np.uint8:
        return np.clip(np.rint(image * np.float32(255.0)), 0, 255).astype(np.uint8)
    return np.array(image, dtype=np.float32, order="C")


def _crop_resized(image: np.ndarray, labels: np.ndarray, box: CropBox, size: int) -> tuple[np.ndarray, ...]:
    img = box.cut(image)
    lab = box.cut(labels)
    if box.size == size:
        return img, lab.copy()
    img = cv2.resize(np.ascontiguousarray(img), (size, size), interpolation=cv2.INTER_LINEAR)
    lab = cv2.resize(np.ascontiguousarray(lab), (size, size), interpolation=cv2.INTER_NEAREST_EXACT)
    return img, lab


def augment(
    image: np.ndarray,
    labels: np.ndarray,
    preset: str,
    rng: np.random.Generator,
    size: int = CROP_SIZE,
) -> list[AugmentedSample]:
    """Expands one sample into all samples of a preset (``preset.samples_per_image`` of them).

    Variants are generated in :attr:`Preset.variants` order from the full image (the photometric ones
    from the un-mirrored original, except ``mirror_hsv``), then, for the cropping presets, each is cut
    into the six squares and resized to ``size`` x ``size``. Random draws (one HSV draw per HSV
    variant, one noise field per noise variant) come from ``rng`` in that order, so a seeded
    generator gives identical output.

    Args:
        image: H x W x 3 RGB, uint8 or float32 in [0, 1].
        labels: H x W uint8 class ids.
        preset: a key of :data:`PRESETS`.
        rng: random generator.
        size: side of the output squares (px; the paper uses 224).

    Returns:
        Samples ordered by variant, then crop.
    """
    spec = get_preset(preset)
    image = np.asarray(image)
    labels = np.asarray(labels)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be H x W x 3, got shape {image.shape}")
    if labels.shape != image.shape[:2] or labels.dtype != np.uint8:
        raise ValueError(f"labels must be uint8 {image.shape[:2]}, got {labels.dtype} {labels.shape}")
    rgb = _as_float(image)

    boxes = crop_boxes(*labels.shape) if spec.crop else ()

    out: list[AugmentedSample] = []
    for variant in spec.variants:
        img = mirror(rgb) if variant.mirrored else rgb
        if variant.hsv:
            img = HsvJitter.sample(rng).apply(img)
        if variant.sigma is not None:
            img = gaussian_noise(img, variant.sigma, rng)
        lab = mirror(labels) if variant.mirrored else labels
        if variant.shadow:
            img = cast_shadows(img, lab, rng)
        if not spec.crop:
            out.append(AugmentedSample(_restore(img, image.dtype), lab.copy(), variant.name, None))
        for index, box in enumerate(boxes):
            img_c, lab_c = _crop_resized(img, lab, box, size)
            out.append(AugmentedSample(_restore(img_c, image.dtype), lab_c, variant.name, index))
    return out


@dataclass(frozen=True)
class Augmenter:
    """Deterministic per-sample expansion for a data set.

    Sample ``index`` draws from ``np.random.default_rng([seed, index])``, so its output depends only on
    (preset, seed, index), not on the order or the worker the data set is expanded in.

    Attributes:
        preset: a key of :data:`PRESETS`.
        seed: base seed.
        size: side of the output squares (px).
    """

    preset: str
    seed: int = 0
    size: int = CROP_SIZE

    def __post_init__(self) -> None:
        get_preset(self.preset)

    @property
    def samples_per_image(self) -> int:
        """Training samples produced from one input image."""
        return get_preset(self.preset).samples_per_image

    def expand(self, image: np.ndarray, labels: np.ndarray, index: int) -> list[AugmentedSample]:
        """All augmented samples of data-set sample ``index`` (see :func:`augment`)."""
        rng = np.random.default_rng([self.seed, index])
        return augment(image, labels, self.preset, rng, self.size)
