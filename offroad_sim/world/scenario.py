"""Scenario files: strict YAML loading into frozen dataclasses.

A scenario names every knob of a world (terrain, trail, vegetation, obstacles, confounders, sun,
camera). Loading is strict: an unknown key, a wrong type or an out-of-range value raises
``ScenarioError`` naming the file, the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

import yaml

from offroad_sim.errors import InputError
from offroad_sim.resources import data_dir

SHADOW_MODES = ("baked", "realtime", "off")


class ScenarioError(InputError):
    """A scenario file or value is invalid; the message names the file and the key."""


def _num(default: float, lo: float, hi: float, doc: str) -> Any:
    return field(default=default, metadata={"range": (lo, hi), "doc": doc})


@dataclass(frozen=True)
class TerrainSpec:
    """Terrain heights: fractal value noise plus a smooth trail bed."""

    cell_m: float = _num(0.5, 0.1, 2.0, "heightfield vertex spacing [m]")
    margin_m: float = _num(30.0, 5.0, 200.0, "ground around the trail's bounding box [m]")
    amplitude_m: float = _num(1.5, 0.0, 20.0, "peak-to-mean height of the largest noise octave [m]")
    feature_m: float = _num(30.0, 2.0, 200.0, "wavelength of the largest noise octave [m]")
    octaves: int = _num(4, 1, 8, "number of noise octaves")
    roughness: float = _num(0.45, 0.0, 1.0, "amplitude ratio between successive octaves")
    tile_m: float = _num(16.0, 4.0, 64.0, "side of one heightfield tile [m] (render culling unit)")


@dataclass(frozen=True)
class TrailSpec:
    """The trail from start to goal."""

    length_m: float = _num(90.0, 20.0, 1000.0, "trail length along its centre line [m]")
    width_m: float = _num(3.2, 1.8, 10.0, "trail width [m]")
    max_curvature_per_m: float = _num(0.04, 0.0, 0.2, "largest centre-line curvature [1/m]")
    curve_wavelength_m: float = _num(40.0, 5.0, 500.0, "typical distance between bends [m]")
    smoothing_m: float = _num(6.0, 0.5, 50.0, "length over which the trail bed smooths heights [m]")
    shoulder_m: float = _num(2.0, 0.0, 10.0, "flattened strip beside the trail, blending to terrain [m]")
    rough_fraction: float = _num(0.2, 0.0, 1.0, "share of the trail length that is rough trail")
    rough_segment_m: float = _num(12.0, 2.0, 200.0, "typical length of one rough segment [m]")
    rough_bump_m: float = _num(0.04, 0.0, 0.3, "height of bumps on rough segments [m]")


@dataclass(frozen=True)
class VegetationSpec:
    """Trees, bushes, grass tufts and dense undergrowth beside the trail."""

    trees_per_ha: float = _num(60.0, 0.0, 1000.0, "tree density off the trail [1/ha]")
    tree_clearance_m: float = _num(2.5, 0.5, 50.0, "smallest gap between trunk and trail edge [m]")
    bushes_per_ha: float = _num(120.0, 0.0, 2000.0, "bush density off the trail [1/ha]")
    bush_clearance_m: float = _num(1.2, 0.3, 50.0, "smallest gap between bush and trail edge [m]")
    grass_tufts_per_ha: float = _num(300.0, 0.0, 5000.0, "visual grass tufts (traversable) [1/ha]")
    undergrowth_share: float = _num(0.15, 0.0, 0.8, "share of off-trail ground that is low vegetation")
    undergrowth_clearance_m: float = _num(2.0, 0.5, 50.0, "undergrowth kept this far from the trail edge [m]")


@dataclass(frozen=True)
class ObstacleSpec:
    """Rocks and logs: collidable obstacles."""

    rocks_beside_trail: int = _num(8, 0, 500, "rocks within a few metres of the trail edge")
    rocks_on_trail: int = _num(0, 0, 50, "rocks on the trail surface")
    logs_on_trail: int = _num(0, 0, 50, "logs lying across the trail")
    rock_radius_m: float = _num(0.45, 0.15, 2.0, "typical rock radius [m]")


@dataclass(frozen=True)
class ConfounderSpec:
    """Things that fool a segmenter into a needless stop; all recorded as ground truth."""

    shadow_trees: int = _num(0, 0, 200, "extra trees placed so their shadows fall across the trail")
    mud_patches: int = _num(2, 0, 200, "dark wet or mud patches on the trail (still trail)")
    puddles: int = _num(1, 0, 200, "puddles on the trail (class puddle, traversable)")
    leaf_litter: int = _num(2, 0, 200, "leaf-litter patches on the trail (still trail)")


@dataclass(frozen=True)
class SunSpec:
    """The directional sun light."""

    azimuth_deg: float = _num(135.0, -360.0, 360.0, "direction the sun shines from, CCW from +x [deg]")
    azimuth_relative_to_trail: bool = field(
        default=False, metadata={"doc": "azimuth_deg counts from the trail's start-to-goal direction"}
    )
    elevation_deg: float = _num(45.0, 5.0, 90.0, "sun height above the horizon [deg]")
    intensity: float = _num(0.8, 0.0, 2.0, "diffuse intensity of the sun")
    ambient: float = _num(0.35, 0.0, 1.0, "ambient light intensity")
    shadows: str = field(
        default="baked",
        metadata={
            "choices": SHADOW_MODES,
            "doc": "baked: tree shadows ray-cast into the ground texture (exact, free to render); "
            "realtime: MuJoCo shadow mapping (every prop, costly); off: none",
        },
    )


@dataclass(frozen=True)
class CameraSpecConfig:
    """The forward camera on the chassis."""

    fovy_deg: float = _num(60.0, 20.0, 120.0, "vertical field of view [deg]")
    pitch_deg: float = _num(12.0, -10.0, 60.0, "downward pitch [deg]")
    height_m: float = _num(1.6, 0.5, 3.0, "lens height above the ground [m]")
    far_m: float = _num(60.0, 10.0, 500.0, "far clipping distance; farther terrain renders as sky [m]")


@dataclass(frozen=True)
class Scenario:
    """A complete scenario: one world recipe; a seed picks one world from it."""

    name: str = "unnamed"
    description: str = ""
    terrain: TerrainSpec = field(default_factory=TerrainSpec)
    trail: TrailSpec = field(default_factory=TrailSpec)
    vegetation: VegetationSpec = field(default_factory=VegetationSpec)
    obstacles: ObstacleSpec = field(default_factory=ObstacleSpec)
    confounders: ConfounderSpec = field(default_factory=ConfounderSpec)
    sun: SunSpec = field(default_factory=SunSpec)
    camera: CameraSpecConfig = field(default_factory=CameraSpecConfig)
    raster_cell_m: float = _num(0.1, 0.02, 0.1, "class raster cell size [m]")

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (the YAML schema)."""
        return dataclasses.asdict(self)


