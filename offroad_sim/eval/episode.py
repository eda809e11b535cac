"""The one episode runner for every driver (:func:`run_driver`), the pilot as a driver, and one
closed-loop drive with a progress bar, score.json, trajectory.png and a video."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cv2
import gymnasium as gym
import numpy as np
from tqdm import tqdm

from offroad_sim.classes import colorize
from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY, HazardMemory, HazardMemoryConfig
from offroad_sim.control.pilot import Pilot, PilotStep
from offroad_sim.control.trail_controller import ControllerConfig, TrailController
from offroad_sim.envs import ENV_ID
from offroad_sim.envs.scoring import MIN_KM_FOR_RATE
from offroad_sim.errors import InputError
from offroad_sim.eval.plots import overlay, world_map
from offroad_sim.io import atomic_write, save_figure, write_json
from offroad_sim.perception.segmenter import Segmenter
from offroad_sim.perception.segmenter import make_segmenter as segmenter_for
from offroad_sim.traversability import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.hazard import clustered_cells
from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD

PANEL_PX = 256  # camera panel size in the video [px]


@dataclass
class EpisodeRecord:
    """What a drive produced."""

    score: dict[str, Any]
    trajectory: np.ndarray
    events: list[dict[str, Any]]
    steps: int
    video_frames: list[np.ndarray] = field(default_factory=list)


def make_segmenter(perception: str, env: gym.Env) -> Segmenter:
    """``oracle`` (ground truth of the env's current frame), ``default`` or a checkpoint folder."""
    return segmenter_for(perception, lambda: env.unwrapped.frame.labels)


def pilot_config(
    hazard_min_confidence: float | None = None, *, hazard_needs_rise: bool = False
) -> TraversabilityConfig:
    """The pilot's traversability settings, with the hazard confidence gate replaced if given and,
    with ``hazard_needs_rise``, predicted hazards counted only where depth shows them rising
    (``TraversabilityConfig.hazard_needs_rise``).

    Raises:
        InputError: a gate outside [0, 1].
    """
    config = DEFAULT_CONFIG
    if hazard_min_confidence is not None:
        if not 0.0 <= hazard_min_confidence <= 1.0:
            raise InputError(
                f"--hazard-min-confidence: expected a number in [0, 1], got {hazard_min_confidence!r}"
            )
        config = dataclasses.replace(config, hazard_min_confidence=float(hazard_min_confidence))
    if hazard_needs_rise:
        config = dataclasses.replace(config, hazard_needs_rise=True)
    return config


def hazard_memory_config(frames: int | None = None) -> HazardMemoryConfig | None:
    """The pilot's hazard memory: the default one for None, none for 0, else one confirming after
    ``frames`` views.

    Raises:
        InputError: a negative frame count.
    """
    if frames is None:
        return DEFAULT_HAZARD_MEMORY
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
        raise InputError(f"--hazard-memory: expected a whole number of frames >= 0, got {frames!r}")
    if frames == 0:
        return None
    return dataclasses.replace(
        DEFAULT_HAZARD_MEMORY,
        confirm_frames=frames,
        max_evidence=max(frames, DEFAULT_HAZARD_MEMORY.max_evidence),
    )


def pilot_settings(config: TraversabilityConfig, memory: HazardMemoryConfig | None) -> dict[str, Any]:
    """The pilot settings recorded in scores and campaign summaries."""
    return {
        "hazard_min_confidence": config.hazard_min_confidence,
        "hazard_memory_frames": 0 if memory is None else memory.confirm_frames,
        "hazard_needs_rise": config.hazard_needs_rise,
    }


def make_pilot(
    env: gym.Env,
    perception: str = "oracle",
    config: TraversabilityConfig = DEFAULT_CONFIG,
    memory: HazardMemoryConfig | None = DEFAULT_HAZARD_MEMORY,
) -> Pilot:
    """The pilot for a ``TrailNav`` env: its segmenter (see :func:`make_segmenter`), camera and frame rate."""
    return Pilot(
        make_segmenter(perception, env),
        env.unwrapped.camera,
        config=config,
        memory=memory,
        dt_s=env.unwrapped.control_dt,
    )


def pilot_step(pilot: Pilot, env: gym.Env, obs: dict[str, Any], info: dict[str, Any]) -> PilotStep:
    """One pilot step on a ``TrailNav`` dict observation: RGB, measured speed and yaw rate, exact depth."""
    return pilot.step(
        obs["rgb"], info["speed_mps"], depth=env.unwrapped.frame.depth, yaw_rate_rps=float(obs["state"][1])
    )


def _paint_cells(panel: np.ndarray, rows: np.ndarray, cols: np.ndarray, side: int, colour) -> None:
    """Fills ``side`` x ``side`` pixel squares with top-left corners (rows, cols), clipped to the panel."""
    r = (rows[:, None, None] + np.arange(side)[None, :, None]).clip(0, panel.shape[0] - 1)
    c = (cols[:, None, None] + np.arange(side)[None, None, :]).clip(0, panel.shape[1] - 1)
    panel[r, c] = colour


def _ground_panel(
    step: PilotStep, config: TraversabilityConfig, memory: HazardMemory | None = None
) -> np.ndarray:
    """Top-down view of the pilot's ground grid, forward = up, rear axle at the bottom centre.

    Grey: ground seen traversable this frame; orange: this frame's hazard clusters; magenta: the
    cells of those that hold pixels labelled trail but rising from the ground (depth); dark red /
    red: the memory's hazard cells before / after confirmation; grey outline: the stopping corridor;
    white outline: the part of it where hazards brake (``hazard_margin_m`` and
    ``hazard_side_margin_m`` inside).
    """
    grid = step.frame_hazard.grid
    x_min, x_max, y_min, y_max = grid.extent_m
    scale = PANEL_PX / (x_max - x_min)  # [px/m]
    width = int(round((y_max - y_min) * scale))
    panel = np.full((PANEL_PX, width, 3), 30, np.uint8)

    def to_px(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return ((y_max - y) * scale).astype(int), ((x_max - x) * scale).astype(int)

    cell = max(1, int(round(grid.cell_m * scale)))
    clusters = clustered_cells(grid.non_traversable, config)
    raised = np.zeros_like(clusters) if grid.raised is None else clusters & (grid.raised > 0)
    for mask, colour in (
        (grid.traversable > 0, (90, 90, 90)),
        (clusters, (255, 150, 0)),
        (raised, (255, 0, 255)),
    ):
        ix, iy = np.nonzero(mask)
        cols, rows = to_px(x_min + (ix + 1) * grid.cell_m, y_min + (iy + 1) * grid.cell_m)
        _paint_cells(panel, rows, cols, cell, colour)
    remembered = np.zeros((0, 4)) if memory is None else memory.remembered_m()
    if len(remembered):
        x, y, _, confirmed = remembered.T
        cols, rows = to_px(x, y)
        for r, c, ok in zip(rows, cols, confirmed, strict=True):
            cv2.circle(panel, (int(c), int(r)), 2, (255, 30, 30) if ok else (120, 20, 20), -1)
    corridor = config.corridor
    front = corridor.front_offset_m
    length = step.estimate.hazard.corridor_length_m
    half = corridor.half_width_m
    tested = (length - config.hazard_margin_m, half - config.hazard_side_margin_m)
    for (reach, side), colour in (((length, half), (120, 120, 120)), (tested, (255, 255, 255))):
        (c0, c1), (r0, r1) = to_px(np.array([front, front + max(reach, 0.0)]), np.array([side, -side]))
        cv2.rectangle(panel, (int(c0), int(r1)), (int(c1), int(r0)), colour, 1)
    return panel


def _annotate(
    step: PilotStep,
    obs_rgb: np.ndarray,
    info: dict[str, Any],
    chase: np.ndarray | None,
    config: TraversabilityConfig = DEFAULT_CONFIG,
    memory: HazardMemory | None = None,
) -> np.ndarray:
    """Video frame: camera with label overlay, fitted path, heading arrow, brake lamp; the pilot's
    ground grid and hazard memory; chase view."""
    h, w = obs_rgb.shape[:2]
    scale = PANEL_PX / h
    panel = cv2.resize(
        overlay(obs_rgb, step.segmentation.labels, 0.4),
        (int(w * scale), PANEL_PX),
        interpolation=cv2.INTER_NEAREST,
    )
    est = step.estimate
    if est.path is not None and len(est.path.rows):
        pts = np.stack([est.path.cols * scale, est.path.rows * scale], axis=1).astype(np.int32)
        cv2.polylines(panel, [pts], False, (255, 255, 0), 2)
    if est.heading is not None:
        base = (int(w * scale / 2), PANEL_PX - 1)
        tip = (int(est.heading.centroid_col * scale), int(est.heading.centroid_row * scale))
        cv2.arrowedLine(panel, base, tip, (255, 255, 255), 2, tipLength=0.08)
    braking = step.action[1] < BRAKE_COMMAND_THRESHOLD
    kinds = {e["kind"] for e in info.get("events", [])}
    lamp = (255, 0, 255) if "phantom_brake" in kinds else (255, 40, 40) if braking else (60, 60, 60)
    cv2.circle(panel, (PANEL_PX - 18, 18), 11, lamp, -1)
    text = f"{info['speed_mps']:4.1f} m/s  {'BRAKE ' + step.decision.brake_reason if braking else ''}"
    cv2.putText(
        panel, text, (6, PANEL_PX - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA
    )
    panels = [panel, _ground_panel(step, config, memory)]
    if chase is not None:
        panels.append(cv2.resize(chase, (int(chase.shape[1] * PANEL_PX / chase.shape[0]), PANEL_PX)))
    return np.concatenate(panels, axis=1)


class Driver(Protocol):
    """Anything that drives a ``TrailNav`` env: the pilot with any segmenter, a learned policy, a
    scripted action sequence. One :func:`run_driver` loop drives every driver."""

    name: str

    def reset(self, env: gym.Env) -> None:
        """Called after each ``env.reset``, before the first ``act``."""
        ...

    def act(self, env: gym.Env, obs: Any, info: dict[str, Any]) -> np.ndarray:
        """The action ``[steer, throttle_brake]`` for this observation."""
        ...


class PilotDriver:
    """The pilot (segmenter -> traversability -> hazard memory -> controller) as a :class:`Driver`.

    Attributes:
        last_step: the pilot's last :class:`PilotStep` (what the video shows), or None.
    """

    def __init__(
        self,
        perception: str = "oracle",
        config: TraversabilityConfig = DEFAULT_CONFIG,
        memory: HazardMemoryConfig | None = DEFAULT_HAZARD_MEMORY,
        controller: ControllerConfig | None = None,
    ) -> None:
        self.perception, self.config, self.memory_config = perception, config, memory
        self.controller_config = controller
        self.name = f"pilot/{perception}"
        self.pilot: Pilot | None = None
        self.last_step: PilotStep | None = None

    def reset(self, env: gym.Env) -> None:
        if self.pilot is None:  # the segmenter is loaded once, the pilot's state cleared per episode
            self.pilot = make_pilot(env, self.perception, self.config, self.memory_config)
        else:
            self.pilot.reset()
        if self.controller_config is not None:
            self.pilot.controller = TrailController(self.controller_config)
        self.last_step = None

    def act(self, env: gym.Env, obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        self.last_step = pilot_step(self.pilot, env, obs, info)
        return self.last_step.action


class ScriptedDriver:
    """Actions from a function of the step index (benchmarks, tests)."""

    def __init__(self, action_at, name: str = "scripted") -> None:
        self._action_at, self.name, self._k = action_at, name, 0

    def reset(self, env: gym.Env) -> None:
        self._k = 0

    def act(self, env: gym.Env, obs: Any, info: dict[str, Any]) -> np.ndarray:
        self._k += 1
        return np.asarray(self._action_at(self._k - 1), dtype=np.float32)


@dataclass
class StepView:
    """What :func:`run_driver` hands its ``on_step`` callback after each step."""

    index: int
    obs_before: Any
    action: np.ndarray
    obs: Any
    info: dict[str, Any]
    step_s: float  # wall time of ``act`` + ``env.step`` [s]


def run_driver(
    env: gym.Env,
    driver: Driver,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    on_step=None,
    until=None,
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
    trajectory, events = [(info["x"], info["y"])], []
    bar = tqdm(total=limit, desc=desc, unit="step", disable=not progress, leave=False, mininterval=0.5)
    steps, truncated, stopped = 0, False, False
    try:
        while True:
            t0 = time.perf_counter()
            action = driver.act(env, obs, info)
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
            view = StepView(steps - 1, before, np.asarray(action), obs, info, dt)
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


def make_driver(
    perception: str = "oracle",
    *,
    policy: str | None = None,
    shield: bool = False,
    hazard_min_confidence: float | None = None,
    hazard_memory_frames: int | None = None,
    hazard_needs_rise: bool = False,
) -> Driver:
    """The pilot on ``perception``, or with ``policy`` (a folder or ``default``) that policy on it,
    optionally with the braking shield (whose hazard test takes the pilot's settings).

    Raises:
        InputError: ``shield`` without a policy, a bad pilot setting or policy folder.
    """
    config = pilot_config(hazard_min_confidence, hazard_needs_rise=hazard_needs_rise)
    memory = hazard_memory_config(hazard_memory_frames)
    if policy is None:
        if shield:
            raise InputError("--shield: the braking shield guards a policy; give --policy DIR|default")
        return PilotDriver(perception, config, memory)
    from offroad_sim.learn.policy import PolicyDriver

    return PolicyDriver(policy, perception, shield=shield, config=config, memory=memory)


def _annotate_policy(step, obs_rgb: np.ndarray, info: dict[str, Any], chase: np.ndarray | None) -> np.ndarray:
    """Video frame of a policy: camera with the segmentation overlay, the policy's input (its label
    maps, oldest left, at their own resolution scaled up), chase view."""
    h, w = obs_rgb.shape[:2]
    scale = PANEL_PX / h
    camera = cv2.resize(overlay(obs_rgb, step.segmentation.labels, 0.4), (int(w * scale), PANEL_PX),
                        interpolation=cv2.INTER_NEAREST)  # fmt: skip
    maps = step.observation["labels"]
    side = PANEL_PX // 2 if len(maps) > 1 else PANEL_PX
    small = [cv2.resize(colorize(m), (side, side), interpolation=cv2.INTER_NEAREST) for m in maps]
    rows = [np.concatenate(small[i : i + 2], axis=1) for i in range(0, len(small), 2)]
    width = max(r.shape[1] for r in rows)
    inputs = np.concatenate([np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows])
    inputs = (
        inputs[:PANEL_PX]
        if len(inputs) >= PANEL_PX
        else np.pad(inputs, ((0, PANEL_PX - len(inputs)), (0, 0), (0, 0)))
    )
    steer, tb = (float(v) for v in step.action)
    text = f"{info['speed_mps']:4.1f} m/s steer {steer:+.2f} {'brake' if tb < 0 else 'thr'} {abs(tb):.2f}"
    if step.shield_braking:
        text += " SHIELD"
    cv2.putText(
        camera, text, (6, PANEL_PX - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA
    )
    braking = tb < BRAKE_COMMAND_THRESHOLD
    kinds = {e["kind"] for e in info.get("events", [])}
    lamp = (255, 0, 255) if "phantom_brake" in kinds else (255, 40, 40) if braking else (60, 60, 60)
    cv2.circle(camera, (camera.shape[1] - 18, 18), 11, lamp, -1)
    panels = [camera, inputs]
    if chase is not None:
        panels.append(cv2.resize(chase, (int(chase.shape[1] * PANEL_PX / chase.shape[0]), PANEL_PX)))
    return np.concatenate(panels, axis=1)


def run_episode(
    scenario: str,
    seed: int,
    *,
    perception: str = "oracle",
    camera_px: int = 128,
    video: bool = False,
    max_steps: int | None = None,
    progress: bool = True,
    env_kwargs: dict[str, Any] | None = None,
    hazard_min_confidence: float | None = None,
    hazard_memory_frames: int | None = None,
    policy: str | None = None,
    shield: bool = False,
    driver: Driver | None = None,
    hazard_needs_rise: bool = False,
) -> EpisodeRecord:
    """Drives one episode (through :func:`run_driver`) and returns its record.

    The driver is ``driver`` if given, else :func:`make_driver`: the pilot, or ``policy`` (with the
    ``shield``). ``hazard_min_confidence`` overrides the pilot's confidence gate on hazard pixels
    (``TraversabilityConfig.hazard_min_confidence``; 0 counts every predicted hazard pixel).
    ``hazard_memory_frames`` sets the views a hazard needs before the pilot brakes for it
    (``HazardMemoryConfig.confirm_frames``; 0: no memory, the per-frame hazard test).
    ``hazard_needs_rise``: see :func:`pilot_config`.
    """
    config = pilot_config(hazard_min_confidence, hazard_needs_rise=hazard_needs_rise)
    settings = pilot_settings(config, hazard_memory_config(hazard_memory_frames))
    if driver is None:
        driver = make_driver(perception, policy=policy, shield=shield, hazard_min_confidence=hazard_min_confidence,
                             hazard_memory_frames=hazard_memory_frames,
                             hazard_needs_rise=hazard_needs_rise)  # fmt: skip
    env = gym.make(
        ENV_ID,
        scenario=scenario,
        obs_type="dict",
        camera_width=camera_px,
        camera_height=camera_px,
        render_mode="rgb_array" if video else None,
        **(env_kwargs or {}),
    )
    frames: list[np.ndarray] = []

    def record(view: StepView) -> None:
        if not video:
            return
        step, chase = driver.last_step, env.render()
        if isinstance(driver, PilotDriver):
            frames.append(
                _annotate(step, view.obs_before["rgb"], view.info, chase, driver.config, driver.pilot.memory)
            )
        else:
            frames.append(_annotate_policy(step, view.obs_before["rgb"], view.info, chase))

    try:
        rec = run_driver(
            env, driver, seed=seed, max_steps=max_steps, on_step=record, progress=progress,
            desc=f"drive {scenario} seed {seed}",
        )  # fmt: skip
    finally:
        env.close()
    rec.score = {
        **rec.score,
        "scenario": scenario,
        "seed": seed,
        "world_fingerprint": env.unwrapped.world.fingerprint(),
        "perception": perception,
        "policy": policy,
        "shield": shield,
        **settings,
    }
    rec.video_frames = frames
    return rec


def write_video(path: Path, frames: list[np.ndarray], fps: int = 10) -> Path:
    """Writes frames as MP4 (H.264 via imageio-ffmpeg), falling back to GIF if MP4 fails."""
    import imageio.v2 as imageio

    even = [f[: f.shape[0] // 2 * 2, : f.shape[1] // 2 * 2] for f in frames]
    try:
        return atomic_write(
            path.with_suffix(".mp4"),
            lambda p: imageio.mimwrite(p, even, fps=fps, codec="libx264", macro_block_size=1),
        )
    except Exception:  # no ffmpeg: a GIF needs nothing else
        return atomic_write(
            path.with_suffix(".gif"), lambda p: imageio.mimwrite(p, even, duration=1000 / fps, loop=0)
        )


def drive(
    scenario: str,
    seed: int,
    out_dir: str | Path,
    *,
    perception: str = "oracle",
    camera_px: int = 128,
    video: bool = True,
    max_steps: int | None = None,
    hazard_min_confidence: float | None = None,
    hazard_memory_frames: int | None = None,
    policy: str | None = None,
    shield: bool = False,
    hazard_needs_rise: bool = False,
) -> dict[str, Any]:
    """Drives one episode (the pilot, or ``policy`` with or without the ``shield``) and writes
    ``score.json``, ``trajectory.png`` and ``drive.mp4`` (or .gif)."""
    from offroad_sim.world import generate_world

    out = Path(out_dir)
    rec = run_episode(
        scenario,
        seed,
        perception=perception,
        camera_px=camera_px,
        video=video,
        max_steps=max_steps,
        hazard_min_confidence=hazard_min_confidence,
        hazard_memory_frames=hazard_memory_frames,
        policy=policy,
        shield=shield,
        hazard_needs_rise=hazard_needs_rise,
    )
    world = generate_world(scenario, seed)
    s = rec.score
    who = perception if policy is None else f"policy {policy}{' + shield' if shield else ''} on {perception}"
    title = (
        f"{world.scenario.name} seed {seed}, {who}: {'goal reached' if s['success'] else s['termination']}, "
        f"{s['distance_m']:.0f} m, {s['phantom_brakes']} phantom brakes, {s['collisions']} collisions"
    )
    save_figure(
        out / "trajectory.png", world_map(world, trajectory=rec.trajectory, events=rec.events, title=title)
    )
    files = ["score.json", "trajectory.png"]
    if video and rec.video_frames:
        files.append(write_video(out / "drive.mp4", rec.video_frames).name)
    write_json(out / "score.json", {**s, "steps": rec.steps, "files": files})
    return {**s, "steps": rec.steps, "files": files}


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
