"""Speed benchmark: env steps, closed loops, rendering, segmentation, PPO training and long worlds.

Every number is a median over repeated runs in one process; ``offroad-sim bench`` prints them and
writes JSON. The same run times a fixed *reference workload* (Gymnasium's CarRacing-v3 when Box2D
is installed, else a fixed numpy workload), so that two runs on a noisy machine can be compared by
their ratios to it (``--compare BEFORE.json``). Targets belong here, never in tests.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from offroad_sim.io import write_json
from offroad_sim.sim.mjcf import GROUP_HIDDEN
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.world import Pose2, generate_world, load_scenario
from offroad_sim.world.scenario import Scenario

SIZES = (64, 128, 256)
SHADOWS = ("baked", "realtime", "off")
CARRACING_ID = "CarRacing-v3"

# Throughput targets, checked in the summary: (key, comparison, value, unit).
TARGETS = (
    ("env_labels_64px_steps_per_s", ">=", "1.5 x CarRacing-v3", "steps/s"),
    ("closed_loop_oracle_128px_steps_per_s", ">=", 120.0, "steps/s"),
    ("closed_loop_default_128px_steps_per_s", ">=", 60.0, "steps/s"),
    ("segmenter_default_128px_ms", "<=", 7.0, "ms"),
    ("ppo_2envs_64px_env_steps_per_s", ">=", 200.0, "steps/s"),
    ("train_policy_oracle_errors_env_steps_per_s", ">=", 150.0, "steps/s"),
    ("trail_long_frame_cost_ratio", "<=", 1.25, "x trail_easy"),
    ("closed_loop_default_zed2i_vs_ideal_ratio", ">=", 0.85, "x ideal"),
)
SENSING_RIGS = ("zed2i", "d435", "multisense_s21", "zed2i_sgbm")  # timed against ideal in the closed loop
# Summary keys where a smaller number is better (the others: larger is better).
LOWER_IS_BETTER = ("_ms", "_ratio", "_mb")
WARMUP_STEPS = 1000  # soak: RSS growth is counted from here


def _median_ms(fn, repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


# --------------------------------------------------------------------------- reference workloads


def carracing_steps_per_s(steps: int = 300) -> float | None:
    """Median steps/s of Gymnasium's CarRacing-v3 (96 x 96 RGB), or None without Box2D/pygame."""
    import gymnasium as gym

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        env = gym.make(CARRACING_ID)
    except Exception:  # gymnasium.error.DependencyNotInstalled and import errors of Box2D/pygame
        return None
    try:
        env.reset(seed=0)
        action = np.array([0.0, 0.5, 0.0], dtype=np.float32)
        times = []
        for _ in range(steps):
            t0 = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            times.append(time.perf_counter() - t0)
            if terminated or truncated:
                env.reset(seed=0)
    finally:
        env.close()
    return float(1.0 / np.median(times[10:]))


def numpy_reference_ms(repeats: int = 30) -> float:
    """Median ms of a fixed numpy workload (256 x 256 float64 matrix product and 2-D FFT)."""
    a = np.random.default_rng(0).standard_normal((256, 256))
    return _median_ms(lambda: np.fft.fft2(a @ a), repeats)


# --------------------------------------------------------------------------- env and closed loops


def _timed_steps(env, driver, steps: int, seed: int = 0, progress: str | None = None) -> list[float]:
    """Wall times [s] of ``steps`` driver + env steps through the episode runner (new episodes on
    the same world as needed; resets are not timed)."""
    from offroad_sim.rollout import run_driver

    times: list[float] = []
    bar = tqdm(total=steps, desc=progress, unit="step", leave=False, disable=progress is None)
    while len(times) < steps:
        n = len(times)
        run_driver(env, driver, seed=seed, max_steps=steps - n, on_step=lambda v: times.append(v.step_s))
        bar.update(len(times) - n)
    bar.close()
    return times


