"""Procedural world generation: scenario + seed -> World (pure numpy, bit-identical per seed).

Each stage draws from its own child of ``np.random.SeedSequence(seed)``, so changing, say, the
number of rocks leaves the terrain and trail of a seed unchanged.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from offroad_sim.classes import (
    GRASS,
    HIGH_VEGETATION,
    LOW_VEGETATION,
    OBSTACLE,
    PUDDLE,
    ROUGH_TRAIL,
    SMOOTH_TRAIL,
)
from offroad_sim.world.noise import fractal_noise_2d, value_noise_1d, value_noise_2d
from offroad_sim.world.scenario import Scenario, ScenarioError, load_scenario
from offroad_sim.world.types import (
    CONFOUNDER_BITS,
    Confounder,
    Pose2,
    Prop,
    PropPart,
    Trail,
    World,
    ellipse_polygon,
    polygon_cells,
)

TRAIL_DS_M = 0.1  # centre-line sample spacing [m]
START_S_M = 3.0  # start pose arc length [m]
GOAL_BEFORE_END_M = 3.0  # goal this far before the trail's end [m]
CLEAR_START_M = 10.0  # no obstacle or confounder within this arc length of the start [m]
TREE_BAND_M = 35.0  # trees up to this far from the trail edge [m]
BUSH_BAND_M = 18.0  # bushes up to this far [m]
TUFT_BAND_M = 6.0  # grass tufts up to this far [m]
SHADOW_NEAR_TRAIL_M = 1.5  # shadows recorded as confounders when this close to the trail edge [m]


def generate_world(scenario: Scenario | str, seed: int) -> World:
    """Builds the world that ``seed`` picks from ``scenario`` (a Scenario, shipped name or path)."""
    sc = load_scenario(scenario)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ScenarioError(f"seed: expected a non-negative integer, got {seed!r}")
    t = sc.terrain
    tile_cells = t.tile_m / t.cell_m
    if abs(tile_cells - round(tile_cells)) > 1e-6:
        raise ScenarioError(
            f"{sc.name}: terrain.tile_m ({t.tile_m}) must be a multiple of terrain.cell_m ({t.cell_m})"
        )
    tile_texels = t.tile_m / sc.raster_cell_m
    if abs(tile_texels - round(tile_texels)) > 1e-6:
        raise ScenarioError(
            f"{sc.name}: raster_cell_m ({sc.raster_cell_m}) must divide terrain.tile_m ({t.tile_m}) into whole cells"
        )
    rng_trail, rng_terrain, rng_raster, rng_conf, rng_props, rng_shadow = (
        np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(6)
    )

    trail = _make_trail(sc, rng_trail)
    half_w = trail.half_width_m
    pad = t.margin_m + half_w
    nx = math.ceil((np.ptp(trail.points[:, 0]) + 2 * pad) / t.tile_m)
    ny = math.ceil((np.ptp(trail.points[:, 1]) + 2 * pad) / t.tile_m)
    x0, y0 = -nx * t.tile_m / 2.0, -ny * t.tile_m / 2.0
    heights = _make_terrain(sc, trail, x0, y0, nx, ny, rng_terrain)

    rc = sc.raster_cell_m
    rows, cols = round(ny * t.tile_m / rc), round(nx * t.tile_m / rc)
    classes, trail_dist = _make_classes(sc, trail, x0, y0, rows, cols, rng_raster)
    grid = SimpleNamespace(x0=x0, y0=y0, raster_cell_m=rc, classes=classes)
    confounder_mask = np.zeros_like(classes)
    confounders = _place_surface_confounders(sc, trail, grid, trail_dist, confounder_mask, rng_conf)

    el, az = math.radians(sc.sun.elevation_deg), math.radians(sc.sun.azimuth_deg)
    if sc.sun.azimuth_relative_to_trail:
        az += math.atan2(*(trail.points[-1] - trail.points[0])[::-1])
    sun_dir = (-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el))

    world_wo_props = SimpleNamespace(x0=x0, y0=y0, cell_m=t.cell_m, heights=heights)
    props = _place_props(sc, trail, grid, world_wo_props, sun_dir, rng_props, rng_shadow)
    shadow = np.zeros(classes.shape, dtype=bool)
    confounders += _tree_shadows(
        props, trail, grid, trail_dist, confounder_mask, shadow, sun_dir, world_wo_props
    )

    sx, sy, syaw = trail.point_at(START_S_M)
    goal_s = trail.length_m - GOAL_BEFORE_END_M
    gx, gy, _ = trail.point_at(goal_s)
    for arr in (heights, classes, confounder_mask, shadow):
        arr.setflags(write=False)
    return World(
        scenario=sc,
        seed=int(seed),
        x0=x0,
        y0=y0,
        cell_m=t.cell_m,
        heights=heights,
        raster_cell_m=rc,
        classes=classes,
        confounder_mask=confounder_mask,
        shadow=shadow,
        trail=trail,
        props=tuple(props),
        confounders=tuple(confounders),
        start=Pose2(sx, sy, syaw),
        goal=(gx, gy),
        goal_s_m=goal_s,
        sun_dir=sun_dir,
    )


# --------------------------------------------------------------------------- trail and terrain


def _make_trail(sc: Scenario, rng: np.random.Generator) -> Trail:
    tr = sc.trail
    n = int(round(tr.length_m / TRAIL_DS_M)) + 1
    s = np.linspace(0.0, tr.length_m, n)
    kappa = tr.max_curvature_per_m * value_noise_1d(s, tr.curve_wavelength_m, rng)
    yaw = rng.uniform(-math.pi, math.pi) + np.concatenate([[0.0], np.cumsum(kappa[:-1]) * (s[1] - s[0])])
    step = np.stack([np.cos(yaw), np.sin(yaw)], axis=1) * (s[1] - s[0])
    pts = np.concatenate([[[0.0, 0.0]], np.cumsum(step[:-1], axis=0)])
    pts -= (pts.min(axis=0) + pts.max(axis=0)) / 2.0
    rough_noise = value_noise_1d(s, tr.rough_segment_m, rng)
    if tr.rough_fraction <= 0.0:
        rough = np.zeros(n, dtype=bool)
    elif tr.rough_fraction >= 1.0:
        rough = np.ones(n, dtype=bool)
    else:
        rough = rough_noise > np.quantile(rough_noise, 1.0 - tr.rough_fraction)
    rough &= s > CLEAR_START_M
    for arr in (pts, s, yaw, rough):
        arr.setflags(write=False)
    return Trail(points=pts, s=s, tangent_yaw=yaw, half_width_m=tr.width_m / 2.0, rough=rough)


def _stamp_distance(
    points: np.ndarray, x0: float, y0: float, h: float, shape: tuple[int, int], radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] from grid nodes ``(x0 + c h, y0 + r h)`` to the nearest point, within ``radius``.

    Returns (distance, index of nearest point); inf and -1 beyond ``radius``.
    """
    dist = np.full(shape, np.inf)
    idx = np.full(shape, -1, dtype=np.int32)
    k = int(math.ceil(radius / h))
    rows, cols = shape
    for i, (px, py) in enumerate(points):
        c, r = int(round((px - x0) / h)), int(round((py - y0) / h))
        c0, c1, r0, r1 = max(c - k, 0), min(c + k + 1, cols), max(r - k, 0), min(r + k + 1, rows)
        if c1 <= c0 or r1 <= r0:
            continue
        dx = x0 + np.arange(c0, c1) * h - px
        dy = y0 + np.arange(r0, r1) * h - py
        d = np.sqrt(dy[:, None] ** 2 + dx[None, :] ** 2)
        sub, sub_idx = dist[r0:r1, c0:c1], idx[r0:r1, c0:c1]
        better = d < sub
        sub[better] = d[better]
        sub_idx[better] = i
    return dist, idx


