"""How close did each stop come? The stop margin of every rock_on_trail episode of a campaign.

    python tools/stop_margins.py RUN_DIR OUT_DIR [--scenario rock_on_trail]

A rock world counts a collision or none; two stacks with the same count can still differ in how
close their stops came. Per episode of the scenario in ``RUN_DIR/episodes.parquet`` (a finished
``offroad-sim evaluate`` run) the world is built again from its seed and the margin is measured at
the episode's last pose: the distance from the front bumper to the first blocked ground cell
straight ahead, in a strip the vehicle's width wide (no lateral margin), up to
``MAX_CORRIDOR_M`` (0 after a collision, inf where nothing blocks the strip: the vehicle steered
past or stopped for nothing). The heading is that of the last 0.5 m driven.

Per stack it prints and writes (``stop_margins.json``, ``stop_margins.png``: the margins' empirical
distribution) the episodes, collisions, how many ended in front of a hazard, the 5 %, 10 % and 50 %
quantiles of their margins, how many were within 0.5, 1.0 and 1.5 m (near misses), and the eight
smallest with their seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

NEAR_M = (0.5, 1.0, 1.5)  # near-miss thresholds [m]
HEADING_FROM_M = 0.5  # the last pose's heading: from the point this far back along the trajectory [m]


def final_margin(truth, x: np.ndarray, y: np.ndarray) -> float:
    """The distance [m] from the front bumper at the last of the poses ``(x, y)`` to the first
    blocked cell straight ahead (``truth``: a :class:`~offroad_sim.envs.ground_truth.GroundTruth`);
    inf if none within ``MAX_CORRIDOR_M``, nan if the trajectory moved less than 0.5 m."""
    from offroad_sim.envs.ground_truth import MAX_CORRIDOR_M

    x, y = np.asarray(x, float), np.asarray(y, float)
    k = len(x) - 1
    back = np.flatnonzero(np.hypot(x[k] - x[:k], y[k] - y[:k]) >= HEADING_FROM_M)
    if k < 1 or not len(back):
        return math.nan
    j = back[-1]
    yaw = math.atan2(y[k] - y[j], x[k] - x[j])
    return float(truth.corridor_status(x[k], y[k], yaw, 0.0, length_m=MAX_CORRIDOR_M).hazard_distance_m)


def margins(run_dir: Path, scenario: str) -> list[dict]:
    """One row per episode of ``scenario``: stack, seed, collisions, termination, margin [m]."""
    import pandas as pd
    from tqdm import tqdm

    from offroad_sim.envs.ground_truth import GroundTruth
    from offroad_sim.vehicle import CORRIDOR
    from offroad_sim.world.generate import generate_world

    path = run_dir / "episodes.parquet"
    if not path.is_file():
        raise SystemExit(f"stop_margins: {path} is missing: run offroad-sim evaluate into {run_dir} first")
    episodes = pd.read_parquet(path)
    episodes = episodes[episodes["scenario"] == scenario]
    if episodes.empty:
        raise SystemExit(f"stop_margins: {path} has no {scenario} episode")
    strip = dataclasses.replace(CORRIDOR, margin_m=0.0)
    truths: dict[int, GroundTruth] = {}
    rows = []
    for r in tqdm(list(episodes.itertuples()), desc="stop margins", unit="episode"):
        seed = int(r.seed)
        if seed not in truths:
            truths[seed] = GroundTruth(generate_world(scenario, seed), strip)
        rows.append({"stack": r.stack, "seed": seed, "collisions": int(r.collisions), "termination": r.termination,
                     "margin_m": final_margin(truths[seed], r.trajectory_x, r.trajectory_y)})  # fmt: skip
    return rows


def summarize(rows: list[dict]) -> dict[str, dict]:
    """Per stack: ``episodes``, ``collisions``, ``in_front`` (finite margins, a collision's 0 among them), ``quantiles_m`` (5, 10,
    50 %), ``within_m`` (counts at or below each of ``NEAR_M``, collisions included) and
    ``smallest`` (eight ``[seed, margin_m]``)."""
    out = {}
    for stack in sorted({r["stack"] for r in rows}):
        mine = sorted((r for r in rows if r["stack"] == stack), key=lambda r: (r["margin_m"], r["seed"]))
        m = np.array([r["margin_m"] for r in mine], float)
        finite = m[np.isfinite(m)]
        out[stack] = {
            "episodes": len(mine),
            "collisions": sum(r["collisions"] > 0 for r in mine),
            "in_front": int(finite.size),
            "quantiles_m": dict(zip(("q05", "q10", "q50"), np.quantile(finite, [0.05, 0.1, 0.5]).round(2).tolist(),
                                    strict=True)) if finite.size else {},
            "within_m": {f"{t:g}": int((finite <= t).sum()) for t in NEAR_M},
            "smallest": [[r["seed"], round(r["margin_m"], 2)] for r in mine[:8]],
        }  # fmt: skip
    return out


def plot(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from offroad_sim.io import atomic_write

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for stack in sorted({r["stack"] for r in rows}):
        m = np.sort([r["margin_m"] for r in rows if r["stack"] == stack and math.isfinite(r["margin_m"])])
        ax.step(m, np.arange(1, len(m) + 1) / max(len(m), 1), where="post", label=f"{stack} ({len(m)})")
    ax.set(xlabel="stop margin: front bumper to the hazard at the episode's end [m]",
           ylabel="share of episodes ending in front of a hazard", xlim=(0, 6))  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=110))
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--scenario", default="rock_on_trail")
    args = ap.parse_args(argv)
    rows = margins(args.run_dir, args.scenario)
    summary = summarize(rows)
    from offroad_sim.io import write_json

    args.out_dir.mkdir(parents=True, exist_ok=True)
    write_json(args.out_dir / "stop_margins.json", {"run": str(args.run_dir), "scenario": args.scenario,
                                                     "stacks": summary, "episodes": rows})  # fmt: skip
    plot(rows, args.out_dir / "stop_margins.png")
    for stack, s in summary.items():
        print(f"{stack}: {s['episodes']} episodes, {s['collisions']} collisions, {s['in_front']} in front of a hazard, "
              f"margin quantiles {s['quantiles_m']}, within {s['within_m']}, smallest {s['smallest']}")  # fmt: skip
    print(f"wrote stop_margins.json, stop_margins.png to {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
