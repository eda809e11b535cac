"""When commands act: a perception-to-actuation delay line and first-order actuator lags.

A command computed from a frame taken at time ``t`` acts from ``t + latency``; until then the
commands before it keep acting. The actuators follow the acting command with first-order lags
(steering and throttle/brake each their own time constant), integrated exactly over each physics
step.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class CommandPipe:
    """The commands on their way to the actuators, and the actuators' own state."""

    def __init__(self, latency_s: float, steer_tau_s: float, throttle_brake_tau_s: float) -> None:
        self.latency_s = latency_s
        self.taus = np.array([steer_tau_s, throttle_brake_tau_s], np.float64)
        self.reset()

    def reset(self) -> None:
        self._queue: deque[tuple[float, np.ndarray]] = deque()
        self.acting = np.zeros(2)  # the command the actuators are driven to
        self.actuators = np.zeros(2)  # where the actuators are (after their lag)

    def push(self, frame_time_s: float, command: np.ndarray, latency_s: float | None = None) -> None:
        """A command computed from the frame taken at ``frame_time_s``."""
        delay = self.latency_s if latency_s is None else latency_s
        self._queue.append((frame_time_s + delay, np.asarray(command, np.float64).copy()))

    def advance(self, time_s: float, dt_s: float) -> np.ndarray:
        """The actuator values over the physics step that starts at ``time_s`` and lasts ``dt_s``."""
        while self._queue and self._queue[0][0] <= time_s + 1e-9:
            self.acting = self._queue.popleft()[1]
        a = np.ones(2)
        lagged = self.taus > 0
        a[lagged] = 1.0 - np.exp(-dt_s / self.taus[lagged])
        self.actuators = self.actuators + a * (self.acting - self.actuators)
        return self.actuators

    @staticmethod
    def step_response(tau_s: float, t_s: float) -> float:
        """Share of a command step a first-order actuator reached after ``t_s``."""
        return 1.0 - math.exp(-t_s / tau_s) if tau_s > 0 else 1.0