def env_steps_per_s(obs_type: str, px: int, steps: int = 300, scenario: str = "trail_easy") -> dict:
    """Median env steps/s of ``TrailNav-v0`` with a fixed, gently weaving throttle."""
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID
    from offroad_sim.rollout import ScriptedDriver

    env = gym.make(ENV_ID, scenario=scenario, obs_type=obs_type, camera_width=px, camera_height=px)
    try:
        driver = ScriptedDriver(lambda k: [0.3 * math.sin(k / 10.0), 0.5])
        med = float(np.median(_timed_steps(env, driver, steps + 5)[5:]))
    finally:
        env.close()
    return {
        "obs_type": obs_type,
        "px": px,
        "steps": steps,
        "step_ms_median": med * 1e3,
        "steps_per_s_median": 1 / med,
    }


def closed_loop_steps_per_s(scenario: str, seed: int, steps: int = 200, perception: str = "oracle") -> dict:
    """Pilot + env at 128 px: physics, rendering, labels, segmentation, traversability, hazard memory
    and controller per step."""
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID
    from offroad_sim.rollout import PilotDriver

    env = gym.make(ENV_ID, scenario=scenario, obs_type="dict", camera_width=128, camera_height=128)
    try:
        times = _timed_steps(
            env, PilotDriver(perception), steps, seed, progress=f"closed loop ({perception})"
        )
    finally:
        env.close()
    med = float(np.median(times))
    return {
        "perception": perception,
        "steps": steps,
        "step_ms_median": med * 1e3,
        "steps_per_s_median": 1 / med,
    }


def rig_costs(rigs=SENSING_RIGS, scenario: str = "trail_easy", seed: int = 0, steps: int = 150,
              block: int = 25, perception: str = "default") -> dict:  # fmt: skip
    """The pilot's closed loop (128 px, ``perception``) under each rig against ``ideal``, in one
    process: the envs take turns in blocks of ``block`` steps, so that a noisy machine slows them
    alike. Returns per rig the median step [ms], steps/s and the rate ratio to ideal."""
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID
    from offroad_sim.rollout import PilotDriver

    names = ("ideal", *rigs)
    envs = {n: gym.make(ENV_ID, scenario=scenario, obs_type="dict", camera_width=128, camera_height=128, rig=n, cached_worlds=1)
            for n in names}  # fmt: skip
    driver = PilotDriver(perception)
    times: dict[str, list[float]] = {n: [] for n in names}
    try:
        with tqdm(total=steps * len(names), desc="closed loop per rig", unit="step", leave=False) as bar:
            while min(len(t) for t in times.values()) < steps:
                for n in names:  # one driver: the segmenter loads once; its state resets per episode
                    _run_block(envs[n], driver, block, seed, times[n])
                    bar.update(block)
    finally:
        for env in envs.values():
            env.close()
    med = {n: float(np.median(t[:steps])) for n, t in times.items()}
    return {
        "scenario": scenario,
        "perception": perception,
        "steps": steps,
        "rigs": {
            n: {
                "step_ms_median": med[n] * 1e3,
                "steps_per_s_median": 1 / med[n],
                "ratio_vs_ideal": med["ideal"] / med[n],
            }
            for n in names
        },  # fmt: skip
    }


def _run_block(env, driver, steps: int, seed: int, times: list[float]) -> None:
    from offroad_sim.rollout import run_driver

    run_driver(env, driver, seed=seed, max_steps=steps, on_step=lambda v: times.append(v.step_s))


# --------------------------------------------------------------------------- long worlds


COUNT_FIELDS = {  # per-world counts of a scenario: scaled with the trail's length
    "obstacles": ("rocks_beside_trail", "rocks_on_trail", "logs_on_trail"),
    "confounders": ("shadow_trees", "mud_patches", "puddles", "leaf_litter"),
}


