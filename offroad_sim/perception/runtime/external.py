"""A user's own segmenter: an ONNX or TorchScript file with a ``perception.yaml``, or a Python entry point.

A model file (``.onnx``; ``.pt``/``.ts`` for TorchScript) comes with a *perception config*, the
``perception.yaml`` beside it or a file given with ``--perception-config``::

    name: rugd_net                 # shown in scores (default: the model file's stem)
    input:
      size: [128, 128]             # (height, width) the model takes [px]; null: the frame's own size
      resize: bilinear             # bilinear | nearest: how a frame of another size is resized
      color_order: rgb             # rgb | bgr
      layout: nchw                 # nchw | nhwc
      dtype: float32               # float32 | uint8 (uint8: raw 0..255, no scale/mean/std)
      scale: 0.00392156862745098   # float32: x = rgb * scale, then (x - mean) / std per channel
      mean: [0.485, 0.456, 0.406]
      std: [0.229, 0.224, 0.225]
    output:
      kind: logits                 # logits | probabilities | labels (class ids)
      layout: nchw                 # logits/probabilities: nchw (1, C, h, w) | nhwc (1, h, w, C)
      name: null                   # which output of the graph (default: the first)
    classes: rugd                  # a shipped class map (envs/class_maps) or a class-map YAML file
    class_map: {}                  # model class -> YCOR class or ignore; with a list of `classes`,
                                   # every class; with a named map, overrides of its entries

Outputs of any spatial size are resized back to the frame (nearest). Labels are the YCOR class of
the highest summed probability (model classes mapped to the same YCOR class add up; ``ignore``
classes add up to :data:`~offroad_sim.perception.data.class_maps.UNKNOWN`, a pixel that is neither
trail nor hazard), and the confidence is that probability, so the pilot's confidence gate works as
for the shipped model. A model that outputs only ``labels`` has no confidence: the gate then lets
every hazard pixel count.

An entry point ``package.module:factory`` is called with no arguments and returns an object with
``name`` and ``predict(rgb) -> Segmentation`` (optionally ``predict_batch``). Its labels are YCOR ids,
or, with a perception config, the ids of the config's classes (mapped like a file's). Its output is
checked on every frame: a wrong shape, dtype or class id raises an :class:`PerceptionError`
naming the entry point.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from offroad_sim.classes import CLASS_NAMES, NUM_CLASSES
from offroad_sim.errors import InputError
from offroad_sim.io import load_entry_point
from offroad_sim.perception.data.class_maps import (
    UNKNOWN,
    ClassMap,
    ClassMapError,
    load_class_map,
    parse_class_map,
)
from offroad_sim.perception.data.datasets import resize_image
from offroad_sim.perception.runtime.segmenter import Segmentation

CONFIG_FILE = "perception.yaml"
MODEL_SUFFIXES = {".onnx": "onnx", ".pt": "torchscript", ".ts": "torchscript"}
_TOP = {"name", "input", "output", "classes", "class_map"}
_INPUT = {"size", "resize", "color_order", "layout", "dtype", "scale", "mean", "std"}
_OUTPUT = {"kind", "layout", "name"}
_CHOICES = {
    "input.resize": ("bilinear", "nearest"),
    "input.color_order": ("rgb", "bgr"),
    "input.layout": ("nchw", "nhwc"),
    "input.dtype": ("float32", "uint8"),
    "output.kind": ("logits", "probabilities", "labels"),
    "output.layout": ("nchw", "nhwc"),
}
PROBABILITY_ATOL = 1e-3  # output.kind probabilities: each pixel's must sum to 1 within this


class PerceptionError(InputError):
    """A user segmenter or its config that cannot be used; the message names the file (or entry
    point) and the field."""


@dataclass(frozen=True)
class PerceptionConfig:
    """A parsed ``perception.yaml`` (see the module docstring for the fields)."""

    source: str
    name: str
    classes: ClassMap
    size: tuple[int, int] | None = None
    resize: str = "bilinear"
    color_order: str = "rgb"
    layout: str = "nchw"
    dtype: str = "float32"
    scale: float = 1.0 / 255.0
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    std: tuple[float, float, float] = (1.0, 1.0, 1.0)
    output_kind: str = "logits"
    output_layout: str = "nchw"
    output_name: str | None = None
    _norm: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        scale = np.asarray(self.scale, np.float32) / np.asarray(self.std, np.float32)
        offset = -np.asarray(self.mean, np.float32) / np.asarray(self.std, np.float32)
        object.__setattr__(self, "_norm", (scale, offset))

    def settings(self) -> dict[str, Any]:
        """Everything that changes what the segmenter outputs (a stack key hashes it)."""
        return {"size": self.size, "resize": self.resize, "color_order": self.color_order, "layout": self.layout,
                "dtype": self.dtype, "scale": self.scale, "mean": list(self.mean), "std": list(self.std),
                "output": [self.output_kind, self.output_layout, self.output_name],
                "classes": self.classes.settings()}  # fmt: skip

    def model_input(self, rgb: np.ndarray) -> np.ndarray:
        """The batch of one the model takes, from an (H, W, 3) uint8 RGB frame."""
        if self.size is not None and rgb.shape[:2] != self.size:
            if self.resize == "bilinear":
                rgb = resize_image(rgb, self.size)
            else:
                rows = (np.arange(self.size[0]) * rgb.shape[0]) // self.size[0]
                cols = (np.arange(self.size[1]) * rgb.shape[1]) // self.size[1]
                rgb = rgb[rows[:, None], cols[None, :]]
        if self.color_order == "bgr":
            rgb = rgb[..., ::-1]
        if self.dtype == "float32":
            scale, offset = self._norm
            x = rgb.astype(np.float32) * scale + offset
        else:
            x = rgb
        if self.layout == "nchw":
            x = x.transpose(2, 0, 1)
        return np.ascontiguousarray(x)[None]

    def segmentation(self, out: np.ndarray, frame_hw: tuple[int, int], check: bool = True) -> Segmentation:
        """The YCOR segmentation of a frame of ``frame_hw`` from the model's raw output (batch of one);
        ``check`` also checks the values (class ids in range, probabilities summing to 1), not only
        the shape.

        Raises:
            PerceptionError: an output whose shape or values are not what the config says.
        """
        out = np.asarray(out)
        n = self.classes.num_classes
        if self.output_kind == "labels":
            ids = np.squeeze(out)
            if ids.ndim != 2:
                raise PerceptionError(
                    f"{self.source}: output.kind: labels must be (1, h, w) class ids, got shape {out.shape}"
                )
            if (
                check
                and not np.issubdtype(ids.dtype, np.integer)
                and (not np.all(np.isfinite(ids)) or np.any(ids != np.round(ids)))
            ):
                raise PerceptionError(f"{self.source}: output.kind: labels must be whole class ids, "
                                      f"got {out.dtype} values (logits or probabilities?)")  # fmt: skip
            if check and ids.size and (ids.min() < 0 or ids.max() >= n):
                raise PerceptionError(f"{self.source}: output.kind: label id {int(ids.max())} outside the "
                                      f"{n} classes of 'classes'")  # fmt: skip
            labels = self.classes.lut[np.clip(ids, 0, 255).astype(np.intp)]  # out of range: unknown
            return Segmentation(labels=_resize_nearest(labels, frame_hw))
        if out.ndim != 4 or out.shape[0] != 1:
            raise PerceptionError(
                f"{self.source}: output.layout: expected a batch of one (1, C, h, w) or (1, h, w, C), got {out.shape}"
            )
        scores = out[0].transpose(1, 2, 0) if self.output_layout == "nchw" else out[0]
        if scores.shape[-1] != n:
            raise PerceptionError(
                f"{self.source}: output.layout/classes: the model gives {scores.shape[-1]} channels on the "
                f"{self.output_layout} class axis, 'classes' lists {n} (shape {out.shape})"
            )
        scores = scores.astype(np.float32, copy=False)
        if self.output_kind == "logits":
            probs = _softmax(scores)
        else:
            probs = scores
            total = probs.sum(axis=-1) if check else None
            if check and (probs.min() < -PROBABILITY_ATOL or np.abs(total - 1.0).max() > PROBABILITY_ATOL):
                raise PerceptionError(
                    f"{self.source}: output.kind: probabilities must lie in [0, 1] and sum to 1 over the "
                    f"classes (sums {total.min():.3g}..{total.max():.3g}); are they logits?"
                )
        return _to_ycor(probs, self.classes, frame_hw)


def _resize_nearest(a: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """Nearest-exact resize of the first two axes to ``hw`` (unchanged where equal)."""
    if a.shape[:2] == tuple(hw):
        return a
    rows = np.minimum(((np.arange(hw[0]) + 0.5) * a.shape[0] / hw[0]).astype(np.intp), a.shape[0] - 1)
    cols = np.minimum(((np.arange(hw[1]) + 0.5) * a.shape[1] / hw[1]).astype(np.intp), a.shape[1] - 1)
    return a[rows[:, None], cols[None, :]]


class MappedSegmentation(Segmentation):
    """A :class:`Segmentation` over YCOR classes from a model of other classes, with its confidence:
    the summed probability of each pixel's label (``ignore`` mass for :data:`UNKNOWN` pixels)."""

    def __init__(self, labels: np.ndarray, probabilities: np.ndarray, confidence: np.ndarray) -> None:
        super().__init__(labels=labels, probabilities=probabilities)
        object.__setattr__(self, "_confidence", confidence)

    @property
    def confidence(self) -> np.ndarray:
        return self._confidence


