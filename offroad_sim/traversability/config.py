"""Parameters of the traversability step, in one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass

from offroad_sim.vehicle import CORRIDOR, StoppingCorridor


@dataclass(frozen=True)
class TraversabilityConfig:
    """Every threshold and size used by ``estimate`` and its parts.

    Attributes:
        min_trail_pixels: fewest trail pixels (rough + smooth) for presence, for the heading's mask
            (smooth trail alone, else all trail) and for the path's main region [px].
        path_degree: degree of the centre-line polynomial col = p(row).
        include_puddle_in_path: count puddle pixels as trail when finding the path's main region.
        min_row_pixels: rows of the main region with fewer pixels are left out of the fit [px].
        min_path_rows: fewest usable rows for a path (>= 2); the degree drops to ``rows - 1`` when
            there are fewer than ``path_degree + 1`` rows.
        near_field_m: ground distance ahead of the rear axle [m] that bounds the image rows (flat
            ground) of the near band, where the surface classes under the path are counted.
        grid_cell_m: side of a local ground-grid cell [m].
        grid_x_max_m: far edge of the ground grid ahead of the rear axle [m] (the near edge is 0).
        grid_y_half_m: half width of the ground grid, to each side [m].
        far_limit_m: pixels with planar depth at or beyond this are ignored by the hazard test [m].
        hazard_margin_m: hazards count only this far inside the corridor's far end (depth and pixel
            resolution), so a brake the test calls lies inside the ground-truth corridor [m].
        hazard_side_margin_m: hazards count only this far inside the corridor's sides, for the same
            reason: ground-grid and memory cells (0.2 m) and dead reckoning place a hazard up to about
            0.15 m off, and a roadside bush just outside the corridor is no reason to brake [m].
        hazard_erode_px: a non-traversable pixel counts only if this many pixels below it are
            non-traversable too. A segmenter's region spills a pixel or so onto the ground in front of
            an object, and with depth that pixel lands on the ground up to 0.6 m (at 8 m) nearer than
            the object; dropping each region's bottom rows drops it [px].
        clearance_height_m: with depth, points at or above this height over the ground block nothing
            (overhanging canopies) [m].
        min_hazard_hits: fewest non-traversable pixels, summed over a cell's neighbourhood inside the
            stopping corridor, for the cell to count as a hazard (rejects single noisy pixels).
        hazard_cluster_cells: radius of that neighbourhood in cells (1 = 3 x 3 cells).
        hazard_min_confidence: non-traversable pixels with max-softmax confidence below this are not counted as
            hazard hits (only when a confidence map is given).
        obstacle_min_rise_m: with depth, a pixel labelled trail counts as non-traversable when its point
            stands at least this high over the point of a pixel up to ``obstacle_max_rows`` below it,
            and rises more steeply than ``obstacle_min_slope`` from it: the face of an object the
            segmenter took for trail (a rock the colour of the trail). Ground is flat at that scale:
            shadows, mud and puddles never rise. 0 turns the test off [m].
        obstacle_min_slope: the rise over horizontal run that makes such a pair an obstacle face
            (1 = 45 deg; trail grades, also seen from a vehicle on the opposite grade, stay under 0.5).
        obstacle_max_rows: how many image rows below a pixel the test looks for the foot of its face.
        hazard_needs_rise: with depth, a pixel labelled non-traversable counts only when it rises
            from the ground by the same test (``obstacle_min_rise_m``, slope and rows): flat
            look-alikes the segmenter takes for obstacles (shadows, mud, puddles) then never brake,
            and the depth test has the last word on every hazard. Off by default; needs
            ``obstacle_min_rise_m`` > 0. Without depth it has no effect.
        depth_sigma_per_m2: the depth sensor's RMS error as ``c * Z^2`` (a stereo camera's
            ``sigma_d / (f * B)``) [1/m]; with it the rise test asks a rise above its own noise at
            each range: ``max(obstacle_min_rise_m, rise_sigmas * sigma_rise)``, where ``sigma_rise`` is
            the height error of two points at the pixel's depth. 0: exact depth.
        rise_sigmas: how many standard deviations of that noise a rise must clear.
        run_sigmas: with depth noise, the slope test adds this many standard deviations of the
            pair's horizontal run noise (``sqrt(2) * depth_sigma_per_m2 * Z^2`` along the ray) to the
            run: noise that pulls two far points of flat ground together must not make a face of
            them (only with ``depth_sigma_per_m2`` > 0). 0 (the default): the run as measured.
            3 took every phantom brake out of the zed2i tuning worlds on trail_rough, but delayed
            the confirmation of far rocks and logs so that three 7 m/s stop cases of the braking
            suite hit (docs/sensing.md).
        trail_run_sigmas: the same allowance for the pixels labelled trail only (the larger of the
            two applies there): the ones whose rise alone can stop the vehicle on open trail. The
            pixels labelled non-traversable keep ``run_sigmas``, so a rock or log the segmenter saw
            is confirmed as early as before. 0 (the default): no allowance.
        latency_s: the time from a frame to the moment its command acts [s]: the corridor tested
            is the one of the pose the command acts at (on the arc driven meanwhile), reaching
            back to the current bumper, with its far end where the current pose's corridor ends:
            the corridor's ``reaction_time_s`` (0.5 s) already budgets the delay from a frame to
            its brake. (Up to 0.2.0 the far end moved on by ``speed * latency_s`` as well: under
            ``zed2i`` that braked for rocks 0.1-0.2 s before the scorer's corridor reached them.)
        corridor: the stopping corridor tested for hazards.
    """

    min_trail_pixels: int = 20
    path_degree: int = 2
    include_puddle_in_path: bool = False
    min_row_pixels: int = 2
    min_path_rows: int = 3
    near_field_m: float = 8.0
    grid_cell_m: float = 0.2
    grid_x_max_m: float = 15.0
    grid_y_half_m: float = 3.0
    far_limit_m: float = 30.0
    clearance_height_m: float = 2.0
    hazard_margin_m: float = 0.3
    hazard_side_margin_m: float = 0.15
    hazard_erode_px: int = 1
    min_hazard_hits: int = 4
    hazard_cluster_cells: int = 1
    hazard_min_confidence: float = 0.95
    obstacle_min_rise_m: float = 0.1
    obstacle_min_slope: float = 1.0
    obstacle_max_rows: int = 6
    hazard_needs_rise: bool = False
    depth_sigma_per_m2: float = 0.0
    rise_sigmas: float = 3.0
    run_sigmas: float = 0.0
    trail_run_sigmas: float = 0.0
    latency_s: float = 0.0
    corridor: StoppingCorridor = CORRIDOR

    def __post_init__(self) -> None:
        if self.path_degree < 0:
            raise ValueError(f"path_degree must be >= 0, got {self.path_degree}")
        if self.min_path_rows < 2:
            raise ValueError(f"min_path_rows must be >= 2, got {self.min_path_rows}")
        if self.grid_cell_m <= 0.0 or self.grid_x_max_m <= 0.0 or self.grid_y_half_m <= 0.0:
            raise ValueError("ground-grid sizes must be positive")
        if self.hazard_erode_px < 0:
            raise ValueError(f"hazard_erode_px must be >= 0, got {self.hazard_erode_px}")
        if not 0.0 <= self.hazard_side_margin_m < self.corridor.half_width_m:
            raise ValueError(
                f"hazard_side_margin_m must lie in [0, {self.corridor.half_width_m}), got {self.hazard_side_margin_m}"
            )
        if self.obstacle_min_rise_m < 0.0 or self.obstacle_min_slope <= 0.0 or self.obstacle_max_rows < 1:
            raise ValueError(
                "obstacle_min_rise_m must be >= 0, obstacle_min_slope > 0 and obstacle_max_rows >= 1, got "
                f"{self.obstacle_min_rise_m}, {self.obstacle_min_slope}, {self.obstacle_max_rows}"
            )
        if self.hazard_needs_rise and self.obstacle_min_rise_m <= 0.0:
            raise ValueError("hazard_needs_rise needs the rise test: obstacle_min_rise_m must be > 0")
        if (
            min(
                self.depth_sigma_per_m2,
                self.rise_sigmas,
                self.run_sigmas,
                self.trail_run_sigmas,
                self.latency_s,
            )
            < 0.0
        ):
            raise ValueError(
                "depth_sigma_per_m2, rise_sigmas, run_sigmas, trail_run_sigmas and latency_s must be >= 0"
            )
        if self.hazard_cluster_cells < 0:
            raise ValueError(f"hazard_cluster_cells must be >= 0, got {self.hazard_cluster_cells}")


DEFAULT_CONFIG = TraversabilityConfig()
