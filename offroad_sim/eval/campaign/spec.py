"""The campaign file (YAML, strict): which stacks drive which scenarios on which world seeds.

```yaml
campaign: shadows_vs_gate
scenarios: [trail_easy, shadow_trail]
seeds: "0:50"            # world seeds A (inclusive) to B (exclusive)
max_steps: null          # optional cap on each episode's control steps
rig: zed2i               # optional: the rig of stacks that name none (default: DEFAULT_RIG)
stacks:
  - {name: default, perception: default}
  - {name: no_memory, perception: default, hazard_memory: 0}
  - {name: oracle, perception: oracle, hazard_min_confidence: 0.9}
```

A *stack* (:class:`~offroad_sim.rollout.stack.Stack`) is a named, hashable driver configuration. Its
``key`` hashes the settings (not the name), so a run can tell whether rows on disk were driven with
the settings the file asks for. Every error names the file, the key (``stacks[2].hazard_memory``) and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from offroad_sim.errors import InputError
from offroad_sim.io import read_yaml
from offroad_sim.rollout.stack import Stack, stack_from_dict
from offroad_sim.sensors.rig import DEFAULT_RIG

TOP_KEYS = {"campaign", "scenarios", "seeds", "stacks", "max_steps", "rig"}


class CampaignError(InputError):
    """A campaign file that cannot be run; the message names the file and key."""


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


def _stack(raw: Any, i: int, source: str, rig: str) -> Stack:
    return stack_from_dict(raw, source, where=f"stacks[{i}]", error=CampaignError, default_rig=rig)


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
    rig = values.get("rig", DEFAULT_RIG)
    if not isinstance(rig, str) or not rig:
        raise _fail(source, "rig", f"expected a rig name or file for stacks that name none, got {rig!r}")
    parsed = tuple(_stack(raw, i, source, rig) for i, raw in enumerate(stacks))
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
