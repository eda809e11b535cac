"""The pilot: segmenter -> traversability -> controller, one plain function call each."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY, HazardMemory, HazardMemoryConfig
from offroad_sim.control.trail_controller import ControlDecision, TrailController
from offroad_sim.geometry import CameraSpec
from offroad_sim.perception.runtime.segmenter import Segmentation, Segmenter
from offroad_sim.traversability import (
    DEFAULT_CONFIG,
    NearFieldHazard,
    TraversabilityConfig,
    TraversabilityEstimate,
    estimate,
)


@dataclass(frozen=True, eq=False)
class PilotStep:
    """Everything one pilot step produced (for logging and videos).

    With a memory, ``estimate.hazard`` is the memory's corridor test and ``frame_hazard`` this
    frame's own; without one they are the same.
    """

    action: np.ndarray
    segmentation: Segmentation
    estimate: TraversabilityEstimate
    decision: ControlDecision
    frame_hazard: NearFieldHazard


class Pilot:
    """Drives from camera frames.

    Once the near-field hazard test fires, the pilot keeps testing the corridor it had when braking
    began (``hazard_latch_speed_mps``) until the hazard is gone: a corridor that shrinks as the
    vehicle slows would otherwise release the brake and re-brake in bursts.

    By default the brake decision comes from a ``HazardMemory``: hazard evidence kept on the ground
    across frames by dead reckoning from the measured speed and yaw rate, so a hazard must be seen in
    several views before it brakes and is not forgotten when it leaves the image. ``memory=None``
    brakes on each frame's own hazard test instead.

    Args:
        segmenter: labels the RGB frame.
        camera: the camera that took the frames.
        controller: maps the estimate to an action (default: ``TrailController()``).
        config: traversability parameters.
        memory: hazard-memory parameters, or None for the per-frame hazard test.
        dt_s: time between frames [s] (used by the memory).
    """

    def __init__(
        self,
        segmenter: Segmenter,
        camera: CameraSpec,
        controller: TrailController | None = None,
        config: TraversabilityConfig = DEFAULT_CONFIG,
        memory: HazardMemoryConfig | None = DEFAULT_HAZARD_MEMORY,
        dt_s: float = 0.1,
    ) -> None:
        self.segmenter = segmenter
        self.camera = camera
        self.controller = controller or TrailController()
        self.config = config
        self.memory = None if memory is None else HazardMemory(memory, dt_s)
        self.hazard_latch_speed_mps: float | None = None

    def reset(self) -> None:
        """Forgets the hazard latch and the hazard memory (call between episodes)."""
        self.hazard_latch_speed_mps = None
        if self.memory is not None:
            self.memory.reset()

    def step(
        self,
        rgb: np.ndarray,
        speed_mps: float,
        depth: np.ndarray | None = None,
        yaw_rate_rps: float | None = None,
    ) -> PilotStep:
        """One control step: segment, estimate traversability, decide.

        Args:
            rgb: H x W x 3 uint8 camera frame.
            speed_mps: measured speed [m/s].
            depth: optional H x W planar depth [m].
            yaw_rate_rps: measured yaw rate over the last step [rad/s], positive = left; required
                with a hazard memory.
        """
        seg = self.segmenter.predict(rgb)
        latch = self.hazard_latch_speed_mps
        corridor_speed = speed_mps if latch is None else max(speed_mps, latch)
        est = estimate(
            seg.labels,
            self.camera,
            speed_mps=corridor_speed,
            depth=depth,
            confidence=seg.confidence,
            config=self.config,
            yaw_rate_rps=0.0 if yaw_rate_rps is None else yaw_rate_rps,
        )
        frame_hazard = est.hazard
        if self.memory is not None:
            if yaw_rate_rps is None:
                raise ValueError(
                    "Pilot.step: the hazard memory needs yaw_rate_rps (measured yaw rate, rad/s) at "
                    "every step; pass it, or build the Pilot with memory=None"
                )
            hazard = self.memory.update(frame_hazard, speed_mps, yaw_rate_rps, self.config)
            est = dataclasses.replace(est, hazard=hazard)
        self.hazard_latch_speed_mps = corridor_speed if est.hazard.detected else None
        decision = self.controller.decide(est, speed_mps)
        return PilotStep(
            action=decision.action(),
            segmentation=seg,
            estimate=est,
            decision=decision,
            frame_hazard=frame_hazard,
        )
