"""Episode scoring from actions and ground truth: braking onsets, phantom brakes, the driving score.

Definitions (the one place they live):
    * A **braking onset** is the rising edge of ``throttle_brake < BRAKE_COMMAND_THRESHOLD`` (-0.1) or
      of an abrupt deceleration beyond ``ABRUPT_DECEL_MPS2`` (2 m/s^2, CommonRoad's abrupt-braking
      rule). Abrupt means both: the vehicle slows by more than 2 m/s^2, and it does so beyond the
      slope's share ``g sin(pitch)`` (:func:`braking_decel`, grade-compensated). So coasting up a
      20 deg hill (3.4 m/s^2 of gravity) is no brake, and neither is holding speed down one on light
      brakes (since 0.1.0.dev7: before, that counted, and the oracle pilot got "phantom brakes" on
      steep descents of trail_rough). Both are measured over the last ``ABRUPT_WINDOW_S`` (0.3 s,
      :class:`DecelerationMeter`), so the speed ripple of a rough trail at 7 m/s (+-1 m/s^2 from one
      0.1 s step to the next) is no brake either; a real brake shows in the command first.
    * A **phantom brake** is an onset while the ground-truth stopping corridor is clear
      (``info["hazard_ahead"]`` False both at the state the agent acted on, i.e. the previous step,
      and after the step: a corridor that shrinks as the brake bites does not turn a justified brake
      into a phantom one). Its cause is the nearest confounder kind in the corridor, else the first
      one in view, else ``none``.
    * A **justified brake** is an onset with a hazard in the corridor.
    * A **brake burst** is an onset (phantom or justified) within ``BURST_WINDOW_S`` (1 s) of the
      end of the previous braking: a release followed at once by a new brake. Its onset event
      carries ``"burst": True``; the score counts them in ``brake_bursts``.
    * A **missed hazard** is a collision, or an entry into non-traversable ground, without braking
      at any time in the preceding ``MISSED_HAZARD_WINDOW_S``.
    * The ground-truth corridor is straight ahead of the vehicle; in a tight bend it can reach
      roadside vegetation the trail bends away from, so a few brakes there count as justified.
    * ``driving_score = route_completion * penalty``, ``penalty = 1 / (1 + sum_i c_i * n_i)`` with the
      coefficients in ``PENALTY_COEFFICIENTS`` (additive, in the spirit of the CARLA leaderboard 2.1).
"""

from __future__ import annotations

from collections import Counter, deque
from typing import Any

import gymnasium as gym
import numpy as np

from offroad_sim.vehicle import ABRUPT_DECEL_MPS2, BRAKE_COMMAND_THRESHOLD
from offroad_sim.world.types import CONFOUNDER_KINDS

MISSED_HAZARD_WINDOW_S = 1.0
BURST_WINDOW_S = 1.0  # an onset this soon after the previous braking ended is a burst [s]
GRAVITY_MPS2 = 9.81
ABRUPT_WINDOW_S = 0.3  # the abrupt-deceleration rule looks at the speed change over this long [s]
PENALTY_COEFFICIENTS = {"collisions": 0.5, "missed_hazards": 0.5, "phantom_brakes": 0.1}
MIN_KM_FOR_RATE = 0.01  # phantom brakes per km use at least 10 m of driving as the denominator [km]
CAUSES = (*CONFOUNDER_KINDS, "none")


