"""offroad-sim: a closed-loop test bed for camera-based off-road navigation."""

__version__ = "0.1.0"
