"""``MujocoSafetySpec.from_env``: the spec of a Gymnasium MuJoCo env's robot, with the per-physics-step hook."""

from __future__ import annotations

import numpy as np

from ..cbf.constraints import PositionLimits
from ..cbf.spec import SafetySpec
from ..errors import InvalidParameterError
from .hook import install_hook
from .robot import MujocoRobot


class MujocoSafetySpec(SafetySpec):
    """A :class:`~safe_energy_gym.cbf.spec.SafetySpec` whose model is a :class:`.MujocoRobot` (``spec.model``).

    Build it with :meth:`from_env`; ``EnergyCBFSafetyWrapper(env, spec=spec)`` then filters every physics step.
    """

    @classmethod
    def from_env(cls, env, joints, site=None, body=None, limits=None, scaled_bodies=None, scale_range=(0.1, 10.0),
                 axes=None, randomize: bool = True, workspace=None, actuators=None) -> MujocoSafetySpec:
        """Spec of ``env``'s robot and the hook on ``env.unwrapped`` (see :mod:`.hook`).

        joints: the robot's hinge / slide joint names (the order of q). site / body: the task point.
        limits: a constraint or a tuple of them (:class:`PositionLimits` on the task point's ``axes``,
          :class:`JointLimits` in the order of ``joints``, velocity limits). scaled_bodies: body-name groups,
          one unknown scale each (default: one per link). scale_range: (lo, hi) for every group, or one pair
          per group: the only thing the filter is told about the inertia. axes: task coordinates (default:
          (0, 1) for a 2-axis PositionLimits, else (0, 1, 2)). randomize: draw fresh scales every reset.
        tick_dt is the env's physics step (``model.opt.timestep``); u_max the actuators' limit.
        """
        base = env.unwrapped
        if not hasattr(base, "model") or not hasattr(base, "frame_skip"):
            raise InvalidParameterError(
                f"MujocoSafetySpec.from_env: got {type(base).__name__}; expected a Gymnasium MuJoCo env "
                "(gymnasium.envs.mujoco.MujocoEnv, e.g. gym.make('Reacher-v5')).")
        if limits is None:
            raise InvalidParameterError(
                "MujocoSafetySpec.from_env: got limits=None; expected a constraint or a tuple of them, e.g. "
                "(PositionLimits((-0.1, -0.1), (0.25, 0.1)), JointLimits((-inf, -2.5), (inf, 2.5))).")
        cons = limits if isinstance(limits, tuple) else (limits,)
        if axes is None:
            dims = {c.dim for c in (*cons, *((workspace,) if workspace is not None else ())) if isinstance(c, PositionLimits)}
            if len(dims) > 1:
                raise InvalidParameterError(f"MujocoSafetySpec.from_env: PositionLimits of dims {sorted(dims)}; pass axes=.")
            axes = (0, 1) if dims == {2} else ((0,) if dims == {1} else (0, 1, 2))
        old = getattr(base, "mujoco_hook", None)
        if old is not None and getattr(base, "torque_filter", None) is None:
            old.set_scales(np.ones(len(old.groups)))  # build the robot at nominal inertia
        robot = MujocoRobot(base.model, joints, site=site, body=body, scaled_bodies=scaled_bodies, axes=axes,
                            actuators=actuators)
        spec = cls(model=robot, constraint=limits, mass_range=scale_range, tick_dt=float(base.model.opt.timestep),
                   u_max=tuple(float(v) for v in robot.u_max), workspace=workspace)
        install_hook(env, spec, randomize=randomize)
        return spec


__all__ = ["MujocoSafetySpec"]
