"""One scenario over a seed range in this process, scored and summarised (`offroad-sim evaluate --scenario`)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from offroad_sim.io import write_json
from offroad_sim.rollout import Stack, make_driver, run_episode, summarize


def run_campaign(
    scenario: str, seeds: Iterable[int], stack: Stack, *, out: str | Path | None = None
) -> dict[str, Any]:
    """Drives ``stack`` on every seed (in this process) and returns ``{"summary", "episodes"}``;
    JSON to ``out``."""
    seeds = list(seeds)
    # Checked before the first drive; one driver (its segmenter, its policy) for every episode.
    settings = stack.record()
    driver = make_driver(stack)
    scores = []
    for seed in tqdm(seeds, desc=f"{scenario} ({driver.name})", unit="episode"):
        rec = run_episode(scenario, seed, stack, driver=driver, progress=False)
        scores.append({k: v for k, v in rec.score.items() if k != "events"} | {"events": rec.events})
    result = {
        "summary": {"scenario": scenario, **settings, "seeds": seeds, **summarize(scores)},
        "episodes": scores,
    }
    if out is not None:
        write_json(out, result)
    return result
