"""Annotated video frames of a drive, drawn from what a driver last saw and did, and the MP4 writer.

:class:`VideoRecorder` is an ``on_step`` callback of the episode runner: after each step it draws the
pilot's panels (camera with labels, path and heading; ground grid and hazard memory) or a policy's
(camera, the label maps it was given), beside the chase view.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from offroad_sim.classes import colorize
from offroad_sim.control.hazard_memory import HazardMemory
from offroad_sim.control.pilot import PilotStep
from offroad_sim.io import atomic_write
from offroad_sim.traversability import DEFAULT_CONFIG, TraversabilityConfig
from offroad_sim.traversability.hazard import clustered_cells
from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD
from offroad_sim.viz.plots import overlay

PANEL_PX = 256  # camera panel size in the video [px]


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


def _plain(obs_rgb: np.ndarray, chase: np.ndarray | None) -> np.ndarray:
    h, w = obs_rgb.shape[:2]
    panels = [cv2.resize(obs_rgb, (int(w * PANEL_PX / h), PANEL_PX), interpolation=cv2.INTER_NEAREST)]
    if chase is not None:
        panels.append(cv2.resize(chase, (int(chase.shape[1] * PANEL_PX / chase.shape[0]), PANEL_PX)))
    return np.concatenate(panels, axis=1)


class VideoRecorder:
    """An ``on_step`` callback that appends one annotated frame per step to ``frames``.

    Needs an env made with ``render_mode="rgb_array"`` (the chase view). A driver whose ``last_step``
    is a :class:`PilotStep` gets the pilot's panels, a policy the policy's, any other driver the
    camera and chase view.
    """

    def __init__(self) -> None:
        self.frames: list[np.ndarray] = []

    def __call__(self, view) -> None:
        driver = view.driver
        step, chase = getattr(driver, "last_step", None), view.env.render()
        if isinstance(step, PilotStep):
            self.frames.append(
                _annotate(step, view.obs_before["rgb"], view.info, chase, driver.config, driver.pilot.memory)
            )
        elif hasattr(step, "segmentation") and hasattr(step, "observation"):
            self.frames.append(_annotate_policy(step, view.obs_before["rgb"], view.info, chase))
        else:  # a driver that shows nothing of its own: the camera and the chase view
            self.frames.append(_plain(view.obs_before["rgb"], chase))
