"""Shared helpers of the MuJoCo tests: reference dynamics from scaled model copies, episodes."""

from __future__ import annotations

import importlib

import mujoco
import numpy as np
import pytest

from safe_energy_gym.mujoco import PolicyView, scale_model


def reference_dynamics(model, robot, scales, q, dq):
    """MuJoCo's own D (dense mass matrix) and b = qfrc_bias - qfrc_passive for the robot's dofs, on a copy of
    ``model`` whose body groups are scaled (mj_setConst) and whose other dofs rest at qpos0; constraints are
    disabled on the copy (they are outside the protocol), so its qacc is the unconstrained one."""
    import copy

    m = copy.deepcopy(model)
    scale_model(m, robot.groups, scales, np.array(model.body_mass), np.array(model.body_inertia))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)  # no limits / contacts in qacc checks
    d = mujoco.MjData(m)
    d.qpos[robot.qpos_adr] = q
    d.qvel[robot.dof_adr] = dq
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    if "MjData" in mujoco.mj_fullM.__doc__.split(",")[1]:
        mujoco.mj_fullM(m, d, M)
    else:  # pragma: no cover - MuJoCo 3.x
        mujoco.mj_fullM(m, M, d.qM)
    ix = np.ix_(robot.dof_adr, robot.dof_adr)
    return M[ix], (d.qfrc_bias - d.qfrc_passive)[robot.dof_adr], m, d


def model_dynamics(robot, scales, q, dq):
    D0, Ds = robot.inertia_basis(q)
    b0, bs = robot.bias_basis(q, dq)
    D = D0 + sum(s * Di for s, Di in zip(scales, Ds, strict=True))
    b = b0 + sum(s * bi for s, bi in zip(scales, bs, strict=True))
    return D, b


def run_episode(env, policy, seed: int, steps: int, scales=None, filtered: bool = True) -> dict:
    """One adversarial episode; totals of cost, violation ticks, uncertified and unmodelled ticks, h_min."""
    policy.reset(np.random.default_rng(seed))
    opts = {"scales": scales} if scales is not None else None
    env.reset(seed=seed, options=opts)
    view = PolicyView(env)
    out = {"cost": 0.0, "violation_ticks": 0, "uncertified_ticks": 0, "unmodelled_ticks": 0, "h_min": np.inf,
           "ticks": 0, "intervened": 0}
    for _ in range(steps):
        a = np.clip(policy(view), -1.0, 1.0).astype(np.float32)
        _, _, _, _, info = env.step(a)
        out["cost"] += info["cost"]
        out["violation_ticks"] += info["violation_ticks"]
        out["unmodelled_ticks"] += info["unmodelled_ticks"]
        out["h_min"] = min(out["h_min"], info["h_min"])
        out["ticks"] += env.unwrapped.frame_skip
        if filtered:
            out["uncertified_ticks"] += info["safety"]["uncertified_ticks"]
            out["intervened"] += info["safety"]["intervention_ticks"]
    return out


def _has_general_filter() -> bool:
    """Whether this tree has issue 10's general sampled-data filter (any model of the protocol)."""
    try:
        mod = importlib.import_module("safe_energy_gym.cbf.sampled")
    except ImportError:
        return False
    return hasattr(mod, "GeneralSampledFilter")


#: The filtered-episode tests need the general filter of issue 10 (the one formulation that takes any
#: robot of the protocol); without it, make_filter("sampled", spec) rejects a MujocoRobot by design.
needs_general_filter = pytest.mark.skipif(
    not _has_general_filter(),
    reason="issue 10's general sampled-data filter (cbf/sampled/general.py) is not in this tree yet")
