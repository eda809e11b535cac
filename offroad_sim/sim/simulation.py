"""The simulated vehicle in its world: reset, controls, physics stepping, state, contacts, cameras."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.geometry import CameraSpec
from offroad_sim.sim.gl import mujoco
from offroad_sim.sim.mjcf import build_model
from offroad_sim.sim.render import Frame, FrameRenderer
from offroad_sim.vehicle import VEHICLE, ackermann_angles
from offroad_sim.world.scenario import Scenario
from offroad_sim.world.types import Pose2, World

SETTLE_S = 0.6  # physics time to settle the suspension at reset, brakes on [s]
WHEELS = ("fl", "fr", "rl", "rr")
BRAKE_TORQUE_NM = 300.0  # friction torque per wheel at full brake [N m] (about 7 m/s^2 on flat ground)


@dataclass(frozen=True)
class VehicleState:
    """Kinematic state of the chassis (rear-axle centre).

    Attributes:
        x, y, z: position [m].
        yaw, pitch, roll: orientation [rad] (yaw CCW from +x; pitch positive nose-down).
        speed_mps: velocity along the chassis x axis [m/s] (negative when reversing).
        up_z: z component of the chassis up axis (1 upright, < 0 upside down).
    """

    x: float
    y: float
    z: float
    yaw: float
    pitch: float
    roll: float
    speed_mps: float
    up_z: float


def _quat_ypr(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (pitch positive nose-down, roll positive left-up)."""
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    qy = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    zy, out = np.zeros(4), np.zeros(4)
    mujoco.mju_mulQuat(zy, qz, qy)
    mujoco.mju_mulQuat(out, zy, qx)
    return out


def camera_spec_for(world: World | Scenario, width: int = 128, height: int = 128) -> CameraSpec:
    """The forward CameraSpec a scenario (or a world's scenario) asks for, at ``width`` x ``height`` px."""
    cam = (world.scenario if isinstance(world, World) else world).camera
    return CameraSpec(
        width=width, height=height, fovy_deg=cam.fovy_deg, height_m=cam.height_m, pitch_deg=cam.pitch_deg
    )


