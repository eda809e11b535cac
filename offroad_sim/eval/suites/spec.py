"""Suite files (YAML, strict): controlled braking cases, each one element in front of a moving vehicle.

```yaml
suite: braking
description: ...
defaults: {scenario: trail_easy, seed: 3}    # optional: values every case starts from
cases:
  - id: shadow_band_low_sun_6mps     # stable, unique; becomes the test id
    expect: no_brake                 # no_brake | stop
    scenario: trail_easy             # base scenario: terrain, vegetation, light
    seed: 3                          # world seed of the base scenario
    speed_mps: 6.0                   # the vehicle starts at this speed and the pilot holds it
    place: {kind: shadow, at_m: 20.0, width_m: 2.0}
    sun: {elevation_deg: 25.0, azimuth_deg: 80.0}   # optional; azimuth from the direction of travel
    window_after_m: 5.0              # optional: the case ends this far past the element [m]
    quick: true                      # optional: part of the --quick subset
```

``place`` keys: ``kind`` (shadow, puddle, mud, leaf_litter, rock, log, gap), ``at_m``, and
optionally ``width_m``, ``size_m``, ``lateral_m``, ``gap_m``, ``rgb`` (see
:class:`offroad_sim.world.placement.Placement`). Every error names the file, the case (by index
and id) and the key, with what is allowed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from offroad_sim.errors import InputError
from offroad_sim.io import read_yaml
from offroad_sim.resources import data_dir
from offroad_sim.world.placement import PLACE_KINDS, SOLID_KINDS, Placement

EXPECTS = ("no_brake", "stop")
TOP_KEYS = {"suite", "description", "defaults", "cases"}
CASE_KEYS = {"id", "expect", "scenario", "seed", "speed_mps", "place", "sun", "window_after_m", "quick"}
PLACE_KEYS = {"kind", "at_m", "width_m", "size_m", "lateral_m", "gap_m", "rgb"}
SUN_KEYS = {"elevation_deg", "azimuth_deg"}
ID_PATTERN = re.compile(r"^[A-Za-z0-9_.-]+$")
SPEED_RANGE_MPS = (1.0, 8.0)  # the vehicle's top speed on flat ground is 8 m/s
WINDOW_AFTER_RANGE_M = (0.0, 30.0)


class SuiteError(InputError):
    """A suite file that cannot be run; the message names the file, case and key."""


@dataclass(frozen=True)
class Case:
    """One controlled case (see the module docstring)."""

    id: str
    expect: str
    scenario: str
    seed: int
    speed_mps: float
    place: Placement
    sun_elevation_deg: float | None = None
    sun_azimuth_deg: float | None = None
    window_after_m: float = 5.0
    quick: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The case as it would be written in a suite file (all values explicit)."""
        p = self.place
        place = {"kind": p.kind, "at_m": p.at_m, "lateral_m": p.lateral_m}
        place.update({"width_m": p.width_m} if p.width_m is not None else {})
        place.update({"size_m": p.size_m} if p.size_m is not None else {})
        place.update({"gap_m": p.gap_m} if p.kind == "gap" else {})
        place.update({"rgb": list(p.rgb)} if p.rgb is not None else {})
        out = {"id": self.id, "expect": self.expect, "scenario": self.scenario, "seed": self.seed,
               "speed_mps": self.speed_mps, "place": place, "window_after_m": self.window_after_m}  # fmt: skip
        if self.sun_elevation_deg is not None or self.sun_azimuth_deg is not None:
            out["sun"] = {"elevation_deg": self.sun_elevation_deg, "azimuth_deg": self.sun_azimuth_deg}
        return out


@dataclass(frozen=True)
class SuiteSpec:
    """A parsed suite file."""

    name: str
    cases: tuple[Case, ...]
    description: str = ""
    source: str = field(default="<dict>", compare=False)

    def select(self, quick: bool = False) -> tuple[Case, ...]:
        """All cases, or the ``quick`` subset."""
        return tuple(c for c in self.cases if c.quick) if quick else self.cases


def _fail(source: str, where: str, message: str) -> SuiteError:
    return SuiteError(f"{source}: {where}: {message}")


def _number(raw: dict, key: str, where: str, source: str, lo: float, hi: float, default=None) -> float | None:
    value = raw.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
        raise _fail(source, f"{where}.{key}", f"expected a number in [{lo}, {hi}], got {value!r}")
    return float(value)


def _check_keys(raw: Any, allowed: set[str], where: str, source: str) -> dict:
    if not isinstance(raw, dict):
        raise _fail(source, where, f"expected a mapping with keys {', '.join(sorted(allowed))}, got {raw!r}")
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise _fail(source, f"{where}.{unknown[0]}", f"unknown key; allowed: {', '.join(sorted(allowed))}")
    return raw


