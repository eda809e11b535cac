"""One closed-loop drive of a stack (``offroad-sim drive``): progress bar, ``score.json``,
``trajectory.png`` and an annotated video."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from offroad_sim.io import save_figure, write_json
from offroad_sim.rollout import Stack, run_episode
from offroad_sim.viz.plots import world_map
from offroad_sim.viz.video import VideoRecorder, write_video
from offroad_sim.world import generate_world


def drive(
    scenario: str,
    seed: int,
    out_dir: str | Path,
    stack: Stack,
    *,
    video: bool = True,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Drives one episode of ``stack`` (the pilot, or a policy with or without the shield) and writes
    ``score.json``, ``trajectory.png`` and ``drive.mp4`` (or .gif); returns the score with ``steps``
    and ``files``."""
    out = Path(out_dir)
    recorder = VideoRecorder() if video else None
    rec = run_episode(scenario, seed, stack, max_steps=max_steps, on_step=recorder,
                      env_kwargs={"render_mode": "rgb_array"} if video else None)  # fmt: skip
    world = generate_world(scenario, seed)
    s = rec.score
    perception, policy = stack.perception, stack.policy
    who = (
        perception
        if policy is None
        else f"policy {policy}{' + shield' if stack.shield else ''} on {perception}"
    )
    title = (
        f"{world.scenario.name} seed {seed}, {who}: {'goal reached' if s['success'] else s['termination']}, "
        f"{s['distance_m']:.0f} m, {s['phantom_brakes']} phantom brakes, {s['collisions']} collisions"
    )
    save_figure(
        out / "trajectory.png", world_map(world, trajectory=rec.trajectory, events=rec.events, title=title)
    )
    files = ["score.json", "trajectory.png"]
    if recorder is not None and recorder.frames:
        files.append(write_video(out / "drive.mp4", recorder.frames).name)
    write_json(out / "score.json", {**s, "steps": rec.steps, "files": files})
    return {**s, "steps": rec.steps, "files": files}
