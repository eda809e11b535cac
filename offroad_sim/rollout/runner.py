"""THE episode runner for every driver (:func:`run_driver`), one episode of a stack on a scenario
(:func:`run_episode`) and the summary of many (:func:`summarize`).

The runner knows nothing of pictures: whoever wants videos or timings passes ``on_step``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from offroad_sim.envs import ENV_ID
from offroad_sim.envs.scoring import MIN_KM_FOR_RATE
from offroad_sim.rollout.driver import Driver, EpisodeRecord, StepView
from offroad_sim.rollout.stack import Stack, make_driver
from offroad_sim.sensors.rig import MEASURED

ORACLE_PILOT = Stack("pilot_oracle")  # the stack a bare run_episode drives


def run_driver(
    env: gym.Env,
    driver: Driver,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    on_step: Callable[[StepView], None] | None = None,
    until: Callable[[StepView], bool] | None = None,
    progress: bool = False,
    desc: str = "drive",
) -> EpisodeRecord:
    """THE episode loop: resets ``env`` (world ``seed``, reset ``options``), lets ``driver`` act
    until the episode ends, ``max_steps`` or ``until(StepView)`` is true, and returns the record
    with the scorer's episode score.

    ``on_step(StepView)`` is called after every step (video frames, timing, memory sampling).
    """
    obs, info = env.reset(seed=seed, options=options)
    driver.reset(env)
    limit = max_steps or env.unwrapped.max_episode_steps
    rig = getattr(env.unwrapped, "rig", None)
    measured = rig is not None and rig.latency_ms == MEASURED
    trajectory, events = [(info["x"], info["y"])], []
    bar = tqdm(total=limit, desc=desc, unit="step", disable=not progress, leave=False, mininterval=0.5)
    steps, truncated, stopped = 0, False, False
    try:
        while True:
            t0 = time.perf_counter()
            action = driver.act(env, obs, info)
            if measured:  # the rig's latency is the driver's own compute time
                env.unwrapped.compute_latency_s = time.perf_counter() - t0
            before = obs
            obs, _, terminated, truncated, info = env.step(action)
            own = driver.pop_events() if hasattr(driver, "pop_events") else []
            if own:  # the driver's own events (a shield's brakes) join the scorer's
                info["events"] = [*info["events"], *own]
            dt = time.perf_counter() - t0
            steps += 1
            bar.update(1)
            bar.set_postfix(
                v=f"{info['speed_mps']:.1f}", done=f"{info['route_completion']:.0%}", refresh=False
            )
            trajectory.append((info["x"], info["y"]))
            events.extend(info["events"])
            view = StepView(steps - 1, before, np.asarray(action), obs, info, dt, env, driver)
            if on_step is not None:
                on_step(view)
            stopped = until is not None and until(view)
            if terminated or truncated or steps >= limit or stopped:
                break
    finally:
        bar.close()
    score = info.get("episode_score")
    if score is None:  # stopped by max_steps or ``until`` before the env's own end
        score = env.get_wrapper_attr("_score")(info, True)
    ended = "time_limit" if truncated or steps >= limit else "until" if stopped else None
    shield = [e for e in events if e["kind"] == "shield_brake"]
    score = {**score, "driver": driver.name, "termination": info.get("termination") or ended,
             "shield_brakes": len(shield), "events": sorted([*score["events"], *shield], key=lambda e: e["t"])}  # fmt: skip
    return EpisodeRecord(score=score, trajectory=np.array(trajectory), events=events, steps=steps)


def run_episode(
    scenario: str,
    seed: int,
    stack: Stack = ORACLE_PILOT,
    *,
    driver: Driver | None = None,
    max_steps: int | None = None,
    progress: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    on_step: Callable[[StepView], None] | None = None,
    camera_px: int | None = None,
) -> EpisodeRecord:
    """Drives one episode of ``stack`` on ``scenario`` world ``seed`` (through :func:`run_driver`)
    in a new ``dict`` env, and returns its record; the score also records the scenario, seed, world
    fingerprint and the stack (:meth:`Stack.record`).

    ``driver``: drive with this one instead of :func:`make_driver` of the stack (a policy in
    training, a driver kept across episodes); the score still records ``stack``. ``camera_px``
    overrides the stack's camera size. ``env_kwargs`` go to ``gymnasium.make`` (e.g.
    ``render_mode="rgb_array"`` for the chase view an ``on_step`` callback draws).
    """
    settings = stack.record()  # checks the pilot settings before anything is built
    if driver is None:
        driver = make_driver(stack)
    px = stack.camera_px if camera_px is None else camera_px
    env = gym.make(ENV_ID, scenario=scenario, obs_type="dict", camera_width=px, camera_height=px,
                   rig=stack.sensor_rig(), **(env_kwargs or {}))  # fmt: skip
    try:
        rec = run_driver(
            env, driver, seed=seed, max_steps=max_steps, on_step=on_step, progress=progress,
            desc=f"drive {scenario} seed {seed}",
        )  # fmt: skip
    finally:
        env.close()
    rec.score = {
        **rec.score,
        "scenario": scenario,
        "seed": seed,
        "world_fingerprint": env.unwrapped.world.fingerprint(),
        **settings,
    }
    return rec


def summarize(scores: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate over episodes: success count, phantom brakes per km over all driving, totals."""
    km = sum(s["distance_m"] for s in scores) / 1000.0
    phantom = sum(s["phantom_brakes"] for s in scores)
    rate_km = max(km, MIN_KM_FOR_RATE)
    return {
        "episodes": len(scores),
        "successes": sum(bool(s["success"]) for s in scores),
        "distance_km": km,
        "phantom_brakes": phantom,
        "phantom_brakes_per_km": phantom / rate_km,
        "collisions": sum(s["collisions"] for s in scores),
        "missed_hazards": sum(s["missed_hazards"] for s in scores),
        "justified_brakes": sum(s["justified_brakes"] for s in scores),
        "mean_route_completion": float(np.mean([s["route_completion"] for s in scores]))
        if scores
        else math.nan,
        "mean_driving_score": float(np.mean([s["driving_score"] for s in scores])) if scores else math.nan,
    }
