"""Vehicle geometry and limits, and the stopping corridor used for hazards and phantom brakes.

These constants are the single place where the vehicle's size and the braking-corridor rule live:
the simulator's vehicle model, the controller, the near-field hazard test and the scorer read them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class VehicleSpec:
    """Dimensions and limits of the simulated four-wheeled off-road vehicle.

    Attributes:
        wheelbase_m: distance between front and rear axles [m].
        track_m: distance between left and right wheel centres [m].
        width_m: overall width [m].
        length_m: overall length [m].
        wheel_radius_m: wheel radius [m].
        max_steer_rad: largest front-wheel angle of the virtual centre wheel [rad].
        max_speed_mps: top speed on flat ground at full throttle [m/s].
    """

    wheelbase_m: float = 2.0
    track_m: float = 1.3
    width_m: float = 1.5
    length_m: float = 2.8
    wheel_radius_m: float = 0.33
    max_steer_rad: float = 0.5
    max_speed_mps: float = 8.0


VEHICLE = VehicleSpec()


@dataclass(frozen=True)
class StoppingCorridor:
    """The ground strip ahead of the vehicle that must be clear for braking to be unjustified.

    The corridor starts at the front bumper, is ``vehicle width + 2 * margin_m`` wide and
    ``max(min_length_m, v * reaction_time_s + v**2 / (2 * brake_decel_mps2))`` long.

    Attributes:
        margin_m: lateral margin on each side of the vehicle [m].
        min_length_m: shortest corridor, used at low speed [m].
        reaction_time_s: perception-to-brake delay [s].
        brake_decel_mps2: assumed braking deceleration [m/s^2].
    """

    margin_m: float = 0.3
    min_length_m: float = 4.0
    reaction_time_s: float = 0.5
    brake_decel_mps2: float = 4.0
    vehicle: VehicleSpec = VEHICLE

    @property
    def half_width_m(self) -> float:
        """Half the corridor width [m]."""
        return self.vehicle.width_m / 2.0 + self.margin_m

    def length_m(self, speed_mps: Any) -> Any:
        """Corridor length ahead of the front bumper [m] at ``speed_mps`` [m/s]: a number, or element
        by element a numpy array or torch tensor (anything with ``clip(min=...)``)."""
        array = hasattr(speed_mps, "clip") and not isinstance(speed_mps, float)
        v = speed_mps.clip(min=0.0) if array else max(0.0, float(speed_mps))
        raw = v * self.reaction_time_s + v * v / (2.0 * self.brake_decel_mps2)
        return raw.clip(min=self.min_length_m) if array else max(self.min_length_m, raw)

    @property
    def front_offset_m(self) -> float:
        """Front bumper ahead of the rear axle [m]."""
        return self.vehicle.wheelbase_m + (self.vehicle.length_m - self.vehicle.wheelbase_m) / 2.0


CORRIDOR = StoppingCorridor()

# Abrupt braking: deceleration beyond this counts as a braking onset (CommonRoad's rule) [m/s^2].
ABRUPT_DECEL_MPS2 = 2.0
# A throttle_brake command below this counts as braking.
BRAKE_COMMAND_THRESHOLD = -0.1


def ackermann_angles(steer_rad: float, spec: VehicleSpec = VEHICLE) -> tuple[float, float]:
    """Left and right front-wheel angles [rad] for a centre-wheel angle (positive turns left)."""
    if abs(steer_rad) < 1e-6:
        return 0.0, 0.0
    radius = spec.wheelbase_m / math.tan(steer_rad)  # signed turn radius at the rear axle centre
    left = math.atan(spec.wheelbase_m / (radius - spec.track_m / 2.0))
    right = math.atan(spec.wheelbase_m / (radius + spec.track_m / 2.0))
    return left, right