def _build(cls: type, values: Any, where: str, source: str) -> Any:
    if not isinstance(values, dict):
        raise ScenarioError(
            f"{source}: {where or 'top level'}: expected a mapping, got {type(values).__name__}"
        )
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        prefix = f"{where}." if where else ""
        raise ScenarioError(
            f"{source}: unknown key {prefix}{unknown[0]}; allowed keys: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, value in values.items():
        key = f"{where}.{name}" if where else name
        hint = hints[name]
        f = fields[name]
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, key, source)
            continue
        kwargs[name] = _check_value(value, hint, f.metadata.get("range"), key, source)
        choices = f.metadata.get("choices")
        if choices and value not in choices:
            raise ScenarioError(f"{source}: {key}: {value!r} is not allowed; allowed: {', '.join(choices)}")
    return cls(**kwargs)


def _check_value(value: Any, hint: type, bounds: tuple | None, key: str, source: str) -> Any:
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{source}: {key}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{source}: {key}: expected a string, got {value!r}")
        return value
    if hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
        kind = "an integer"
    else:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        kind = "a number"
    lo, hi = bounds if bounds else (-math.inf, math.inf)
    if not ok:
        raise ScenarioError(f"{source}: {key}: expected {kind} in [{lo}, {hi}], got {value!r}")
    if not lo <= value <= hi:
        raise ScenarioError(f"{source}: {key}: {value!r} is out of range; allowed: [{lo}, {hi}]")
    return hint(value)


def scenario_from_dict(values: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Builds a Scenario from a nested mapping, strictly (see module docstring)."""
    return _build(Scenario, values, "", source)


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``envs/``."""
    return sorted(p.stem for p in data_dir("envs").glob("*.yaml"))


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario name (``trail_easy``) or a path to a YAML file -> the file's path.

    Raises:
        ScenarioError: not a name or path (e.g. a YAML null or number), or no such scenario.
    """
    if not isinstance(name_or_path, str | Path) or not str(name_or_path):
        raise ScenarioError(
            f"scenario: expected a scenario name ({', '.join(list_scenarios())}) or a YAML file, got {name_or_path!r}"
        )
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ScenarioError(f"{path}: scenario file not found")
        return path
    shipped = data_dir("envs") / f"{name_or_path}.yaml"
    if not shipped.is_file():
        raise ScenarioError(
            f"unknown scenario {str(name_or_path)!r}; shipped: {', '.join(list_scenarios())} (or give a .yaml path)"
        )
    return shipped


def load_scenario(name_or_path: str | Path | Scenario) -> Scenario:
    """Loads a scenario by shipped name or path (a Scenario passes through)."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    path = resolve_scenario_path(name_or_path)
    try:
        values = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ScenarioError(f"{path}: not valid YAML: {err}") from err
    values = {} if values is None else values
    if isinstance(values, dict) and "name" not in values:
        values = {**values, "name": path.stem}
    return scenario_from_dict(values, str(path))
