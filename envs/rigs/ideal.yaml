# The ideal sensor: the renderer's exact depth, no camera effects, commands act in the step they
# are given, no actuator lag. What every verdict of offroad-sim 0.1 was measured with.
rig: ideal
