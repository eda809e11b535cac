"""Pass criteria of braking cases: the one place they live (pure functions on a step trace).

A case drives from the start (already at ``speed_mps``) until the front bumper is
``window_after_m`` past the element, the vehicle stands still for ``STANDSTILL_HOLD_S``, it hits
something, or ``time_limit_s`` runs out. That stretch is the **case window**; every braking onset
in it counts. A braking onset is the scorer's (``offroad_sim.envs.scoring``): a brake command below
-0.1 or a grade-compensated deceleration above 2 m/s^2 over 0.3 s, counted at its rising edge.

* ``no_brake`` passes when the window holds no braking onset and no collision, and the vehicle
  drove through it to its end.
* ``stop`` passes when the vehicle braked (an onset) and came to a standstill (speed below
  ``STANDSTILL_MPS``) without touching the obstacle.

Every case records what it measured (:func:`measure`): the onsets with their kind (phantom or
justified) and cause, the collision, the gap at standstill, the peak deceleration, the lowest
speed, and the time from the element's first sight to the first onset.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

STANDSTILL_MPS = 0.2  # below this the vehicle stands still [m/s]
STANDSTILL_HOLD_S = 1.0  # ... for this long, and the case ends [s]
ONSET_KINDS = ("phantom_brake", "justified_brake")


@dataclass(frozen=True)
class TraceStep:
    """One control step of a case, as the criteria see it.

    Attributes:
        t: sim time after the step [s].
        front_s_m: front bumper's distance along the trail from the start [m].
        speed_mps: speed after the step [m/s].
        decel_mps2: grade-compensated deceleration over the last 0.3 s, as the scorer measures it
            (``offroad_sim.envs.scoring.DecelerationMeter``) [m/s^2].
        events: the scorer's events of this step (dicts with ``kind``, ...).
        collision: the vehicle touched an obstacle in this step.
        in_sight: the element lies in the camera's view after the step.
    """

    t: float
    front_s_m: float
    speed_mps: float
    decel_mps2: float
    events: tuple[dict[str, Any], ...]
    collision: bool
    in_sight: bool


def time_limit_s(at_m: float, depth_m: float, window_after_m: float, speed_mps: float) -> float:
    """Longest a case may run [s]: twice the time to cross its window at speed, plus 10 s."""
    return 2.0 * (at_m + depth_m + window_after_m) / max(speed_mps, 1.0) + 10.0


def measure(trace: list[TraceStep], near_s_m: float, far_s_m: float, window_end_s_m: float) -> dict[str, Any]:
    """What a case measured, from its trace; ``near_s_m`` / ``far_s_m``: the element's near and far
    edge along the trail, ``window_end_s_m``: where the window ends [m from the start]."""
    onsets = []
    first_sight = next((st.t for st in trace if st.in_sight), None)
    collision_at = None
    for st in trace:
        for ev in st.events:
            if ev["kind"] in ONSET_KINDS:
                onsets.append({"t": ev["t"], "front_s_m": round(st.front_s_m, 3), "kind": ev["kind"],
                               "cause": ev.get("cause"), "speed_mps": round(ev["speed_mps"], 4)})  # fmt: skip
        if st.collision and collision_at is None:
            collision_at = st
    still = [st for st in trace if st.speed_mps < STANDSTILL_MPS]
    stopped = _held_still(trace)
    last = trace[-1] if trace else None
    first_onset_t = onsets[0]["t"] if onsets else None
    return {
        "braking_onsets": len(onsets),
        "onsets": onsets,
        "phantom_brakes": sum(o["kind"] == "phantom_brake" for o in onsets),
        "phantom_causes": dict(Counter(o["cause"] for o in onsets if o["kind"] == "phantom_brake")),
        "collision": collision_at is not None,
        "collision_speed_mps": None if collision_at is None else round(collision_at.speed_mps, 4),
        "stopped": stopped,
        "stop_gap_m": round(near_s_m - still[0].front_s_m, 4) if stopped and still else None,
        "reached_window_end": bool(last is not None and last.front_s_m >= window_end_s_m),
        "peak_decel_mps2": round(max((st.decel_mps2 for st in trace), default=0.0), 4),
        "min_speed_mps": round(min((st.speed_mps for st in trace), default=math.nan), 4),
        "first_sight_t": first_sight,
        "time_to_onset_s": None
        if first_onset_t is None or first_sight is None
        else round(first_onset_t - first_sight, 3),
        "end_t": None if last is None else round(last.t, 3),
        "end_front_s_m": None if last is None else round(last.front_s_m, 3),
        "element_s_m": [round(near_s_m, 3), round(far_s_m, 3)],
    }


def _held_still(trace: list[TraceStep]) -> bool:
    """Whether the speed stayed below STANDSTILL_MPS for STANDSTILL_HOLD_S at some point."""
    since = None
    for st in trace:
        if st.speed_mps < STANDSTILL_MPS:
            since = st.t if since is None else since
            if st.t - since >= STANDSTILL_HOLD_S - 1e-9:
                return True
        else:
            since = None
    return False


def _still_for(trace: list[TraceStep]) -> float:
    """How long the speed has stayed below STANDSTILL_MPS up to the last step [s] (0 if moving)."""
    if not trace or trace[-1].speed_mps >= STANDSTILL_MPS:
        return 0.0
    k = len(trace) - 1
    while k > 0 and trace[k - 1].speed_mps < STANDSTILL_MPS:
        k -= 1
    return trace[-1].t - trace[k].t


def should_end(trace: list[TraceStep], window_end_s_m: float, limit_s: float) -> bool:
    """Whether the case is over after the last step of ``trace``. Called after every step, it
    looks back only over the current standstill (a case ends at its first long enough one)."""
    last = trace[-1]
    return (
        last.collision
        or last.front_s_m >= window_end_s_m
        or last.t >= limit_s
        or _still_for(trace) >= STANDSTILL_HOLD_S - 1e-9
    )


def verdict(expect: str, m: dict[str, Any]) -> tuple[bool, str]:
    """(passed, message): the message says what was expected and what was measured."""
    onsets = m["onsets"]
    if expect == "no_brake":
        if onsets:
            o = onsets[0]
            before = m["element_s_m"][0] - o["front_s_m"]
            where = (
                f"{before:.1f} m before the element" if before >= 0 else f"{-before:.1f} m past its near edge"
            )
            return False, (
                f"expected no_brake; measured {len(onsets)} braking onset(s), the first at t={o['t']:.1f} s, "
                f"{o['speed_mps']:.1f} m/s, {where} ({o['kind']}, cause {o['cause']})"
            )
        if m["collision"]:
            return False, f"expected no_brake; measured a collision at {m['collision_speed_mps']:.1f} m/s"
        if not m["reached_window_end"]:
            return False, (
                f"expected no_brake; the vehicle did not get through the window (ended at "
                f"{m['end_front_s_m']:.1f} m of {m['element_s_m'][1]:.1f} m, lowest speed {m['min_speed_mps']:.1f} m/s)"
            )
        return True, "no braking onset; drove through"
    if not onsets:
        hit = f"collision at {m['collision_speed_mps']:.1f} m/s" if m["collision"] else "no collision"
        return False, f"expected stop; measured no braking onset ({hit})"
    if m["collision"]:
        return False, (
            f"expected stop; braked at t={onsets[0]['t']:.1f} s but hit the obstacle at {m['collision_speed_mps']:.1f} m/s"
        )
    if not m["stopped"]:
        return (
            False,
            f"expected stop; braked but did not stand still (lowest speed {m['min_speed_mps']:.2f} m/s)",
        )
    return True, f"stopped {m['stop_gap_m']:.2f} m short, {m['time_to_onset_s']} s from first sight to onset"
