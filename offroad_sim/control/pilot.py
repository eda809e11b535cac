"""The pilot: segmenter -> traversability -> controller, one plain function call each."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from offroad_sim.control.trail_controller import ControlDecision, TrailController
from offroad_sim.geometry import CameraSpec
from offroad_sim.perception.segmenter import Segmentation, Segmenter
from offroad_sim.traversability import DEFAULT_CONFIG, TraversabilityConfig, TraversabilityEstimate, estimate


@dataclass(frozen=True, eq=False)
class PilotStep:
    """Everything one pilot step produced (for logging and videos)."""

    action: np.ndarray
    segmentation: Segmentation
    estimate: TraversabilityEstimate
    decision: ControlDecision


class Pilot:
    """Drives from camera frames.

    Once the near-field hazard test fires, the pilot keeps testing the corridor it had when braking
    began (``hazard_latch_speed_mps``) until the hazard is gone: a corridor that shrinks as the
    vehicle slows would otherwise release the brake and re-brake in bursts.

    Args:
        segmenter: labels the RGB frame.
        camera: the camera that took the frames.
        controller: maps the estimate to an action (default: ``TrailController()``).
        config: traversability parameters.
    """

    def __init__(
        self,
        segmenter: Segmenter,
        camera: CameraSpec,
        controller: TrailController | None = None,
        config: TraversabilityConfig = DEFAULT_CONFIG,
    ) -> None:
        self.segmenter = segmenter
        self.camera = camera
        self.controller = controller or TrailController()
        self.config = config
        self.hazard_latch_speed_mps: float | None = None

    def reset(self) -> None:
        """Forgets the hazard latch (call between episodes)."""
        self.hazard_latch_speed_mps = None

    def step(self, rgb: np.ndarray, speed_mps: float, depth: np.ndarray | None = None) -> PilotStep:
        """One control step: segment, estimate traversability, decide."""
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
        )
        self.hazard_latch_speed_mps = corridor_speed if est.hazard.detected else None
        decision = self.controller.decide(est, speed_mps)
        return PilotStep(action=decision.action(), segmentation=seg, estimate=est, decision=decision)
