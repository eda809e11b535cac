"""Pilot variants under the default rig (zed2i, rise gate) on the tuning worlds 7100-7139
(trail_rough, and rock_on_trail capped at 300 steps), one JSON line per episode.

    MUJOCO_GL=egl python tools/tune_pilot.py arc,arc_run3 docs/tuning_rig_pilot/episodes.jsonl
    MUJOCO_GL=egl python tools/tune_pilot.py mem2 docs/tuning_rig_pilot/episodes_memory2.jsonl

Variants (``VARIANTS``) replace fields of the stack's ``TraversabilityConfig``: ``arc`` is the
pilot with the arc corridor under latency and ``run_sigmas=0``; ``arc_run3`` adds the run-noise
allowance of the slope test (3 sigma; not the default: it costs 7 m/s stops, see docs/sensing.md);
``mem2`` confirms a hazard in two views instead of three (the default under such rigs now). Every
variant but ``mem2`` uses three views (``hazard_memory=3``), and none has the run-noise allowance on
trail-labelled pixels of 0.2.2 (``trail_run_sigmas=0``). Measured 2026-12-18 with 0.2.0, whose
corridor under latency also moved its far end on (see docs/sensing.md); this tree's corridor keeps
it in place, so a rerun gives other rows.
"""

import dataclasses
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

VARIANTS = {
    "arc": {"run_sigmas": 0.0},
    "arc_run3": {"run_sigmas": 3.0},
    "arc_run2": {"run_sigmas": 2.0},
    "mem2": {"memory": 2},
}


def run(args):
    scenario, seed, name = args
    os.environ.setdefault("MUJOCO_GL", "egl")
    from offroad_sim.rollout import PilotDriver
    from offroad_sim.rollout.runner import run_episode
    from offroad_sim.rollout.stack import Stack

    v = dict(VARIANTS[name])
    st = Stack("x", perception="default", hazard_memory=v.pop("memory", 3), trail_run_sigmas=0)
    cfg = dataclasses.replace(st.traversability(), **v)
    rec = run_episode(
        scenario,
        seed,
        st,
        driver=PilotDriver("default", cfg, st.memory()),
        max_steps=300 if scenario == "rock_on_trail" else None,
        progress=False,
    )
    s = rec.score
    return {
        "scenario": scenario,
        "seed": seed,
        "v": name,
        "km": s["distance_m"] / 1000,
        "pb": s["phantom_brakes"],
        "coll": s["collisions"],
        "just": s["justified_brakes"],
        "goal": s["success"],
        "missed": s["missed_hazards"],
        "speed": s["mean_speed_mps"],
        "pbt": [e["t"] for e in s["events"] if e["kind"] == "phantom_brake"],
    }


if __name__ == "__main__":
    names = sys.argv[1].split(",")
    jobs = [(sc, s, n) for sc in ("trail_rough", "rock_on_trail") for s in range(7100, 7140) for n in names]
    with open(sys.argv[2], "w") as out, ProcessPoolExecutor(2) as ex:
        for r in ex.map(run, jobs):
            out.write(json.dumps(r) + "\n")
            out.flush()
