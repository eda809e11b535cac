"""Pictures for people: top-down world maps, trajectories with events, depth colour maps, overlays."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch, Polygon  # noqa: E402

from offroad_sim.classes import CLASS_NAMES, PALETTE, colorize  # noqa: E402
from offroad_sim.world.types import World  # noqa: E402

CONFOUNDER_COLOURS = {"shadow": "#303030", "puddle": "#1f5fbf", "mud": "#5a3a1a", "litter": "#d08020"}
EVENT_STYLES = {
    "phantom_brake": {"marker": "X", "color": "#ff00ff", "label": "phantom brake"},
    "justified_brake": {"marker": "o", "color": "#00c0ff", "label": "justified brake"},
    "collision": {"marker": "*", "color": "#ff2020", "label": "collision"},
    "missed_hazard": {"marker": "^", "color": "#ffa000", "label": "missed hazard"},
}


def overlay(rgb: np.ndarray, labels: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Blends the label palette over an RGB frame (uint8)."""
    return (rgb.astype(np.float32) * (1 - alpha) + colorize(labels).astype(np.float32) * alpha + 0.5).astype(
        np.uint8
    )


def depth_colormap(depth: np.ndarray, far_m: float) -> np.ndarray:
    """Colour-maps a depth image [m] (near = bright) to RGB uint8."""
    t = np.sqrt(np.clip(depth / max(far_m, 1e-6), 0.0, 1.0))  # sqrt spreads the near field
    rgb = plt.get_cmap("turbo")(1.0 - t)[..., :3]
    return (rgb * 255 + 0.5).astype(np.uint8)


def world_map(
    world: World,
    *,
    trajectory: np.ndarray | None = None,
    events: Sequence[dict] = (),
    title: str | None = None,
    max_px: int = 1400,
):
    """Top-down class map with trail, props, confounders, start and goal (and a driven path).

    Returns the matplotlib figure; save it with ``offroad_sim.io.save_figure``.
    """
    occ = world.occupancy
    step = max(1, int(np.ceil(max(occ.shape) / max_px)))
    img = colorize(occ[::step, ::step])
    extent = (world.x0, world.x0 + world.size_x, world.y0, world.y0 + world.size_y)
    aspect = world.size_y / max(world.size_x, 1e-6)
    fig, ax = plt.subplots(figsize=(10, max(3.0, 10 * aspect)))
    ax.imshow(img, origin="lower", extent=extent, interpolation="nearest")
    if world.shadow.any():
        shade = np.zeros((*world.shadow[::step, ::step].shape, 4))
        shade[world.shadow[::step, ::step]] = (0, 0, 0, 0.35)
        ax.imshow(shade, origin="lower", extent=extent, interpolation="nearest")
    pts = world.trail.points
    ax.plot(pts[:, 0], pts[:, 1], "--", color="white", lw=0.8, alpha=0.8)
    for conf in world.confounders:
        ax.add_patch(Polygon(conf.polygon, closed=True, fill=False, ec=CONFOUNDER_COLOURS[conf.kind], lw=1.0))
    if trajectory is not None and len(trajectory):
        ax.plot(trajectory[:, 0], trajectory[:, 1], color="black", lw=1.6, label="driven path")
    ax.plot(world.start.x, world.start.y, "s", color="lime", mec="black", ms=9, label="start")
    ax.plot(*world.goal, "*", color="gold", mec="black", ms=14, label="goal")
    seen = set()
    for ev in events:
        style = EVENT_STYLES.get(ev.get("kind"))
        if style is None:
            continue
        label = style["label"] if ev["kind"] not in seen else None
        seen.add(ev["kind"])
        ax.plot(ev["x"], ev["y"], style["marker"], color=style["color"], mec="black", ms=10, label=label)
    pad = 8.0
    ax.set_xlim(pts[:, 0].min() - pad - 10, pts[:, 0].max() + pad + 10)
    ax.set_ylim(pts[:, 1].min() - pad - 10, pts[:, 1].max() + pad + 10)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{world.scenario.name}, seed {world.seed}")
    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(color=PALETTE[i] / 255.0, label=CLASS_NAMES[i]) for i in range(1, len(CLASS_NAMES))]
    handles += [Patch(fill=False, ec=c, label=f"{k} (confounder)") for k, c in CONFOUNDER_COLOURS.items()]
    ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    return fig
