"""The campaign file (YAML, strict): which stacks drive which scenarios on which world seeds.

```yaml
campaign: shadows_vs_gate
scenarios: [trail_easy, shadow_trail]
seeds: "0:50"            # world seeds A (inclusive) to B (exclusive)
max_steps: null          # optional cap on each episode's control steps
stacks:
  - {name: default, perception: default}
  - {name: no_memory, perception: default, hazard_memory: 0}
  - {name: oracle, perception: oracle, hazard_min_confidence: 0.9}
```

A *stack* is a named, hashable driver configuration. Its ``key`` hashes the settings (not the
name), so a run can tell whether rows on disk were driven with the settings the file asks for.
Every error names the file, the key (``stacks[2].hazard_memory``) and what is allowed.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from offroad_sim.errors import InputError
from offroad_sim.io import read_yaml

TOP_KEYS = {"campaign", "scenarios", "seeds", "stacks", "max_steps"}
STACK_KEYS = {"name", "perception", "hazard_memory", "hazard_min_confidence", "hazard_needs_rise", "camera_px",
              "policy", "shield"}  # fmt: skip


class CampaignError(InputError):
    """A campaign file that cannot be run; the message names the file and key."""


@dataclass(frozen=True)
class Stack:
    """A named driver configuration: the pilot, or a trained policy, on a segmenter, with its settings.

    Attributes:
        name: unique within a campaign.
        perception: ``oracle``, ``default`` or a checkpoint folder.
        hazard_memory: views a hazard needs before the pilot (or the shield) brakes (None: default).
        hazard_min_confidence: the pilot's (or the shield's) hazard confidence gate (None: default).
        camera_px: forward camera size [px].
        policy: a policy folder or ``default`` drives instead of the pilot (None: the pilot).
        shield: the braking shield guards the policy.
        hazard_needs_rise: predicted hazards brake only where depth shows them rising
            (``TraversabilityConfig.hazard_needs_rise``).
    """

    name: str
    perception: str = "oracle"
    hazard_memory: int | None = None
    hazard_min_confidence: float | None = None
    camera_px: int = 128
    policy: str | None = None
    shield: bool = False
    hazard_needs_rise: bool = False

    def settings(self) -> dict[str, Any]:
        """Everything that changes how the stack drives (the name does not). A pilot stack leaves
        out ``policy`` and ``shield``, so its key is the one it had before policies existed."""
        out = {k: v for k, v in asdict(self).items() if k != "name"}
        if not self.hazard_needs_rise:  # so that stacks without it keep the keys they had
            del out["hazard_needs_rise"]
        if self.policy is None and not self.shield:
            del out["policy"], out["shield"]
        else:  # the weights, not only the path: a policy retrained in place is another stack
            out["policy_sha256"] = _policy_digest(self.policy)
        return out

    @property
    def key(self) -> str:
        """Short SHA-256 of :meth:`settings`."""
        return hashlib.sha256(json.dumps(self.settings(), sort_keys=True).encode()).hexdigest()[:16]


def _policy_digest(policy: str | None) -> str | None:
    """SHA-256 (16 hex digits) of a policy folder's ``model.zip``, or None when it is absent."""
    if policy is None:
        return None
    from offroad_sim.learn.policy import MODEL_FILE, policy_dir

    path = policy_dir(policy) / MODEL_FILE
    if not path.is_file():
        return None
    stat = path.stat()
    return _file_digest(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=64)
