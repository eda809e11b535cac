"""One rendered frame of a world with all its pictures: what ``offroad-sim render`` writes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from offroad_sim.classes import CLASS_NAMES, NUM_CLASSES, colorize
from offroad_sim.errors import InputError
from offroad_sim.io import save_figure, write_json, write_npy, write_png
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.viz.plots import depth_colormap, overlay, world_map
from offroad_sim.world import Pose2, Scenario, generate_world


def render_snapshot(
    scenario: str | Scenario,
    seed: int,
    out_dir: str | Path,
    *,
    width: int = 256,
    height: int = 256,
    at_m: float | None = None,
    shadows: str | None = None,
) -> dict:
    """Renders the forward camera at the start (or ``at_m`` metres along the trail) and writes
    ``rgb.png``, ``labels.png``, ``overlay.png``, ``depth.png``, ``depth.npy``, ``world.png`` and
    ``frame.json`` into ``out_dir``. Returns the frame.json content."""
    if width < 16 or height < 16 or width > 2048 or height > 2048:
        raise InputError(f"--width/--height: {width}x{height} is out of range; allowed: 16..2048 px")
    world = generate_world(scenario, seed)
    if at_m is not None and not 0.0 <= at_m <= world.trail.length_m:
        raise InputError(f"--at-m: {at_m} is out of range; allowed: 0..{world.trail.length_m:.1f} m")
    camera = camera_spec_for(world, width, height)
    sim = Simulation(world, camera, shadows=shadows)
    try:
        if at_m is not None:
            sim.reset(Pose2(*world.trail.point_at(at_m)))
        frame = sim.render_front()
        state = sim.state()
    finally:
        sim.close()
    out = Path(out_dir)
    write_png(out / "rgb.png", frame.rgb)
    write_png(out / "labels.png", colorize(frame.labels))
    write_png(out / "overlay.png", overlay(frame.rgb, frame.labels))
    write_png(out / "depth.png", depth_colormap(frame.depth, world.scenario.camera.far_m))
    write_npy(out / "depth.npy", frame.depth)
    save_figure(out / "world.png", world_map(world))
    counts = np.bincount(frame.labels.ravel(), minlength=NUM_CLASSES)
    info = {
        "scenario": world.scenario.name,
        "seed": seed,
        "world_fingerprint": world.fingerprint(),
        "shadows": shadows or world.scenario.sun.shadows,
        "camera": {
            "width": camera.width,
            "height": camera.height,
            "fovy_deg": camera.fovy_deg,
            "pitch_deg": camera.pitch_deg,
            "height_m": camera.height_m,
            "focal_px": camera.focal_px,
            "far_m": world.scenario.camera.far_m,
        },
        "pose": {
            "x": state.x,
            "y": state.y,
            "z": state.z,
            "yaw_deg": math.degrees(state.yaw),
            "pitch_deg": math.degrees(state.pitch),
            "roll_deg": math.degrees(state.roll),
        },
        "class_histogram": {CLASS_NAMES[i]: float(counts[i] / counts.sum()) for i in range(NUM_CLASSES)},
        "confounders_in_view": frame.confounders_in_view,
        "files": [
            "rgb.png",
            "labels.png",
            "overlay.png",
            "depth.png",
            "depth.npy",
            "world.png",
            "frame.json",
        ],
    }
    write_json(out / "frame.json", info)
    return info
