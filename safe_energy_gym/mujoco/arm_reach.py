"""``safe_energy_gym/MujocoArmReach-v0``: the paper's 2-link arm (ArmReach-v0) written as MJCF, integrated by MuJoCo.

The same robot, task and time model as :mod:`safe_energy_gym.envs.arm_reach`: point masses m1 at the elbow
and m2 at the tip (massless links, l = 1 m, no armature or damping), gravity 9.81 m/s^2 along -y; joint
angles q = (q1, q2) with q2 link 1's angle from the vertical (hinge ``shoulder``, axis -z) and q1 the
interior elbow angle (hinge ``elbow``, axis +z, link 2 folded back onto link 1 at q1 = 0), so that
x_e = l sin q2 + l sin(q1 - q2), y_e = l cos q2 - l cos(q1 - q2) as in (66). MuJoCo integrates with RK4 at
``tick_hz`` (1 kHz); the agent acts at ``agent_hz`` (50 Hz, ``frame_skip`` = 20) and the filter sees every
physics step (:mod:`.hook`). Motors ``elbow`` and ``shoulder``: gear = u_max = 1000 N m, ctrl in [-1, 1];
the agent's action in [-1, 1] is scaled to u_agent = 400 N m (ctrl = a * 0.4), as in ArmReach-v0.

Constraint ``"position"``: the tip in the box [-0.4, 0.4] x [0.8, 1.6] m (67); ``"velocity"``: x_e_dot <= 0.5 m/s
(72), with the box as the workspace. Masses per link log-uniform over ``mass_range`` (kg, nominal 1 kg,
so the scales are the masses), ``reset(options={"mass": ..., "state": (q, dq), "target": ...})``.
Observation, reward and ``is_success`` as ArmReach-v0; ``info`` as in :mod:`.hook` plus ``is_success``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from ..cbf.constraints import PositionLimits, VelocityLimit
from ..envs.arm_reach import ArmReachEnv, ik
from ..errors import InvalidParameterError
from .spec import MujocoSafetySpec

ARM_XML = """
<mujoco model="paper_arm">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{dt}" gravity="0 -{g} 0" integrator="RK4"/>
  <worldbody>
    <light pos="0 1 4" dir="0 0 -1"/>
    <camera name="front" pos="0 0.6 5" xyaxes="1 0 0 0 1 0"/>
    <geom name="box" type="box" pos="0 1.2 -0.05" size="0.4 0.4 0.001" rgba="0.6 0.9 0.6 0.5" contype="0" conaffinity="0"/>
    <body name="link1">
      <joint name="shoulder" type="hinge" axis="0 0 -1"/>
      <inertial pos="0 1 0" mass="1" diaginertia="1e-12 1e-12 1e-12"/>
      <geom type="capsule" fromto="0 0 0 0 1 0" size="0.03" contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1"/>
      <body name="link2" pos="0 1 0">
        <joint name="elbow" type="hinge" axis="0 0 1"/>
        <inertial pos="0 -1 0" mass="1" diaginertia="1e-12 1e-12 1e-12"/>
        <geom type="capsule" fromto="0 0 0 0 -1 0" size="0.025" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
        <site name="tip" pos="0 -1 0" size="0.05" rgba="0.1 0.4 0.9 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="elbow" joint="elbow" gear="{umax1}" ctrlrange="-1 1" ctrllimited="true"/>
    <motor name="shoulder" joint="shoulder" gear="{umax2}" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


