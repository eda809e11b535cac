<!--
  offroad-sim vehicle: a four-wheeled off-road vehicle, 2.0 m wheelbase, 1.3 m track.
  Body frame "chassis": origin at the rear-axle centre (wheel-centre height), x forward, y left, z up.
  Each wheel hangs on a sprung slide joint (suspension); front wheels steer on knuckle hinges
  (position actuators), all four wheels are driven by a motor whose torque falls linearly with wheel
  speed (affine gain: tau = 300 N m * ctrl * (1 - omega / 27 rad/s)). Brakes are not actuators: the
  simulator sets each wheel joint's frictionloss to brake * 300 N m, a speed-independent friction
  torque that also holds the vehicle on a slope.
  Collision wheels are spheres (stable on heightfields); cylinders are visual only.
  Collision bits: vehicle geoms contype 0 / conaffinity 1; terrain and obstacles contype 1.
  Cameras "front" and "chase"; the world builder sets the front camera's pose and fov per scenario.
-->
<mujoco model="offroad_vehicle">
  <compiler angle="radian"/>
  <option timestep="0.005" integrator="implicitfast"/>
  <default>
    <default class="vehicle">
      <geom contype="0" conaffinity="1" group="2" friction="1.0 0.01 0.001" solref="0.015 1"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="wheel">
        <geom type="sphere" size="0.33" mass="15" group="3" friction="1.1 0.02 0.002" solref="0.012 1"
              solimp="0.9 0.95 0.002"/>
      </default>
      <default class="susp">
        <joint type="slide" axis="0 0 1" range="-0.12 0.12" stiffness="30000" springref="0.035"
               damping="2500" armature="1"/>
      </default>
      <default class="spin">
        <joint type="hinge" axis="0 1 0" damping="0.8" armature="0.05"/>
      </default>
      <default class="steer">
        <joint type="hinge" axis="0 0 1" range="-0.65 0.65" damping="40" armature="0.2"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="chassis" pos="0 0 0.6" childclass="vehicle">
      <freejoint name="root"/>
      <geom name="chassis_box" type="box" pos="1.0 0 0.22" size="1.4 0.68 0.18" mass="320" rgba="0.72 0.16 0.12 1"/>
      <geom name="cabin" type="box" pos="0.55 0 0.62" size="0.55 0.6 0.22" mass="40" rgba="0.2 0.2 0.22 1"/>
      <geom name="roll_bar" class="visual" type="capsule" fromto="0.05 0.55 0.4 0.05 -0.55 0.4" size="0.04"
            rgba="0.1 0.1 0.1 1"/>
      <camera name="front" pos="1.2 0 1.27" xyaxes="0 -1 0 0.208 0 0.978" fovy="60"/>
      <camera name="chase" pos="-6.0 0 3.0" xyaxes="0 -1 0 0.42 0 0.91" fovy="60"/>

      <body name="susp_fl" pos="2.0 0.65 0">
        <joint name="susp_fl" class="susp"/>
        <inertial pos="0 0 0" mass="4" diaginertia="0.05 0.05 0.05"/>
        <body name="knuckle_fl">
          <joint name="steer_fl" class="steer"/>
          <inertial pos="0 0 0" mass="3" diaginertia="0.05 0.05 0.05"/>
          <body name="wheel_fl">
            <joint name="spin_fl" class="spin"/>
            <geom name="wheel_fl" class="wheel"/>
            <geom class="visual" type="cylinder" size="0.33 0.12" zaxis="0 1 0" rgba="0.12 0.12 0.12 1"/>
          </body>
        </body>
      </body>
      <body name="susp_fr" pos="2.0 -0.65 0">
        <joint name="susp_fr" class="susp"/>
        <inertial pos="0 0 0" mass="4" diaginertia="0.05 0.05 0.05"/>
        <body name="knuckle_fr">
          <joint name="steer_fr" class="steer"/>
          <inertial pos="0 0 0" mass="3" diaginertia="0.05 0.05 0.05"/>
          <body name="wheel_fr">
            <joint name="spin_fr" class="spin"/>
            <geom name="wheel_fr" class="wheel"/>
            <geom class="visual" type="cylinder" size="0.33 0.12" zaxis="0 1 0" rgba="0.12 0.12 0.12 1"/>
          </body>
        </body>
      </body>
      <body name="susp_rl" pos="0 0.65 0">
        <joint name="susp_rl" class="susp"/>
        <inertial pos="0 0 0" mass="4" diaginertia="0.05 0.05 0.05"/>
        <body name="wheel_rl">
          <joint name="spin_rl" class="spin"/>
          <geom name="wheel_rl" class="wheel"/>
          <geom class="visual" type="cylinder" size="0.33 0.12" zaxis="0 1 0" rgba="0.12 0.12 0.12 1"/>
        </body>
      </body>
      <body name="susp_rr" pos="0 -0.65 0">
        <joint name="susp_rr" class="susp"/>
        <inertial pos="0 0 0" mass="4" diaginertia="0.05 0.05 0.05"/>
        <body name="wheel_rr">
          <joint name="spin_rr" class="spin"/>
          <geom name="wheel_rr" class="wheel"/>
          <geom class="visual" type="cylinder" size="0.33 0.12" zaxis="0 1 0" rgba="0.12 0.12 0.12 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="steer_fl" joint="steer_fl" kp="2500" ctrlrange="-0.65 0.65" forcerange="-800 800"/>
    <position name="steer_fr" joint="steer_fr" kp="2500" ctrlrange="-0.65 0.65" forcerange="-800 800"/>
    <general name="drive_fl" joint="spin_fl" gaintype="affine" gainprm="300 0 -11.1" ctrlrange="0 1"/>
    <general name="drive_fr" joint="spin_fr" gaintype="affine" gainprm="300 0 -11.1" ctrlrange="0 1"/>
    <general name="drive_rl" joint="spin_rl" gaintype="affine" gainprm="300 0 -11.1" ctrlrange="0 1"/>
    <general name="drive_rr" joint="spin_rr" gaintype="affine" gainprm="300 0 -11.1" ctrlrange="0 1"/>
  </actuator>
</mujoco>