def _max_last(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arg-max (uint8; the first of equal maxima) and max over the last axis."""
    return a.argmax(axis=-1).astype(np.uint8), a.max(axis=-1)


def _softmax(scores: np.ndarray) -> np.ndarray:
    """Softmax over the last axis (float32)."""
    probs = np.exp(scores - scores.max(axis=-1, keepdims=True))
    probs /= probs.sum(axis=-1, keepdims=True)
    return probs


def _to_ycor(probs: np.ndarray, cmap: ClassMap, frame_hw: tuple[int, int]) -> Segmentation:
    """(h, w, C) model-class probabilities -> YCOR labels, (H, W, 8) probabilities and confidence."""
    if cmap.is_identity:
        ycor = probs
        labels, confidence = _max_last(probs)  # the arg-max class and its probability
    else:
        matrix = np.concatenate([cmap.matrix, (cmap.lut[: cmap.num_classes] == UNKNOWN)[:, None]], axis=1)
        summed = probs @ matrix.astype(np.float32)  # (h, w, 9): the eight YCOR classes, then ignore
        best, confidence = _max_last(summed)
        labels = np.where(best == NUM_CLASSES, UNKNOWN, best).astype(np.uint8)
        ycor = summed[..., :NUM_CLASSES]
    return MappedSegmentation(
        _resize_nearest(labels, frame_hw),
        np.ascontiguousarray(_resize_nearest(ycor, frame_hw), dtype=np.float32),
        np.ascontiguousarray(_resize_nearest(confidence, frame_hw), dtype=np.float32),
    )


# --------------------------------------------------------------------------------------------------
# The config file
# --------------------------------------------------------------------------------------------------


def _section(raw: dict, key: str, allowed: set[str], source: str) -> dict:
    sub = raw.get(key) or {}
    if not isinstance(sub, dict):
        raise PerceptionError(f"{source}: {key}: expected a mapping with keys {', '.join(sorted(allowed))}")
    unknown = sorted(set(sub) - allowed)
    if unknown:
        raise PerceptionError(
            f"{source}: {key}.{unknown[0]}: unknown key; allowed: {', '.join(sorted(allowed))}"
        )
    return sub


def _choice(sub: dict, section: str, key: str, default: str, source: str) -> str:
    value = sub.get(key, default)
    allowed = _CHOICES[f"{section}.{key}"]
    if value not in allowed:
        raise PerceptionError(
            f"{source}: {section}.{key}: expected one of {', '.join(allowed)}, got {value!r}"
        )
    return value


def _triple(sub: dict, key: str, default: tuple[float, ...], source: str, positive: bool = False) -> tuple:
    value = sub.get(key, default)
    ok = (
        isinstance(value, (list, tuple))
        and len(value) == 3
        and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and (v > 0 or not positive) for v in value
        )
    )
    if not ok:
        what = "three positive numbers" if positive else "three numbers"
        raise PerceptionError(f"{source}: input.{key}: expected {what} (one per channel), got {value!r}")
    return tuple(float(v) for v in value)


def _classes(raw: dict, source: str) -> ClassMap:
    classes, overrides = raw.get("classes"), raw.get("class_map") or {}
    if not isinstance(overrides, dict):
        raise PerceptionError(
            f"{source}: class_map: expected a mapping from model class to YCOR class or ignore"
        )
    try:
        if isinstance(classes, str):
            base = load_class_map(classes if "/" not in classes else str(Path(source).parent / classes))
            unknown = sorted(set(overrides) - set(base.classes))
            if unknown:
                raise PerceptionError(
                    f"{source}: class_map.{unknown[0]}: not a class of {base.name!r} ({', '.join(base.classes)})"
                )
            mapping = {
                c: overrides.get(c, _name_of(y)) for c, y in zip(base.classes, base.to_ycor, strict=True)
            }
            return parse_class_map(
                mapping, source, "class_map", base.name if not overrides else f"{base.name}+"
            )
        if isinstance(classes, list) and classes and all(isinstance(c, str) for c in classes):
            if len(set(classes)) != len(classes):
                raise PerceptionError(f"{source}: classes: a class is listed twice")
            missing = [c for c in classes if c not in overrides]
            if missing:
                raise PerceptionError(
                    f"{source}: class_map.{missing[0]}: class {missing[0]!r} is not mapped; map every class "
                    "of 'classes' to a YCOR class or ignore"
                )
            extra = sorted(set(overrides) - set(classes))
            if extra:
                raise PerceptionError(f"{source}: class_map.{extra[0]}: not in 'classes'")
            return parse_class_map({c: overrides[c] for c in classes}, source, "class_map", "custom")
    except ClassMapError as exc:
        raise PerceptionError(f"{source}: classes: {exc}") from None
    raise PerceptionError(
        f"{source}: classes: expected a shipped class map name (ycor, rugd, rellis3d, fcn6, cityscapes), "
        f"a class-map file, or the model's class names in output order; got {classes!r}"
    )


def _name_of(ycor_id: int) -> str:
    return "ignore" if ycor_id == UNKNOWN else CLASS_NAMES[ycor_id]


def parse_perception_config(raw: Any, source: str, default_name: str) -> PerceptionConfig:
    """Validates a perception config mapping (errors name ``source`` and the field)."""
    if not isinstance(raw, dict):
        raise PerceptionError(f"{source}: expected a mapping with keys {', '.join(sorted(_TOP))}")
    unknown = sorted(set(raw) - _TOP)
    if unknown:
        raise PerceptionError(f"{source}: {unknown[0]}: unknown key; allowed: {', '.join(sorted(_TOP))}")
    name = raw.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise PerceptionError(f"{source}: name: expected a non-empty string, got {name!r}")
    inp = _section(raw, "input", _INPUT, source)
    out = _section(raw, "output", _OUTPUT, source)
    size = inp.get("size")
    if size is not None:
        if not (isinstance(size, (list, tuple)) and len(size) == 2 and all(
            isinstance(v, int) and not isinstance(v, bool) and 8 <= v <= 4096 for v in size
        )):  # fmt: skip
            raise PerceptionError(
                f"{source}: input.size: expected [height, width] in px (8..4096) or null, got {size!r}"
            )
        size = (int(size[0]), int(size[1]))
    dtype = _choice(inp, "input", "dtype", "float32", source)
    if dtype == "uint8" and any(k in inp for k in ("scale", "mean", "std")):
        raise PerceptionError(
            f"{source}: input.dtype: uint8 input takes raw 0..255 values; drop scale, mean and std"
        )
    scale = inp.get("scale", 1.0 / 255.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or scale <= 0:
        raise PerceptionError(f"{source}: input.scale: expected a positive number, got {scale!r}")
    output_name = out.get("name")
    if output_name is not None and not isinstance(output_name, str):
        raise PerceptionError(
            f"{source}: output.name: expected the name of a model output, got {output_name!r}"
        )
    return PerceptionConfig(
        source=source, name=name, classes=_classes(raw, source), size=size,
        resize=_choice(inp, "input", "resize", "bilinear", source),
        color_order=_choice(inp, "input", "color_order", "rgb", source),
        layout=_choice(inp, "input", "layout", "nchw", source), dtype=dtype, scale=float(scale),
        mean=_triple(inp, "mean", (0.0, 0.0, 0.0), source), std=_triple(inp, "std", (1.0, 1.0, 1.0), source, True),
        output_kind=_choice(out, "output", "kind", "logits", source),
        output_layout=_choice(out, "output", "layout", "nchw", source), output_name=output_name,
    )  # fmt: skip


def load_perception_config(path: str | Path, default_name: str | None = None) -> PerceptionConfig:
    """Reads and validates a ``perception.yaml``.

    Raises:
        PerceptionError: a missing or unreadable file, an unknown key or a bad value (naming the file
            and field).
    """
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise PerceptionError(f"{path}: perception config not found") from None
    except (OSError, yaml.YAMLError) as exc:
        raise PerceptionError(f"{path}: cannot read the perception config ({exc})") from None
    return parse_perception_config(raw, str(path), default_name or path.stem)


def config_for(model: str | Path, config: str | Path | None) -> PerceptionConfig:
    """The perception config of a model file: ``config`` if given, else ``perception.yaml`` beside it."""
    model = Path(model)
    path = Path(config) if config is not None else model.parent / CONFIG_FILE
    if config is None and not path.is_file():
        raise PerceptionError(
            f"{model}: no {CONFIG_FILE} beside it; write one (input, output, classes) or give --perception-config FILE"
        )
    return load_perception_config(path, default_name=model.stem)


# --------------------------------------------------------------------------------------------------
# Runtimes
# --------------------------------------------------------------------------------------------------


class FileSegmenter:
    """An ONNX or TorchScript model file run with its perception config (a :class:`Segmenter`).

    Args:
        path: the ``.onnx``, ``.pt`` or ``.ts`` file.
        config: its :class:`PerceptionConfig`.
        threads: intra-op threads (default: torch's thread count).

    Raises:
        PerceptionError: a file that does not load, an input that does not fit the config, or an
            output that is not what the config says (checked on a probe frame at load).
    """

    def __init__(self, path: str | Path, config: PerceptionConfig, threads: int | None = None) -> None:
        import torch

        self.path, self.config = Path(path), config
        self.runtime = MODEL_SUFFIXES.get(self.path.suffix)
        if self.runtime is None:
            raise PerceptionError(f"{path}: unknown model file type; expected {', '.join(MODEL_SUFFIXES)}")
        self.name = config.name
        threads = threads or torch.get_num_threads()
        self._head = None  # ONNX logits/probabilities: the graph with the class-map head appended
        self._head_args = None  # (output name, session options, input name) of an ONNX scores output
        self._run = self._onnx(threads) if self.runtime == "onnx" else self._torchscript(threads)
        probe_hw = config.size or (64, 64)
        probe = np.random.default_rng(0).integers(0, 256, (*probe_hw, 3), dtype=np.uint8)
        self._check_values = True
        self.predict(probe)  # the values are checked on this frame; shapes on every one
        self._check_values = False
        if self._head_args is not None:
            output, options, input_name = self._head_args
            head = _head_session(self.path, output, self.config, options)
            self._head = lambda x: head.run(list(HEAD_OUTPUTS), {input_name: x})

    def _onnx(self, threads: int):
        import onnxruntime as ort

        options = ort.SessionOptions()  # as the shipped model's session (onnx_runtime.OnnxSession)
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        options.log_severity_level = 3
        try:
            session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # a user's file: anything wrong with it is bad input
            raise PerceptionError(
                f"{self.path}: ONNX Runtime cannot load it ({type(exc).__name__}: {exc})"
            ) from None
        inp = session.get_inputs()[0]
        self._check_input_shape(list(inp.shape), inp.type)
        names = [o.name for o in session.get_outputs()]
        want = self.config.output_name or names[0]
        if want not in names:
            raise PerceptionError(
                f"{self.config.source}: output.name: the model has no output {want!r}; it has {', '.join(names)}"
            )
        if self.config.output_kind != "labels":  # built once the probe frame has checked the output
            self._head_args = (want, options, inp.name)
        return lambda x: session.run([want], {inp.name: x})[0]

    def _check_input_shape(self, shape: list, type_name: str) -> None:
        c = self.config
        want_type = "tensor(float)" if c.dtype == "float32" else "tensor(uint8)"
        if type_name != want_type:
            raise PerceptionError(
                f"{c.source}: input.dtype: the model takes {type_name}, the config says {c.dtype}"
            )
        if len(shape) != 4:
            raise PerceptionError(
                f"{c.source}: input.layout: the model takes a rank-{len(shape)} input {shape}, not (1, 3, H, W) or (1, H, W, 3)"
            )
        channels = shape[1] if c.layout == "nchw" else shape[3]
        hw = shape[2:4] if c.layout == "nchw" else shape[1:3]
        if isinstance(channels, int) and channels != 3:
            raise PerceptionError(
                f"{c.source}: input.layout: with {c.layout} the model's input {shape} has {channels} channels, not 3"
            )
        if c.size is not None and all(isinstance(v, int) for v in hw) and tuple(hw) != c.size:
            raise PerceptionError(
                f"{c.source}: input.size: the model takes {tuple(hw)} (input {shape}), the config says {list(c.size)}"
            )
        if c.size is None and all(isinstance(v, int) for v in hw):
            raise PerceptionError(
                f"{c.source}: input.size: the model takes a fixed {tuple(hw)}; say so (size: {list(hw)})"
            )

    def _torchscript(self, threads: int):
        import torch

        try:
            with warnings.catch_warnings():  # torch 2.9+ marks TorchScript deprecated; files still load
                warnings.simplefilter("ignore", DeprecationWarning)
                module = torch.jit.load(str(self.path), map_location="cpu").eval()
        except Exception as exc:
            raise PerceptionError(
                f"{self.path}: torch.jit.load cannot load it ({type(exc).__name__}: {exc})"
            ) from None
        want = self.config.output_name

        def run(x: np.ndarray) -> np.ndarray:
            with torch.inference_mode():
                out = module(torch.from_numpy(x))
            if isinstance(out, dict):
                if want is None or want not in out:
                    raise PerceptionError(
                        f"{self.config.source}: output.name: the model returns {', '.join(out)}; name one"
                    )
                out = out[want]
            elif isinstance(out, (tuple, list)):
                out = out[0]
            return out.numpy()

        return run

    def predict(self, rgb: np.ndarray) -> Segmentation:
        """Segments an (H, W, 3) uint8 RGB frame into YCOR labels (and probabilities)."""
        x = self.config.model_input(np.asarray(rgb))
        try:
            if self._head is not None and not self._check_values:  # the class map runs in the graph
                best, confidence, ycor = self._head(x)
                labels = np.where(best[0] == NUM_CLASSES, UNKNOWN, best[0]).astype(np.uint8)
                hw = rgb.shape[:2]
                return MappedSegmentation(_resize_nearest(labels, hw), _resize_nearest(ycor[0], hw),
                                          _resize_nearest(confidence[0], hw))  # fmt: skip
            out = self._run(x)
        except PerceptionError:
            raise
        except Exception as exc:
            raise PerceptionError(
                f"{self.path}: the model failed on the config's input {x.dtype} {x.shape} "
                f"({self.config.source}: input): {type(exc).__name__}: {str(exc)[:300]}"
            ) from None
        return self.config.segmentation(out, rgb.shape[:2], check=self._check_values)


HEAD_OUTPUTS = ("offroad_best", "offroad_confidence", "offroad_ycor")


def _head_session(path: Path, output: str, config: PerceptionConfig, session_options):
    """An ONNX Runtime session of the user's graph with the class map appended after ``output``:
    (softmax of logits,) sum of the mapped classes' probabilities, arg-max and max, so that a frame
    costs one ``run`` as with the shipped model's graph. Outputs :data:`HEAD_OUTPUTS`: the (1, h, w)
    best index (``NUM_CLASSES``: ignore), its summed probability, and the (1, h, w, 8) YCOR
    probabilities; ``output`` stays an output (the first frame's value checks read it)."""
    import onnx
    import onnxruntime as ort
    from onnx import TensorProto, helper, numpy_helper

    model = onnx.load(str(path))
    opset = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), 13)
    cmap = config.classes
    matrix = np.concatenate([cmap.matrix, (cmap.lut[: cmap.num_classes] == UNKNOWN)[:, None]], axis=1)
    g = model.graph
    if not cmap.is_identity:
        g.initializer.append(numpy_helper.from_array(matrix.astype(np.float32), "offroad_class_map"))
    nodes, x = [], output
    if config.output_layout == "nchw":
        nodes.append(helper.make_node("Transpose", [x], ["offroad_nhwc"], perm=[0, 2, 3, 1]))
        x = "offroad_nhwc"
    if config.output_kind == "logits":
        nodes.append(helper.make_node("Softmax", [x], ["offroad_probs"], axis=-1))
        x = "offroad_probs"
    if cmap.is_identity:  # YCOR classes already: no sums, nothing to ignore
        summed = x
        nodes.append(helper.make_node("Identity", [x], ["offroad_ycor"]))
    else:
        summed = "offroad_summed"
        nodes.append(helper.make_node("MatMul", [x, "offroad_class_map"], [summed]))
        for name, value in (("offroad_starts", [0]), ("offroad_ends", [NUM_CLASSES]), ("offroad_axes", [-1])):
            g.initializer.append(numpy_helper.from_array(np.array(value, np.int64), name))
        nodes.append(helper.make_node("Slice", [summed, "offroad_starts", "offroad_ends", "offroad_axes"],
                                      ["offroad_ycor"]))  # fmt: skip
    nodes.append(helper.make_node("ArgMax", [summed], ["offroad_best"], axis=-1, keepdims=0))
    if opset >= 18:  # ReduceMax takes its axes as an input from opset 18 on
        g.initializer.append(numpy_helper.from_array(np.array([-1], np.int64), "offroad_last_axis"))
        nodes.append(
            helper.make_node("ReduceMax", [summed, "offroad_last_axis"], ["offroad_confidence"], keepdims=0)
        )
    else:
        nodes.append(helper.make_node("ReduceMax", [summed], ["offroad_confidence"], axes=[-1], keepdims=0))
    g.node.extend(nodes)
    g.output.extend([helper.make_tensor_value_info("offroad_best", TensorProto.INT64, None),
                     helper.make_tensor_value_info("offroad_confidence", TensorProto.FLOAT, None),
                     helper.make_tensor_value_info("offroad_ycor", TensorProto.FLOAT, None)])  # fmt: skip
    try:
        return ort.InferenceSession(
            model.SerializeToString(), session_options, providers=["CPUExecutionProvider"]
        )
    except Exception as exc:
        raise PerceptionError(
            f"{path}: the class-map head cannot follow output {output!r} ({type(exc).__name__}: {exc}); "
            f"check output.layout and output.kind in {config.source}"
        ) from None


class EntryPointSegmenter:
    """A user's Python segmenter (``package.module:factory``) behind the checks of its output.

    Raises (``predict``):
        PerceptionError: labels of the wrong shape or dtype, class ids outside the classes, or
            probabilities of the wrong shape (naming the entry point).
    """

    def __init__(self, entry_point: str, config: PerceptionConfig | None = None) -> None:
        self.entry_point, self.config = entry_point, config
        inner = _import_factory(entry_point)
        try:
            self.inner = inner()
        except Exception as exc:
            raise PerceptionError(
                f"--perception: {entry_point} failed: {type(exc).__name__}: {exc}"
            ) from None
        if not callable(getattr(self.inner, "predict", None)) or not isinstance(
            getattr(self.inner, "name", None), str
        ):
            raise PerceptionError(
                f"--perception: {entry_point} returned {type(self.inner).__name__}, not a Segmenter "
                "(a str name and predict(rgb) -> Segmentation)"
            )
        self.name = self.inner.name
        if callable(getattr(self.inner, "predict_batch", None)):
            self.predict_batch = self._predict_batch

    def _checked(self, seg: Any, hw: tuple[int, int]) -> Segmentation:
        where = f"--perception: {self.entry_point}"
        labels = getattr(seg, "labels", None)
        if labels is None:
            raise PerceptionError(f"{where}: predict returned {type(seg).__name__}, not a Segmentation")
        labels = np.asarray(labels)
        if labels.shape != tuple(hw) or not np.issubdtype(labels.dtype, np.integer):
            raise PerceptionError(
                f"{where}: labels must be {hw} integer class ids, got {labels.dtype} {labels.shape}"
            )
        n = NUM_CLASSES if self.config is None else self.config.classes.num_classes
        bad = (labels < 0) | (labels >= n)
        if self.config is None:
            bad &= labels != UNKNOWN  # YCOR ids, or unknown
        if bad.any():
            raise PerceptionError(f"{where}: class id {int(labels[bad][0])} outside the {n} classes"
                                  + ("" if self.config is None else f" of {self.config.source}"))  # fmt: skip
        probs = getattr(seg, "probabilities", None)
        if probs is not None and np.shape(probs) != (*hw, n):
            raise PerceptionError(f"{where}: probabilities must be {(*hw, n)}, got {np.shape(probs)}")
        if self.config is None:
            return seg if isinstance(seg, Segmentation) else Segmentation(labels.astype(np.uint8), probs)
        if probs is None:
            return Segmentation(labels=self.config.classes.lut[labels.astype(np.intp)])
        return _to_ycor(np.asarray(probs, np.float32), self.config.classes, hw)

    def predict(self, rgb: np.ndarray) -> Segmentation:
        return self._checked(self.inner.predict(rgb), rgb.shape[:2])

    def _predict_batch(self, frames: np.ndarray) -> list[Segmentation]:
        return [
            self._checked(s, f.shape[:2])
            for s, f in zip(self.inner.predict_batch(frames), frames, strict=True)
        ]


def _import_factory(entry_point: str):
    factory = load_entry_point(entry_point, "--perception", PerceptionError)
    if not callable(factory):
        module, _, attr = entry_point.partition(":")
        raise PerceptionError(f"--perception: {module!r} has no callable {attr!r} ({entry_point!r})")
    return factory
