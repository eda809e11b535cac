"""Speed benchmark: physics steps per second, milliseconds per rendered frame and per segmented frame.

Timings are medians over repeated runs, measured in one process; ``offroad-sim bench`` prints
them and writes JSON. Targets belong here, never in tests (shared machines are noisy).
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from offroad_sim.io import write_json
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.world import generate_world

SIZES = (64, 128, 256)
SHADOWS = ("baked", "realtime", "off")


def _median_ms(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def _drive_ahead(sim: Simulation) -> None:
    """Puts the vehicle 20 m along the trail so the camera looks at a typical view."""
    from offroad_sim.world import Pose2

    sim.reset(Pose2(*sim.world.trail.point_at(20.0)))


def closed_loop_steps_per_s(scenario: str, seed: int, steps: int = 200, perception: str = "oracle") -> dict:
    """Pilot + env at 128 px: physics, rendering, labels, segmentation, traversability, hazard memory
    and controller per step."""
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID
    from offroad_sim.eval.episode import make_pilot, pilot_step

    env = gym.make(ENV_ID, scenario=scenario, obs_type="dict", camera_width=128, camera_height=128)
    try:
        obs, info = env.reset(seed=seed)
        pilot = make_pilot(env, perception)
        times = []
        for _ in tqdm(range(steps), desc=f"closed loop ({perception})", unit="step"):
            t0 = time.perf_counter()
            action = pilot_step(pilot, env, obs, info).action
            obs, _, terminated, truncated, info = env.step(action)
            times.append(time.perf_counter() - t0)
            if terminated or truncated:
                obs, info = env.reset(seed=seed)
                pilot.reset()
    finally:
        env.close()
    med = float(np.median(times))
    return {
        "perception": perception,
        "steps": steps,
        "step_ms_median": med * 1e3,
        "steps_per_s_median": 1.0 / med,
        "target_steps_per_s": 50.0,
    }


def run_benchmark(
    scenario: str = "trail_easy",
    *,
    seed: int = 0,
    repeats: int = 30,
    out: str | Path | None = None,
    quick: bool = False,
) -> dict:
    """Measures and returns ``{"config", "physics", "render", "summary"}``; writes JSON to ``out``."""
    sizes = (128,) if quick else SIZES
    shadows = ("baked",) if quick else SHADOWS
    repeats = min(repeats, 5) if quick else repeats
    world = generate_world(scenario, seed)

    sim = Simulation(world, camera_spec_for(world, 128, 128))
    try:
        sim.apply_action(0.0, 0.6)
        n_steps = 200 if quick else 1000
        rates = []
        for _ in range(3 if quick else 7):
            t0 = time.perf_counter()
            sim.step_physics(n_steps)
            rates.append(n_steps / (time.perf_counter() - t0))
        physics_sps = float(np.median(rates))
    finally:
        sim.close()

    rows = []
    frame = None  # the 128 px baked-shadow view, segmented below
    jobs = [(s, sh) for sh in shadows for s in sizes]
    for size, mode in tqdm(jobs, desc="render configurations", unit="cfg"):
        sim = Simulation(world, camera_spec_for(world, size, size), shadows=mode)
        try:
            _drive_ahead(sim)
            rgb = _median_ms(lambda sim=sim: sim.render_front(depth=False, labels=False), repeats)
            full = _median_ms(lambda sim=sim: sim.render_front(), repeats)
            if (size, mode) == (128, "baked"):
                frame = sim.render_front(depth=False, labels=False).rgb
        finally:
            sim.close()
        rows.append({"size_px": size, "shadows": mode, "rgb_ms": rgb, "rgb_depth_labels_ms": full})

    from offroad_sim.perception.inference import load_segmenter

    segmenter = load_segmenter("default")
    segment_ms = _median_ms(lambda: segmenter.predict(frame), repeats)

    loop = closed_loop_steps_per_s(scenario, seed, steps=30 if quick else 200)
    loop_default = closed_loop_steps_per_s(scenario, seed, steps=30 if quick else 200, perception="default")

    key = next((r for r in rows if r["size_px"] == 128 and r["shadows"] == "baked"), rows[0])
    result = {
        "config": {
            "scenario": scenario,
            "seed": seed,
            "repeats": repeats,
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "mujoco_gl": os.environ.get("MUJOCO_GL"),
            "physics_dt_s": 0.005,
        },
        "physics": {"steps_per_s": physics_sps, "realtime_factor": physics_sps * 0.005},
        "render": rows,
        "segmenter": {
            "checkpoint": str(segmenter.path),
            "frame_px": 128,
            "threads": torch.get_num_threads(),
            "predict_ms_median": segment_ms,
            "target_ms": 15.0,
        },
        "closed_loop": loop,
        "closed_loop_default": loop_default,
        "summary": {
            "closed_loop_oracle_steps_per_s_128px": round(loop["steps_per_s_median"], 1),
            "closed_loop_default_model_steps_per_s_128px": round(loop_default["steps_per_s_median"], 1),
            "segmenter_default_128px_ms": round(segment_ms, 2),
            "segmenter_meets_target": segment_ms <= 15.0,
            "physics_steps_per_s": round(physics_sps, 1),
            "rgb_depth_labels_128px_baked_shadows_ms": round(key["rgb_depth_labels_ms"], 2),
            "target_ms": 15.0,
            "meets_target": key["rgb_depth_labels_ms"] <= 15.0,
            "table": [
                f"{r['size_px']:>4d}px shadows={r['shadows']:<8s} rgb {r['rgb_ms']:6.2f} ms  rgb+depth+labels {r['rgb_depth_labels_ms']:6.2f} ms"
                for r in rows
            ],
        },
    }
    if out is not None:
        write_json(out, result)
    return result
