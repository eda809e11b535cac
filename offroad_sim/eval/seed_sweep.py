"""One scenario over a seed range in this process, scored and summarised (`offroad-sim evaluate --scenario`)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from offroad_sim.eval.episode import (
    hazard_memory_config,
    make_driver,
    pilot_config,
    pilot_settings,
    run_episode,
    summarize,
)
from offroad_sim.io import write_json


def run_campaign(
    scenario: str,
    seeds: Iterable[int],
    *,
    perception: str = "oracle",
    out: str | Path | None = None,
    hazard_min_confidence: float | None = None,
    hazard_memory_frames: int | None = None,
    policy: str | None = None,
    shield: bool = False,
    hazard_needs_rise: bool = False,
) -> dict[str, Any]:
    """Drives every seed (in this process) and returns ``{"summary", "episodes"}``; JSON to ``out``.

    ``hazard_min_confidence``, ``hazard_memory_frames``, ``policy``, ``shield``, ``hazard_needs_rise``: see
    :func:`offroad_sim.eval.episode.run_episode`.
    """
    seeds = list(seeds)
    # Checked before the first drive; one driver (its segmenter, its policy) for every episode.
    config = pilot_config(hazard_min_confidence, hazard_needs_rise=hazard_needs_rise)
    settings = pilot_settings(config, hazard_memory_config(hazard_memory_frames))
    settings.update(policy=policy, shield=shield)
    driver = make_driver(perception, policy=policy, shield=shield, hazard_min_confidence=hazard_min_confidence,
                         hazard_memory_frames=hazard_memory_frames, hazard_needs_rise=hazard_needs_rise)  # fmt: skip
    scores = []
    for seed in tqdm(seeds, desc=f"{scenario} ({driver.name})", unit="episode"):
        rec = run_episode(
            scenario,
            seed,
            perception=perception,
            progress=False,
            hazard_min_confidence=hazard_min_confidence,
            hazard_memory_frames=hazard_memory_frames,
            policy=policy,
            shield=shield,
            driver=driver,
            hazard_needs_rise=hazard_needs_rise,
        )
        scores.append({k: v for k, v in rec.score.items() if k != "events"} | {"events": rec.events})
    result = {
        "summary": {
            "scenario": scenario,
            "perception": perception,
            **settings,
            "seeds": seeds,
            **summarize(scores),
        },
        "episodes": scores,
    }
    if out is not None:
        write_json(out, result)
    return result
