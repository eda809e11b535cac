"""Recording simulated segmentation data sets (``offroad-sim dataset``): the oracle pilot drives
varied worlds and frames are sampled as it goes. The layout is :mod:`offroad_sim.perception.data.layout`'s.

Layouts (``layout``):

* ``ycor``: ``<out>/<split>/iid000000/rgb.png + labels.png`` (YCOR palette colours);
* ``rugd``: RUGD's ``RUGD_frames-with-annotations/<scene>/<scene>_00000.png`` and
  ``RUGD_annotations/<scene>/<scene>_00000.png`` in RUGD's palette (YCOR classes written as the RUGD
  classes of the ``rugd`` class map's ``from_ycor``), with ``RUGD_annotation-colormap.txt``; a scene
  is one world, ``<split>-<scenario>-<seed>``, so a RUGD tool's scene lists give the splits.

Both have ``<out>/manifest.json``.
Splits are by world seed: the seed range is cut into train / val / test blocks, so no world is in
two splits. Every world varies what a real camera sees (see ``Appearance``): sun direction and
elevation (shadow length), light intensity and colour, ground palette, camera height and pitch,
haze, exposure and sensor noise. The whole dataset is written to a temporary sibling folder and
renamed into place at the end: an interrupted run leaves nothing half-written behind.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from offroad_sim.classes import NUM_CLASSES, PALETTE, colorize
from offroad_sim.control.pilot import Pilot
from offroad_sim.errors import InputError
from offroad_sim.geometry import CameraSpec
from offroad_sim.io import write_json, write_png
from offroad_sim.perception.data.class_maps import load_class_map
from offroad_sim.perception.data.layout import SPLITS, put_in_place, split_seeds, temporary_sibling
from offroad_sim.perception.data.palettes import BUNDLED_PALETTES, RUGD_ANNOTATIONS, RUGD_FRAMES
from offroad_sim.perception.runtime.segmenter import OracleSegmenter
from offroad_sim.sim.simulation import Simulation
from offroad_sim.sim.texture import ground_texture
from offroad_sim.world import Pose2, generate_world, load_scenario

SKY_RGB = np.array([0.72, 0.8, 0.9])  # haze colour, as the renderer's fog
LAYOUTS = ("ycor", "rugd")
LAYOUT_TEXT = {
    "ycor": "<split>/iid<6 digits>/rgb.png + labels.png",
    "rugd": f"{RUGD_FRAMES}/<split>-<scenario>-<seed>/<scene>_<5 digits>.png + {RUGD_ANNOTATIONS}/<same>",
}


@dataclass(frozen=True)
class Appearance:
    """One world's look; drawn per world seed by ``Appearance.sample``.

    Attributes:
        sun_azimuth_deg, sun_elevation_deg: sun direction [deg].
        sun_intensity: diffuse intensity; ambient: ambient intensity.
        sun_colour: RGB tint of the sunlight.
        palette_jitter: relative change of the ground colours.
        camera_height_m, camera_pitch_deg: forward camera mounting.
        haze_visibility_m: distance at which haze reaches 63 % [m] (inf: none).
        exposure: brightness gain; gamma: tone curve exponent.
        noise_sigma: sensor noise standard deviation (on [0, 1] intensities).
    """

    sun_azimuth_deg: float
    sun_elevation_deg: float
    sun_intensity: float
    ambient: float
    sun_colour: tuple[float, float, float]
    palette_jitter: float
    camera_height_m: float
    camera_pitch_deg: float
    haze_visibility_m: float
    exposure: float
    gamma: float
    noise_sigma: float

    @staticmethod
    def sample(rng: np.random.Generator, base_height_m: float, base_pitch_deg: float) -> Appearance:
        warm = rng.uniform(-0.12, 0.12)
        return Appearance(
            sun_azimuth_deg=float(rng.uniform(-180, 180)),
            sun_elevation_deg=float(rng.uniform(18, 75)),
            sun_intensity=float(rng.uniform(0.55, 1.05)),
            ambient=float(rng.uniform(0.22, 0.45)),
            sun_colour=(float(1 + warm), 1.0, float(1 - warm)),
            palette_jitter=float(rng.uniform(0.0, 0.18)),
            camera_height_m=float(np.clip(base_height_m + rng.normal(0, 0.12), 0.9, 2.5)),
            camera_pitch_deg=float(np.clip(base_pitch_deg + rng.normal(0, 3.0), 0.0, 30.0)),
            haze_visibility_m=float(rng.choice([math.inf, rng.uniform(300, 1200)])),
            exposure=float(rng.uniform(0.8, 1.2)),
            gamma=float(rng.uniform(0.85, 1.15)),
            noise_sigma=float(rng.uniform(0.0, 0.025)),
        )

    def apply_camera_effects(
        self, rgb: np.ndarray, depth: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Haze (by depth), exposure, gamma and sensor noise on an RGB frame; labels are unaffected."""
        img = rgb.astype(np.float32) / 255.0
        if math.isfinite(self.haze_visibility_m):
            h = 1.0 - np.exp(-depth / self.haze_visibility_m)
            img = img * (1 - h[..., None]) + SKY_RGB * h[..., None]
        img = np.clip(img * self.exposure, 0, 1) ** self.gamma
        if self.noise_sigma > 0:
            img = img + rng.normal(0.0, self.noise_sigma, img.shape)
        return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def _record_world(
    scenario: str, seed: int, frames: int, size: tuple[int, int], rng: np.random.Generator
) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict[str, Any]]:
    """Drives the oracle pilot through one varied world and samples ``frames`` (rgb, labels)."""
    base = load_scenario(scenario)
    look = Appearance.sample(rng, base.camera.height_m, base.camera.pitch_deg)
    sun = dataclasses.replace(
        base.sun,
        azimuth_deg=look.sun_azimuth_deg,
        azimuth_relative_to_trail=False,
        elevation_deg=look.sun_elevation_deg,
        intensity=look.sun_intensity,
        ambient=look.ambient,
    )
    varied = dataclasses.replace(base, sun=sun)
    world = generate_world(varied, seed)
    camera = CameraSpec(
        width=size[0],
        height=size[1],
        fovy_deg=base.camera.fovy_deg,
        height_m=look.camera_height_m,
        pitch_deg=look.camera_pitch_deg,
    )
    texture = ground_texture(world, baked_shadows=sun.shadows == "baked", palette_jitter=look.palette_jitter)
    sim = Simulation(world, camera, texture=texture, sun_colour=look.sun_colour)
    out: list[tuple[np.ndarray, np.ndarray]] = []
    try:
        # Start somewhere along the first part of the trail, a little off the centre line and askew,
        # so frames do not all look straight down a centred trail.
        s0 = float(rng.uniform(3.0, max(3.5, 0.3 * world.trail.length_m)))
        x, y, yaw = world.trail.point_at(s0)
        off = float(rng.uniform(-0.6, 0.6)) * world.trail.half_width_m
        sim.reset(
            Pose2(x - math.sin(yaw) * off, y + math.cos(yaw) * off, yaw + float(rng.uniform(-0.2, 0.2)))
        )
        frame = sim.render_front()
        # The per-frame hazard test, as when the shipped data sets were recorded (reproducible).
        pilot = Pilot(OracleSegmenter(lambda: frame.labels), camera, memory=None)
        steps = max(frames * 4, 40)
        keep = set(np.linspace(0, steps - 1, frames).round().astype(int).tolist())
        for k in range(steps):
            if k in keep:
                out.append((look.apply_camera_effects(frame.rgb, frame.depth, rng), frame.labels.copy()))
            action = pilot.step(frame.rgb, sim.state().speed_mps, depth=frame.depth).action
            sim.apply_action(float(action[0]), float(action[1]))
            sim.step(0.1)
            frame = sim.render_front()
    finally:
        sim.close()
    return out, {"scenario": base.name, "seed": seed, "appearance": dataclasses.asdict(look)}


