"""One scenario over a seed range in this process, scored and summarised (`offroad-sim evaluate --scenario`)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from offroad_sim.eval.episode import (
    hazard_memory_config,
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
) -> dict[str, Any]:
    """Drives every seed (in this process) and returns ``{"summary", "episodes"}``; JSON to ``out``.

    ``hazard_min_confidence``, ``hazard_memory_frames``: see :func:`offroad_sim.eval.episode.run_episode`.
    """
    seeds = list(seeds)
    # Checked before the first drive.
    settings = pilot_settings(pilot_config(hazard_min_confidence), hazard_memory_config(hazard_memory_frames))
    scores = []
    for seed in tqdm(seeds, desc=f"{scenario} ({perception})", unit="episode"):
        rec = run_episode(
            scenario,
            seed,
            perception=perception,
            progress=False,
            hazard_min_confidence=hazard_min_confidence,
            hazard_memory_frames=hazard_memory_frames,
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