def _case(raw: Any, i: int, defaults: dict, source: str) -> Case:
    raw = _check_keys(raw, CASE_KEYS, f"cases[{i}]", source)
    merged = {**defaults, **raw}
    case_id = merged.get("id")
    if not isinstance(case_id, str) or not ID_PATTERN.match(case_id):
        raise _fail(source, f"cases[{i}].id", f"expected letters, digits, '_', '.', '-', got {case_id!r}")
    where = f"cases[{i}] ({case_id})"
    for key in ("expect", "scenario", "seed", "speed_mps", "place"):
        if key not in merged:
            raise _fail(source, f"{where}.{key}", "missing")
    expect = merged["expect"]
    if expect not in EXPECTS:
        raise _fail(source, f"{where}.expect", f"{expect!r} is not allowed; allowed: {', '.join(EXPECTS)}")
    scenario = merged["scenario"]
    from offroad_sim.world import load_scenario

    try:
        load_scenario(scenario)
    except InputError as err:
        raise _fail(source, f"{where}.scenario", str(err)) from None
    seed = merged["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail(source, f"{where}.seed", f"expected a whole number >= 0, got {seed!r}")
    speed = _number(merged, "speed_mps", where, source, *SPEED_RANGE_MPS)
    place_raw = _check_keys(merged["place"], PLACE_KEYS, f"{where}.place", source)
    kind = place_raw.get("kind")
    if kind not in PLACE_KINDS:
        raise _fail(
            source, f"{where}.place.kind", f"{kind!r} is not allowed; allowed: {', '.join(PLACE_KINDS)}"
        )
    if "at_m" not in place_raw:
        raise _fail(source, f"{where}.place.at_m", "missing")
    if "gap_m" in place_raw and kind != "gap":
        raise _fail(source, f"{where}.place.gap_m", "only a gap has gap_m")
    if "width_m" in place_raw and kind in SOLID_KINDS:
        raise _fail(source, f"{where}.place.width_m", "rocks, logs and gaps take size_m (their radius)")
    if "size_m" in place_raw and kind == "shadow":
        raise _fail(source, f"{where}.place.size_m", "a shadow band spans the trail; give its width_m")
    try:
        place = Placement(**place_raw)
    except (InputError, TypeError) as err:
        raise _fail(source, f"{where}.place", str(err).removeprefix("place.")) from None
    if expect == "stop" and kind not in ("rock", "log"):
        raise _fail(source, f"{where}.expect", f"stop needs a rock or a log, not a {kind}")
    if expect == "no_brake" and kind in ("rock", "log"):
        raise _fail(source, f"{where}.expect", f"a {kind} on the trail must be stopped for (expect: stop)")
    sun = _check_keys(merged.get("sun") or {}, SUN_KEYS, f"{where}.sun", source)
    elevation = _number(sun, "elevation_deg", f"{where}.sun", source, 5.0, 90.0)
    azimuth = _number(sun, "azimuth_deg", f"{where}.sun", source, -360.0, 360.0)
    window = _number(merged, "window_after_m", where, source, *WINDOW_AFTER_RANGE_M, default=5.0)
    quick = merged.get("quick", False)
    if not isinstance(quick, bool):
        raise _fail(source, f"{where}.quick", f"expected true or false, got {quick!r}")
    return Case(case_id, expect, scenario, seed, speed, place, elevation, azimuth, window, quick)


def suite_from_dict(values: Any, source: str = "<dict>") -> SuiteSpec:
    """Validates a suite mapping (see the module docstring)."""
    if not isinstance(values, dict):
        raise SuiteError(f"{source}: expected a mapping with keys {', '.join(sorted(TOP_KEYS))}")
    _check_keys(values, TOP_KEYS, "top level", source)
    name = values.get("suite")
    if not isinstance(name, str) or not ID_PATTERN.match(name):
        raise _fail(source, "suite", f"expected a name of letters, digits, '_', '.', '-', got {name!r}")
    defaults = _check_keys(values.get("defaults") or {}, CASE_KEYS - {"id"}, "defaults", source)
    cases = values.get("cases")
    if not isinstance(cases, list) or not cases:
        raise _fail(source, "cases", "expected a non-empty list of cases")
    parsed = tuple(_case(raw, i, defaults, source) for i, raw in enumerate(cases))
    seen: set[str] = set()
    for i, case in enumerate(parsed):
        if case.id in seen:
            raise _fail(source, f"cases[{i}].id", f"{case.id!r} is used twice; case ids must be unique")
        seen.add(case.id)
    return SuiteSpec(name, parsed, str(values.get("description", "")), source)


def list_suites() -> list[str]:
    """Names of the suites shipped in ``envs/suites/``."""
    return sorted(p.stem for p in (data_dir("envs") / "suites").glob("*.yaml"))


def load_suite(name_or_path: str | Path) -> SuiteSpec:
    """Reads and validates a suite: a shipped name (``braking``) or a YAML file.

    Raises:
        SuiteError: an unknown name, an unreadable file or an invalid one.
    """
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml") and not path.exists():
        shipped = data_dir("envs") / "suites" / f"{name_or_path}.yaml"
        if not shipped.is_file():
            raise SuiteError(
                f"--suite: unknown suite {str(name_or_path)!r}; shipped: {', '.join(list_suites())} (or give a .yaml path)"
            )
        path = shipped
    return suite_from_dict(read_yaml(path, SuiteError, "suite file"), str(path))