class Simulation:
    """A World compiled into MuJoCo with the vehicle on it.

    Args:
        world: the world.
        camera: the forward camera; default: the scenario's camera at 128 x 128 px.
        shadows: ``baked``, ``realtime`` or ``off``; overrides the scenario's ``sun.shadows``.
        chase_size: (width, height) of the chase view [px].
        physics_dt: physics time step [s].
        cull: leave geoms outside the forward camera's view out of its render.
        lod: draw far terrain tiles at coarser levels of detail (vertical error under half a pixel).
        texture: ground texture override (see ``build_model``).
        sun_colour: RGB tint of the sunlight.
    """

    def __init__(
        self,
        world: World,
        camera: CameraSpec | None = None,
        *,
        shadows: str | None = None,
        chase_size: tuple[int, int] = (320, 240),
        physics_dt: float = 0.005,
        cull: bool = True,
        lod: bool = True,
        texture: np.ndarray | None = None,
        sun_colour: tuple[float, float, float] = (1.0, 1.0, 1.0),
    ) -> None:
        self.world = world
        self.camera = camera or camera_spec_for(world)
        self.chase_size = chase_size
        self.built = build_model(
            world, self.camera, shadows=shadows, offscreen=chase_size, texture=texture, sun_colour=sun_colour
        )
        self.model = self.built.model
        self.model.opt.timestep = physics_dt
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._steer_act = [m.actuator(f"steer_{w}").id for w in ("fl", "fr")]
        self._drive_act = [m.actuator(f"drive_{w}").id for w in WHEELS]
        self._wheel_dofs = [m.jnt_dofadr[m.joint(f"spin_{w}").id] for w in WHEELS]
        self._wheel_geoms = [m.geom(f"wheel_{w}").id for w in WHEELS]
        self._root_qpos = m.jnt_qposadr[m.joint("root").id]
        self._root_qvel = m.jnt_dofadr[m.joint("root").id]
        self._chassis = self.built.chassis_body
        self._is_obstacle = np.zeros(m.ngeom, dtype=bool)
        self._is_obstacle[self.built.obstacle_geoms] = True
        self._is_vehicle = np.zeros(m.ngeom, dtype=bool)
        self._is_vehicle[self.built.vehicle_geoms] = True
        self._cull, self._lod = cull, lod
        self._renderer: FrameRenderer | None = None
        self.command = np.zeros(2)
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self, pose: Pose2 | None = None, speed_mps: float = 0.0) -> None:
        """Puts the vehicle at ``pose`` (default: the world's start) on the terrain, settled, then
        moving forward at ``speed_mps`` [m/s] (chassis and wheels rolling; 0: at rest)."""
        pose = pose or self.world.start
        mujoco.mj_resetData(self.model, self.data)
        cy, sy = math.cos(pose.yaw), math.sin(pose.yaw)
        wb, half_track = VEHICLE.wheelbase_m, VEHICLE.track_m / 2
        local = np.array([[wb, half_track], [wb, -half_track], [0.0, half_track], [0.0, -half_track]])
        wx = pose.x + cy * local[:, 0] - sy * local[:, 1]
        wy = pose.y + sy * local[:, 0] + cy * local[:, 1]
        g = self.world.height_at(wx, wy)
        pitch = math.atan2((g[2] + g[3]) / 2 - (g[0] + g[1]) / 2, wb)  # nose-down positive
        roll = math.atan2((g[0] + g[2]) / 2 - (g[1] + g[3]) / 2, 2 * half_track)  # left side up positive
        quat = _quat_ypr(pose.yaw, pitch, roll)
        q = self._root_qpos
        self.data.qpos[q : q + 3] = [pose.x, pose.y, float((g[2] + g[3]) / 2) + VEHICLE.wheel_radius_m + 0.08]
        self.data.qpos[q + 3 : q + 7] = quat
        self.apply_action(0.0, -1.0)
        mujoco.mj_step(self.model, self.data, nstep=int(round(SETTLE_S / self.model.opt.timestep)))
        self.data.time = 0.0
        self.apply_action(0.0, 0.0)
        if speed_mps:
            fwd = self.data.xmat[self._chassis].reshape(3, 3)[:, 0]
            v = self._root_qvel
            self.data.qvel[v : v + 3] = float(speed_mps) * fwd
            self.data.qvel[self._wheel_dofs] = float(speed_mps) / VEHICLE.wheel_radius_m
            mujoco.mj_forward(self.model, self.data)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ control and stepping
    def apply_action(self, steer: float, throttle_brake: float) -> None:
        """Sets the controls: ``steer`` in [-1, 1] (left +), ``throttle_brake`` in [-1, 1] (brake -)."""
        steer = float(np.clip(steer, -1.0, 1.0))
        tb = float(np.clip(throttle_brake, -1.0, 1.0))
        self.command[:] = (steer, tb)
        left, right = ackermann_angles(steer * VEHICLE.max_steer_rad)
        ctrl = self.data.ctrl
        ctrl[self._steer_act] = (left, right)
        ctrl[self._drive_act] = max(tb, 0.0)
        self.model.dof_frictionloss[self._wheel_dofs] = BRAKE_TORQUE_NM * max(-tb, 0.0)

    def step(self, duration_s: float) -> None:
        """Advances physics by ``duration_s`` (rounded to a whole number of physics steps, at least one)."""
        self.step_physics(max(1, int(round(duration_s / self.model.opt.timestep))))

    def step_physics(self, n: int) -> None:
        """Advances physics by exactly ``n`` physics steps."""
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    # ------------------------------------------------------------------ state
    def state(self) -> VehicleState:
        d = self.data
        q = self._root_qpos
        pos = d.qpos[q : q + 3]
        rot = d.xmat[self._chassis].reshape(3, 3)
        fwd, up = rot[:, 0], rot[:, 2]
        vel = d.qvel[self._root_qvel : self._root_qvel + 3]
        return VehicleState(
            x=float(pos[0]),
            y=float(pos[1]),
            z=float(pos[2]),
            yaw=math.atan2(fwd[1], fwd[0]),
            pitch=-math.asin(float(np.clip(fwd[2], -1, 1))),
            roll=math.atan2(float(rot[2, 1]), float(rot[2, 2])),
            speed_mps=float(np.dot(vel, fwd)),
            up_z=float(up[2]),
        )

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def obstacle_contacts(self) -> list[int]:
        """Indices (into ``world.props``) of obstacles the vehicle touches now."""
        d = self.data
        if d.ncon == 0:
            return []
        g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
        hit = (self._is_obstacle[g1] & self._is_vehicle[g2]) | (self._is_obstacle[g2] & self._is_vehicle[g1])
        if not hit.any():
            return []
        geoms = np.where(self._is_obstacle[g1[hit]], g1[hit], g2[hit])
        return sorted({int(self.built.geom_prop[g]) for g in geoms})

    # ------------------------------------------------------------------ cameras
    @property
    def renderer(self) -> FrameRenderer:
        if self._renderer is None:
            self._renderer = FrameRenderer(
                self.built, self.world, self.camera, cull=self._cull, lod=self._lod
            )
        return self._renderer

    def render_front(self, *, rgb: bool = True, depth: bool = True, labels: bool = True) -> Frame:
        """The forward camera: RGB, depth [m] and ground-truth labels (each optional)."""
        return self.renderer.render_front(self.data, rgb=rgb, depth=depth, labels=labels)

    def render_front_shifted(self, right_m: float) -> np.ndarray:
        """The forward camera's colour image from ``right_m`` metres to its right along its own x axis
        (a stereo pair's second camera); the camera is back in place afterwards."""
        cam = self.built.front_camera
        m, d = self.model, self.data
        saved = m.cam_pos[cam].copy()
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.cam_quat[cam])
        m.cam_pos[cam] = saved + rot.reshape(3, 3)[:, 0] * float(right_m)
        try:
            mujoco.mj_camlight(m, d)
            return self.renderer.render_front(d, rgb=True, depth=False, labels=False).rgb
        finally:
            m.cam_pos[cam] = saved
            mujoco.mj_camlight(m, d)

    def render_chase(self) -> np.ndarray:
        """The chase camera view (RGB uint8) for people."""
        return self.renderer.render_chase(self.data, *self.chase_size)
