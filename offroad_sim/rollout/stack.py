"""A *stack*: the named, hashable driver configuration that drive, evaluate, campaigns, suites,
studies and training all drive with, and the one function that turns it into a driver.

A stack is the perception (``oracle``, ``default``, a checkpoint folder, a model file or a Python
entry point, see :mod:`offroad_sim.perception.runtime.resolve`), the pilot's settings
(hazard confidence gate, hazard memory, rise test), the camera size, the sensor rig (what the
vehicle senses and how late its commands act) and, optionally, a trained policy with or without the
braking shield. Its ``key`` hashes the settings (not the name), and a
policy stack's key includes the SHA-256 of the policy's weights, so rows driven by a policy
retrained in place never pass for the new one's.

Drivers other than the pilot *register* by kind (:func:`register_driver`, or an entry point in the
``offroad_sim.drivers`` group); the trained policies of :mod:`offroad_sim.learn` register as
``policy``. This layer never imports the layers above it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY, HazardMemoryConfig
from offroad_sim.errors import InputError
from offroad_sim.io import load_entry_point as io_load_entry_point
from offroad_sim.perception.runtime.resolve import (
    check_perception,
    file_digest,
    module_digest,
    perception_identity,
)
from offroad_sim.resources import POLICY_HEAD_FILE, POLICY_META_FILE, POLICY_MODEL_FILE, policy_dir
from offroad_sim.rollout.driver import Driver
from offroad_sim.rollout.pilot import PilotDriver
from offroad_sim.sensors.rig import DEFAULT_RIG, MEASURED, Rig, RigError, load_rig
from offroad_sim.traversability import DEFAULT_CONFIG, TraversabilityConfig

STACK_KEYS = {"name", "perception", "perception_config", "hazard_memory", "hazard_min_confidence",
              "hazard_needs_rise", "rise_sigmas", "trail_run_sigmas", "camera_px", "policy", "shield", "rig",
              "latency_ms", "driver"}  # fmt: skip
DRIVER_GROUP = "offroad_sim.drivers"  # entry-point group of driver factories, by kind

# A driver factory: (stack, pilot traversability settings, hazard memory) -> Driver.
DriverFactory = Callable[["Stack", TraversabilityConfig, "HazardMemoryConfig | None"], Driver]
_FACTORIES: dict[str, DriverFactory] = {}
# Views a hazard needs under a rig that measures depth, with the rise gate on: each view is then
# the segmenter's label and the depth's rise, two kinds of evidence (exact depth: the memory's own 3).
RIG_MEMORY_FRAMES = 2


@dataclass(frozen=True)
class Stack:
    """A named driver configuration: the pilot, or a trained policy, on a segmenter, with its settings.

    Attributes:
        name: unique within a campaign.
        perception: ``oracle``, ``default``, a checkpoint folder, ``FILE.onnx``/``FILE.pt`` or
            ``package.module:factory`` (see :mod:`offroad_sim.perception.runtime.resolve`).
        hazard_memory: views a hazard needs before the pilot (or the shield) brakes (None: the
            default, see :meth:`memory_frames`).
        hazard_min_confidence: the pilot's (or the shield's) hazard confidence gate (None: default).
        camera_px: forward camera size [px].
        policy: a policy folder or ``default`` drives instead of the pilot (None: the pilot).
        shield: the braking shield guards the policy.
        hazard_needs_rise: predicted hazards brake only where depth shows them rising
            (``TraversabilityConfig.hazard_needs_rise``); None: on under a rig that measures depth
            (stereo, SGBM), off with exact depth (see :meth:`needs_rise`).
        rig: the sensor rig, a shipped preset name or a rig file (:mod:`offroad_sim.sensors`;
            default :data:`~offroad_sim.sensors.rig.DEFAULT_RIG`, ``ideal`` for exact sensing).
        latency_ms: overrides the rig's latency [ms] (or ``"measured"``; None: the rig's own).
        driver: a user's own driver, ``package.module:factory``: ``factory(stack)`` returns an
            object with ``name``, ``reset(env)`` and ``act(env, obs, info)`` (the
            :class:`~offroad_sim.rollout.driver.Driver` protocol) that drives instead of the pilot;
            imported by name, so it works in spawned workers and on Ray.
        perception_config: a model file's or entry point's ``perception.yaml`` (None: the one
            beside the model file).
        rise_sigmas: how many standard deviations of the rig's depth noise a rise must clear
            (``TraversabilityConfig.rise_sigmas``; None: the default).
        trail_run_sigmas: how many standard deviations of the rig's run noise the slope test allows
            on trail-labelled pixels (``TraversabilityConfig.trail_run_sigmas``; None: 0, no
            allowance). Opt-in: it removes phantom brakes on rough trail under stereo noise but can
            delay a stop for a rock on the trail (docs/sensing.md).
    """

    name: str
    perception: str = "oracle"
    hazard_memory: int | None = None
    hazard_min_confidence: float | None = None
    camera_px: int = 128
    policy: str | None = None
    shield: bool = False
    hazard_needs_rise: bool | None = None
    rig: str = DEFAULT_RIG
    latency_ms: float | str | None = None
    driver: str | None = None
    perception_config: str | None = None
    rise_sigmas: float | None = None
    trail_run_sigmas: float | None = None

    def sensor_rig(self) -> Rig:
        """The stack's rig, loaded (see :func:`offroad_sim.sensors.load_rig`).

        Raises:
            RigError: an unknown preset or a bad rig file (naming the file and key).
        """
        return load_rig(self.rig, latency_ms=self.latency_ms)

    def needs_rise(self) -> bool:
        """Whether predicted hazards need a rise: ``hazard_needs_rise`` where it is set, else on
        under a rig that measures depth (its noise makes the segmenter's flat look-alikes, taken for
        obstacles, brake; the depth test has the last word) and off with exact depth."""
        if self.hazard_needs_rise is not None:
            return self.hazard_needs_rise
        return self.sensor_rig().depth.model != "exact"

    def memory_frames(self) -> int | None:
        """Views a hazard needs: ``hazard_memory`` where it is set; else :data:`RIG_MEMORY_FRAMES`
        under a rig that measures depth with the rise gate on (a view needs both the label and the
        depth's rise there, and at 7 m/s a third view came too late for a small rock); None (the
        memory's default, 3) otherwise."""
        if self.hazard_memory is not None:
            return self.hazard_memory
        if self.needs_rise() and self.sensor_rig().depth.model != "exact":
            return RIG_MEMORY_FRAMES
        return None

    def settings(self) -> dict[str, Any]:
        """Everything that changes how the stack drives (the name does not). A pilot stack leaves
        out ``policy`` and ``shield``, so its key is the one it had before policies existed."""
        out = {k: v for k, v in asdict(self).items()
               if k not in ("name", "rig", "latency_ms", "driver", "perception_config")}  # fmt: skip
        if self.driver is not None:  # the code, not only its name: a driver edited in place is another stack
            out["driver"] = {"entry_point": self.driver, "sha256": module_digest(self.driver)}
        source = perception_identity(self.perception, self.perception_config)
        if source is not None:  # the model file's bytes and its config: retrained in place is another stack
            out["perception_source"] = source
        rig = self.sensor_rig()
        if not rig.is_ideal:  # the rig's values, not its name: a rig file edited in place is another stack
            out["rig"] = rig.settings()
        out["hazard_memory"] = self.memory_frames()  # the behaviour, not how it was asked for
        if self.needs_rise():
            out["hazard_needs_rise"] = True
        else:  # so that stacks without it keep the keys they had
            del out["hazard_needs_rise"]
        if self.rise_sigmas is None:
            del out["rise_sigmas"]
        out["trail_run_sigmas"] = self.traversability().trail_run_sigmas  # the behaviour, as for the memory
        if not out["trail_run_sigmas"]:  # so that stacks without it keep the keys they had
            del out["trail_run_sigmas"]
        if self.policy is None and not self.shield:
            del out["policy"], out["shield"]
        else:  # the weights, not only the path: a policy retrained in place is another stack
            out["policy_sha256"] = _policy_digest(self.policy)
            # and its brake head, weights and settings (folders without one keep their keys)
            head = _brake_head_identity(self.policy)
            if head is not None:
                out["brake_head"] = head
        return out

    @property
    def key(self) -> str:
        """Short SHA-256 of :meth:`settings`."""
        return hashlib.sha256(json.dumps(self.settings(), sort_keys=True).encode()).hexdigest()[:16]

    def traversability(self) -> TraversabilityConfig:
        """The pilot's (or the shield's) traversability settings for this stack's rig (see
        :func:`pilot_config`)."""
        return pilot_config(
            self.hazard_min_confidence, hazard_needs_rise=self.needs_rise(), rig=self.sensor_rig(),
            rise_sigmas=self.rise_sigmas, trail_run_sigmas=self.trail_run_sigmas,
        )  # fmt: skip

    def memory(self) -> HazardMemoryConfig | None:
        """The pilot's (or the shield's) hazard memory (see :func:`hazard_memory_config`)."""
        return hazard_memory_config(self.memory_frames())

    def record(self) -> dict[str, Any]:
        """What an episode's score records of the stack that drove it."""
        source = perception_identity(self.perception, self.perception_config)
        return {"perception": self.perception, **({"perception_source": source} if source else {}),
                "policy": self.policy, "shield": self.shield,
                **pilot_settings(self.traversability(), self.memory()), "rig": self.sensor_rig().name}  # fmt: skip


def load_entry_point(entry_point: str, flag: str = "--driver"):
    """The object ``package.module:name`` names (:func:`offroad_sim.io.load_entry_point`).

    Raises:
        InputError: a malformed name, a module that does not import, or no such attribute (each
            naming the entry point).
    """
    return io_load_entry_point(entry_point, flag, InputError)


def user_driver(stack: Stack) -> Driver:
    """The driver of a stack with ``driver``: its factory called with the stack, checked against the
    Driver protocol.

    Raises:
        InputError: the entry point does not load, fails, or returns no Driver (naming it).
    """
    factory = load_entry_point(stack.driver)
    try:
        driver = factory(stack)
    except Exception as exc:
        raise InputError(f"--driver: {stack.driver} failed: {type(exc).__name__}: {exc}") from None
    missing = [m for m in ("reset", "act") if not callable(getattr(driver, m, None))]
    if missing or not isinstance(getattr(driver, "name", None), str):
        what = f"no {', '.join(missing)} method" if missing else "no name (a str)"
        raise InputError(f"--driver: {stack.driver} returned {type(driver).__name__} with {what}; "
                         "a driver has name, reset(env) and act(env, obs, info)")  # fmt: skip
    return driver


def _policy_digest(policy: str | None) -> str | None:
    """SHA-256 (16 hex digits) of a policy folder's ``model.zip``, or None when it is absent."""
    if policy is None:
        return None
    path = policy_dir(policy) / POLICY_MODEL_FILE
    if not path.is_file():
        return None
    return file_digest(path)


def _brake_head_identity(policy: str | None) -> dict[str, Any] | None:
    """A policy folder's brake head as it drives: ``policy.json``'s ``brake_head`` section and the
    SHA-256 (16 hex digits) of the weights file it names; None without one (or without a readable
    ``policy.json``: loading the policy reports that)."""
    if policy is None:
        return None
    folder = policy_dir(policy)
    try:
        head = json.loads((folder / POLICY_META_FILE).read_text()).get("brake_head")
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(head, dict):
        return None
    weights = folder / str(head.get("file", POLICY_HEAD_FILE))
    return {"settings": head, "sha256": file_digest(weights) if weights.is_file() else None}


def _is_count_of_sigmas(value: Any) -> bool:
    """Whether ``value`` is a number >= 0 (not a bool): a count of standard deviations."""
    return not isinstance(value, bool) and isinstance(value, (int, float)) and value >= 0


def pilot_config(
    hazard_min_confidence: float | None = None,
    *,
    hazard_needs_rise: bool = False,
    rig: Rig | None = None,
    rise_sigmas: float | None = None,
    trail_run_sigmas: float | None = None,
) -> TraversabilityConfig:
    """The pilot's traversability settings, with the hazard confidence gate replaced if given and,
    with ``hazard_needs_rise``, predicted hazards counted only where depth shows them rising
    (``TraversabilityConfig.hazard_needs_rise``). With a ``rig``, the pilot knows its sensor as its
    designers would: the stereo depth error (the rise test asks a rise above it at each range) and
    the latency (the corridor tested is that of the pose a command acts at, see
    ``TraversabilityConfig.latency_s``); the ideal rig changes nothing. ``rise_sigmas`` replaces
    how many standard deviations of that depth error a rise must clear; ``trail_run_sigmas`` sets
    the slope test's run-noise allowance on trail-labelled pixels (default 0; with exact depth it
    has no effect).

    Raises:
        InputError: a gate outside [0, 1], a negative ``rise_sigmas`` or ``trail_run_sigmas``.
    """
    config = DEFAULT_CONFIG
    if hazard_min_confidence is not None:
        if not 0.0 <= hazard_min_confidence <= 1.0:
            raise InputError(
                f"--hazard-min-confidence: expected a number in [0, 1], got {hazard_min_confidence!r}"
            )
        config = dataclasses.replace(config, hazard_min_confidence=float(hazard_min_confidence))
    if hazard_needs_rise:
        config = dataclasses.replace(config, hazard_needs_rise=True)
    for flag, field, value in (("--rise-sigmas", "rise_sigmas", rise_sigmas),
                               ("--trail-run-sigmas", "trail_run_sigmas", trail_run_sigmas)):  # fmt: skip
        if value is not None:
            if not _is_count_of_sigmas(value):
                raise InputError(f"{flag}: expected a number >= 0, got {value!r}")
            config = dataclasses.replace(config, **{field: float(value)})
    if rig is not None and rig.depth.model == "stereo":
        spec = rig.depth
        config = dataclasses.replace(
            config,
            depth_sigma_per_m2=spec.disparity_sigma_px / (spec.focal_px * spec.baseline_m),
        )
    if rig is not None and rig.latency_ms != MEASURED and rig.latency_ms:
        config = dataclasses.replace(config, latency_s=float(rig.latency_ms) / 1000.0)
    return config


def hazard_memory_config(frames: int | None = None) -> HazardMemoryConfig | None:
    """The pilot's hazard memory: the default one for None, none for 0, else one confirming after
    ``frames`` views.

    Raises:
        InputError: a negative frame count.
    """
    if frames is None:
        return DEFAULT_HAZARD_MEMORY
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
        raise InputError(f"--hazard-memory: expected a whole number of frames >= 0, got {frames!r}")
    if frames == 0:
        return None
    return dataclasses.replace(
        DEFAULT_HAZARD_MEMORY,
        confirm_frames=frames,
        max_evidence=max(frames, DEFAULT_HAZARD_MEMORY.max_evidence),
    )


def pilot_settings(config: TraversabilityConfig, memory: HazardMemoryConfig | None) -> dict[str, Any]:
    """The pilot settings recorded in scores and campaign summaries."""
    return {
        "hazard_min_confidence": config.hazard_min_confidence,
        "hazard_memory_frames": 0 if memory is None else memory.confirm_frames,
        "hazard_needs_rise": config.hazard_needs_rise,
        "rise_sigmas": config.rise_sigmas,
        "trail_run_sigmas": config.trail_run_sigmas,
    }


def register_driver(kind: str, factory: DriverFactory) -> None:
    """Makes ``factory(stack, config, memory)`` the driver of stacks of ``kind`` (``policy``: stacks
    with a policy). Registered factories win over entry points of the same kind."""
    _FACTORIES[kind] = factory


def driver_factory(kind: str) -> DriverFactory:
    """The factory registered for ``kind``, else the ``offroad_sim.drivers`` entry point of that name.

    Raises:
        InputError: nothing provides ``kind``.
    """
    if kind not in _FACTORIES:
        found = [ep for ep in metadata.entry_points(group=DRIVER_GROUP) if ep.name == kind]
        if not found:
            raise InputError(
                f"no driver of kind {kind!r} is registered (entry-point group {DRIVER_GROUP}); "
                "is offroad-sim installed (pip install -e .)?"
            )
        _FACTORIES[kind] = found[0].load()
    return _FACTORIES[kind]


def make_driver(stack: Stack) -> Driver:
    """THE stack -> driver resolution: the pilot on the stack's perception with its settings, or the
    registered ``policy`` driver (a trained policy, optionally with the braking shield, whose hazard
    test takes the pilot's settings).

    Raises:
        InputError: ``shield`` without a policy, a bad pilot setting or policy folder.
    """
    if stack.driver is not None:
        if stack.policy is not None or stack.shield:
            raise InputError(
                "--driver: a user's driver drives instead of the pilot or a policy; drop --policy/--shield"
            )
        return user_driver(stack)
    config, memory = stack.traversability(), stack.memory()
    if stack.policy is None:
        if stack.shield:
            raise InputError("--shield: the braking shield guards a policy; give --policy DIR|default")
        return PilotDriver(stack.perception, config, memory, perception_config=stack.perception_config)
    return driver_factory("policy")(stack, config, memory)


def _fail(error: type[InputError], source: str, key: str, message: str) -> InputError:
    return error(f"{source}: {key}: {message}")


def stack_from_dict(
    raw: Any,
    source: str = "stack",
    *,
    where: str = "stack",
    error: type[InputError] = InputError,
    default_rig: str = DEFAULT_RIG,
) -> Stack:
    """Validates one stack mapping (the keys of :data:`STACK_KEYS`); errors name ``source`` (the
    file) and ``where`` (e.g. ``stacks[2]``) with the key, and are of class ``error``. A stack
    without ``rig`` gets ``default_rig``."""
    if not isinstance(raw, dict):
        raise _fail(error, source, where, f"expected a mapping with keys {sorted(STACK_KEYS)}, got {raw!r}")
    unknown = set(raw) - STACK_KEYS
    if unknown:
        raise _fail(error, source, f"{where}.{sorted(unknown)[0]}",
                    f"unknown key; allowed: {', '.join(sorted(STACK_KEYS))}")  # fmt: skip
    name = raw.get("name")
    if not isinstance(name, str) or not name or "/" in name:
        raise _fail(error, source, f"{where}.name", f"expected a non-empty name without '/', got {name!r}")
    perception = raw.get("perception", "oracle")
    perception_config = raw.get("perception_config")
    if perception_config is not None and not isinstance(perception_config, str):
        raise _fail(
            error, source, f"{where}.perception_config", f"expected a file path, got {perception_config!r}"
        )
    if not isinstance(perception, str):
        raise _fail(error, source, f"{where}.perception", f"expected a string, got {perception!r}")
    try:
        check_perception(perception, perception_config)
    except InputError as err:
        raise _fail(error, source, f"{where}.perception", str(err)) from None
    memory = raw.get("hazard_memory")
    if memory is not None and (isinstance(memory, bool) or not isinstance(memory, int) or memory < 0):
        raise _fail(error, source, f"{where}.hazard_memory",
                    f"expected a whole number of frames >= 0, got {memory!r}")  # fmt: skip
    gate = raw.get("hazard_min_confidence")
    if gate is not None and (
        isinstance(gate, bool) or not isinstance(gate, (int, float)) or not 0 <= gate <= 1
    ):
        raise _fail(
            error, source, f"{where}.hazard_min_confidence", f"expected a number in [0, 1], got {gate!r}"
        )
    px = raw.get("camera_px", 128)
    if isinstance(px, bool) or not isinstance(px, int) or not 16 <= px <= 1024:
        raise _fail(error, source, f"{where}.camera_px",
                    f"expected a whole number of pixels in 16..1024, got {px!r}")  # fmt: skip
    policy = raw.get("policy")
    if policy is not None and (
        not isinstance(policy, str) or (policy != "default" and not Path(policy).is_dir())
    ):
        raise _fail(error, source, f"{where}.policy", f"expected default or a policy folder, got {policy!r}")
    shield = raw.get("shield", False)
    if not isinstance(shield, bool):
        raise _fail(error, source, f"{where}.shield", f"expected true or false, got {shield!r}")
    if shield and policy is None:
        raise _fail(error, source, f"{where}.shield", "the braking shield guards a policy: give policy too")
    needs_rise = raw.get("hazard_needs_rise")
    if needs_rise is not None and not isinstance(needs_rise, bool):
        raise _fail(
            error, source, f"{where}.hazard_needs_rise", f"expected true or false, got {needs_rise!r}"
        )
    sigmas, run_sigmas = raw.get("rise_sigmas"), raw.get("trail_run_sigmas")
    for key, value in (("rise_sigmas", sigmas), ("trail_run_sigmas", run_sigmas)):
        if value is not None and not _is_count_of_sigmas(value):
            raise _fail(error, source, f"{where}.{key}", f"expected a number >= 0, got {value!r}")
    rig = raw.get("rig", default_rig)
    latency = raw.get("latency_ms")
    if (
        latency is not None
        and latency != MEASURED
        and (isinstance(latency, bool) or not isinstance(latency, (int, float)))
    ):
        raise _fail(
            error, source, f"{where}.latency_ms", f"expected a number of ms or 'measured', got {latency!r}"
        )
    driver = raw.get("driver")
    if driver is not None and (not isinstance(driver, str) or ":" not in driver):
        raise _fail(error, source, f"{where}.driver", f"expected package.module:factory, got {driver!r}")
    if driver is not None and (policy is not None or shield):
        raise _fail(
            error, source, f"{where}.driver", "a user's driver drives instead of a policy: drop policy/shield"
        )
    stack = Stack(name, perception, memory, None if gate is None else float(gate), px, policy, shield, needs_rise,
                  str(rig), latency, driver, perception_config, None if sigmas is None else float(sigmas),
                  None if run_sigmas is None else float(run_sigmas))  # fmt: skip
    try:
        stack.sensor_rig()
    except RigError as err:
        raise _fail(error, source, f"{where}.rig", str(err)) from None
    return stack
