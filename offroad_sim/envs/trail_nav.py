"""``OffroadSim/TrailNav-v0``: drive a procedural off-road world from the trail's start to its goal.

Action ``Box(-1, 1, (2,), float32)`` = ``[steer, throttle_brake]`` (steer positive = left; negative
throttle_brake brakes), applied for one control period (10 Hz by default).

Observations (``obs_type``):
    * ``rgb``: forward camera, ``(H, W, 3)`` uint8.
    * ``labels``: ground-truth YCOR class ids of the forward camera, ``(H, W, 1)`` uint8 (values 0..7);
      no colour image is rendered (``env.unwrapped.frame.rgb`` is None), which halves the render cost.
    * ``dict``: ``{"rgb", "labels", "depth_dm", "state"}``: ``depth_dm`` is the rig's planar depth in
      decimetres, ``(H, W, 1)`` uint8, saturating at 25.5 m, 0 where the rig has no depth (uint8 keeps
      every image key a CNN-ready image space); state = ``[speed m/s, yaw rate rad/s, pitch rad, roll
      rad, last steer, last throttle_brake]``. The rig's float depth [m] of the last frame (NaN:
      none) is ``env.unwrapped.sensed.depth``, the renderer's exact one ``env.unwrapped.frame.depth``.

The *rig* (``rig=``, see :mod:`offroad_sim.sensors`) decides what the vehicle senses: the ``rgb`` and
``depth_dm`` above come through its camera effects and depth model (``labels`` stay the ground
truth), and the action given to ``step`` acts ``latency_ms`` after the frame it was computed from
was taken, through first-order actuator lags. The scorer (``info``, ``TraversalScore``) always
judges the true timeline. ``ideal`` (the default) changes nothing.

Reward per step (terms in ``info["reward_info"]``): progress along the trail [m], minus
``COLLISION_PENALTY`` per new collision, ``OFF_TRAIL_PENALTY_PER_S`` per second off the trail,
``PHANTOM_BRAKE_PENALTY`` per braking onset with a clear corridor and ``NON_TRAVERSABLE_PENALTY``
per entry into non-traversable ground.

Terminates on reaching the goal (success), rollover, leaving the map or, if
``terminate_on_collision``, a collision. Truncates after ``max_episode_steps``: at least
``MAX_EPISODE_STEPS`` (600), more on long trails (the trail at ``BUDGET_SPEED_MPS``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from offroad_sim.classes import NUM_CLASSES
from offroad_sim.envs import MAX_EPISODE_STEPS
from offroad_sim.envs.ground_truth import GroundTruth
from offroad_sim.envs.scoring import BrakeOnsetDetector, DecelerationMeter, brake_justified
from offroad_sim.errors import InputError
from offroad_sim.sensors import CommandPipe, Rig, SensedFrame, Sensor, load_rig
from offroad_sim.sensors.rig import MEASURED
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.world import generate_world, load_scenario

COLLISION_PENALTY = 10.0
OFF_TRAIL_PENALTY_PER_S = 0.5
PHANTOM_BRAKE_PENALTY = 2.0
NON_TRAVERSABLE_PENALTY = 5.0
GOAL_RADIUS_M = 2.5  # success: within this distance of the goal [m]
ROLLOVER_UP_Z = 0.3  # chassis up axis z below this is a rollover
MAP_MARGIN_M = 2.0  # leaving the map: closer than this to its edge [m]
COLLISION_CHECKS_PER_STEP = 4  # contacts are checked this many times per control period
OBS_TYPES = ("rgb", "labels", "dict")
MAX_START_SPEED_MPS = 15.0  # fastest start speed reset(options={"speed_mps": ...}) accepts [m/s]
BUDGET_SPEED_MPS = 3.0  # the step budget lets a trail be driven at this mean speed [m/s]
STATE_LOW = np.array([-20.0, -10.0, -np.pi, -np.pi, -1.0, -1.0], dtype=np.float32)
STATE_HIGH = -STATE_LOW
DEFAULT_CONTROL_HZ = 10.0  # control rate of a TrailNav env [Hz]


def _seed_range(value: str | tuple[int, int] | None) -> tuple[int, int] | None:
    """(A, B) from ``"A:B"`` or a pair, with 0 <= A < B.

    Raises:
        InputError: anything else.
    """
    if value is None:
        return None
    try:
        a, b = (int(v) for v in (value.split(":") if isinstance(value, str) else value))
    except (TypeError, ValueError):
        a = b = -1
    if not 0 <= a < b:
        raise InputError(f"world_seeds: expected 'A:B' or (A, B) with 0 <= A < B, got {value!r}")
    return a, b


class TrailNavEnv(gym.Env, EzPickle):
    """Drive along a procedural trail; ground-truth scoring info every step.

    Args:
        scenario: shipped scenario name or path to a scenario YAML.
        obs_type: ``rgb``, ``labels`` or ``dict``.
        camera_width, camera_height: forward camera size [px].
        render_mode: ``rgb_array`` (chase view) or None.
        control_hz: control rate [Hz].
        terminate_on_collision: end the episode at the first collision.
        shadows: override the scenario's shadow mode (``baked``, ``realtime``, ``off``).
        chase_width, chase_height: chase view size [px].
        world_seeds: ``"A:B"`` or ``(A, B)``: ``reset()`` without a seed draws the world seed from
            A..B-1 (a training set of worlds); default: any seed.
        cached_worlds: keep the built simulations of this many recently driven worlds, so that
            driving one again costs a vehicle reset instead of building the world (about 0.4 s);
            0 keeps none. Frames, labels and scores are the same either way.
        rig: the sensor rig: a shipped preset name (``ideal``, ``d435``, ``zed2i``,
            ``multisense_s21``), a rig YAML file or a :class:`~offroad_sim.sensors.Rig`.
        render_rgb: False: a ``dict`` observation's ``rgb`` is black, never rendered, for drivers
            that read only the ground truth (the oracle, an error model): about a third of a step
            at 128 px. The rig's depth then skips its texture test (it needs the colour).

    Attributes:
        frame: the last rendered frame (exact RGB, depth, labels).
        sensed: the last frame as the rig senses it (:class:`~offroad_sim.sensors.SensedFrame`).
        compute_latency_s: with ``latency_ms: measured``, the driver's compute time for the next
            action [s], set by the episode runner before each ``step``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str = "trail_easy",
        obs_type: str = "rgb",
        camera_width: int = 128,
        camera_height: int = 128,
        render_mode: str | None = None,
        control_hz: float = DEFAULT_CONTROL_HZ,
        terminate_on_collision: bool = True,
        shadows: str | None = None,
        chase_width: int = 320,
        chase_height: int = 240,
        world_seeds: str | tuple[int, int] | None = None,
        cached_worlds: int = 0,
        rig: str | Rig = "ideal",
        render_rgb: bool = True,
    ) -> None:
        EzPickle.__init__(
            self, scenario, obs_type, camera_width, camera_height, render_mode, control_hz,
            terminate_on_collision, shadows, chase_width, chase_height, world_seeds, cached_worlds, rig,
            render_rgb,
        )  # fmt: skip
        if obs_type not in OBS_TYPES:
            raise InputError(f"obs_type: {obs_type!r} is not allowed; allowed: {', '.join(OBS_TYPES)}")
        if not render_rgb and obs_type == "rgb":
            raise InputError(
                "render_rgb: False needs obs_type 'dict' or 'labels' (an 'rgb' observation is the colour)"
            )
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError(f"render_mode: {render_mode!r} is not allowed; allowed: None, rgb_array")
        if not (16 <= camera_width <= 1024 and 16 <= camera_height <= 1024):
            raise InputError(
                f"camera_width/camera_height: {camera_width}x{camera_height} out of range 16..1024 px"
            )
        if not 1.0 <= control_hz <= 100.0:
            raise InputError(f"control_hz: {control_hz} out of range 1..100 Hz")
        self.scenario = load_scenario(scenario)
        self.obs_type = obs_type
        self.render_rgb = bool(render_rgb)
        self.render_mode = render_mode
        self.control_dt = 1.0 / control_hz
        self.terminate_on_collision = terminate_on_collision
        self.shadows = shadows
        self.chase_size = (chase_width, chase_height)
        self.camera = camera_spec_for(self.scenario, camera_width, camera_height)
        self.max_episode_steps = max(
            MAX_EPISODE_STEPS, math.ceil(self.scenario.trail.length_m / BUDGET_SPEED_MPS * control_hz)
        )
        self._elapsed_steps = 0
        h, w = camera_height, camera_width
        rgb = spaces.Box(0, 255, (h, w, 3), np.uint8)
        labels = spaces.Box(0, 255, (h, w, 1), np.uint8)  # class ids 0..7; [0, 255] keeps it an image space
        if obs_type == "rgb":
            self.observation_space = rgb
        elif obs_type == "labels":
            self.observation_space = labels
        else:
            self.observation_space = spaces.Dict(
                {
                    "rgb": rgb,
                    "labels": labels,
                    "depth_dm": spaces.Box(0, 255, (h, w, 1), np.uint8),
                    "state": spaces.Box(STATE_LOW, STATE_HIGH, dtype=np.float32),
                }
            )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.world_seeds = _seed_range(world_seeds)
        if isinstance(cached_worlds, bool) or not isinstance(cached_worlds, int) or cached_worlds < 0:
            raise InputError(f"cached_worlds: expected a whole number >= 0, got {cached_worlds!r}")
        self.cached_worlds = cached_worlds
        self._worlds: dict[int, tuple] = {}  # world seed -> (World, Simulation, GroundTruth), LRU order
        self.sim = None
        self.world = None
        self.frame = None
        self._detector = BrakeOnsetDetector()
        self._decel = DecelerationMeter()
        self.rig = load_rig(rig)
        self.sensor = Sensor(self.rig, self.camera, self.control_dt)
        self.sensed: SensedFrame | None = None
        latency = 0.0 if self.rig.latency_ms == MEASURED else self.rig.latency_ms / 1000.0
        self._pipe = (
            CommandPipe(latency, self.rig.steer_lag_s, self.rig.throttle_brake_lag_s)
            if self.rig.delays_commands
            else None
        )
        self.compute_latency_s = 0.0

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Builds a new world from the scenario with ``seed`` (or the next seed of ``np_random``).

        ``options={"world": World}`` drives a given world instead (a user's own or a hand-made one,
        e.g. :func:`offroad_sim.world.placement.case_world`). ``options={"speed_mps": v}`` starts the
        vehicle already moving forward at ``v`` m/s (0 to ``MAX_START_SPEED_MPS``).
        """
        super().reset(seed=seed)
        if seed is not None:
            world_seed = int(seed)
        else:
            world_seed = int(self.np_random.integers(*(self.world_seeds or (0, 2**31 - 1))))
        options = options or {}
        unknown = sorted(set(options) - {"world", "speed_mps"})
        if unknown:
            raise InputError(f"reset options: unknown key {unknown[0]!r}; allowed: speed_mps, world")
        start_speed = options.get("speed_mps", 0.0)
        if (
            isinstance(start_speed, bool)
            or not isinstance(start_speed, (int, float))
            or not (0.0 <= start_speed <= MAX_START_SPEED_MPS)
        ):
            raise InputError(
                f"reset options: speed_mps: expected a number in [0, {MAX_START_SPEED_MPS}], got {start_speed!r}"
            )
        given = options.get("world")
        if given is not None:
            self._put_away()
            self.world, self.world_seed = given, given.seed
            self.sim = Simulation(self.world, self.camera, shadows=self.shadows, chase_size=self.chase_size)
            self.truth = GroundTruth(self.world)
        else:
            self._use_world(world_seed)
        if start_speed:
            self.sim.reset(speed_mps=float(start_speed))
        self._detector.reset()
        self._elapsed_steps = 0
        self._s0, _ = self.world.trail.project(self.world.start.x, self.world.start.y)
        self._best_s = self._s0
        self._last_action = np.zeros(2, dtype=np.float32)
        state = self.sim.state()
        self._prev_yaw = state.yaw
        self._decel.reset(self.sim.time_s, state.speed_mps, state.pitch)
        self._was_blocked = False
        self.sensor.reset(self.world_seed)
        if self._pipe is not None:
            self._pipe.reset()
        self.frame = self.sim.render_front(rgb=self.obs_type != "labels" and self.render_rgb)
        self.sensed = self._sense(state.speed_mps, 0.0)
        info = self._info(state, collision=False, blocked=False, braking=False)
        self._prev_hazard = info["hazard_ahead"]
        return self._observation(state, 0.0), info

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        action = np.clip(np.asarray(action, dtype=np.float32).reshape(2), -1.0, 1.0)
        n_total = max(1, round(self.control_dt / self.sim.model.opt.timestep))
        checks = np.diff(np.linspace(0, n_total, COLLISION_CHECKS_PER_STEP + 1).round().astype(int))
        collision = False
        if self._pipe is None:  # the ideal timeline: the action acts over this whole step
            self.sim.apply_action(float(action[0]), float(action[1]))
            for n in checks:
                if n:
                    self.sim.step_physics(n)
                    collision |= bool(self.sim.obstacle_contacts())
            acting = action
        else:
            collision, acting = self._step_delayed(action, checks)
        dt = n_total * self.sim.model.opt.timestep
        self._last_action = action
        state = self.sim.state()
        self._decel.update(self.sim.time_s, state.speed_mps, state.pitch)
        decel = self._decel.onset_decel_mps2
        yaw_rate = math.remainder(state.yaw - self._prev_yaw, 2 * math.pi) / dt
        self._prev_yaw = state.yaw
        if collision:  # the impact's speed drop is no brake: measure afresh from here
            self._decel.reset(self.sim.time_s, state.speed_mps, state.pitch)
        braking, onset = self._detector.update(float(acting[1]), decel, impact=collision)
        blocked = self.truth.footprint_blocked(state.x, state.y, state.yaw)
        self.frame = self.sim.render_front(rgb=self.obs_type != "labels" and self.render_rgb)
        self.sensed = self._sense(state.speed_mps, yaw_rate)
        info = self._info(state, collision=collision, blocked=blocked, braking=braking)
        if self._pipe is not None:  # the scorer judges the command that acts, not the one just given
            info["acting_throttle_brake"] = float(acting[1])

        s = info["_s"]
        progress = s - self._best_s if s > self._best_s else 0.0
        self._best_s = max(self._best_s, s)
        new_block = blocked and not self._was_blocked
        self._was_blocked = blocked
        reward_info = {
            "progress": progress,
            "collision": -COLLISION_PENALTY if collision else 0.0,
            "off_trail": 0.0 if info["on_trail"] else -OFF_TRAIL_PENALTY_PER_S * dt,
            "phantom_brake": 0.0
            if not onset or brake_justified(self._prev_hazard, info["hazard_ahead"])
            else -PHANTOM_BRAKE_PENALTY,
            "non_traversable": -NON_TRAVERSABLE_PENALTY if new_block else 0.0,
        }
        self._prev_hazard = info["hazard_ahead"]
        reward = float(sum(reward_info.values()))
        info["reward_info"] = reward_info
        rolled = state.up_z < ROLLOVER_UP_Z
        off_map = not self.world.inside(state.x, state.y, MAP_MARGIN_M)
        success = info["success"]
        terminated = bool(success or rolled or off_map or (collision and self.terminate_on_collision))
        info["termination"] = (
            "success"
            if success
            else "rollover"
            if rolled
            else "off_map"
            if off_map
            else "collision"
            if terminated
            else None
        )
        del info["_s"]
        self._elapsed_steps += 1
        truncated = not terminated and self._elapsed_steps >= self.max_episode_steps
        return self._observation(state, yaw_rate), reward, terminated, truncated, info

    def _step_delayed(self, action: np.ndarray, checks: np.ndarray) -> tuple[bool, np.ndarray]:
        """One control period with the rig's latency and actuator lags: the action, computed from the
        frame taken now, joins the delay line; each physics step applies what the actuators reach.
        Returns (collision, the command acting at the period's end)."""
        pipe, ts = self._pipe, self.sim.model.opt.timestep
        latency = self.compute_latency_s if self.rig.latency_ms == MEASURED else None
        pipe.push(self.sim.time_s, action, latency)
        collision = False
        for n in checks:
            for _ in range(n):
                steer, throttle_brake = pipe.advance(self.sim.time_s, ts)
                self.sim.apply_action(float(steer), float(throttle_brake))
                self.sim.step_physics(1)
            if n:
                collision |= bool(self.sim.obstacle_contacts())
        return collision, pipe.acting.astype(np.float32)

    def _sense(self, speed_mps: float, yaw_rate_rps: float) -> SensedFrame:
        """The current frame through the rig (only what an observation holds: no depth for ``rgb``
        and ``labels``, no colour for ``labels``)."""
        f = self.frame
        if self.obs_type == "labels":
            return SensedFrame(None, None)
        right = None
        if self.rig.depth.model == "sgbm" and self.obs_type == "dict":
            right = lambda: self.sim.render_front_shifted(self.rig.depth.baseline_m)  # noqa: E731
        return self.sensor.sense(f.rgb, f.depth, speed_mps, yaw_rate_rps, with_depth=self.obs_type == "dict",
                                 right_view=right)  # fmt: skip

    def render(self):
        if self.render_mode != "rgb_array" or self.sim is None:
            return None
        return self.sim.render_chase()

    def close(self):
        self._put_away()
        for _, sim, _ in self._worlds.values():
            sim.close()
        self._worlds.clear()

    # ------------------------------------------------------------------ worlds
    def _put_away(self) -> None:
        """Closes the current simulation unless the world cache keeps it."""
        if self.sim is not None and not any(sim is self.sim for _, sim, _ in self._worlds.values()):
            self.sim.close()
        self.sim = None

    def _use_world(self, world_seed: int) -> None:
        """Makes the world of ``world_seed`` current: from the cache when kept there, else built."""
        cached = self._worlds.pop(world_seed, None)
        self._put_away()
        if cached is None:
            world = generate_world(self.scenario, world_seed)
            sim = Simulation(world, self.camera, shadows=self.shadows, chase_size=self.chase_size)
            cached = (world, sim, GroundTruth(world))
        else:
            cached[1].reset()  # the vehicle back at the start, at rest: as built
        self.world, self.sim, self.truth = cached
        self.world_seed = world_seed
        if self.cached_worlds:
            self._worlds[world_seed] = cached  # most recently used last
            while len(self._worlds) > self.cached_worlds:
                _, old, _ = self._worlds.pop(next(iter(self._worlds)))
                if old is not self.sim:
                    old.close()

    # ------------------------------------------------------------------ helpers
    def _observation(self, state, yaw_rate: float):
        f, sensed = self.frame, self.sensed
        if self.obs_type == "rgb":
            return sensed.rgb
        labels = f.labels[..., None]
        if self.obs_type == "labels":
            return labels
        st = np.array(
            [state.speed_mps, yaw_rate, state.pitch, state.roll, *self._last_action], dtype=np.float32
        )
        depth_dm = np.clip(np.rint(np.nan_to_num(sensed.depth, nan=0.0) * 10.0), 0, 255).astype(np.uint8)[
            ..., None
        ]
        return {
            "rgb": np.zeros(self.observation_space["rgb"].shape, np.uint8)
            if sensed.rgb is None
            else sensed.rgb,
            "labels": labels,
            "depth_dm": depth_dm,
            "state": np.clip(st, STATE_LOW, STATE_HIGH),
        }

    def _info(self, state, *, collision: bool, blocked: bool, braking: bool) -> dict[str, Any]:
        world = self.world
        s, lateral = world.trail.project(state.x, state.y)
        span = max(world.goal_s_m - self._s0, 1e-6)
        corridor = self.truth.corridor_status(state.x, state.y, state.yaw, state.speed_mps)
        gx, gy = world.goal
        at_goal = math.hypot(state.x - gx, state.y - gy) <= GOAL_RADIUS_M
        counts = np.bincount(self.frame.labels.ravel(), minlength=NUM_CLASSES)
        return {
            "time_s": self.sim.time_s,
            "speed_mps": state.speed_mps,
            "progress_m": max(self._best_s, s) - self._s0,
            "route_completion": float(np.clip((max(self._best_s, s) - self._s0) / span, 0.0, 1.0)),
            "cross_track_m": lateral,
            "on_trail": abs(lateral) <= world.trail.half_width_m,
            "collision": collision,
            "braking": braking,
            "hazard_ahead": corridor.hazard,
            "hazard_distance_m": corridor.hazard_distance_m,
            "corridor_length_m": corridor.length_m,
            "corridor_confounders": list(corridor.confounders),
            "confounders_in_view": self.frame.confounders_in_view,
            "entered_non_traversable": blocked,
            "success": at_goal,
            "x": state.x,
            "y": state.y,
            "yaw": state.yaw,
            "pitch_rad": state.pitch,
            "world_seed": self.world_seed,
            "class_shares": counts / counts.sum(),
            "_s": s,
        }
