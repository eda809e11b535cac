"""A perception error model: a segmenter's mistakes, fitted in closed loop, applied to ground truth.

A policy trained on a network's labels pays the network's forward pass at every step. An error
model stands in for the network: it turns the simulator's exact labels into the labels and
confidence the network would give, at a small part of the cost. It holds, per image row band
(:data:`BANDS` equal bands, top first: on the mounted camera a row is a range on flat ground),
distance to the nearest class boundary and the class across it (:class:`Cells`,
:func:`boundary_fields`: a network errs most on the rims of objects and regions, and mostly takes a
rim pixel for its neighbour) and true class:

* ``confusion[r, d, n, c, k]``: P(predicted class k | true class c, band r, distance bin d,
  neighbour class n);
* ``confidence[r, d, n, c, e, b]``: P(max softmax probability in bin b of :data:`CONFIDENCE_EDGES`
  | the same cell, e = 0 correct, 1 wrong);
* ``sigma_px``: the network errs in blobs, not pixel by pixel. Each frame's draws come from a
  Gaussian random field (white noise blurred with a Gaussian of this standard deviation, in pixels
  of the fitted width, scaled to unit variance); at a pixel with field value ``z`` and
  ``u = Phi(z)`` (uniform), the pixel keeps its class if ``u < P(correct)``, else it takes the
  wrong class whose cumulative share ``u`` falls in. Each pixel's marginal is the fitted confusion
  exactly, and neighbours with similar fields make the same mistake;
* ``rho``: the field's correlation from one frame to the next (an AR(1) process on the white
  noise), so mistakes persist over frames as the network's do.

A second, independent field of the same ``sigma_px`` and ``rho`` draws the confidence. Both
``sigma_px`` and ``rho`` are fitted by simulation to the network's measured error persistence (see
:func:`fit_error_model`). :class:`ErrorModelSegmenter` applies a model; ``--perception
oracle+errors`` is the shipped segmenter's model, ``--perception FILE.json`` any fitted one
(``offroad-sim fit-errors``).

What it does not model: errors that follow the scene's content beyond class, row and boundary
distance and neighbour (a shadow's edge, a texture), and the camera effects' frame-to-frame
changes; see ``held_out`` in the file for how close a fitted model comes on frames it was not
fitted on. Files of version 1 (offroad-sim 0.2.2) have neither distance nor neighbour (one cell per
band and class, :data:`CELLS_V1`) and load and drive as they did.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.special import ndtr

from offroad_sim.classes import CLASS_NAMES, NUM_CLASSES, OBSTACLE
from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write, jsonable
from offroad_sim.perception.runtime.segmenter import RuntimeSegmentation

FORMAT = "offroad-sim-error-model"
ERROR_MODEL_FILE = "error_model.json"  # the shipped one, beside the default segmenter
# the fields that change the labels a model gives (its stack identity); source, fit and held_out do not
DRIVING_FIELDS = ("format", "version", "classes", "bands", "confidence_edges", "width_px", "height_px",
                  "sigma_px", "coarse_sigma_px", "coarse_weight", "rho", "edge_px", "neighbour_classes", "confusion",
                  "confidence")  # fmt: skip
VERSION = 2  # 2: boundary distance and neighbour cells (2026-12-24); 1: bands and classes only (0.2.2)
READ_VERSIONS = (1, 2)
BANDS = 8  # image row bands (top first)
# upper edges of the distance-to-boundary bins [px at the fitted width, chessboard]: on a boundary,
# 1 px, 2-3 px, 4-7 px and 8 px or more away
EDGE_PX = (0.5, 1.5, 3.5, 7.5)
# max-softmax bins: fine near 1, where the pilot's confidence gate (0.95) and the paper's 99.7 % are
CONFIDENCE_EDGES = np.array(
    [0.0, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.93, 0.95, 0.97, 0.98, 0.99, 0.995, 0.997, 0.999, 1.0]
)
_EDGES_LO = CONFIDENCE_EDGES[:-1].astype(np.float32)
_EDGES_WIDTH = np.diff(CONFIDENCE_EDGES).astype(np.float32)
SPATIAL_LAGS = (1, 2, 4, 8)  # [px at the fitted width] of the error-persistence statistic
SIGMA_GRID = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0)  # [px] candidates of the fine scale
COARSE_GRID = (8.0, 16.0, 32.0)  # [px] candidates of the coarse scale
COARSE_WEIGHT_GRID = (0.0, 0.25, 0.5, 0.75)  # candidates of the coarse scale's share of the variance
COARSE_STEP_SIGMA = 4.0  # a blur this wide [px] or wider runs at a lower resolution
RHO_GRID = (0.0, 0.3, 0.5, 0.7, 0.8, 0.85, 0.9, 0.95, 0.98)  # candidates of the fit
PRIOR_PIXELS = 50.0  # pseudo-count pulling a sparse band's confusion row to the class's all-band row
SEED_SALT = 0x5E6E  # separates the model's random stream from the sensor's on the same seed


class ErrorModelError(InputError):
    """A bad error model file (the message names the file and field)."""


@dataclass(frozen=True)
class Cells:
    """How a table groups pixels beside their row band and true class.

    Attributes:
        edge_px: upper edges of the distance-to-boundary bins [px at the fitted width, chessboard]
            (empty: one bin); D = len + 1 bins.
        neighbours: one cell per class across the nearest boundary (N = C), else one (N = 1).
    """

    edge_px: tuple[float, ...] = EDGE_PX
    neighbours: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "edge_px", tuple(float(e) for e in self.edge_px))

    @property
    def lead(self) -> tuple[int, int, int]:
        """The tables' leading shape (BANDS, D, N)."""
        return (BANDS, len(self.edge_px) + 1, NUM_CLASSES if self.neighbours else 1)

    def index(self, labels: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """(H, W) int64 table row of each pixel, ``((band * D + d) * N + n) * C + true class``, on
        distances times ``scale`` (the fitted width over this frame's)."""
        labels = labels.astype(np.int64, copy=False)
        _, d_bins, n_bins = self.lead
        cell = _bands(labels.shape) * d_bins
        if d_bins == n_bins == 1:
            return cell * NUM_CLASSES + labels
        distance, neighbour = boundary_fields(labels)
        if d_bins > 1:
            cell = cell + np.searchsorted(np.asarray(self.edge_px, np.float32), distance * np.float32(scale))
        return (cell * n_bins + (neighbour if n_bins > 1 else 0)) * NUM_CLASSES + labels


CELLS_V1 = Cells((), False)  # a version-1 file's: one cell per band and class
# fit-errors --cells: band and class only (version 1's), with distance bins, with neighbours too
CELL_LAYOUTS = {"bands": CELLS_V1, "distance": Cells(EDGE_PX, False), "neighbour": Cells()}


@dataclass(frozen=True, eq=False)
class ErrorModel:
    """A fitted perception error model (see the module docstring).

    Attributes:
        confusion: (BANDS, D, N, C, C) P(predicted k | true c in cell (r, d, n)) of ``cells``; rows
            sum to 1 (a (BANDS, C, C) table is taken as one cell per band and class).
        confidence: (BANDS, D, N, C, 2, len(CONFIDENCE_EDGES) - 1) P(confidence bin | true c in the
            cell, correct / wrong); rows sum to 1.
        sigma_px: spatial correlation of the fields' fine scale [px at ``width_px``] (0: independent
            pixels).
        rho: frame-to-frame correlation of the fields, in [0, 1).
        width_px, height_px: the camera size it was fitted at [px].
        coarse_sigma_px: the coarse scale [px at ``width_px``] (large regions taken for another
            class together, a shadow's whole area).
        coarse_weight: the coarse scale's share of the fields' variance, in [0, 1).
        source: what it was fitted on (perception, rig, scenarios, seeds, frames, pixels, version).
        fit: the fit's measured statistics and the candidates' distances.
        held_out: the check on frames it was not fitted on (None before it).
        cells: the tables' cells (:data:`CELLS_V1`: a version-1 model's).
    """

    confusion: np.ndarray
    confidence: np.ndarray
    sigma_px: float
    rho: float
    width_px: int
    height_px: int
    coarse_sigma_px: float = 0.0
    coarse_weight: float = 0.0
    source: dict[str, Any] = field(default_factory=dict)
    fit: dict[str, Any] = field(default_factory=dict)
    held_out: dict[str, Any] | None = None
    cells: Cells = CELLS_V1

    def __post_init__(self) -> None:
        for name, ndim in (("confusion", 3), ("confidence", 4)):
            table = np.asarray(getattr(self, name))
            if table.ndim == ndim:  # one cell per band and class
                object.__setattr__(self, name, table[:, None, None])
        if self.confusion.shape[:3] != self.cells.lead:
            raise ValueError(
                f"confusion's cells {self.confusion.shape[:3]} are not {self.cells}'s {self.cells.lead}"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "classes": NUM_CLASSES,
            "bands": BANDS,
            "confidence_edges": CONFIDENCE_EDGES.tolist(),
            "width_px": self.width_px,
            "height_px": self.height_px,
            "sigma_px": self.sigma_px,
            "coarse_sigma_px": self.coarse_sigma_px,
            "coarse_weight": self.coarse_weight,
            "rho": self.rho,
            "edge_px": list(self.cells.edge_px),
            "neighbour_classes": self.cells.neighbours,
            "confusion": np.round(self.confusion, 7).tolist(),
            "confidence": np.round(self.confidence, 7).tolist(),
            "source": self.source,
            "fit": self.fit,
            "held_out": self.held_out,
        }

    def with_held_out(self, held_out: dict[str, Any]) -> ErrorModel:
        return dataclasses.replace(self, held_out=held_out)


TABLES = ("confusion", "confidence")


def save_error_model(model: ErrorModel, path: str | Path) -> Path:
    """Writes ``model`` as JSON (atomically; see :func:`error_model_json`)."""
    text = error_model_json(model.to_dict())
    return atomic_write(path, lambda p: p.write_text(text))


def error_model_json(doc: dict[str, Any]) -> str:
    """An error model file's text: indented JSON with each innermost row of the tables on one line
    (a version-2 table has some 100,000 numbers)."""

    def rows(a: list, depth: int) -> str:
        if not a or not isinstance(a[0], list):
            return json.dumps(a)
        pad = "  " * (depth + 1)
        return "[\n" + ",\n".join(pad + rows(x, depth + 1) for x in a) + "\n" + "  " * depth + "]"

    text = json.dumps(jsonable({**doc, **{k: f"@{k}@" for k in TABLES}}), indent=2)
    for k in TABLES:
        text = text.replace(f'"@{k}@"', rows(doc[k], 1))
    return text + "\n"


def load_error_model(path: str | Path) -> ErrorModel:
    """Reads and checks an error model file.

    Raises:
        ErrorModelError: not found, not JSON, another format or version, or a field of the wrong
            shape or range (naming the file and field).
    """
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise ErrorModelError(f"{path}: error model file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ErrorModelError(f"{path}: not a JSON error model ({exc})") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise ErrorModelError(f"{path}: format: expected {FORMAT!r} (written by offroad-sim fit-errors)")
    version = raw.get("version")
    if isinstance(version, bool) or version not in READ_VERSIONS:
        raise ErrorModelError(f"{path}: version: expected one of {list(READ_VERSIONS)}, got {version!r}")
    expect = {"classes": NUM_CLASSES, "bands": BANDS}
    for key, want in expect.items():
        if raw.get(key) != want:
            raise ErrorModelError(f"{path}: {key}: expected {want}, got {raw.get(key)!r}")
    if raw.get("confidence_edges") != CONFIDENCE_EDGES.tolist():
        raise ErrorModelError(f"{path}: confidence_edges: expected {CONFIDENCE_EDGES.tolist()}")
    edge_px = raw.get("edge_px", []) if version >= 2 else []
    neighbours = raw.get("neighbour_classes", False) if version >= 2 else False
    if not isinstance(neighbours, bool):
        raise ErrorModelError(f"{path}: neighbour_classes: expected true or false, got {neighbours!r}")
    if (not isinstance(edge_px, list) or len(edge_px) > 8
            or not all(isinstance(e, (int, float)) and not isinstance(e, bool) and e > 0 for e in edge_px)
            or any(b <= a for a, b in zip(edge_px, edge_px[1:], strict=False))):  # fmt: skip
        raise ErrorModelError(
            f"{path}: edge_px: expected at most 8 increasing positive numbers, got {edge_px!r}"
        )
    bins = len(CONFIDENCE_EDGES) - 1
    cells = Cells(tuple(edge_px), neighbours)
    lead = cells.lead if version >= 2 else (BANDS,)
    arrays = {}
    for key, shape in (("confusion", (*lead, NUM_CLASSES, NUM_CLASSES)),
                       ("confidence", (*lead, NUM_CLASSES, 2, bins))):  # fmt: skip
        try:
            a = np.asarray(raw.get(key), dtype=np.float64)
        except (TypeError, ValueError):
            a = np.zeros(0)
        if a.shape != shape or not np.isfinite(a).all() or (a < 0).any():
            raise ErrorModelError(f"{path}: {key}: expected non-negative numbers of shape {list(shape)}")
        if not np.allclose(a.sum(axis=-1), 1.0, atol=1e-4):
            raise ErrorModelError(f"{path}: {key}: every row must sum to 1")
        arrays[key] = a / a.sum(axis=-1, keepdims=True)
    for key, lo, hi in (("sigma_px", 0.0, 64.0), ("coarse_sigma_px", 0.0, 256.0), ("coarse_weight", 0.0, 0.999),
                        ("rho", 0.0, 0.999)):  # fmt: skip
        v = raw.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
            raise ErrorModelError(f"{path}: {key}: expected a number in [{lo}, {hi}], got {v!r}")
    for key in ("width_px", "height_px"):
        v = raw.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 1024:
            raise ErrorModelError(f"{path}: {key}: expected a whole number in [16, 1024], got {v!r}")
    return ErrorModel(arrays["confusion"], arrays["confidence"], float(raw["sigma_px"]), float(raw["rho"]),
                      raw["width_px"], raw["height_px"], float(raw["coarse_sigma_px"]), float(raw["coarse_weight"]),
                      raw.get("source") or {}, raw.get("fit") or {}, raw.get("held_out"), cells)  # fmt: skip


# --------------------------------------------------------------------------- applying a model


def band_index(height: int) -> np.ndarray:
    """(height,) the row band of each image row (top band 0)."""
    return np.minimum(np.arange(height) * BANDS // height, BANDS - 1)


@functools.lru_cache(maxsize=8)
def _bands(shape: tuple[int, int]) -> np.ndarray:
    """(H, W) the row band of each pixel (read-only, cached)."""
    out = np.ascontiguousarray(np.broadcast_to(band_index(shape[0])[:, None], shape))
    out.setflags(write=False)
    return out


def boundary_fields(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 distance [px, chessboard] of each pixel to the nearest class boundary (0 on
    one: a pixel with a 4-neighbour of another class, on either side) and (H, W) int64 the class
    across that boundary; in a frame of one class, a large distance and the pixel's own class."""
    labels = labels.astype(np.int64, copy=False)
    edge = np.zeros(labels.shape, bool)
    other = labels.copy()  # on a boundary pixel: the class of a 4-neighbour unlike it
    for axis in (1, 0):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        first, second = labels[tuple(a)], labels[tuple(b)]
        differ = first != second
        edge[tuple(a)] |= differ
        edge[tuple(b)] |= differ
        other[tuple(a)] = np.where(differ, second, other[tuple(a)])
        other[tuple(b)] = np.where(differ, first, other[tuple(b)])
    if not edge.any():
        return np.full(labels.shape, 1e6, np.float32), labels
    distance, nearest = cv2.distanceTransformWithLabels(
        np.where(edge, 0, 255).astype(np.uint8), cv2.DIST_C, 3, labelType=cv2.DIST_LABEL_PIXEL
    )
    # the labels number the boundary pixels in raster order from 1
    at = np.flatnonzero(edge.ravel())[nearest.ravel() - 1].reshape(labels.shape)
    across = labels.ravel()[at]
    return distance, np.where(across != labels, across, other.ravel()[at])


class _Scale:
    """AR(1) white noise blurred by a Gaussian of std ``sigma`` [px]: (2, H, W) unit-variance
    fields. A wide blur runs at a lower resolution (``sigma`` / :data:`COARSE_STEP_SIGMA` times
    fewer pixels a side) and is resized up bilinearly: the same field at a fraction of the cost."""

    def __init__(self, height: int, width: int, sigma: float, rho: float, rng: np.random.Generator) -> None:
        self.h, self.w, self.rho, self.rng = height, width, rho, rng
        self.step = max(1, int(sigma // COARSE_STEP_SIGMA))
        self.sigma = sigma / self.step
        self.lh, self.lw = -(-height // self.step) + 1, -(-width // self.step) + 1
        self.pad = int(math.ceil(3.0 * self.sigma)) if self.sigma > 0 else 0
        if self.sigma > 0:
            k = cv2.getGaussianKernel(2 * self.pad + 1, self.sigma).astype(np.float32)
            self.kernel = k
            self.norm = np.float32(np.sum(k.astype(np.float64) ** 2))  # std of the 2-D blur: sum k^2
        self.noise: np.ndarray | None = None

    def next(self) -> np.ndarray:
        shape = (2, self.lh + 2 * self.pad, self.lw + 2 * self.pad)
        fresh = self.rng.standard_normal(shape, dtype=np.float32)
        if self.noise is None or self.rho == 0.0:
            self.noise = fresh
        else:
            self.noise = np.float32(self.rho) * self.noise + np.float32(math.sqrt(1.0 - self.rho**2)) * fresh
        if self.sigma <= 0:
            return self.noise[:, : self.h, : self.w]
        p = self.pad
        out = np.empty((2, self.h, self.w), np.float32)
        for i in range(2):
            low = cv2.sepFilter2D(self.noise[i], -1, self.kernel, self.kernel, borderType=cv2.BORDER_CONSTANT)
            low = low[p : p + self.lh, p : p + self.lw] / self.norm
            if self.step == 1:
                out[i] = low[: self.h, : self.w]
            else:
                size = ((self.lw - 1) * self.step, (self.lh - 1) * self.step)
                out[i] = cv2.resize(low, size, interpolation=cv2.INTER_LINEAR)[: self.h, : self.w]
        return out


class _Field:
    """Two independent (2, H, W) standard-normal fields per frame: a fine and a coarse scale mixed
    with weights ``1 - coarse_weight`` and ``coarse_weight`` of the variance."""

    def __init__(self, height: int, width: int, model: ErrorModel, rng: np.random.Generator) -> None:
        scale = width / model.width_px
        self.parts = [
            (_Scale(height, width, model.sigma_px * scale, model.rho, rng), 1.0 - model.coarse_weight)
        ]
        self.shape = (height, width)
        if model.coarse_weight > 0:
            self.parts.append(
                (_Scale(height, width, model.coarse_sigma_px * scale, model.rho, rng), model.coarse_weight)
            )

    def next(self) -> np.ndarray:
        if len(self.parts) == 1:
            return self.parts[0][0].next()
        return sum(np.float32(math.sqrt(w)) * part.next() for part, w in self.parts)


class ErrorModelSegmenter:
    """Segments by corrupting the ground truth with an :class:`ErrorModel`.

    It reads the frame's ground-truth labels (``truth()`` for :meth:`predict`, or the labels handed
    to :meth:`predict_truth`), never its colour. Its random stream starts afresh at
    :meth:`start_episode` (the drivers call it at each episode with the world seed), so the same world
    and seed give the same labels.

    Args:
        model: the error model.
        truth: returns the current frame's ground-truth labels (None: only ``predict_truth``).
        name: the perception value it was made from.
    """

    reads_truth = True

    def __init__(
        self, model: ErrorModel, truth: Callable[[], np.ndarray] | None = None, name: str = "errors"
    ) -> None:
        self.model, self._truth, self.name = model, truth, name
        confusion = model.confusion.reshape(-1, NUM_CLASSES, NUM_CLASSES)  # one table per cell
        order = np.empty(confusion.shape, np.int64)
        cum = np.empty(confusion.shape, np.float32)
        for r in range(len(confusion)):
            for c in range(NUM_CLASSES):  # the true class first, then the wrong classes
                o = np.array([c, *[k for k in range(NUM_CLASSES) if k != c]])
                order[r, c] = o
                cum[r, c] = np.cumsum(confusion[r, c, o])
        cum[..., -1] = 1.0 + 1e-6  # every draw lands in a slot
        bins = len(CONFIDENCE_EDGES) - 1
        # flat tables, indexed by Cells.index [* 2 + wrong] [* K + slot or bin]
        self._order = order.astype(np.uint8).reshape(-1)
        self._cum = cum.reshape(-1, NUM_CLASSES)
        ccum = np.cumsum(model.confidence, axis=-1).astype(np.float32)
        ccum[..., -1] = 1.0 + 1e-6
        self._conf_cum = ccum.reshape(-1, bins)
        self._conf_p = model.confidence.astype(np.float32).reshape(-1)
        self._field: _Field | None = None
        self.start_episode(0)

    def start_episode(self, seed: int | Sequence[int]) -> None:
        """A new episode: a fresh random stream from ``seed`` (an int or a sequence of ints)."""
        key = [int(s) for s in (seed if isinstance(seed, (list, tuple)) else [seed])]
        self._rng = np.random.default_rng([*key, SEED_SALT])
        self._field = None

    def predict(self, rgb: np.ndarray) -> RuntimeSegmentation:
        if self._truth is None:
            raise ValueError("ErrorModelSegmenter.predict needs a truth() source; use predict_truth(labels)")
        labels = self._truth()
        if labels.shape != rgb.shape[:2]:
            raise ValueError(f"ground-truth labels {labels.shape} do not match the frame {rgb.shape[:2]}")
        return self.predict_truth(labels)

    def predict_truth(self, labels: np.ndarray) -> RuntimeSegmentation:
        """The modelled segmentation of a frame with ground-truth ``labels`` (H, W) class ids."""
        if self._field is None or self._field.shape != labels.shape:
            self._field = _Field(*labels.shape, self.model, self._rng)
        u = ndtr(self._field.next())  # float32 in, float32 out
        return self.apply(labels, u[0], u[1])

    def apply(self, labels: np.ndarray, u_class: np.ndarray, u_conf: np.ndarray) -> RuntimeSegmentation:
        """Labels and confidence of true ``labels`` for uniform draws ``u_class``, ``u_conf`` (H, W)."""
        idx = self.model.cells.index(labels, self.model.width_px / labels.shape[1])
        cum = np.take(self._cum, idx, axis=0)  # (H, W, C)
        slot = np.minimum((u_class[..., None] >= cum).sum(axis=-1, dtype=np.int64), NUM_CLASSES - 1)
        pred = np.take(self._order, idx * NUM_CLASSES + slot)
        row = idx * 2 + (slot > 0)  # (cell, class, wrong)
        ccum = np.take(self._conf_cum, row, axis=0)  # (H, W, B)
        bins = len(CONFIDENCE_EDGES) - 1
        b = np.minimum((u_conf[..., None] >= ccum).sum(axis=-1, dtype=np.int64), bins - 1)
        at = row * bins + b
        p = np.take(self._conf_p, at)
        frac = np.clip((u_conf - (np.take(self._conf_cum, at) - p)) / np.maximum(p, 1e-9), 0.0, 1.0)
        lo, width = np.take(_EDGES_LO, b), np.take(_EDGES_WIDTH, b)
        conf = np.maximum(lo + frac * width, np.float32(1.0 / NUM_CLASSES))
        return RuntimeSegmentation(labels=pred, max_probability=conf)


# --------------------------------------------------------------------------- fitting


class ErrorStats:
    """Counts of a segmenter's mistakes on frames with ground truth, added frame by frame in the
    order they were seen (consecutive frames of one episode give the temporal statistic), and a
    sample of the ground-truth frames the fit simulates on.

    Args:
        keep_every: keep every this many-th frame (with its predecessor) for the simulation.
        cells: the tables' cells (:class:`Cells`: distance and neighbour by default).
    """

    def __init__(self, keep_every: int = 5, cells: Cells = Cells()) -> None:  # noqa: B008 (frozen)
        bins = len(CONFIDENCE_EDGES) - 1
        self.cells = cells
        self.confusion = np.zeros((*cells.lead, NUM_CLASSES, NUM_CLASSES), np.int64)
        self.confidence = np.zeros((*cells.lead, NUM_CLASSES, 2, bins), np.int64)
        self.spatial = np.zeros((len(SPATIAL_LAGS), 2), np.int64)  # (pairs with the first wrong, both wrong)
        self.temporal = np.zeros(2, np.int64)
        self.frames = 0
        self.keep_every = keep_every
        self.kept: list[tuple[np.ndarray | None, np.ndarray]] = []  # (previous truth or None, truth)
        self.shape: tuple[int, int] | None = None
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def new_episode(self) -> None:
        self._prev = None

    @classmethod
    def combined(cls, parts: Iterable[ErrorStats]) -> ErrorStats:
        """One statistics object of several (episodes', of the same cells)."""
        parts = list(parts)
        out = cls(cells=parts[0].cells if parts else Cells())
        for part in parts:
            out.merge(part)
        return out

    def coarsened(self, cells: Cells) -> ErrorStats:
        """These counts summed into the coarser ``cells`` (one distance bin or one neighbour cell
        where ``cells`` has them; its distance bins, if any, must be these), sharing the kept frames."""
        if (
            len(cells.edge_px) > 0
            and cells.edge_px != self.cells.edge_px
            or cells.neighbours > self.cells.neighbours
        ):
            raise ValueError(f"cells {cells} are not a coarsening of {self.cells}")
        out = copy.copy(self)
        out.cells = cells
        axes = tuple(a for a, keep in ((1, len(cells.edge_px) > 0), (2, cells.neighbours)) if not keep)
        out.confusion = self.confusion.sum(axis=axes, keepdims=True)
        out.confidence = self.confidence.sum(axis=axes, keepdims=True)
        return out

    def class_confusion(self) -> np.ndarray:
        """(C, C) counts of (true, predicted) over every cell."""
        return self.confusion.sum(axis=(0, 1, 2))

    def merge(self, other: ErrorStats) -> None:
        """Adds the counts and kept frames of ``other`` (another episode's)."""
        if other.shape is not None and self.shape is not None and other.shape != self.shape:
            raise ValueError(f"frames of {other.shape} and {self.shape} in one fit")
        if other.cells != self.cells:
            raise ValueError(f"cells {other.cells} and {self.cells} in one fit")
        self.shape = self.shape or other.shape
        self.confusion += other.confusion
        self.confidence += other.confidence
        self.spatial += other.spatial
        self.temporal += other.temporal
        self.frames += other.frames
        self.kept.extend(other.kept)

    def add(self, truth: np.ndarray, pred: np.ndarray, confidence: np.ndarray) -> None:
        """One frame: ground truth, predicted labels (H, W) and max-softmax confidence (H, W)."""
        if self.shape is None:
            self.shape = truth.shape
        elif truth.shape != self.shape:
            raise ValueError(f"frames of {truth.shape} and {self.shape} in one fit")
        t, p = truth.astype(np.int64), pred.astype(np.int64)
        cell = self.cells.index(t).ravel()
        self.confusion += np.bincount(cell * NUM_CLASSES + p.ravel(),
                                      minlength=self.confusion.size).reshape(self.confusion.shape)  # fmt: skip
        wrong = t != p
        bins = len(CONFIDENCE_EDGES) - 1
        b = np.clip(np.searchsorted(CONFIDENCE_EDGES, confidence.ravel(), side="right") - 1, 0, bins - 1)
        at = (cell * 2 + wrong.ravel()) * bins + b
        self.confidence += np.bincount(at, minlength=self.confidence.size).reshape(self.confidence.shape)
        self.spatial += persistence(t, wrong)
        if self._prev is not None:
            self.temporal += temporal_persistence(self._prev[0], self._prev[1], t, wrong)
        if self.frames % self.keep_every == 0:
            self.kept.append(
                (None if self._prev is None else self._prev[0].astype(np.uint8), truth.astype(np.uint8))
            )
        self._prev = (t, wrong)
        self.frames += 1


def persistence(truth: np.ndarray, wrong: np.ndarray) -> np.ndarray:
    """(lags, 2): over pixel pairs ``lag`` apart across and down the image with the same true class,
    the count whose first pixel is wrong and the count where both are."""
    out = np.zeros((len(SPATIAL_LAGS), 2), np.int64)
    for i, lag in enumerate(SPATIAL_LAGS):
        for axis in (0, 1):
            a = [slice(None), slice(None)]
            b = [slice(None), slice(None)]
            a[axis], b[axis] = slice(0, -lag), slice(lag, None)
            same = truth[tuple(a)] == truth[tuple(b)]
            first = wrong[tuple(a)] & same
            out[i, 0] += int(first.sum())
            out[i, 1] += int((first & wrong[tuple(b)]).sum())
    return out


def temporal_persistence(prev_truth, prev_wrong, truth, wrong) -> np.ndarray:
    """(2,): over pixels of the same true class in consecutive frames, the count wrong in the
    first and the count wrong in both."""
    same = prev_truth == truth
    first = prev_wrong & same
    return np.array([int(first.sum()), int((first & wrong).sum())], np.int64)


def _rates(counts: np.ndarray) -> np.ndarray:
    return counts[..., 1] / np.maximum(counts[..., 0], 1)


def _smoothed(counts: np.ndarray, prior_pixels: float) -> np.ndarray:
    """Row-normalised ``counts`` (BANDS, D, N, C, ..., K), each row pulled by ``prior_pixels``
    pseudo-counts to the class's row one level up: a cell's to its (distance, neighbour) row over
    all bands, that to its distance row over all neighbours, that to the class's row over all cells
    (a class never seen is uniform here)."""
    counts = counts.astype(np.float64)
    k = counts.shape[-1]
    top = counts.sum(axis=(0, 1, 2), keepdims=True)
    p = (top + 1e-3) / (top.sum(axis=-1, keepdims=True) + 1e-3 * k)
    for level in (counts.sum(axis=(0, 2), keepdims=True), counts.sum(axis=0, keepdims=True), counts):
        p = (level + prior_pixels * p) / (level.sum(axis=-1, keepdims=True) + prior_pixels)
    return p


def _never_seen_correct(confusion: np.ndarray, counts: np.ndarray) -> np.ndarray:
    out = confusion.copy()
    seen = counts.sum(axis=(0, 1, 2, 4)) > 0
    for c in np.flatnonzero(~seen):
        out[:, :, :, c, :] = 0.0
        out[:, :, :, c, c] = 1.0
    return out


def spatial_candidates() -> list[tuple[float, float, float]]:
    """The (fine sigma, coarse sigma, coarse weight) candidates of the fit: every fine scale alone,
    and with every coarse scale at every weight above 0."""
    out = [(f, 0.0, 0.0) for f in SIGMA_GRID]
    out += [(f, c, w) for f in SIGMA_GRID for c in COARSE_GRID for w in COARSE_WEIGHT_GRID if w > 0]
    return out


def fit_error_model(stats: ErrorStats, source: dict[str, Any] | None = None, seed: int = 0,
                    progress=None) -> ErrorModel:  # fmt: skip
    """The error model of the mistakes counted in ``stats``: the confusion and confidence tables
    from the counts; the spatial scales the candidate of :func:`spatial_candidates` whose
    simulated errors, on the kept ground-truth frames, persist across :data:`SPATIAL_LAGS` closest
    to the measured (squared difference of the conditional error rates); then ``rho`` of
    :data:`RHO_GRID` likewise for the next frame. ``progress()`` is called after each candidate."""
    if stats.frames == 0 or stats.shape is None:
        raise ValueError("fit_error_model: no frames")
    confusion = _never_seen_correct(_smoothed(stats.confusion, PRIOR_PIXELS), stats.confusion)
    confidence = _smoothed(stats.confidence, PRIOR_PIXELS / 5)
    h, w = stats.shape
    spatial_real = _rates(stats.spatial)
    temporal_real = float(_rates(stats.temporal))

    def simulate(scales: tuple[float, float, float], rho: float, pairs: bool) -> tuple[np.ndarray, float]:
        fine, coarse, weight = scales
        seg = ErrorModelSegmenter(
            ErrorModel(confusion, confidence, fine, rho, w, h, coarse, weight, cells=stats.cells)
        )
        spatial, temporal = np.zeros((len(SPATIAL_LAGS), 2), np.int64), np.zeros(2, np.int64)
        for i, (prev, cur) in enumerate(stats.kept):
            seg.start_episode([seed, i])
            if pairs:
                if prev is None:
                    continue
                p0 = seg.predict_truth(prev).labels
                p1 = seg.predict_truth(cur).labels
                temporal += temporal_persistence(prev, p0 != prev, cur, p1 != cur)
            else:
                spatial += persistence(cur.astype(np.int64), seg.predict_truth(cur).labels != cur)
        return _rates(spatial), float(_rates(temporal))

    def tick() -> None:
        if progress is not None:
            progress()

    spatial_dist = {}
    for scales in spatial_candidates():
        sim, _ = simulate(scales, 0.0, pairs=False)
        spatial_dist[scales] = float(np.sum((sim - spatial_real) ** 2))
        tick()
    scales = min(spatial_dist, key=spatial_dist.get)
    rho_dist = {}
    for rho in RHO_GRID:
        _, sim_t = simulate(scales, rho, pairs=True)
        rho_dist[rho] = (sim_t - temporal_real) ** 2
        tick()
    rho = min(rho_dist, key=rho_dist.get)
    sim_spatial, _ = simulate(scales, rho, pairs=False)
    _, sim_temporal = simulate(scales, rho, pairs=True)
    fit = {
        "frames": stats.frames,
        "pixels": int(stats.confusion.sum()),
        "kept_frames": len(stats.kept),
        "spatial_lags_px": list(SPATIAL_LAGS),
        "p_wrong_given_wrong_at_lag": {"measured": spatial_real.tolist(), "model": sim_spatial.tolist()},
        "p_wrong_given_wrong_next_frame": {"measured": temporal_real, "model": sim_temporal},
        "spatial_candidates": [{"sigma_px": f, "coarse_sigma_px": c, "coarse_weight": wt, "distance": d}
                               for (f, c, wt), d in sorted(spatial_dist.items(), key=lambda kv: kv[1])[:10]],
        "rho_candidates": {str(k): v for k, v in rho_dist.items()},
    }  # fmt: skip
    fine, coarse, weight = scales
    return ErrorModel(confusion, confidence, float(fine), float(rho), w, h, float(coarse), float(weight),
                      dict(source or {}), fit, cells=stats.cells)  # fmt: skip


# --------------------------------------------------------------------------- comparing


def confusion_rows(confusion: np.ndarray) -> np.ndarray:
    """Row-normalised (C, C) confusion of counts (a row without pixels stays 0)."""
    c = confusion.astype(np.float64)
    return c / np.maximum(c.sum(axis=1, keepdims=True), 1)


def compare(real: ErrorStats, modelled: ErrorStats, min_share: float = 0.01) -> dict[str, Any]:
    """How close the modelled segmentation of some frames comes to the real one on the same frames:
    per true class (``per_class``), its share of the pixels, the share labelled right by each, and
    the total variation distance of the two confusion rows (half the L1 distance: the share of the
    class's pixels that would have to change label); the largest distance over the classes with at
    least ``min_share`` of the pixels (rarer ones are listed, not counted: a few worlds' puddles are
    no rate); the pixel accuracy, mIoU, the share of pixels at confidence >= 0.95, and the
    persistence statistics of both; and by distance to the nearest class boundary (``by_distance``,
    the bins of ``real``): the share of pixels, the share labelled wrong and the share of the
    pixels not of an obstacle labelled one (false obstacles, what brakes a pilot that trusts its
    labels) by each."""
    if real.cells != modelled.cells:
        raise ValueError(f"compare: cells {real.cells} and {modelled.cells}")
    names = list(CLASS_NAMES)
    rc, mc = real.class_confusion(), modelled.class_confusion()
    rr, mr = confusion_rows(rc), confusion_rows(mc)
    share = rc.sum(axis=1) / max(rc.sum(), 1)
    per_class = {
        names[c]: {"pixel_share": float(share[c]), "real_right": float(rr[c, c]), "model_right": float(mr[c, c]),
                   "total_variation": float(0.5 * np.abs(rr[c] - mr[c]).sum())}
        for c in range(NUM_CLASSES) if share[c] > 0
    }  # fmt: skip
    counted = [n for n, v in per_class.items() if v["pixel_share"] >= min_share]

    def summary(s: ErrorStats) -> dict[str, float]:
        cm = s.class_confusion().astype(np.float64)
        inter = np.diag(cm)
        union = cm.sum(axis=0) + cm.sum(axis=1) - inter
        present = cm.sum(axis=1) > 0
        conf = s.confidence.reshape(-1, len(CONFIDENCE_EDGES) - 1).sum(axis=0)
        high = int(np.searchsorted(CONFIDENCE_EDGES, 0.95))
        return {
            "pixel_accuracy": float(inter.sum() / max(cm.sum(), 1)),
            "false_obstacle_share": _false_obstacle_share(cm),
            **_false_obstacle_by_neighbour(s),
            "miou": float(np.mean(inter[present] / np.maximum(union[present], 1))),
            "share_confidence_ge_0_95": float(conf[high:].sum() / max(conf.sum(), 1)),
            "p_wrong_given_wrong_at_lag": _rates(s.spatial).tolist(),
            "p_wrong_given_wrong_next_frame": float(_rates(s.temporal)),
        }

    return {
        "frames": real.frames,
        "per_class": per_class,
        "min_share": min_share,
        "counted_classes": counted,
        "max_total_variation": max((per_class[n]["total_variation"] for n in counted), default=math.nan),
        "real": summary(real),
        "model": summary(modelled),
        "by_distance": by_distance(real, modelled),
    }


def _false_obstacle_share(cm: np.ndarray) -> float:
    """The share of the pixels not of an obstacle that (C, C) counts ``cm`` label one."""
    rest = np.delete(cm, OBSTACLE, axis=0)
    return float(rest[:, OBSTACLE].sum() / max(rest.sum(), 1))


def _false_obstacle_by_neighbour(s: ErrorStats) -> dict[str, float]:
    """With neighbour cells: the false-obstacle share of the pixels whose nearest boundary is with
    an obstacle (a rock's rim) and of the others."""
    if not s.cells.neighbours:
        return {}
    by_n = s.confusion.sum(axis=(0, 1)).astype(np.float64)  # (N, C, C)
    rest = np.delete(np.arange(NUM_CLASSES), OBSTACLE)
    return {"false_obstacle_share_beside_obstacle": _false_obstacle_share(by_n[OBSTACLE]),
            "false_obstacle_share_elsewhere": _false_obstacle_share(by_n[rest].sum(axis=0))}  # fmt: skip


def by_distance(real: ErrorStats, modelled: ErrorStats) -> list[dict[str, Any]]:
    """Per distance-to-boundary bin of ``real``'s: its px range, share of the pixels, and by the
    segmenter and the model the share labelled wrong and the false-obstacle share."""
    out = []
    lo = 0.0
    for d, hi in enumerate([*real.cells.edge_px, math.inf]):
        rc = real.confusion[:, d].sum(axis=(0, 1)).astype(np.float64)
        mc = modelled.confusion[:, d].sum(axis=(0, 1)).astype(np.float64)
        out.append({
            "px": [math.ceil(lo), None if math.isinf(hi) else math.floor(hi)],
            "pixel_share": float(rc.sum() / max(real.confusion.sum(), 1)),
            "real_wrong": float(1.0 - np.trace(rc) / max(rc.sum(), 1)),
            "model_wrong": float(1.0 - np.trace(mc) / max(mc.sum(), 1)),
            "real_false_obstacle": _false_obstacle_share(rc),
            "model_false_obstacle": _false_obstacle_share(mc),
        })  # fmt: skip
        lo = hi
    return out


def segment_episode(model: ErrorModel, frames: Iterable[np.ndarray], seed) -> Iterator[RuntimeSegmentation]:
    """The model's segmentations of one episode's ground-truth frames, in order, on stream ``seed``."""
    seg = ErrorModelSegmenter(model)
    seg.start_episode(seed)
    for truth in frames:
        yield seg.predict_truth(truth)


def model_stats(model: ErrorModel, episodes: Iterable[Sequence[np.ndarray]], seed: int = 0) -> ErrorStats:
    """The statistics of ``model`` applied to episodes of ground-truth frames (each a sequence of
    (H, W) label maps), episode ``i`` on seed ``[seed, i]``."""
    stats = ErrorStats()
    for i, frames in enumerate(episodes):
        stats.new_episode()
        for truth, s in zip(frames, segment_episode(model, frames, [seed, i]), strict=True):
            stats.add(truth, s.labels, s.confidence)
    return stats
