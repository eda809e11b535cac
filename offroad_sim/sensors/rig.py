"""A sensor *rig*: what the vehicle senses and how late its commands act, as a named, hashable value.

A rig has a depth model (:class:`DepthSpec`: ``exact`` or ``stereo``), camera effects
(:class:`CameraEffects`: motion blur, auto-exposure lag, sensor noise, JPEG), and timing (a
perception-to-actuation latency, first-order actuator lags). ``ideal`` is exact depth, no effects, no
latency, no lag: the simulator as it always was, bit for bit.

Rigs are YAML files (strict keys, units in the names); the shipped presets are in ``envs/rigs/``
with the figures they are modelled on::

    rig: my_rig                  # its name in scores and stack keys
    base: zed2i                  # optional: a preset (or file) whose values the keys below change
    depth: {model: stereo, baseline_m: 0.12, width_px: 1280, hfov_deg: 110, subpixel_px: 0.08,
            subpixel_step_px: 0.0625, correlation_px: 4, min_range_m: 0.3, max_range_m: 20,
            min_texture: 1.5, texture_window_px: 9}
    effects: {exposure_ms: 8, auto_exposure_tau_s: 0.3, noise_sigma: 0.01, jpeg_quality: 90}
    latency_ms: 150              # a number, or "measured" (the driver's own compute time)
    actuator_lag_s: {steer: 0.15, throttle_brake: 0.1}
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from offroad_sim.errors import InputError
from offroad_sim.io import read_yaml
from offroad_sim.resources import data_dir

DEPTH_MODELS = ("exact", "stereo", "sgbm")
MEASURED = "measured"  # latency_ms: the driver's own compute time, mapped into simulated time
# The rig stacks are judged under unless told otherwise (drive, evaluate, regress, campaigns, suites):
# a passive stereo camera with 150 ms from frame to actuation, what an off-road robot flies.
DEFAULT_RIG = "zed2i"
TOP_KEYS = {"rig", "base", "description", "depth", "effects", "latency_ms", "actuator_lag_s"}
LAG_KEYS = {"steer", "throttle_brake"}


class RigError(InputError):
    """A rig that cannot be used; the message names the file and key."""


@dataclass(frozen=True)
class DepthSpec:
    """The depth sensor.

    Attributes:
        model: ``exact`` (the renderer's depth), ``stereo`` (a single-view stereo model, see
            :mod:`offroad_sim.sensors.stereo`) or ``sgbm`` (OpenCV's semi-global matcher on a second
            rendered view ``baseline_m`` to the right, at the camera's resolution: slower, real
            artefacts; the pair's own size and noise fields do not apply).
        baseline_m: stereo baseline [m].
        width_px: width of the stereo pair's images [px]; with ``hfov_deg`` it sets the focal
            length the disparity is measured in, independent of the segmentation camera's.
        hfov_deg: horizontal field of view of the stereo pair [deg].
        subpixel_px: matching error, one standard deviation of the disparity [px of the pair].
        subpixel_step_px: the matcher's disparity step [px] (0: continuous).
        correlation_px: length over which the matching error is correlated [px of the pair] (a
            matching window's size; 1: independent pixels).
        min_range_m, max_range_m: depths outside this range are invalid [m].
        min_texture: pixels whose mean absolute grey-level gradient in the rendered image, over the
            matching window, is below this are invalid [grey levels per px of the rendered image]
            (0: keep all).
        texture_window_px: the matching window [px of the pair].
    """

    model: str = "exact"
    baseline_m: float = 0.0
    width_px: int = 0
    hfov_deg: float = 0.0
    subpixel_px: float = 0.0
    subpixel_step_px: float = 0.0
    correlation_px: float = 1.0
    min_range_m: float = 0.0
    max_range_m: float = math.inf
    min_texture: float = 0.0
    texture_window_px: int = 7

    @property
    def focal_px(self) -> float:
        """Focal length of the stereo pair [px]."""
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def disparity_sigma_px(self) -> float:
        """Standard deviation of the measured disparity [px]: matching error and quantisation."""
        return math.sqrt(self.subpixel_px**2 + self.subpixel_step_px**2 / 12.0)

    def depth_sigma_m(self, z_m: float) -> float:
        """RMS depth error at planar depth ``z_m`` [m]: z^2 * sigma_d / (f * B) (0 for ``exact``)."""
        if self.model != "stereo":
            return 0.0
        return z_m * z_m * self.disparity_sigma_px / (self.focal_px * self.baseline_m)


@dataclass(frozen=True)
class CameraEffects:
    """What the colour camera adds, deterministic per world seed.

    Attributes:
        exposure_ms: exposure time: motion blur from the vehicle's motion during it [ms] (0: none).
        auto_exposure_tau_s: time constant of the auto-exposure's gain [s] (0: no auto-exposure).
        auto_exposure_target: the mean grey level (0..1) the auto-exposure drives the image to.
        noise_sigma: sensor noise, one standard deviation on [0, 1] intensities (0: none).
        jpeg_quality: JPEG compression quality 1..100 (0: none).
    """

    exposure_ms: float = 0.0
    auto_exposure_tau_s: float = 0.0
    auto_exposure_target: float = 0.45
    noise_sigma: float = 0.0
    jpeg_quality: int = 0

    @property
    def any(self) -> bool:
        return bool(self.exposure_ms or self.auto_exposure_tau_s or self.noise_sigma or self.jpeg_quality)


@dataclass(frozen=True)
class Rig:
    """A named sensor rig (see the module docstring).

    Attributes:
        name: the rig's name (recorded in scores, part of stack keys).
        depth: the depth sensor.
        effects: the colour camera's effects.
        latency_ms: perception-to-actuation latency [ms]: a command computed from a frame acts this
            long after the frame was taken; or ``"measured"``.
        steer_lag_s, throttle_brake_lag_s: first-order actuator time constants [s] (0: none).
        description: where its figures come from.
    """

    name: str = "ideal"
    depth: DepthSpec = field(default_factory=DepthSpec)
    effects: CameraEffects = field(default_factory=CameraEffects)
    latency_ms: float | str = 0.0
    steer_lag_s: float = 0.0
    throttle_brake_lag_s: float = 0.0
    description: str = field(default="", compare=False)

    @property
    def is_ideal(self) -> bool:
        """Exact depth, no effects, no latency, no lag."""
        return self.depth.model == "exact" and not self.effects.any and not self.delays_commands

    @property
    def delays_commands(self) -> bool:
        """Whether commands act later or slower than the step they were given in."""
        return bool(self.latency_ms) or bool(self.steer_lag_s) or bool(self.throttle_brake_lag_s)

    def settings(self) -> dict[str, Any]:
        """Everything that changes what the vehicle senses and when it acts (not the name)."""
        out = dataclasses.asdict(self)
        del out["name"], out["description"]
        return out


IDEAL = Rig()


def rig_dir() -> Path:
    """The folder of the shipped rig presets (``envs/rigs``)."""
    return data_dir("envs") / "rigs"


def list_rigs() -> list[str]:
    """Names of the shipped rig presets."""
    return sorted(p.stem for p in rig_dir().glob("*.yaml"))


def _fail(source: str, key: str, message: str) -> RigError:
    return RigError(f"{source}: {key}: {message}")


def _number(value: Any, source: str, key: str, *, low: float = 0.0, high: float = math.inf,
            integer: bool = False) -> float:  # fmt: skip
    kind = "a whole number" if integer else "a number"
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if (
        isinstance(value, bool)
        or not ok
        or not low <= value <= high
        or (isinstance(value, float) and math.isnan(value))
    ):
        raise _fail(source, key, f"expected {kind} in [{low:g}, {high:g}], got {value!r}")
    return value


# Allowed range and integer-ness of the rig fields that are not plain non-negative numbers.
_BOUNDS: dict[str, tuple[float, float, bool]] = {
    "width_px": (1, 16384, True),
    "texture_window_px": (1, 16384, True),
    "jpeg_quality": (0, 100, True),
    "hfov_deg": (1.0, 179.0, False),
    "correlation_px": (1.0, 64.0, False),
    "auto_exposure_target": (0.05, 0.95, False),
    "noise_sigma": (0.0, 0.5, False),
}


def _section(cls, raw: Any, base, source: str, key: str):
    """``base`` with the fields of mapping ``raw`` replaced, each checked."""
    if raw is None:
        return base
    names = {f.name for f in dataclasses.fields(cls)}
    if not isinstance(raw, dict):
        raise _fail(source, key, f"expected a mapping with keys {sorted(names)}, got {raw!r}")
    unknown = sorted(set(raw) - names)
    if unknown:
        raise _fail(source, f"{key}.{unknown[0]}", f"unknown key; allowed: {', '.join(sorted(names))}")
    values = {}
    for name, value in raw.items():
        where = f"{key}.{name}"
        if name == "model":
            if value not in DEPTH_MODELS:
                raise _fail(source, where, f"expected one of {', '.join(DEPTH_MODELS)}, got {value!r}")
            values[name] = value
            continue
        low, high, integer = _BOUNDS.get(name, (0.0, math.inf, False))
        _number(value, source, where, low=low, high=high, integer=integer)
        values[name] = value if integer else float(value)
    return dataclasses.replace(base, **values)


def rig_from_dict(raw: Any, source: str = "<rig>") -> Rig:
    """Validates a rig mapping (see the module docstring); errors name ``source`` and the key."""
    if not isinstance(raw, dict):
        raise RigError(f"{source}: expected a mapping with keys {sorted(TOP_KEYS)}")
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise _fail(source, unknown[0], f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    name = raw.get("rig")
    if not isinstance(name, str) or not name or "/" in name:
        raise _fail(source, "rig", f"expected a non-empty name without '/', got {name!r}")
    base = IDEAL
    if "base" in raw:
        if not isinstance(raw["base"], str):
            raise _fail(source, "base", f"expected a rig name or file, got {raw['base']!r}")
        base = load_rig(raw["base"])
    depth = _section(DepthSpec, raw.get("depth"), base.depth, source, "depth")
    effects = _section(CameraEffects, raw.get("effects"), base.effects, source, "effects")
    latency = raw.get("latency_ms", base.latency_ms)
    if latency != MEASURED:
        latency = float(_number(latency, source, "latency_ms", high=5000.0))
    lags = raw.get("actuator_lag_s", {})
    if not isinstance(lags, dict) or set(lags) - LAG_KEYS:
        bad = sorted(set(lags) - LAG_KEYS) if isinstance(lags, dict) else []
        raise _fail(source, "actuator_lag_s" + (f".{bad[0]}" if bad else ""),
                    f"expected a mapping with keys {', '.join(sorted(LAG_KEYS))}")  # fmt: skip
    steer = float(_number(lags.get("steer", base.steer_lag_s), source, "actuator_lag_s.steer", high=10.0))
    throttle = float(_number(lags.get("throttle_brake", base.throttle_brake_lag_s), source,
                             "actuator_lag_s.throttle_brake", high=10.0))  # fmt: skip
    if depth.model in ("stereo", "sgbm"):
        for key in ("baseline_m", "width_px", "hfov_deg") if depth.model == "stereo" else ("baseline_m",):
            if not getattr(depth, key):
                raise _fail(source, f"depth.{key}", "the stereo model needs it (> 0)")
        if depth.max_range_m <= depth.min_range_m:
            raise _fail(source, "depth.max_range_m", f"must exceed min_range_m ({depth.min_range_m})")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise _fail(source, "description", "expected text")
    return Rig(name, depth, effects, latency, steer, throttle, description)


@functools.lru_cache(maxsize=64)
def _read_rig(path: str, _mtime_ns: int, _size: int) -> Rig:
    """A rig file parsed once per version of it (stacks ask for their rig at every key and score)."""
    return rig_from_dict(read_yaml(path, RigError, "rig file"), path)


def load_rig(name_or_file: str | Path | Rig, *, latency_ms: float | str | None = None) -> Rig:
    """A shipped preset by name, a rig YAML file, or a :class:`Rig` as is; ``latency_ms`` overrides
    its latency (the CLI's ``--latency-ms``).

    Raises:
        RigError: an unknown name, an unreadable or invalid file (naming the file and key).
    """
    if isinstance(name_or_file, Rig):
        rig = name_or_file
    else:
        text = str(name_or_file)
        path = (
            rig_dir() / f"{text}.yaml"
            if "/" not in text and not text.endswith((".yaml", ".yml"))
            else Path(text)
        )
        if not path.is_file():
            raise RigError(
                f"--rig: {text!r} is neither a shipped rig ({', '.join(list_rigs())}) nor a rig file"
            )
        stat = path.stat()
        rig = _read_rig(str(path), stat.st_mtime_ns, stat.st_size)
    if latency_ms is not None:
        if latency_ms != MEASURED:
            latency_ms = float(_number(latency_ms, "--latency-ms", "latency_ms", high=5000.0))
        rig = dataclasses.replace(rig, latency_ms=latency_ms, name=f"{rig.name}@{latency_ms}ms")
    return rig
