"""What the vehicle senses, from exact frames: a *rig* (:mod:`.rig`) with a depth model (exact or
:mod:`.stereo`), camera effects (:mod:`.effects`) and timing (:mod:`.timing`: latency, actuator lag),
applied frame by frame by a :class:`~.sensor.Sensor`. Between ``sim/`` and everything that consumes
frames; pure functions of (exact frame, rig, random stream) plus the small state a delay line and an
auto-exposure need."""

from offroad_sim.sensors.rig import DEFAULT_RIG, IDEAL, Rig, RigError, list_rigs, load_rig
from offroad_sim.sensors.sensor import SensedFrame, Sensor
from offroad_sim.sensors.timing import CommandPipe

__all__ = [
    "DEFAULT_RIG",
    "IDEAL",
    "CommandPipe",
    "Rig",
    "RigError",
    "SensedFrame",
    "Sensor",
    "list_rigs",
    "load_rig",
]