def _file_digest(path: str, _mtime_ns: int, _size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


@dataclass(frozen=True)
class CampaignSpec:
    """A parsed campaign file."""

    name: str
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    stacks: tuple[Stack, ...]
    max_steps: int | None = None
    source: str = field(default="<dict>", compare=False)

    def jobs(self) -> list[dict[str, Any]]:
        """One job per (stack, scenario, seed), in a fixed order."""
        return [
            {"stack": stack, "scenario": scenario, "seed": seed, "max_steps": self.max_steps}
            for stack in self.stacks
            for scenario in self.scenarios
            for seed in self.seeds
        ]


def _fail(source: str, key: str, message: str) -> CampaignError:
    return CampaignError(f"{source}: {key}: {message}")


def _seeds(value: Any, source: str) -> tuple[int, ...]:
    try:
        a, b = (int(v) for v in str(value).split(":"))
    except ValueError:
        raise _fail(source, "seeds", f"expected 'A:B' (A inclusive, B exclusive), got {value!r}") from None
    if not 0 <= a < b:
        raise _fail(source, "seeds", f"expected 0 <= A < B, got {value!r}")
    return tuple(range(a, b))


def _stack(raw: Any, i: int, source: str) -> Stack:
    where = f"stacks[{i}]"
    if not isinstance(raw, dict):
        raise _fail(source, where, f"expected a mapping with keys {sorted(STACK_KEYS)}, got {raw!r}")
    unknown = set(raw) - STACK_KEYS
    if unknown:
        raise _fail(
            source, f"{where}.{sorted(unknown)[0]}", f"unknown key; allowed: {', '.join(sorted(STACK_KEYS))}"
        )
    name = raw.get("name")
    if not isinstance(name, str) or not name or "/" in name:
        raise _fail(source, f"{where}.name", f"expected a non-empty name without '/', got {name!r}")
    perception = raw.get("perception", "oracle")
    if not isinstance(perception, str) or (
        perception not in ("oracle", "default") and not Path(perception).is_dir()
    ):
        raise _fail(
            source,
            f"{where}.perception",
            f"expected oracle, default or a checkpoint folder, got {perception!r}",
        )
    memory = raw.get("hazard_memory")
    if memory is not None and (isinstance(memory, bool) or not isinstance(memory, int) or memory < 0):
        raise _fail(
            source, f"{where}.hazard_memory", f"expected a whole number of frames >= 0, got {memory!r}"
        )
    gate = raw.get("hazard_min_confidence")
    if gate is not None and (
        isinstance(gate, bool) or not isinstance(gate, (int, float)) or not 0 <= gate <= 1
    ):
        raise _fail(source, f"{where}.hazard_min_confidence", f"expected a number in [0, 1], got {gate!r}")
    px = raw.get("camera_px", 128)
    if isinstance(px, bool) or not isinstance(px, int) or not 16 <= px <= 1024:
        raise _fail(
            source, f"{where}.camera_px", f"expected a whole number of pixels in 16..1024, got {px!r}"
        )
    policy = raw.get("policy")
    if policy is not None and (
        not isinstance(policy, str) or (policy != "default" and not Path(policy).is_dir())
    ):
        raise _fail(source, f"{where}.policy", f"expected default or a policy folder, got {policy!r}")
    shield = raw.get("shield", False)
    if not isinstance(shield, bool):
        raise _fail(source, f"{where}.shield", f"expected true or false, got {shield!r}")
    if shield and policy is None:
        raise _fail(source, f"{where}.shield", "the braking shield guards a policy: give policy too")
    needs_rise = raw.get("hazard_needs_rise", False)
    if not isinstance(needs_rise, bool):
        raise _fail(source, f"{where}.hazard_needs_rise", f"expected true or false, got {needs_rise!r}")
    return Stack(
        name, perception, memory, None if gate is None else float(gate), px, policy, shield, needs_rise
    )


def stack_from_dict(raw: Any, source: str = "stack") -> Stack:
    """Validates one stack mapping (keys as in a campaign's ``stacks`` entries)."""
    return _stack(raw, 0, source)


def campaign_from_dict(values: Any, source: str = "<dict>") -> CampaignSpec:
    """Validates a campaign mapping (see the module docstring)."""
    if not isinstance(values, dict):
        raise CampaignError(f"{source}: expected a mapping with keys {sorted(TOP_KEYS)}")
    unknown = set(values) - TOP_KEYS
    if unknown:
        raise _fail(source, sorted(unknown)[0], f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    for key in ("campaign", "scenarios", "seeds", "stacks"):
        if key not in values:
            raise _fail(source, key, "missing")
    name = values["campaign"]
    if not isinstance(name, str) or not name:
        raise _fail(source, "campaign", f"expected a non-empty name, got {name!r}")
    scenarios = values["scenarios"]
    if not isinstance(scenarios, list) or not scenarios or not all(isinstance(s, str) for s in scenarios):
        raise _fail(
            source, "scenarios", f"expected a non-empty list of scenario names or paths, got {scenarios!r}"
        )
    from offroad_sim.world import load_scenario

    for i, scenario in enumerate(scenarios):
        try:
            load_scenario(scenario)
        except InputError as err:
            raise _fail(source, f"scenarios[{i}]", str(err)) from None
    if len(set(scenarios)) != len(scenarios):
        raise _fail(source, "scenarios", "a scenario is listed twice")
    stacks = values["stacks"]
    if not isinstance(stacks, list) or not stacks:
        raise _fail(source, "stacks", "expected a non-empty list of stacks")
    parsed = tuple(_stack(raw, i, source) for i, raw in enumerate(stacks))
    names = [s.name for s in parsed]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise _fail(source, "stacks", f"the name {dup!r} is used twice")
    max_steps = values.get("max_steps")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
    ):
        raise _fail(source, "max_steps", f"expected a whole number >= 1 or null, got {max_steps!r}")
    return CampaignSpec(name, tuple(scenarios), _seeds(values["seeds"], source), parsed, max_steps, source)


def load_campaign(path: str | Path) -> CampaignSpec:
    """Reads and validates a campaign YAML file."""
    return campaign_from_dict(read_yaml(path, CampaignError, "campaign file"), str(path))