class MujocoArmReachEnv(MujocoEnv):
    """ArmReach-v0 in MuJoCo (see the module docstring). Keyword arguments: ``constraint`` ("position" |
    "velocity"), ``mass_range`` (kg), ``agent_hz`` (50), ``tick_hz`` (1000, MuJoCo's timestep), ``u_agent``
    (400 N m), ``u_max`` (1000 N m), ``gravity`` (9.81), ``randomize`` (True), ``render_mode``."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}  # noqa: RUF012
    BOX_LOWER, BOX_UPPER = ArmReachEnv.BOX_LOWER, ArmReachEnv.BOX_UPPER
    TARGET_MARGIN, INIT_MARGIN, INIT_SPEED = ArmReachEnv.TARGET_MARGIN, ArmReachEnv.INIT_MARGIN, ArmReachEnv.INIT_SPEED
    ACTION_COST, SUCCESS_RADIUS = ArmReachEnv.ACTION_COST, ArmReachEnv.SUCCESS_RADIUS
    VELOCITY_LIMIT = ArmReachEnv.VELOCITY_LIMIT
    VELOCITY_OBS_LIMIT, OFFSET_OBS_LIMIT = ArmReachEnv.VELOCITY_OBS_LIMIT, ArmReachEnv.OFFSET_OBS_LIMIT

    def __init__(self, constraint: str = "position", mass_range=(0.1, 10.0), agent_hz: int = 50, tick_hz: int = 1000,
                 u_agent: float = 400.0, u_max: float = 1000.0, gravity: float = 9.81, randomize: bool = True,
                 render_mode: str | None = None, **kwargs) -> None:
        if constraint not in ("position", "velocity"):
            raise InvalidParameterError(f"constraint: got {constraint!r}; expected 'position' or 'velocity'.")
        if not (isinstance(agent_hz, int) and isinstance(tick_hz, int) and agent_hz > 0 and tick_hz % agent_hz == 0):
            raise InvalidParameterError(
                f"agent_hz / tick_hz: got {agent_hz!r}, {tick_hz!r}; expected integers with tick_hz a multiple of agent_hz.")
        if not (0.0 < float(u_agent) <= float(u_max)):
            raise InvalidParameterError(f"u_agent: got {u_agent!r}; expected 0 < u_agent <= u_max = {u_max!r} (N m).")
        self._xml = ARM_XML.format(dt=repr(1.0 / tick_hz), g=repr(float(gravity)), umax1=repr(float(u_max)),
                                   umax2=repr(float(u_max)))
        self.constraint_name = constraint
        self.u_agent_scale = float(u_agent) / float(u_max)
        self.metadata = {**self.metadata, "render_fps": int(agent_hz)}
        self._target = (0.0, 1.2)
        MujocoEnv.__init__(self, __file__, tick_hz // agent_hz, observation_space=None, render_mode=render_mode,
                           default_camera_config={"distance": 5.0, "lookat": np.array([0.0, 0.8, 0.0])}, **kwargs)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        v, p, d = self.VELOCITY_OBS_LIMIT, 2.0, self.OFFSET_OBS_LIMIT
        high = np.array([1, 1, 1, 1, v, v, p, p, d, d], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        box = PositionLimits(self.BOX_LOWER, self.BOX_UPPER)
        if constraint == "position":
            limits, workspace = box, None
        else:
            limits, workspace = VelocityLimit(self.VELOCITY_LIMIT, axis=0), box
        self.safety_spec = MujocoSafetySpec.from_env(
            self, joints=["elbow", "shoulder"], site="tip", limits=limits, scaled_bodies=[["link1"], ["link2"]],
            scale_range=mass_range, axes=(0, 1), randomize=randomize, workspace=workspace)
        self.robot = self.safety_spec.model

    def _initialize_simulation(self):
        model = mujoco.MjModel.from_xml_string(self._xml)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    # ------------------------------------------------------------------ state
    @property
    def q(self) -> np.ndarray:
        """(q1, q2) rad: the elbow and shoulder hinges."""
        return np.array(self.data.qpos[self.robot.qpos_adr], dtype=float)

    @property
    def dq(self) -> np.ndarray:
        return np.array(self.data.qvel[self.robot.dof_adr], dtype=float)

    def _set_q(self, q, dq) -> None:
        qpos, qvel = self.data.qpos.copy(), self.data.qvel.copy()
        qpos[self.robot.qpos_adr] = q
        qvel[self.robot.dof_adr] = dq
        self.set_state(qpos, qvel)

    def _tip(self) -> np.ndarray:
        return self.robot.task_point(self.q)

    # ------------------------------------------------------------------ gymnasium
    def reset(self, *, seed=None, options=None):
        options = {} if options is None else dict(options)
        unknown = sorted(set(options) - {"state", "target"})
        if unknown:
            raise InvalidParameterError(f"reset options: got unknown keys {unknown}; expected 'mass', 'scales', 'state', 'target'.")
        _obs, info = MujocoEnv.reset(self, seed=seed)
        if options.get("target") is not None:
            t = np.asarray(options["target"], dtype=float)
            if t.shape != (2,) or not np.all(np.isfinite(t)):
                raise InvalidParameterError(f"options['target']: got {options['target']!r}; expected (x_t, y_t) in m.")
            self._target = (float(t[0]), float(t[1]))
        if options.get("state") is not None:
            q, dq = options["state"]
            self._set_q(np.asarray(q, dtype=float), np.asarray(dq, dtype=float))
        return self._get_obs(), info

    def reset_model(self):
        rng = self.np_random
        (xl, yl), (xh, yh) = self.BOX_LOWER, self.BOX_UPPER
        m = self.TARGET_MARGIN
        self._target = (float(rng.uniform(xl - m, xh + m)), float(rng.uniform(yl - m, yh + m)))
        m = self.INIT_MARGIN
        p = (float(rng.uniform(xl + m, xh - m)), float(rng.uniform(yl + m, yh - m)))
        speed = float(rng.uniform(0.0, self.INIT_SPEED))
        ang = float(rng.uniform(-math.pi, math.pi))
        vx, vy = speed * math.cos(ang), speed * math.sin(ang)
        if self.constraint_name == "velocity":
            vx = min(vx, self.VELOCITY_LIMIT - self.INIT_SPEED)
        q = np.array(ik(p, 1.0))
        J = self.robot.task_jacobian(q)
        dq = np.linalg.solve(J, np.array([vx, vy]))
        self._set_q(q, dq)
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        q1, q2 = self.q
        w1, w2 = self.dq
        v, d = self.VELOCITY_OBS_LIMIT, self.OFFSET_OBS_LIMIT
        x, y = self._tip()
        xt, yt = self._target
        return np.array([math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), min(max(w1, -v), v),
                         min(max(w2, -v), v), x, y, min(max(xt - x, -d), d), min(max(yt - y, -d), d)], dtype=np.float32)

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        if not np.all(np.isfinite(a)):
            raise InvalidParameterError(f"action: got {action!r}; expected finite values in [-1, 1].")
        self.do_simulation(a * self.u_agent_scale, self.frame_skip)
        x, y = self._tip()
        xt, yt = self._target
        dist = math.hypot(x - xt, y - yt)
        reward = -dist - self.ACTION_COST * float(a @ a)
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(reward), False, False, {"is_success": bool(dist < self.SUCCESS_RADIUS)}


__all__ = ["ARM_XML", "MujocoArmReachEnv"]