def scaled_to_length(scenario: str, length_m: float) -> Scenario:
    """``scenario`` with its trail cut (or stretched) to ``length_m`` and its per-world counts
    (rocks, logs, confounders) scaled with it: the same content per metre of trail. Densities per
    hectare are unchanged."""
    sc = load_scenario(scenario)
    factor = length_m / sc.trail.length_m
    changes = {"name": f"{sc.name}_{length_m:g}m", "trail": dataclasses.replace(sc.trail, length_m=length_m)}
    for part, fields in COUNT_FIELDS.items():
        spec = getattr(sc, part)
        changes[part] = dataclasses.replace(spec, **{f: round(getattr(spec, f) * factor) for f in fields})
    return dataclasses.replace(sc, **changes)


def frame_cost_by_world(
    worlds: dict[str, Any],
    seeds=(0, 1, 2),
    px: int = 128,
    points: int = 12,
    repeats: int = 5,
    without_props: tuple[str, ...] = (),
) -> dict:
    """Median ms of a full frame (RGB, depth, labels) of each world, ``points`` places spread along
    its trail, for every scenario in ``worlds`` (label -> scenario) and seed. The frames are timed
    round-robin over all worlds, one frame at a time, so that machine noise hits every world alike.
    Worlds whose label is in ``without_props`` are drawn with every prop hidden (terrain alone: a
    bound on what any cheaper way of drawing the props could save).

    Returns ``{label: {"frame_ms_median", "per_seed_ms", "ngeom"}}``."""
    sims, places, times = {}, {}, {}
    try:
        for label, scenario in worlds.items():
            for seed in seeds:
                world = generate_world(scenario, seed)
                sim = Simulation(world, camera_spec_for(world, px, px))
                if label in without_props:
                    sim.built.base_group[sim.built.geom_prop >= 0] = GROUP_HIDDEN
                sims[label, seed] = sim
                places[label, seed] = [
                    Pose2(*world.trail.point_at(float(s)))
                    for s in np.linspace(5.0, world.trail.length_m - 10.0, points)
                ]
                times[label, seed] = []
        rounds = tqdm(range(repeats + 1), desc="frame cost by world", unit="round", leave=False)
        for r in rounds:
            for k in range(points):
                for key, sim in sims.items():
                    sim.reset(places[key][k])
                    sim.render_front()  # warm-up frame at this place
                    t0 = time.perf_counter()
                    sim.render_front()
                    if r:  # round 0 warms every world up
                        times[key].append((time.perf_counter() - t0) * 1e3)
    finally:
        for sim in sims.values():
            sim.close()
    out = {}
    for label in worlds:
        per_seed = [float(np.median(times[label, seed])) for seed in seeds]
        out[label] = {
            "frame_ms_median": float(np.median([t for seed in seeds for t in times[label, seed]])),
            "per_seed_ms": per_seed,
            "ngeom": [int(sims[label, seed].model.ngeom) for seed in seeds],
        }
    return out


def long_world_costs(seeds=(0, 1, 2), repeats: int = 5) -> dict:
    """trail_long against trail_easy (its target), against trail_long's own content on a
    150 m trail (what world size alone costs), and both drawn without props (what the terrain in
    view costs), timed together; ratios per seed and of the medians."""
    worlds = {
        "trail_easy": "trail_easy",
        "trail_long": "trail_long",
        "trail_long_150m": scaled_to_length("trail_long", 150.0),
        "trail_easy_no_props": "trail_easy",
        "trail_long_no_props": "trail_long",
    }
    costs = frame_cost_by_world(
        worlds, seeds=seeds, repeats=repeats, without_props=("trail_easy_no_props", "trail_long_no_props")
    )
    for name, long, ref in (
        ("ratio_vs_trail_easy", "trail_long", "trail_easy"),
        ("ratio_vs_trail_long_150m", "trail_long", "trail_long_150m"),
        ("ratio_no_props", "trail_long_no_props", "trail_easy_no_props"),
    ):
        costs[name] = costs[long]["frame_ms_median"] / costs[ref]["frame_ms_median"]
        costs[f"{name}_per_seed"] = [
            a / b for a, b in zip(costs[long]["per_seed_ms"], costs[ref]["per_seed_ms"], strict=True)
        ]
    costs["seeds"] = list(seeds)
    return costs