class BrakeOnsetDetector:
    """Rising edges of braking (command or abrupt deceleration)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._braking = False

    @property
    def braking(self) -> bool:
        """Whether the last step was braking."""
        return self._braking

    def update(self, throttle_brake: float, decel_mps2: float, impact: bool = False) -> tuple[bool, bool]:
        """Returns (braking now, braking onset this step).

        ``impact``: the vehicle hit something this step; the deceleration is then the impact's, not
        braking, and only the command counts.
        """
        abrupt = decel_mps2 > ABRUPT_DECEL_MPS2 and not impact
        braking = throttle_brake < BRAKE_COMMAND_THRESHOLD or abrupt
        onset = braking and not self._braking
        self._braking = braking
        return braking, onset


def braking_decel(speed_before_mps: float, speed_after_mps: float, dt_s: float, pitch_rad: float) -> float:
    """Deceleration [m/s^2] over a step that is not gravity's: measured minus the slope's share.

    ``pitch_rad`` is the chassis pitch over the step (positive nose-down, as ``VehicleState``):
    gravity accelerates the vehicle along its axis by ``g sin(pitch)``.
    """
    return (speed_before_mps - speed_after_mps) / dt_s + GRAVITY_MPS2 * float(np.sin(pitch_rad))


class DecelerationMeter:
    """Grade-compensated deceleration [m/s^2] over the last ``ABRUPT_WINDOW_S`` of samples.

    Attributes:
        onset_decel_mps2: what the braking-onset rule tests after the last ``update``: the smaller of
            the measured (kinematic) and the grade-compensated deceleration [m/s^2].
    """

    def __init__(self, window_s: float = ABRUPT_WINDOW_S) -> None:
        self.window_s = window_s
        self._samples: deque[tuple[float, float, float]] = deque()
        self.onset_decel_mps2 = 0.0

    def reset(self, t: float, speed_mps: float, pitch_rad: float) -> None:
        self._samples = deque([(float(t), float(speed_mps), float(pitch_rad))])
        self.onset_decel_mps2 = 0.0

    def update(self, t: float, speed_mps: float, pitch_rad: float) -> float:
        """Adds the sample at time ``t`` [s]; returns the deceleration since ``window_s`` ago (or
        since the first sample, if that is later), the slope's share taken out."""
        samples = self._samples
        samples.append((float(t), float(speed_mps), float(pitch_rad)))
        while len(samples) > 2 and samples[1][0] <= t - self.window_s + 1e-9:
            samples.popleft()
        t0, v0, _ = samples[0]
        pitch = sum(p for _, _, p in samples) / len(samples)
        dt = max(t - t0, 1e-9)
        compensated = braking_decel(v0, speed_mps, dt, pitch)
        self.onset_decel_mps2 = min(compensated, (v0 - speed_mps) / dt)
        return compensated


def brake_justified(hazard_before: bool, hazard_after: bool) -> bool:
    """An onset is justified when the corridor held a hazard at the state acted on or after the step."""
    return bool(hazard_before or hazard_after)


def phantom_cause(info: dict[str, Any]) -> str:
    """Cause of a phantom brake: nearest confounder in the corridor, else in view, else ``none``."""
    for key in ("corridor_confounders", "confounders_in_view"):
        kinds = info.get(key) or ()
        if kinds:
            return str(kinds[0])
    return "none"


def driving_score(route_completion: float, counts: dict[str, int]) -> float:
    """route completion x 1 / (1 + sum of coefficient x count)."""
    penalty = 1.0 / (1.0 + sum(c * counts.get(k, 0) for k, c in PENALTY_COEFFICIENTS.items()))
    return float(route_completion) * penalty