def _bilinear(grid: np.ndarray, x0: float, y0: float, h: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    fx = np.clip((x - x0) / h, 0, grid.shape[1] - 1.000001)
    fy = np.clip((y - y0) / h, 0, grid.shape[0] - 1.000001)
    c, r = np.floor(fx).astype(int), np.floor(fy).astype(int)
    tx, ty = fx - c, fy - r
    return (grid[r, c] * (1 - tx) + grid[r, c + 1] * tx) * (1 - ty) + (
        grid[r + 1, c] * (1 - tx) + grid[r + 1, c + 1] * tx
    ) * ty


def _gaussian_smooth(values: np.ndarray, sigma: float) -> np.ndarray:
    if sigma < 0.5:
        return values.copy()
    half = int(math.ceil(3 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(values, half, mode="reflect" if len(values) > half else "edge")
    return np.convolve(padded, kernel, mode="valid")


def _make_terrain(
    sc: Scenario, trail: Trail, x0: float, y0: float, nx: int, ny: int, rng: np.random.Generator
) -> np.ndarray:
    t, tr = sc.terrain, sc.trail
    ncol, nrow = round(nx * t.tile_m / t.cell_m) + 1, round(ny * t.tile_m / t.cell_m) + 1
    xs, ys = x0 + np.arange(ncol) * t.cell_m, y0 + np.arange(nrow) * t.cell_m
    raw = t.amplitude_m * fractal_noise_2d(xs, ys, t.feature_m, t.octaves, t.roughness, rng)
    bumps = tr.rough_bump_m * value_noise_2d(xs, ys, max(1.0, 2.5 * t.cell_m), rng)
    bed = _bilinear(raw, x0, y0, t.cell_m, trail.points[:, 0], trail.points[:, 1])
    bed = _gaussian_smooth(bed, tr.smoothing_m / TRAIL_DS_M)
    half_w = trail.half_width_m
    dist, idx = _stamp_distance(trail.points, x0, y0, t.cell_m, raw.shape, half_w + tr.shoulder_m + t.cell_m)
    near = idx >= 0
    u = np.clip((dist - half_w) / max(tr.shoulder_m, 1e-6), 0.0, 1.0)
    w = np.where(near, 1.0 - u * u * (3 - 2 * u), 0.0)
    target = np.where(near, bed[np.maximum(idx, 0)], 0.0)
    target = target + np.where(near & (dist < half_w) & trail.rough[np.maximum(idx, 0)], bumps, 0.0)
    return (raw * (1 - w) + target * w).astype(np.float64)


def _make_classes(
    sc: Scenario, trail: Trail, x0: float, y0: float, rows: int, cols: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Ground class raster and the distance of each cell centre to the trail centre line."""
    rc, veg = sc.raster_cell_m, sc.vegetation
    half_w = trail.half_width_m
    reach = half_w * 1.2 + veg.undergrowth_clearance_m + 1.0
    dist, idx = _stamp_distance(trail.points, x0 + rc / 2, y0 + rc / 2, rc, (rows, cols), reach)
    xs, ys = x0 + (np.arange(cols) + 0.5) * rc, y0 + (np.arange(rows) + 0.5) * rc
    edge = 1.0 + 0.08 * value_noise_2d(xs, ys, 2.0, rng)
    on_trail = dist < half_w * edge
    classes = np.full((rows, cols), GRASS, dtype=np.uint8)
    if veg.undergrowth_share > 0:
        # Coarse noise (0.4 m) upsampled keeps this cheap; undergrowth edges need no finer detail.
        step = 4
        coarse = fractal_noise_2d(xs[::step], ys[::step], 8.0, 3, 0.5, rng)
        u = np.repeat(np.repeat(coarse, step, axis=0), step, axis=1)[:rows, :cols]
        allowed = ~(dist < half_w + veg.undergrowth_clearance_m)
        if allowed.any():
            thr = np.quantile(u[allowed][::7], 1.0 - veg.undergrowth_share)
            classes[allowed & (u > thr)] = LOW_VEGETATION
    rough = trail.rough[np.maximum(idx, 0)]
    classes[on_trail] = np.where(rough[on_trail], ROUGH_TRAIL, SMOOTH_TRAIL)
    return classes, dist


# --------------------------------------------------------------------------- confounders


def _trail_spots(trail: Trail, count: int, rng: np.random.Generator, lo: float, hi: float) -> np.ndarray:
    """``count`` arc lengths spread over [lo, hi] with jitter (stratified), sorted."""
    if count <= 0 or hi <= lo:
        return np.zeros(0)
    edges = np.linspace(lo, hi, count + 1)
    return edges[:-1] + rng.uniform(0.15, 0.85, count) * np.diff(edges)


def _place_surface_confounders(
    sc: Scenario,
    trail: Trail,
    grid: SimpleNamespace,
    trail_dist: np.ndarray,
    mask: np.ndarray,
    rng: np.random.Generator,
) -> list[Confounder]:
    """Puddles, mud patches and leaf litter on the trail; writes their bits (and puddle class)."""
    cf = sc.confounders
    half_w = trail.half_width_m
    out: list[Confounder] = []
    specs = (
        ("puddle", cf.puddles, (0.5, 1.1), (0.35, 0.8), 0.4),
        ("mud", cf.mud_patches, (0.8, 2.0), (0.6, 1.3), 0.3),
        ("litter", cf.leaf_litter, (0.8, 2.5), (0.6, 1.5), 0.5),
    )
    on_trail = np.isin(grid.classes, (ROUGH_TRAIL, SMOOTH_TRAIL))
    for kind, count, a_range, b_range, lateral in specs:
        for s in _trail_spots(trail, count, rng, CLEAR_START_M + 2.0, trail.length_m - 4.0):
            x, y, yaw = trail.point_at(s)
            off = rng.uniform(-lateral, lateral) * half_w
            cx, cy = x - math.sin(yaw) * off, y + math.cos(yaw) * off
            poly = ellipse_polygon(
                cx, cy, rng.uniform(*a_range), rng.uniform(*b_range), yaw + rng.uniform(-0.6, 0.6)
            )
            r, c = polygon_cells(poly, grid)
            keep = on_trail[r, c] if kind != "litter" else trail_dist[r, c] < half_w + 0.6
            r, c = r[keep], c[keep]
            if len(r) == 0:
                continue
            if kind == "puddle":
                grid.classes[r, c] = PUDDLE
            mask[r, c] |= CONFOUNDER_BITS[kind]
            out.append(Confounder(kind=kind, polygon=poly, s_m=float(s)))
    return out


def _tree_shadows(
    props: list[Prop],
    trail: Trail,
    grid: SimpleNamespace,
    trail_dist: np.ndarray,
    mask: np.ndarray,
    shadow: np.ndarray,
    sun_dir: tuple[float, float, float],
    terrain: SimpleNamespace,
) -> list[Confounder]:
    """Ray-casts every tree's canopy and trunk towards the sun over the ground raster.

    Fills ``shadow`` (all trees) exactly at raster-cell centres on the real terrain, sets the shadow
    bit in ``mask`` where a shadow lies within SHADOW_NEAR_TRAIL_M of the trail edge, and returns one
    confounder per tree whose shadow does (its polygon is the outline on flat ground, for plots).
    """
    lx, ly, lz = (-v for v in sun_dir)  # towards the sun
    horiz = math.hypot(lx, ly)
    rc = grid.raster_cell_m
    rows, cols = shadow.shape
    out: list[Confounder] = []
    bit = CONFOUNDER_BITS["shadow"]
    near_trail = trail_dist < trail.half_width_m + SHADOW_NEAR_TRAIL_M
    for prop in props:
        if prop.kind != "tree":
            continue
        trunk, canopy = prop.parts
        (cx, cy, cz), (ca, _, cc) = canopy.pos, canopy.size
        base = float(
            _bilinear(
                terrain.heights, terrain.x0, terrain.y0, terrain.cell_m, np.array(prop.x), np.array(prop.y)
            )
        )
        reach = (cz + cc - base + 1.0) * horiz / max(lz, 1e-3)  # farthest shadow from the trunk [m]
        ux, uy = (-lx / horiz, -ly / horiz) if horiz > 1e-6 else (1.0, 0.0)
        ex, ey = prop.x + ux * reach, prop.y + uy * reach
        pad = ca + 1.0
        c0 = max(int((min(prop.x, ex) - pad - grid.x0) / rc), 0)
        c1 = min(int((max(prop.x, ex) + pad - grid.x0) / rc) + 1, cols)
        r0 = max(int((min(prop.y, ey) - pad - grid.y0) / rc), 0)
        r1 = min(int((max(prop.y, ey) + pad - grid.y0) / rc) + 1, rows)
        if c1 <= c0 or r1 <= r0:
            continue
        cc_, rr_ = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
        px, py = grid.x0 + (cc_ + 0.5) * rc, grid.y0 + (rr_ + 0.5) * rc
        pz = _bilinear(terrain.heights, terrain.x0, terrain.y0, terrain.cell_m, px, py)
        # Canopy: ellipsoid (ca, ca, cc); scale z to a sphere of radius ca and solve |o + t l|^2 = ca^2.
        k = ca / cc
        ox, oy, oz = px - cx, py - cy, (pz - cz) * k
        dxs, dys, dzs = lx, ly, lz * k
        a = dxs * dxs + dys * dys + dzs * dzs
        b = 2 * (ox * dxs + oy * dys + oz * dzs)
        c = ox * ox + oy * oy + oz * oz - ca * ca
        disc = b * b - 4 * a * c
        hit = (disc >= 0) & ((-b + np.sqrt(np.maximum(disc, 0))) > 0)
        # Trunk: vertical cylinder of radius r from its base to its top; 2-D ray-circle test.
        tr, (tx, ty, tz), th = trunk.size[0], trunk.pos, trunk.size[1]
        if horiz > 1e-6:
            qx, qy = px - tx, py - ty
            along = -(qx * lx + qy * ly) / (horiz * horiz)  # ray parameter of closest approach in xy
            cross_x, cross_y = qx + along * lx, qy + along * ly
            z_at = pz + along * lz
            hit |= (along > 0) & (cross_x**2 + cross_y**2 <= tr * tr) & (z_at <= tz + th) & (z_at >= tz - th)
        if not hit.any():
            continue
        rr, cc2 = rr_[hit], cc_[hit]
        shadow[rr, cc2] = True
        near = near_trail[rr, cc2]
        if near.any():
            mask[rr[near], cc2[near]] |= bit
            sx, sy = (
                cx + ux * (cz - base) * horiz / max(lz, 1e-3),
                cy + uy * (cz - base) * horiz / max(lz, 1e-3),
            )
            outline = ellipse_polygon(sx, sy, ca / max(lz, 1e-3), ca, math.atan2(uy, ux))
            s, _ = trail.project(float(px[hit][near].mean()), float(py[hit][near].mean()))
            out.append(Confounder(kind="shadow", polygon=outline, s_m=s))
    return out


# --------------------------------------------------------------------------- props


def _distance_to_trail(trail: Trail, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] from points to the centre line and the arc length of the nearest sample."""
    pts = trail.points[::2]
    s = trail.s[::2]
    d = np.empty(len(x))
    near = np.empty(len(x))
    for i0 in range(0, len(x), 256):
        sl = slice(i0, i0 + 256)
        dd = (x[sl, None] - pts[None, :, 0]) ** 2 + (y[sl, None] - pts[None, :, 1]) ** 2
        j = np.argmin(dd, axis=1)
        d[sl] = np.sqrt(dd[np.arange(len(j)), j])
        near[sl] = s[j]
    return d, near


def _sample_band(
    trail: Trail,
    grid: SimpleNamespace,
    count: int,
    d_min: float,
    d_max: float,
    rng: np.random.Generator,
    min_s: float = 0.0,
) -> np.ndarray:
    """Up to ``count`` points whose distance to the centre line is in [d_min, d_max]."""
    if count <= 0:
        return np.zeros((0, 2))
    lo = trail.points.min(axis=0) - d_max
    hi = trail.points.max(axis=0) + d_max
    lo = np.maximum(lo, [grid.x0 + 1.0, grid.y0 + 1.0])
    hi = np.minimum(
        hi,
        [
            grid.x0 + grid.classes.shape[1] * grid.raster_cell_m - 1.0,
            grid.y0 + grid.classes.shape[0] * grid.raster_cell_m - 1.0,
        ],
    )
    out = np.zeros((0, 2))
    for _ in range(20):
        cand = rng.uniform(lo, hi, size=(max(4 * count, 64), 2))
        d, s = _distance_to_trail(trail, cand[:, 0], cand[:, 1])
        ok = (d >= d_min) & (d <= d_max) & (s >= min_s)
        out = np.concatenate([out, cand[ok]])
        if len(out) >= count:
            break
    return out[:count]


_IDENTITY = (1.0, 0.0, 0.0, 0.0)


def _quat_yaw(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` [rad] about z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _quat_lying(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion turning a z-axis capsule to lie horizontally along direction ``yaw`` [rad]."""
    c, s = math.cos(yaw / 2), math.sin(yaw / 2)
    h = math.sqrt(0.5)  # rotation by 90 deg about y: (h, 0, h, 0); then about z: (c, 0, 0, s)
    return (c * h, -s * h, c * h, s * h)


def _band_area_ha(trail: Trail, d_min: float, d_max: float) -> float:
    return max(d_max - d_min, 0.0) * 2.0 * trail.length_m / 1e4


def _rgba(
    rng: np.random.Generator, base: tuple[float, float, float], jitter: float
) -> tuple[float, float, float, float]:
    r, g, b = (float(np.clip(v * (1.0 + rng.uniform(-jitter, jitter)), 0.0, 1.0)) for v in base)
    return (round(r, 4), round(g, 4), round(b, 4), 1.0)


def _tree(x: float, y: float, ground: float, trunk_h: float, rng: np.random.Generator) -> Prop:
    trunk_r = float(rng.uniform(0.12, 0.25))
    canopy_r = float(rng.uniform(1.3, 2.4))
    canopy_z = ground + trunk_h + 0.6 * canopy_r
    trunk = PropPart(
        "cylinder",
        HIGH_VEGETATION,
        (x, y, ground + trunk_h / 2 + 0.3),
        (trunk_r, trunk_h / 2 + 0.3),
        _IDENTITY,
        _rgba(rng, (0.33, 0.24, 0.16), 0.15),
        True,
    )
    canopy = PropPart(
        "ellipsoid",
        HIGH_VEGETATION,
        (x, y, canopy_z),
        (canopy_r, canopy_r, 0.9 * canopy_r),
        _IDENTITY,
        _rgba(rng, (0.16, 0.36, 0.12), 0.2),
        False,
    )
    return Prop(
        "tree", x, y, (trunk, canopy), ellipse_polygon(x, y, trunk_r, trunk_r, 0.0, 12), HIGH_VEGETATION
    )


def _rock(x: float, y: float, ground: float, radius: float, rng: np.random.Generator) -> Prop:
    a, b, c = (
        radius * rng.uniform(0.85, 1.3),
        radius * rng.uniform(0.7, 1.05),
        radius * rng.uniform(0.55, 0.85),
    )
    yaw = float(rng.uniform(-180, 180))
    part = PropPart(
        "ellipsoid",
        OBSTACLE,
        (x, y, ground + 0.45 * c),
        (a, b, c),
        _quat_yaw(math.radians(yaw)),
        _rgba(rng, (0.47, 0.45, 0.42), 0.15),
        True,
    )
    return Prop("rock", x, y, (part,), ellipse_polygon(x, y, a, b, math.radians(yaw), 16), OBSTACLE)


def _place_props(
    sc: Scenario,
    trail: Trail,
    grid: SimpleNamespace,
    terrain: SimpleNamespace,
    sun_dir: tuple[float, float, float],
    rng: np.random.Generator,
    rng_shadow: np.random.Generator,
) -> list[Prop]:
    veg, obs = sc.vegetation, sc.obstacles
    half_w = trail.half_width_m

    def ground(x: float, y: float) -> float:
        return float(
            _bilinear(terrain.heights, terrain.x0, terrain.y0, terrain.cell_m, np.array(x), np.array(y))
        )

    props: list[Prop] = []
    trunks: list[tuple[float, float]] = []

    def far_from_trunks(x: float, y: float, gap: float) -> bool:
        return all((x - tx) ** 2 + (y - ty) ** 2 >= gap * gap for tx, ty in trunks)

    # Trees along the trail.
    d0 = half_w + veg.tree_clearance_m
    n_trees = int(round(veg.trees_per_ha * _band_area_ha(trail, d0, half_w + TREE_BAND_M)))
    for x, y in _sample_band(trail, grid, n_trees, d0, half_w + TREE_BAND_M, rng):
        if far_from_trunks(x, y, 2.5):
            props.append(_tree(float(x), float(y), ground(x, y), float(rng.uniform(2.6, 5.0)), rng))
            trunks.append((float(x), float(y)))

    # Shadow trees: placed up-sun of a trail point so the canopy's shadow falls on the trail.
    dx, dy, dz = sun_dir
    horiz = math.hypot(dx, dy)
    for s in _trail_spots(
        trail, sc.confounders.shadow_trees, rng_shadow, CLEAR_START_M + 2.0, trail.length_m - 5.0
    ):
        px, py, _ = trail.point_at(float(s))
        trunk_h = float(rng_shadow.uniform(2.8, 5.5))
        canopy_h = trunk_h + 0.6 * 1.9 + ground(px, py)
        for _ in range(6):
            reach = (canopy_h - ground(px, py)) * horiz / max(-dz, 1e-3)
            tx, ty = (px - dx / horiz * reach, py - dy / horiz * reach) if horiz > 1e-6 else (px, py)
            d, _ = _distance_to_trail(trail, np.array([tx]), np.array([ty]))
            if d[0] >= d0:
                break
            canopy_h += 1.0  # too close to the trail: a taller tree throws a longer shadow
        else:
            continue
        inside = (
            grid.x0 + 1.0 < tx < grid.x0 + grid.classes.shape[1] * grid.raster_cell_m - 1.0
            and grid.y0 + 1.0 < ty < grid.y0 + grid.classes.shape[0] * grid.raster_cell_m - 1.0
        )
        if inside and far_from_trunks(tx, ty, 2.0):
            g = ground(tx, ty)
            props.append(_tree(float(tx), float(ty), g, max(canopy_h - g - 0.6 * 1.9, 2.5), rng_shadow))
            trunks.append((float(tx), float(ty)))

    # Bushes (non-traversable low vegetation, not collidable).
    d0b = half_w + veg.bush_clearance_m
    n_bush = int(round(veg.bushes_per_ha * _band_area_ha(trail, d0b, half_w + BUSH_BAND_M)))
    for x, y in _sample_band(trail, grid, n_bush, d0b + 0.5, half_w + BUSH_BAND_M, rng):
        if not far_from_trunks(x, y, 1.0):
            continue
        r = float(rng.uniform(0.45, 1.0))
        a, b, c = r * rng.uniform(0.9, 1.3), r * rng.uniform(0.8, 1.1), r * rng.uniform(0.55, 0.8)
        yaw = float(rng.uniform(-180, 180))
        part = PropPart(
            "ellipsoid",
            LOW_VEGETATION,
            (float(x), float(y), ground(x, y) + 0.55 * c),
            (a, b, c),
            _quat_yaw(math.radians(yaw)),
            _rgba(rng, (0.12, 0.42, 0.1), 0.2),
            False,
        )
        props.append(
            Prop(
                "bush",
                float(x),
                float(y),
                (part,),
                ellipse_polygon(x, y, a, b, math.radians(yaw), 16),
                LOW_VEGETATION,
            )
        )

    # Grass tufts (traversable, visual only) on grass near the trail.
    n_tufts = int(round(veg.grass_tufts_per_ha * _band_area_ha(trail, half_w * 0.9, half_w + TUFT_BAND_M)))
    for x, y in _sample_band(trail, grid, n_tufts, half_w * 0.9, half_w + TUFT_BAND_M, rng):
        r, c = int((y - grid.y0) / grid.raster_cell_m), int((x - grid.x0) / grid.raster_cell_m)
        if grid.classes[r, c] != GRASS:
            continue
        a, h = float(rng.uniform(0.12, 0.25)), float(rng.uniform(0.12, 0.3))
        part = PropPart(
            "ellipsoid",
            GRASS,
            (float(x), float(y), ground(x, y) + 0.3 * h),
            (a, a * 0.8, h),
            _quat_yaw(float(rng.uniform(-math.pi, math.pi))),
            _rgba(rng, (0.45, 0.62, 0.2), 0.15),
            False,
        )
        props.append(Prop("grass", float(x), float(y), (part,), None, GRASS))

    # Rocks beside the trail.
    rr = obs.rock_radius_m
    for x, y in _sample_band(
        trail, grid, obs.rocks_beside_trail, half_w + 0.5 + rr, half_w + 3.0 + rr, rng, CLEAR_START_M
    ):
        props.append(_rock(float(x), float(y), ground(x, y), rr * float(rng.uniform(0.7, 1.3)), rng))

    # Rocks and logs on the trail.
    for s in _trail_spots(trail, obs.rocks_on_trail, rng, 25.0, trail.length_m - 10.0):
        px, py, yaw = trail.point_at(float(s))
        off = float(rng.uniform(-0.3, 0.3)) * half_w
        x, y = px - math.sin(yaw) * off, py + math.cos(yaw) * off
        props.append(_rock(x, y, ground(x, y), rr * float(rng.uniform(0.9, 1.2)), rng))
    for s in _trail_spots(trail, obs.logs_on_trail, rng, 25.0, trail.length_m - 10.0):
        px, py, yaw = trail.point_at(float(s))
        radius = float(rng.uniform(0.15, 0.25))
        half_len = half_w + float(rng.uniform(0.8, 1.5))
        axis = yaw + math.pi / 2 + float(rng.uniform(-0.35, 0.35))
        part = PropPart(
            "capsule",
            OBSTACLE,
            (px, py, ground(px, py) + 0.8 * radius),
            (radius, half_len),
            _quat_lying(axis),
            _rgba(rng, (0.4, 0.28, 0.17), 0.15),
            True,
        )
        ca, sa = math.cos(axis), math.sin(axis)
        ex, ey = ca * (half_len + radius), sa * (half_len + radius)
        nx, ny = -sa * radius, ca * radius
        foot = np.array(
            [
                [px - ex - nx, py - ey - ny],
                [px + ex - nx, py + ey - ny],
                [px + ex + nx, py + ey + ny],
                [px - ex + nx, py - ey + ny],
            ]
        )
        props.append(Prop("log", px, py, (part,), foot, OBSTACLE))
    return props