# --------------------------------------------------------------------------- PPO


def ppo_env_steps_per_s(
    n_envs: int = 2, px: int = 64, timesteps: int = 2048, world_seeds: str | None = "0:8"
) -> dict:
    """SB3 PPO on ``labels`` observations in ``n_envs`` SubprocVecEnv workers (spawn): env steps per
    second of ``learn`` including rollouts, resets and updates, with the one-hot class-id extractor.

    ``world_seeds`` is the training set of worlds, kept built in each worker (``cached_worlds``), as
    a training run on fixed seeds would; None draws a new world at every reset (then an untrained
    policy's short episodes make the world building, about 0.4 s a reset, the main cost)."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from offroad_sim.envs import ENV_ID
    from offroad_sim.learn import policy_kwargs

    n_steps = 256
    config = {"n_steps": n_steps, "batch_size": 128, "n_epochs": 4, "learning_rate": 3e-4}
    threads = torch.get_num_threads()
    with _env_var("LP_NUM_THREADS", "1"):  # one llvmpipe thread per worker: the workers share the cores
        venv = make_vec_env(
            lambda: gym.make(
                ENV_ID,
                obs_type="labels",
                camera_width=px,
                camera_height=px,
                world_seeds=world_seeds,
                cached_worlds=0 if world_seeds is None else 8,
            ),
            n_envs=n_envs,
            seed=0,
            vec_env_cls=SubprocVecEnv,
            vec_env_kwargs={"start_method": "spawn"},
        )
    try:
        torch.set_num_threads(1)  # one learner thread leaves the cores to the env workers (measured faster)
        if world_seeds is not None:  # build the training worlds once in every worker, as a long run would
            a, b = (int(v) for v in world_seeds.split(":"))
            for seed in range(a, b):
                venv.env_method("reset", seed=seed)
        model = PPO(
            "CnnPolicy", venv, policy_kwargs=policy_kwargs(), seed=0, verbose=0, device="cpu", **config
        )
        model.set_logger(_silent_logger())
        model.learn(n_steps * n_envs)  # warm-up: worker start, first resets, first update
        t0 = time.perf_counter()
        model.learn(timesteps, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
    finally:
        venv.close()
        torch.set_num_threads(threads)
    return {
        "n_envs": n_envs,
        "px": px,
        "world_seeds": world_seeds,
        "timesteps": timesteps,
        "config": config,
        "torch_threads": 1,
        "wall_s": wall,
        "env_steps_per_s": timesteps / wall,
    }


def _silent_logger():
    """An SB3 logger that writes nothing (without one, every ``learn`` leaves an empty SB3-<time>
    folder in the temp directory)."""
    from stable_baselines3.common.logger import Logger

    return Logger(None, [])


def policy_training_env_steps_per_s(
    perception: str = "oracle", *, batched: bool = True, runtime: str | None = None, timesteps: int = 2048
) -> dict:
    """``train-policy``'s PPO (2 SubprocVecEnv workers, 128 px camera, 64 px label maps, 2 frames)
    on ``perception``'s labels: env steps per second of ``learn`` including rollouts, segmentation,
    resets and updates, on 8 cached training worlds. ``batched``: segmentation in the main process
    for both envs at once (``runtime`` ``torch``: one forward pass; ``onnx``: one call per frame);
    else in each worker."""
    import tempfile

    from offroad_sim.envs.segmentation_obs import ObservationSpec
    from offroad_sim.learn.train import TrainConfig, learner_threads, make_vec_env, new_model
    from offroad_sim.perception.runtime.load import RUNTIME_ENV

    with tempfile.TemporaryDirectory() as tmp, _env_var(RUNTIME_ENV, runtime or "auto"):
        cfg = TrainConfig(out=Path(tmp), perception=perception, mix="trail_easy", seeds=(0, 8),
                          eval_seeds=(8, 9), n_envs=2, spec=ObservationSpec(64, 2), progress=False)  # fmt: skip
        venv = make_vec_env(cfg, batched=batched)
        try:
            model = new_model(cfg, venv)
            model.tensorboard_log = None
            model.set_logger(_silent_logger())
            with learner_threads():  # as train-policy's RL phase
                model.learn(model.n_steps * cfg.n_envs)  # warm-up: worker start, first worlds, first update
                t0 = time.perf_counter()
                model.learn(timesteps, reset_num_timesteps=False)
                wall = time.perf_counter() - t0
        finally:
            venv.close()
    return {"perception": perception, "batched": batched, "runtime": runtime or "auto", "timesteps": timesteps,
            "wall_s": wall, "env_steps_per_s": timesteps / wall}  # fmt: skip


@contextlib.contextmanager
def _env_var(name: str, value: str):
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


# train-policy's PPO on each perception (policy_training_env_steps_per_s's keywords); oracle_errors is
# train-policy's default way (in each worker), the one the 150 steps/s target is for
TRAINING_RUNS = {
    "oracle": {"perception": "oracle"},
    "oracle_errors": {"perception": "oracle+errors", "batched": False},
    "oracle_errors_batched": {"perception": "oracle+errors"},
    "default_per_env": {"perception": "default", "batched": False},
    "default_batched_onnx": {"perception": "default", "runtime": "onnx"},
    "default_batched_torch": {"perception": "default", "runtime": "torch"},
}


def frame_costs(frame, repeats: int = 30) -> dict[str, Any]:
    """Median ms of one 128 px ``frame`` (a rendered :class:`Frame` with colour and labels) through
    the shipped segmenter and through its error model (on the frame's ground truth)."""
    from offroad_sim.perception.runtime.load import load_segmenter
    from offroad_sim.perception.runtime.resolve import make_segmenter

    segmenter = load_segmenter("default")
    errors = make_segmenter("oracle+errors", lambda: frame.labels)
    return {
        "segmenter": {"checkpoint": str(segmenter.path), "runtime": getattr(segmenter, "runtime", "torch"),
                      "frame_px": frame.rgb.shape[1], "threads": torch.get_num_threads(),
                      "predict_ms_median": _median_ms(lambda: segmenter.predict(frame.rgb), repeats)},
        "error_model": {"perception": "oracle+errors", "frame_px": frame.rgb.shape[1],
                        "predict_ms_median": _median_ms(lambda: errors.predict(frame.rgb), repeats)},
    }  # fmt: skip


def training_rates(timesteps: int = 2048) -> dict[str, dict]:
    """:func:`policy_training_env_steps_per_s` of every :data:`TRAINING_RUNS` entry, one after the other."""
    return {name: policy_training_env_steps_per_s(timesteps=timesteps, **kw)
            for name, kw in tqdm(TRAINING_RUNS.items(), desc="train-policy runs", unit="run", leave=False)}  # fmt: skip


def training_costs(
    scenario: str = "trail_easy", seed: int = 0, repeats: int = 30, timesteps: int = 4096
) -> dict:
    """``offroad-sim bench --training``: the per-frame costs of :func:`frame_costs` on the
    benchmark's view (``scenario`` world ``seed``, 20 m along the trail) and :func:`training_rates`."""
    world = generate_world(scenario, seed)
    sim = Simulation(world, camera_spec_for(world, 128, 128))
    try:
        sim.reset(Pose2(*world.trail.point_at(20.0)))
        frame = sim.render_front(depth=False)
    finally:
        sim.close()
    out = {"config": {"scenario": scenario, "seed": seed, "repeats": repeats, "timesteps": timesteps,
                      "machine": platform.machine(), "cpus": os.cpu_count()},
           **frame_costs(frame, repeats), "policy_training": training_rates(timesteps)}  # fmt: skip
    out["summary"] = {f"train_policy_{k}_env_steps_per_s": round(v["env_steps_per_s"], 1)
                      for k, v in out["policy_training"].items()}  # fmt: skip
    out["summary"]["segmenter_default_128px_ms"] = round(out["segmenter"]["predict_ms_median"], 2)
    out["summary"]["error_model_128px_ms"] = round(out["error_model"]["predict_ms_median"], 2)
    return out


# --------------------------------------------------------------------------- the benchmark


def run_benchmark(
    scenario: str = "trail_easy",
    *,
    seed: int = 0,
    repeats: int = 30,
    out: str | Path | None = None,
    quick: bool = False,
) -> dict:
    """Measures everything and returns ``{"config", "reference", ..., "summary"}``; writes JSON to ``out``.

    ``quick`` measures one render configuration with few repeats and leaves out PPO and trail_long.
    """
    sizes = (128,) if quick else SIZES
    shadows = ("baked",) if quick else SHADOWS
    repeats = min(repeats, 5) if quick else repeats
    steps = 30 if quick else 200
    world = generate_world(scenario, seed)

    reference = {"carracing_v3_steps_per_s": carracing_steps_per_s(60 if quick else 300)}
    reference["numpy_ms"] = numpy_reference_ms(repeats)

    sim = Simulation(world, camera_spec_for(world, 128, 128))
    try:
        # 1 s of driving on the ground from 20 m along the trail, wheels in contact throughout
        # (a longer straight run leaves the map and falls, which costs far less and means nothing).
        n_steps, rates = 200, []
        for _ in range(3 if quick else 7):
            sim.reset(Pose2(*world.trail.point_at(20.0)))
            sim.apply_action(0.0, 0.6)
            t0 = time.perf_counter()
            sim.step_physics(n_steps)
            rates.append(n_steps / (time.perf_counter() - t0))
            if sim.data.ncon == 0:
                raise RuntimeError("physics benchmark: the vehicle left the ground")
        physics_sps = float(np.median(rates))
    finally:
        sim.close()

    rows = []
    frame = None  # the 128 px baked-shadow view (colour and labels), segmented below
    jobs = [(s, sh) for sh in shadows for s in sizes]
    for size, mode in tqdm(jobs, desc="render configurations", unit="cfg", leave=False):
        sim = Simulation(world, camera_spec_for(world, size, size), shadows=mode)
        try:
            sim.reset(Pose2(*world.trail.point_at(20.0)))
            rgb = _median_ms(lambda sim=sim: sim.render_front(depth=False, labels=False), repeats)
            labels = _median_ms(lambda sim=sim: sim.render_front(rgb=False), repeats)
            full = _median_ms(lambda sim=sim: sim.render_front(), repeats)
            if (size, mode) == (128, "baked"):
                frame = sim.render_front(depth=False)
        finally:
            sim.close()
        rows.append(
            {
                "size_px": size,
                "shadows": mode,
                "rgb_ms": rgb,
                "labels_ms": labels,
                "rgb_depth_labels_ms": full,
            }
        )

    frames = frame_costs(frame, repeats)

    env_labels = env_steps_per_s("labels", 64, steps=60 if quick else 300)
    env_dict = env_steps_per_s("dict", 128, steps=60 if quick else 300)
    loop = closed_loop_steps_per_s(scenario, seed, steps=steps)
    loop_default = closed_loop_steps_per_s(scenario, seed, steps=steps, perception="default")
    rigs = rig_costs(steps=60 if quick else 200)
    if quick:
        long_world = ppo = ppo_fresh = None
        policy_training = {}
    else:
        long_world = long_world_costs()
        ppo = ppo_env_steps_per_s()
        ppo_fresh = ppo_env_steps_per_s(world_seeds=None)
        policy_training = training_rates()

    key = next((r for r in rows if r["size_px"] == 128 and r["shadows"] == "baked"), rows[0])
    carracing = reference["carracing_v3_steps_per_s"]
    summary = {
        "carracing_v3_steps_per_s": None if carracing is None else round(carracing, 1),
        "env_labels_64px_steps_per_s": round(env_labels["steps_per_s_median"], 1),
        "env_dict_128px_steps_per_s": round(env_dict["steps_per_s_median"], 1),
        "closed_loop_oracle_128px_steps_per_s": round(loop["steps_per_s_median"], 1),
        "closed_loop_default_128px_steps_per_s": round(loop_default["steps_per_s_median"], 1),
        "segmenter_default_128px_ms": round(frames["segmenter"]["predict_ms_median"], 2),
        "error_model_128px_ms": round(frames["error_model"]["predict_ms_median"], 2),
        "rgb_depth_labels_128px_ms": round(key["rgb_depth_labels_ms"], 2),
        "labels_128px_ms": round(key["labels_ms"], 2),
        "physics_steps_per_s": round(physics_sps, 1),
        "ppo_2envs_64px_env_steps_per_s": None if ppo is None else round(ppo["env_steps_per_s"], 1),
        "ppo_2envs_64px_fresh_worlds_env_steps_per_s": None
        if ppo_fresh is None
        else round(ppo_fresh["env_steps_per_s"], 1),
        **{
            f"train_policy_{k}_env_steps_per_s": round(v["env_steps_per_s"], 1)
            for k, v in policy_training.items()
        },
        **{
            f"closed_loop_default_{n}_vs_ideal_ratio": round(r["ratio_vs_ideal"], 3)
            for n, r in rigs["rigs"].items()
            if n != "ideal"
        },  # fmt: skip
        "trail_long_frame_cost_ratio": None
        if long_world is None
        else round(long_world["ratio_vs_trail_easy"], 3),
        "trail_long_vs_150m_frame_cost_ratio": None
        if long_world is None
        else round(long_world["ratio_vs_trail_long_150m"], 3),
    }
    summary["targets"] = _check_targets(summary)
    summary["table"] = [
        f"{r['size_px']:>4d}px shadows={r['shadows']:<8s} rgb {r['rgb_ms']:6.2f} ms  labels {r['labels_ms']:6.2f} ms"
        f"  rgb+depth+labels {r['rgb_depth_labels_ms']:6.2f} ms"
        for r in rows
    ]
    result = {
        "config": {
            "scenario": scenario,
            "seed": seed,
            "repeats": repeats,
            "quick": quick,
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "mujoco_gl": os.environ.get("MUJOCO_GL"),
            "physics_dt_s": 0.005,
        },
        "reference": reference,
        "physics": {"steps_per_s": physics_sps, "realtime_factor": physics_sps * 0.005},
        "render": rows,
        **frames,
        "env_labels_64px": env_labels,
        "env_dict_128px": env_dict,
        "closed_loop": loop,
        "closed_loop_default": loop_default,
        "rigs": rigs,
        "long_world": long_world,
        "ppo": ppo,
        "ppo_fresh_worlds": ppo_fresh,
        "policy_training": policy_training,
        "summary": summary,
    }
    if out is not None:
        write_json(out, result)
    return result


def _check_targets(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target with the measured value and whether it is met (None where not measured)."""
    rows = []
    for key, op, value, unit in TARGETS:
        if isinstance(value, str):  # relative to CarRacing-v3 in the same run
            ref = summary["carracing_v3_steps_per_s"]
            value = None if ref is None else round(1.5 * ref, 1)
        measured = summary.get(key)
        met = None
        if measured is not None and value is not None:
            met = measured >= value if op == ">=" else measured <= value
        rows.append({"metric": key, "target": f"{op} {value} {unit}", "measured": measured, "met": met})
    return rows


# --------------------------------------------------------------------------- before/after


def reference_ms(result: dict[str, Any]) -> float | None:
    """The run's reference workload in ms: a CarRacing-v3 step if measured, else the numpy workload."""
    ref = result.get("reference") or {}
    if ref.get("carracing_v3_steps_per_s"):
        return 1000.0 / ref["carracing_v3_steps_per_s"]
    return ref.get("numpy_ms")


def compare(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """Before/after table of the summary metrics both runs have.

    ``speedup`` is the raw gain (>1 better); ``speedup_vs_reference`` divides it by how much faster
    the reference workload ran in the after run, so machine load that slows both runs alike cancels.
    """
    ref_before, ref_after = reference_ms(before), reference_ms(after)
    machine = None if not (ref_before and ref_after) else ref_before / ref_after  # >1: after ran faster
    rows = []
    for key, new in after["summary"].items():
        old = before.get("summary", {}).get(key)
        if not isinstance(new, (int, float)) or not isinstance(old, (int, float)) or not old or not new:
            continue
        lower = key.endswith(LOWER_IS_BETTER)
        gain = old / new if lower else new / old
        rows.append(
            {
                "metric": key,
                "before": old,
                "after": new,
                "speedup": round(gain, 3),
                "speedup_vs_reference": None if machine is None else round(gain / machine, 3),
            }
        )
    return {"reference_before_ms": ref_before, "reference_after_ms": ref_after, "rows": rows}


def format_comparison(table: dict[str, Any]) -> str:
    """The comparison as a fixed-width text table."""
    lines = [
        f"reference workload: before {table['reference_before_ms']} ms, after {table['reference_after_ms']} ms",
        f"{'metric':42s} {'before':>10s} {'after':>10s} {'gain':>7s} {'gain/ref':>9s}",
    ]
    for r in table["rows"]:
        norm = "-" if r["speedup_vs_reference"] is None else f"{r['speedup_vs_reference']:.2f}x"
        lines.append(f"{r['metric']:42s} {r['before']:>10} {r['after']:>10} {r['speedup']:>6.2f}x {norm:>9s}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- soak


def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux /proc; psutil elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        import psutil

        return psutil.Process().memory_info().rss / 2**20


def soak(steps: int = 10_000, *, long_drive: bool = True, out: str | Path | None = None) -> dict:
    """Memory over a long run: ``steps`` closed-loop steps with the oracle pilot on ``trail_easy``
    (a new world every episode), then one full ``trail_long`` drive; RSS sampled as it goes."""
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID
    from offroad_sim.rollout import PilotDriver, run_driver

    def drive(scenario: str, seeds, budget: int, every: int, label: str) -> dict:
        env = gym.make(ENV_ID, scenario=scenario, obs_type="dict", camera_width=128, camera_height=128)
        driver = PilotDriver("oracle")
        samples: list[tuple[int, float]] = []
        done, resets, last = 0, 0, {}
        bar = tqdm(total=budget, desc=f"soak {label}", unit="step", mininterval=1.0)

        def sample(view) -> None:
            if (done + view.index + 1) % every == 0:
                samples.append((done + view.index + 1, rss_mb()))

        try:
            for seed in seeds:
                rec = run_driver(env, driver, seed=seed, max_steps=budget - done, on_step=sample)
                done, resets, last = done + rec.steps, resets + 1, rec.score
                bar.update(rec.steps)
                if done >= budget:
                    break
        finally:
            bar.close()
            env.close()
        rss = [r for _, r in samples]
        warm = [r for n, r in samples if n >= WARMUP_STEPS]
        return {
            "scenario": scenario,
            "steps": done,
            "resets": resets,
            "rss_mb": samples,
            "rss_first_mb": rss[0] if rss else None,
            "rss_last_mb": rss[-1] if rss else None,
            "rss_growth_mb": (rss[-1] - rss[0]) if rss else None,
            # Allocators, GL driver caches and the like fill up over the first steps: growth after
            # them is what a leak would show.
            "rss_growth_after_warmup_mb": (rss[-1] - warm[0]) if warm else None,
            "last_episode": {k: last.get(k) for k in ("success", "distance_m", "termination")},
        }

    result = {"short_worlds": drive("trail_easy", range(10_000), steps, 250, "trail_easy")}
    if long_drive:
        result["trail_long"] = drive("trail_long", [0], 20_000, 100, "trail_long")
    if out is not None:
        write_json(out, result)
    return result
