"""Ground texture (RGB per raster cell) painted from a World's class raster and confounders.

Pure numpy; what the camera sees of the ground. Labels never come from these colours: they come
from the class raster itself, so any palette or lighting change leaves ground truth untouched.
"""

from __future__ import annotations

import numpy as np

from offroad_sim.classes import GRASS, LOW_VEGETATION, PUDDLE, ROUGH_TRAIL, SMOOTH_TRAIL
from offroad_sim.world.noise import fractal_noise_2d
from offroad_sim.world.types import CONFOUNDER_BITS, World

# Natural colours (linear RGB in [0, 1]) of each ground class; classes absent here use grass.
GROUND_COLOURS: dict[int, tuple[float, float, float]] = {
    SMOOTH_TRAIL: (0.63, 0.56, 0.44),
    ROUGH_TRAIL: (0.47, 0.39, 0.31),
    PUDDLE: (0.24, 0.27, 0.29),
    GRASS: (0.35, 0.5, 0.19),
    LOW_VEGETATION: (0.14, 0.31, 0.09),
}
# Per-texel speckle strength per class (gravel on rough trail speckles most).
SPECKLE: dict[int, float] = {
    SMOOTH_TRAIL: 0.05,
    ROUGH_TRAIL: 0.22,
    PUDDLE: 0.02,
    GRASS: 0.12,
    LOW_VEGETATION: 0.18,
}
MUD_TINT = (0.5, 0.45, 0.4)  # multiplies the trail colour in mud patches
LITTER_COLOUR = (0.55, 0.33, 0.12)  # leaves
LITTER_COVER = 0.45  # share of litter-patch texels covered by leaves


def ground_texture(
    world: World, *, baked_shadows: bool = True, palette_jitter: float = 0.0, seed: int | None = None
) -> np.ndarray:
    """RGB uint8 image (R, C, 3) aligned with ``world.classes`` (row 0 = south edge).

    Args:
        world: the world to paint.
        baked_shadows: darken the texels in tree shadow (``world.shadow``) to what MuJoCo's lighting
            gives a surface lit by ambient light alone: factor ambient / (ambient + diffuse * cos(i)).
        palette_jitter: relative random change of every class colour (0 keeps the defaults); used
            by dataset generation to vary what a camera sees.
        seed: seed for the texture's own randomness (default: the world's seed).
    """
    rng = np.random.default_rng(np.random.SeedSequence([world.seed if seed is None else seed, 7]))
    rows, cols = world.classes.shape
    colours = np.tile(np.array(GROUND_COLOURS[GRASS]), (256, 1))
    speckle = np.full(256, SPECKLE[GRASS])
    for cls, rgb in GROUND_COLOURS.items():
        colours[cls] = rgb
        speckle[cls] = SPECKLE[cls]
    if palette_jitter > 0:
        colours = np.clip(colours * (1.0 + rng.uniform(-palette_jitter, palette_jitter, colours.shape)), 0, 1)
    img = colours[world.classes]
    step = 4
    xs = world.x0 + (np.arange(0, cols, step) + 0.5) * world.raster_cell_m
    ys = world.y0 + (np.arange(0, rows, step) + 0.5) * world.raster_cell_m
    coarse = fractal_noise_2d(xs, ys, 3.0, 3, 0.5, rng)
    shade = np.repeat(np.repeat(coarse, step, axis=0), step, axis=1)[:rows, :cols]
    img *= (1.0 + 0.08 * shade)[..., None]
    img *= (1.0 + speckle[world.classes] * rng.uniform(-1, 1, (rows, cols)))[..., None]
    mask = world.confounder_mask
    mud = (mask & CONFOUNDER_BITS["mud"]) > 0
    img[mud] *= np.array(MUD_TINT)
    litter = ((mask & CONFOUNDER_BITS["litter"]) > 0) & (rng.random((rows, cols)) < LITTER_COVER)
    img[litter] = np.array(LITTER_COLOUR) * (1.0 + 0.25 * rng.uniform(-1, 1, (int(litter.sum()), 1)))
    if baked_shadows and world.shadow.any():
        img[world.shadow] *= _shadow_factor(world)[:, None]
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def _shadow_factor(world: World) -> np.ndarray:
    """Brightness ratio shadowed / lit for every shadowed texel, from the terrain normal there."""
    rows, cols = np.nonzero(world.shadow)
    x = world.x0 + (cols + 0.5) * world.raster_cell_m
    y = world.y0 + (rows + 0.5) * world.raster_cell_m
    h = world.cell_m / 2
    gx = (world.height_at(x + h, y) - world.height_at(x - h, y)) / (2 * h)
    gy = (world.height_at(x, y + h) - world.height_at(x, y - h)) / (2 * h)
    normal = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    cos_i = np.clip(normal @ -np.asarray(world.sun_dir), 0.0, 1.0)
    sun = world.scenario.sun
    return sun.ambient / np.maximum(sun.ambient + sun.intensity * cos_i, 1e-6)