class TraversalScore(gym.Wrapper):
    """Scores any agent on an env whose ``info`` carries the ground-truth keys of the contract.

    Needs per step: ``speed_mps``, ``time_s``, ``hazard_ahead``, ``collision``, ``route_completion``,
    ``confounders_in_view`` and, optionally, ``pitch_rad`` (for the grade compensation; 0 if
    absent), ``corridor_confounders``, ``entered_non_traversable``, ``success``, ``x``, ``y`` and
    ``acting_throttle_brake`` (the command acting on the vehicle, where a rig's latency or lag makes
    it another than the action just given; default: that action). Adds ``info["events"]`` (this step's events) every step and
    ``info["episode_score"]`` on the last one (terminated or truncated).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._detector = BrakeOnsetDetector()
        self._clear()

    def _clear(self) -> None:
        self._detector.reset()
        self._events: list[dict[str, Any]] = []
        self._counts: Counter[str] = Counter()
        self._causes: Counter[str] = Counter({c: 0 for c in CAUSES})
        self._last_brake_t = -np.inf
        self._brake_end_t = -np.inf
        self._prev_speed: float | None = None
        self._prev_t: float | None = None
        self._decel = DecelerationMeter()
        self._prev_collision = False
        self._prev_blocked = False
        self._prev_hazard = False
        self._distance = 0.0
        self._time = 0.0
        self.episode_score: dict[str, Any] | None = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._clear()
        self._prev_speed = float(info.get("speed_mps", 0.0))
        self._prev_t = float(info.get("time_s", 0.0))
        self._decel.reset(self._prev_t, self._prev_speed, float(info.get("pitch_rad", 0.0)))
        self._prev_hazard = bool(info.get("hazard_ahead", False))
        info["events"] = []
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        t = float(info["time_s"])
        speed = float(info["speed_mps"])
        dt = max(t - (self._prev_t if self._prev_t is not None else t), 1e-9)
        self._decel.update(t, speed, float(info.get("pitch_rad", 0.0)))
        decel = self._decel.onset_decel_mps2
        self._distance += abs(speed + (self._prev_speed or 0.0)) / 2 * dt
        self._time = t
        self._prev_speed, self._prev_t = speed, t
        # The command acting on the vehicle: with a rig's latency not the one just given (an env
        # that delays commands reports it as ``acting_throttle_brake``).
        tb = float(info.get("acting_throttle_brake", np.asarray(action, dtype=np.float64).reshape(-1)[1]))
        collision = bool(info["collision"])
        was_braking = self._detector.braking
        braking, onset = self._detector.update(tb, decel, impact=collision)
        if was_braking and not braking:
            self._brake_end_t = t
        if collision:  # the impact's speed drop is no brake: measure afresh from here
            self._decel.reset(t, speed, float(info.get("pitch_rad", 0.0)))
        pos = {"t": round(t, 3), "x": float(info.get("x", np.nan)), "y": float(info.get("y", np.nan))}
        events: list[dict[str, Any]] = []
        if braking:
            self._last_brake_t = t
        if onset:
            if brake_justified(self._prev_hazard, info["hazard_ahead"]):
                events.append({"kind": "justified_brake", **pos, "speed_mps": speed})
            else:
                cause = phantom_cause(info)
                events.append({"kind": "phantom_brake", **pos, "cause": cause, "speed_mps": speed})
                self._causes[cause] += 1
            if t - self._brake_end_t <= BURST_WINDOW_S + 1e-9:
                events[-1]["burst"] = True
                self._counts["brake_burst"] += 1
        blocked = bool(info.get("entered_non_traversable", False))
        unwarned = t - self._last_brake_t > MISSED_HAZARD_WINDOW_S
        if collision and not self._prev_collision:
            events.append({"kind": "collision", **pos, "speed_mps": speed})
            if unwarned:
                events.append({"kind": "missed_hazard", **pos, "what": "collision"})
        if blocked and not self._prev_blocked and not collision and unwarned:
            events.append({"kind": "missed_hazard", **pos, "what": "non_traversable"})
        self._prev_collision, self._prev_blocked = collision, blocked
        self._prev_hazard = bool(info["hazard_ahead"])
        for ev in events:
            self._counts[ev["kind"]] += 1
        self._events.extend(events)
        info["events"] = events
        if terminated or truncated:
            self.episode_score = self._score(info, truncated and not terminated)
            info["episode_score"] = self.episode_score
        return obs, reward, terminated, truncated, info

    def _score(self, info: dict[str, Any], truncated: bool) -> dict[str, Any]:
        km = self._distance / 1000.0
        counts = {
            "collisions": self._counts["collision"],
            "missed_hazards": self._counts["missed_hazard"],
            "phantom_brakes": self._counts["phantom_brake"],
        }
        completion = float(info["route_completion"])
        return {
            "success": bool(info.get("success", False)),
            "truncated": truncated,
            "route_completion": completion,
            "distance_m": self._distance,
            "time_s": self._time,
            "phantom_brakes": counts["phantom_brakes"],
            "phantom_brakes_per_km": counts["phantom_brakes"] / max(km, MIN_KM_FOR_RATE),
            "phantom_brake_causes": dict(self._causes),
            "justified_brakes": self._counts["justified_brake"],
            "brake_bursts": self._counts["brake_burst"],
            "collisions": counts["collisions"],
            "missed_hazards": counts["missed_hazards"],
            "mean_speed_mps": self._distance / self._time if self._time > 0 else 0.0,
            "driving_score": driving_score(completion, counts),
            "penalty_coefficients": dict(PENALTY_COEFFICIENTS),
            "events": list(self._events),
        }
