"""Gymnasium's ``Reacher-v5`` protected through the spec: ``safe_energy_gym/MujocoReacher-v5`` and a low-armature variant.

The env is Gymnasium's own ``ReacherEnv`` (its XML, observation, reward), with :mod:`.hook` installed by
:meth:`MujocoSafetySpec.from_env`: joints ``joint0``, ``joint1``; task point the ``fingertip`` body's origin
(x, y); limits: the fingertip in the box ``BOX`` = [-0.1, 0.25] x [-0.1, 0.1] m (the start, near (0.21, 0),
is inside; about half of Reacher's targets are outside) and ``joint1`` in [-2.5, 2.5] rad (inside MuJoCo's
own [-3, 3] range, so that the filter, not the joint-limit constraint, stops the elbow); one unknown scale
per link, ``[["body0"], ["body1", "fingertip"]]``, log-uniform over ``scale_range`` = (0.1, 10) every episode.

Armature and damping. Reacher-v5 has ``armature = 1.0`` kg m^2 and ``damping = 1.0`` N m s/rad on both
joints, against link inertias of about 1e-4 to 1e-3 kg m^2: at the default scale the armature is 99.9 % of
D. Both are *known* to the filter (D0 = diag(armature), b0 = damping qd, :class:`.MujocoRobot`), as a
robot's rotor inertia and viscous friction would be from its data sheet; only the link masses are
unknown. So on ``MujocoReacher-v5`` the mass range barely matters (D varies by under 2 % over 0.1-10x).
``variant="low-armature"`` (``safe_energy_gym/MujocoReacherLowArmature-v5``) makes it matter: armature
0.001 and damping 0.001 (the link inertia is then 10-90 % of D across the range), motor gear 0.5 N m per
unit instead of 200 (with 200 N m on ~2e-3 kg m^2 the arm would turn 1e5 rad/s^2) and MuJoCo's timestep 1 ms
with ``frame_skip = 20`` (still 50 Hz for the agent; Reacher's 10 ms steps are far too coarse for that
acceleration). Physics of ``MujocoReacher-v5`` is Reacher-v5's own: RK4 at 10 ms, ``frame_skip`` 2, so
the filter runs at 100 Hz there.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ..cbf.constraints import JointLimits, PositionLimits
from ..errors import InvalidParameterError
from .spec import MujocoSafetySpec

BOX = PositionLimits((-0.1, -0.1), (0.25, 0.1))
ELBOW_LIMIT = 2.5
VARIANTS = {
    "default": {},
    "low-armature": {"armature": 1e-3, "damping": 1e-3, "gear": 0.5, "timestep": 1e-3, "frame_skip": 20},
}


def reacher_limits(box: PositionLimits = BOX, elbow_limit: float = ELBOW_LIMIT):
    """(fingertip box, joint1 range) as the spec's constraints (joint0 unlimited)."""
    return (box, JointLimits((-math.inf, -float(elbow_limit)), (math.inf, float(elbow_limit))))


def make_reacher(variant: str = "default", scale_range=(0.1, 10.0), randomize: bool = True, box=BOX,
                 elbow_limit: float = ELBOW_LIMIT, armature=None, damping=None, gear=None, timestep=None,
                 frame_skip=None, **kwargs):
    """Gymnasium's ``ReacherEnv`` with the safety hook (see the module docstring); ``kwargs`` go to ReacherEnv.

    ``variant``: "default" (Reacher-v5 as shipped) or "low-armature"; ``armature``, ``damping`` (both
    joints), ``gear`` (N m per action unit), ``timestep`` (s) and ``frame_skip`` override it.
    """
    from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv

    if variant not in VARIANTS:
        raise InvalidParameterError(f"variant: got {variant!r}; expected one of {sorted(VARIANTS)}.")
    cfg = dict(VARIANTS[variant])
    for k, v in (("armature", armature), ("damping", damping), ("gear", gear), ("timestep", timestep),
                 ("frame_skip", frame_skip)):
        if v is not None:
            cfg[k] = v
    env = ReacherEnv(**kwargs)
    m = env.model
    arm = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ("joint0", "joint1")]
    dofs = [int(m.jnt_dofadr[j]) for j in arm]
    if "armature" in cfg:
        m.dof_armature[dofs] = float(cfg["armature"])
    if "damping" in cfg:
        m.dof_damping[dofs] = float(cfg["damping"])
    if "gear" in cfg:
        m.actuator_gear[:, 0] = float(cfg["gear"])
    if "timestep" in cfg or "frame_skip" in cfg:
        ts = float(cfg.get("timestep", m.opt.timestep))
        fs = int(cfg.get("frame_skip", env.frame_skip))
        if not (ts > 0 and fs >= 1):
            raise InvalidParameterError(f"timestep / frame_skip: got {ts!r}, {fs!r}; expected > 0 and >= 1.")
        m.opt.timestep = ts
        env.frame_skip = fs
        env.metadata = {**env.metadata, "render_fps": int(np.round(1.0 / env.dt))}
    mujoco.mj_setConst(m, mujoco.MjData(m))  # armature changes dof_invweight0 and friends
    MujocoSafetySpec.from_env(env, joints=["joint0", "joint1"], body="fingertip",
                              limits=reacher_limits(box, elbow_limit), scale_range=scale_range, axes=(0, 1),
                              randomize=randomize)
    return env


def make_reacher_low_armature(**kwargs):
    """``safe_energy_gym/MujocoReacherLowArmature-v5``: ``make_reacher(variant="low-armature", **kwargs)``."""
    kwargs.setdefault("variant", "low-armature")
    return make_reacher(**kwargs)


__all__ = ["BOX", "ELBOW_LIMIT", "VARIANTS", "make_reacher", "make_reacher_low_armature", "reacher_limits"]