def write_dataset(
    scenarios: Sequence[str],
    seeds: Sequence[int],
    out_dir: str | Path,
    *,
    frames_per_world: int = 20,
    size: tuple[int, int] = (128, 128),
    val_fraction: float = 0.15,
    test_fraction: float = 0.15,
    overwrite: bool = False,
    layout: str = "ycor",
) -> dict[str, Any]:
    """Records a dataset in ``layout`` (:data:`LAYOUTS`); returns the manifest. Each world seed is
    driven once per scenario."""
    if layout not in LAYOUTS:
        raise InputError(f"--layout: expected one of {', '.join(LAYOUTS)}, got {layout!r}")
    out = Path(out_dir)
    if out.exists() and not overwrite:
        raise InputError(f"--out: {out} exists; pass --overwrite to replace it")
    if frames_per_world < 1:
        raise InputError(f"--frames: expected at least 1 frame per world, got {frames_per_world}")
    for name in scenarios:
        load_scenario(name)  # fail on a bad scenario before any work
    splits = split_seeds(seeds, val_fraction, test_fraction)
    rugd = BUNDLED_PALETTES["rugd"]
    rugd_colours = rugd.colors[list(load_class_map("rugd").from_ycor)]  # YCOR id -> RUGD colour
    tmp = temporary_sibling(out)
    counts = {s: 0 for s in SPLITS}
    pixels = np.zeros(NUM_CLASSES, dtype=np.int64)
    worlds: list[dict[str, Any]] = []
    jobs = [(split, sc, seed) for split in SPLITS for seed in splits[split] for sc in scenarios]
    try:
        for split, scenario, seed in tqdm(jobs, desc="recording worlds", unit="world"):
            rng = np.random.default_rng(np.random.SeedSequence([seed, 1234]))
            samples, meta = _record_world(scenario, seed, frames_per_world, size, rng)
            first = counts[split]
            scene = f"{split}-{scenario}-{seed}"
            for k, (rgb, labels) in enumerate(samples):
                if layout == "ycor":
                    folder = tmp / split / f"iid{counts[split]:06d}"
                    write_png(folder / "rgb.png", rgb)
                    write_png(folder / "labels.png", colorize(labels))
                else:
                    name = f"{scene}/{scene}_{k:05d}.png"
                    write_png(tmp / RUGD_FRAMES / name, rgb)
                    write_png(tmp / RUGD_ANNOTATIONS / name, rugd_colours[labels])
                pixels += np.bincount(labels.ravel(), minlength=NUM_CLASSES)
                counts[split] += 1
            worlds.append({**meta, "split": split, "first_index": first, "frames": len(samples),
                           **({"scene": scene} if layout == "rugd" else {})})  # fmt: skip
        if layout == "rugd":
            rows = [f"{c.id} {c.name} {c.rgb[0]} {c.rgb[1]} {c.rgb[2]}" for c in rugd.classes]
            colormap = tmp / RUGD_ANNOTATIONS / "RUGD_annotation-colormap.txt"
            colormap.parent.mkdir(parents=True, exist_ok=True)
            colormap.write_text("\n".join(rows) + "\n")
        manifest = {
            "format": layout,
            "layout": LAYOUT_TEXT[layout],
            "scenarios": list(scenarios),
            "seeds": splits,
            "camera": {"width": size[0], "height": size[1]},
            "class_set": "ycor8" if layout == "ycor" else "rugd",
            "palette": PALETTE.tolist() if layout == "ycor" else rugd.colors.tolist(),
            "frames_per_world": frames_per_world,
            "counts": counts,
            "class_pixel_share": (pixels / max(pixels.sum(), 1)).tolist(),
            "worlds": worlds,
        }
        write_json(tmp / "manifest.json", manifest)
        put_in_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest
