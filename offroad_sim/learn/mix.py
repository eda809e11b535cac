"""Training worlds: every reset draws its scenario (or a braking-style case) and world from a weighted mix.

A mix is written ``"trail_rough=2,shadow_trail=1,rock_on_trail=2,cases=1"`` (a name without ``=W``
weighs 1). Names are shipped scenarios or scenario files; ``cases`` draws a controlled case world
(:func:`~offroad_sim.world.placement.case_world`): one element on a straight stretch of a base
scenario's world, the vehicle already moving. The elements, sizes, distances, start speeds and sun
are drawn here from ranges of our own, on the run's training world seeds, never the shipped suite's
cases (whose seeds are 1..58 and whose placements are fixed). Half the cases are elements to stop
for (``rock``, ``log``), half look-alikes to drive through (shadow, puddle, mud, leaf litter, gap).

:class:`ScenarioMixEnv` is a Gymnasium wrapper that holds one
:class:`~offroad_sim.envs.trail_nav.TrailNavEnv` per scenario and makes the drawn one current at
each reset, so every vector-env worker drives the whole mix. It is deterministic per seed: a
``reset(seed=s)`` reseeds its draws, later resets continue them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from offroad_sim.envs import ENV_ID
from offroad_sim.errors import InputError
from offroad_sim.world import load_scenario
from offroad_sim.world.placement import Placement, case_world

CASES = "cases"  # the mix entry that draws case worlds
CASE_BASES = ("trail_easy", "trail_rough", "shadow_trail")  # base scenarios of case worlds
STOP_KINDS = ("rock", "log")
GO_KINDS = ("shadow", "puddle", "mud", "leaf_litter", "gap")
HAZARD_ENTRIES = ("rock_on_trail", CASES)  # what a hazard-weighted mix (DAgger) weighs up
STOP_PATIENCE_S = 4.0  # a training episode stopped this long [s] is truncated (see ScenarioMixEnv)
STOPPED_MPS = 0.3  # below this the vehicle counts as stopped [m/s]


@dataclass(frozen=True)
class ScenarioMix:
    """Weighted training entries: ``((name, weight), ...)``, weights > 0."""

    entries: tuple[tuple[str, float], ...]

    def __post_init__(self) -> None:
        if not self.entries:
            raise InputError("--mix: expected at least one scenario")
        names = [n for n, _ in self.entries]
        if len(set(names)) != len(names):
            raise InputError(f"--mix: a scenario appears twice in {', '.join(names)}")
        for name, weight in self.entries:
            if not (isinstance(weight, int | float) and not isinstance(weight, bool) and weight > 0):
                raise InputError(f"--mix: {name}: weight {weight!r} is not a number > 0")
            if name != CASES:
                load_scenario(name)  # a ScenarioError names the file and field

    @classmethod
    def parse(cls, text: str | dict[str, float] | ScenarioMix) -> ScenarioMix:
        """From ``"a=2,b,cases=1"``, a ``{name: weight}`` dict or a mix.

        Raises:
            InputError: an empty entry, a weight that is not a number > 0, a repeated name.
            ScenarioError: an unknown scenario.
        """
        if isinstance(text, ScenarioMix):
            return text
        if isinstance(text, dict):
            return cls(tuple((str(k), v) for k, v in text.items()))
        entries = []
        for part in str(text).split(","):
            name, _, weight = part.strip().partition("=")
            if not name.strip():
                raise InputError(f"--mix: empty entry in {text!r}; expected NAME[=WEIGHT],...")
            try:
                w = float(weight) if weight.strip() else 1.0
            except ValueError:
                raise InputError(f"--mix: {name.strip()}: weight {weight!r} is not a number > 0") from None
            entries.append((name.strip(), w))
        return cls(tuple(entries))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.entries)

    @property
    def scenarios(self) -> tuple[str, ...]:
        """The named scenarios (every entry but ``cases``)."""
        return tuple(n for n in self.names if n != CASES)

    def probabilities(self) -> np.ndarray:
        w = np.array([w for _, w in self.entries], float)
        return w / w.sum()

    def draw(self, rng: np.random.Generator) -> str:
        return self.names[int(rng.choice(len(self.entries), p=self.probabilities()))]

    def hazard_weighted(self, factor: float) -> ScenarioMix:
        """The mix with the hazard entries (``rock_on_trail``, ``cases``) weighed ``factor`` times more."""
        return ScenarioMix(tuple((n, w * factor if n in HAZARD_ENTRIES else w) for n, w in self.entries))

    def to_dict(self) -> dict[str, float]:
        return {n: float(w) for n, w in self.entries}

    def __str__(self) -> str:
        return ",".join(f"{n}={w:g}" for n, w in self.entries)


def random_case(rng: np.random.Generator) -> dict[str, Any]:
    """A case drawn from our own ranges: ``{"base", "place": {...}, "speed_mps", "sun": {...}|None}``."""
    stop = rng.random() < 0.5
    kind = str(rng.choice(STOP_KINDS if stop else GO_KINDS))
    place: dict[str, Any] = {"kind": kind, "at_m": round(float(rng.uniform(14.0, 34.0)), 2)}
    if kind == "rock":
        place |= {"size_m": float(rng.uniform(0.3, 0.6)), "lateral_m": float(rng.uniform(-0.5, 0.5))}
    elif kind == "log":
        place |= {"size_m": float(rng.uniform(0.14, 0.26))}
    elif kind == "gap":
        place |= {"gap_m": float(rng.uniform(2.5, 3.5)), "size_m": float(rng.uniform(0.35, 0.55))}
    elif kind == "shadow":
        place |= {"width_m": float(rng.uniform(0.8, 3.5))}
    else:
        place |= {"width_m": float(rng.uniform(1.0, 3.0)), "size_m": float(rng.uniform(1.0, 2.6)),
                  "lateral_m": float(rng.uniform(-0.6, 0.6))}  # fmt: skip
    sun = None
    if rng.random() < 0.5:
        sun = {
            "elevation_deg": float(rng.uniform(15.0, 70.0)),
            "azimuth_deg": float(rng.uniform(30.0, 150.0)),
        }
    return {"base": str(rng.choice(CASE_BASES)), "place": place, "speed_mps": float(rng.uniform(2.0, 7.5)),
            "sun": sun}  # fmt: skip


def draw_episode(
    mix: ScenarioMix, rng: np.random.Generator, seeds: tuple[int, int]
) -> tuple[str, int, dict[str, Any] | None]:
    """One training episode from ``mix``: (entry, world seed in A..B-1, the :func:`random_case` of a
    ``cases`` entry or None), in this order of draws from ``rng``."""
    entry = mix.draw(rng)
    world_seed = int(rng.integers(*seeds))
    return entry, world_seed, random_case(rng) if entry == CASES else None


def case_options(case: dict[str, Any], seed: int) -> dict[str, Any]:
    """The ``reset`` options that drive a :func:`random_case` on world ``seed``: its world, its speed."""
    sun = case.get("sun") or {}
    world = case_world(case["base"], seed, Placement(**case["place"]),
                       sun_elevation_deg=sun.get("elevation_deg"), sun_azimuth_deg=sun.get("azimuth_deg"))  # fmt: skip
    return {"world": world, "speed_mps": case["speed_mps"]}


class StopWatch:
    """Whether a vehicle that had moved has stood still (below ``STOPPED_MPS``) for ``patience_s``."""

    def __init__(self, patience_s: float, dt_s: float) -> None:
        self.patience_steps = math.ceil(float(patience_s) / float(dt_s) - 1e-9)  # 0: never
        self.reset(0.0)

    def reset(self, speed_mps: float) -> None:
        self.still_steps, self.moved = 0, speed_mps > STOPPED_MPS

    def update(self, speed_mps: float) -> bool:
        """Advances one step at ``speed_mps``; True once the patience has run out (never if 0)."""
        self.moved |= speed_mps > STOPPED_MPS
        self.still_steps = self.still_steps + 1 if self.moved and speed_mps < STOPPED_MPS else 0
        return self.patience_steps > 0 and self.still_steps >= self.patience_steps


class ScenarioMixEnv(gym.Wrapper):
    """``dict``-observation TrailNav envs, one per scenario; each reset draws scenario and world.

    Args:
        mix: a :class:`ScenarioMix` or its text.
        world_seeds: (A, B): worlds (and case worlds) are drawn from seeds A..B-1.
        stop_patience_s: truncate an episode once the vehicle has stood still (below
            ``STOPPED_MPS``) this long [s], after it had moved: a stop for a rock would otherwise
            idle to the step limit and fill the rollout buffer with standing still. 0: never.
        **env_kwargs: passed to every ``gym.make(ENV_ID, ...)`` (``obs_type`` is ``dict``).

    ``info`` of ``reset`` and ``step`` carries ``"mix_entry"`` (the drawn name) and ``"case"`` (the
    drawn case, or None); ``"stopped_out"`` is True on the step that truncates for standing still.
    """

    def __init__(
        self,
        mix: ScenarioMix | str,
        world_seeds: tuple[int, int],
        stop_patience_s: float = STOP_PATIENCE_S,
        **env_kwargs: Any,
    ) -> None:
        self.mix = ScenarioMix.parse(mix)
        self.world_seeds = (int(world_seeds[0]), int(world_seeds[1]))
        self.env_kwargs = {**env_kwargs, "obs_type": "dict"}
        self._envs: dict[str, gym.Env] = {}
        first = self.mix.scenarios[0] if self.mix.scenarios else CASE_BASES[0]
        super().__init__(self._env(first))
        self.watch = StopWatch(stop_patience_s, self.env.control_dt)
        self._rng = np.random.default_rng()
        self.entry: str | None = None
        self.case: dict[str, Any] | None = None

    def _env(self, scenario: str) -> gym.Env:
        if scenario not in self._envs:
            self._envs[scenario] = gym.make(ENV_ID, scenario=scenario, **self.env_kwargs).unwrapped
        return self._envs[scenario]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.entry, world_seed, self.case = draw_episode(self.mix, self._rng, self.world_seeds)
        self.env = self._env(self.case["base"] if self.case else self.entry)
        opts = {**(options or {}), **case_options(self.case, world_seed)} if self.case else options
        obs, info = self.env.reset(seed=world_seed, options=opts)
        self.watch.reset(info["speed_mps"])
        return obs, self._tag(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = self._tag(info)
        if self.watch.update(info["speed_mps"]) and not terminated:
            truncated, info["stopped_out"] = True, True
        return obs, reward, terminated, truncated, info

    def _tag(self, info: dict[str, Any]) -> dict[str, Any]:
        info["mix_entry"], info["case"] = self.entry, self.case
        return info

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()
