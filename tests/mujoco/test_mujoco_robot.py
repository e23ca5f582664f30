"""MujocoRobot implements the robot-model protocol exactly (to rounding) against MuJoCo's own dynamics."""

from __future__ import annotations

import copy

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from mj_helpers import model_dynamics, reference_dynamics

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models.protocol import check_model
from safe_energy_gym.mujoco import MujocoRobot

#: relative agreement with MuJoCo's own mass matrix / bias / acceleration (float64 rounding of two orders)
EXACT_RTOL = 1e-12

# A 3-D arm exercising what Reacher does not: a slide joint, a tilted gravity, offset and rotated inertia
# frames, a known (unscaled) body, armature, damping, springs, a welded child body and a site.
ARM3D = """
<mujoco>
  <option gravity="1.0 -2.0 -9.0" timestep="0.001" integrator="RK4"/>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <joint name="yaw" type="hinge" axis="0 0 1" armature="0.02" damping="0.3"/>
      <inertial pos="0.01 0.02 0.05" quat="0.9 0.1 0.2 0.3" mass="2.0" diaginertia="0.03 0.02 0.01"/>
      <body name="upper" pos="0 0 0.2">
        <joint name="pitch" type="hinge" axis="0 1 0" stiffness="1.5" springref="0.2" damping="0.1"/>
        <inertial pos="0.15 0 0.01" quat="0.7 0.0 0.7 0.1" mass="1.2" diaginertia="0.02 0.015 0.008"/>
        <body name="motor" pos="0.3 0 0">
          <inertial pos="0 0.02 0" mass="0.4" diaginertia="0.001 0.001 0.0005"/>
        </body>
        <body name="fore" pos="0.3 0 0">
          <joint name="reach" type="slide" axis="1 0 0.2" armature="0.05"/>
          <inertial pos="0.1 0.01 0" quat="1 0.2 0 0" mass="0.8" diaginertia="0.006 0.005 0.003"/>
          <body name="hand" pos="0.2 0 0">
            <joint name="wrist" type="hinge" axis="0.3 1 0"/>
            <inertial pos="0.03 0 0.01" mass="0.3" diaginertia="0.0004 0.0003 0.0002"/>
            <site name="tool" pos="0.08 0.01 -0.02"/>
          </body>
        </body>
      </body>
    </body>
    <body name="other" pos="1 1 0">
      <joint name="free_x" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="5" diaginertia="1 1 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="m_wrist" joint="wrist" gear="-3" ctrlrange="-1 2"/>
    <motor name="m_yaw" joint="yaw" gear="10" ctrlrange="-1 1"/>
    <motor name="m_pitch" joint="pitch" gear="8" ctrlrange="-1 1" forcerange="-0.5 0.5" forcelimited="true"/>
    <motor name="m_reach" joint="reach" gear="20" ctrlrange="-0.5 0.5"/>
  </actuator>
</mujoco>
"""
ARM3D_JOINTS = ["yaw", "pitch", "reach", "wrist"]
ARM3D_GROUPS = [["upper", "motor"], ["fore"], ["hand"]]  # "base" is the known body


def _arm3d():
    m = mujoco.MjModel.from_xml_string(ARM3D)
    return m, MujocoRobot(m, ARM3D_JOINTS, site="tool", scaled_bodies=ARM3D_GROUPS)


def _reacher(env_id="safe_energy_gym/MujocoReacher-v5"):
    env = gym.make(env_id)
    return copy.deepcopy(env.unwrapped.model), env.unwrapped.safety_spec.model


def _pusher():
    env = gym.make("Pusher-v5")
    m = env.unwrapped.model
    joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(7)]
    return copy.deepcopy(m), MujocoRobot(m, joints, body="tips_arm")


def _mujoco_arm():
    env = gym.make("safe_energy_gym/MujocoArmReach-v0")
    return copy.deepcopy(env.unwrapped.model), env.unwrapped.safety_spec.model


ROBOTS = {"arm3d": _arm3d, "reacher": _reacher,
          "reacher-low-armature": lambda: _reacher("safe_energy_gym/MujocoReacherLowArmature-v5"),
          "pusher": _pusher, "mujoco-arm": _mujoco_arm}


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_basis_matches_mujoco_mass_matrix_and_bias_at_random_states_and_scales(name):
    model, robot = ROBOTS[name]()
    check_model(robot)
    rng = np.random.default_rng(7)
    for _ in range(6):
        q = rng.uniform(-1.5, 1.5, robot.n)
        dq = rng.uniform(-4.0, 4.0, robot.n)
        s = np.exp(rng.uniform(np.log(0.1), np.log(10.0), robot.n_params))
        D_ref, b_ref, m, d = reference_dynamics(model, robot, s, q, dq)
        D, b = model_dynamics(robot, s, q, dq)
        assert np.abs(D - D_ref).max() <= EXACT_RTOL * np.abs(D_ref).max()
        assert np.abs(b - b_ref).max() <= EXACT_RTOL * max(np.abs(b_ref).max(), 1e-12)
        # and the acceleration MuJoCo integrates, for a torque through the actuators
        u = rng.uniform(-1.0, 1.0, robot.n) * robot.u_max
        d.ctrl[robot.actuator_ids] = robot.torque_to_ctrl(u)
        mujoco.mj_forward(m, d)
        qdd = np.linalg.solve(D, u - b)
        assert np.allclose(d.qacc[robot.dof_adr], qdd, rtol=1e-9, atol=1e-9 * np.abs(qdd).max())


@pytest.mark.parametrize("name", ["arm3d", "reacher", "pusher"])
def test_task_point_jacobian_and_jdot_qdot_match_mujoco_and_finite_differences(name):
    model, robot = ROBOTS[name]()
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(4):
        q = rng.uniform(-1.2, 1.2, robot.n)
        dq = rng.uniform(-2.0, 2.0, robot.n)
        p, J, jd = robot.task_point(q), robot.task_jacobian(q), robot.task_jdot_qdot(q, dq)
        # J: central differences of the task point
        Jfd = np.stack([(robot.task_point(q + eps * e) - robot.task_point(q - eps * e)) / (2 * eps)
                        for e in np.eye(robot.n)], axis=1)
        assert np.allclose(J, Jfd, rtol=1e-6, atol=1e-7)
        # J_dot qd = d/dt (J(q(t))) qd at t = 0 along q(t) = q + t dq
        jdfd = (robot.task_jacobian(q + eps * dq) - robot.task_jacobian(q - eps * dq)) @ dq / (2 * eps)
        assert np.allclose(jd, jdfd, rtol=1e-6, atol=1e-7)
        # the point is MuJoCo's own site / body position
        _, _, _m, d = reference_dynamics(model, robot, np.ones(robot.n_params), q, dq)
        ref = d.site_xpos[robot.site_id] if robot.site_id is not None else d.xpos[robot.point_body]
        assert np.allclose(p, ref[list(robot.axes)], atol=1e-14)


def test_joint_order_signs_and_torque_limits_come_from_mujoco_addresses():
    m, robot = _arm3d()
    assert robot.joint_names == tuple(ARM3D_JOINTS)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in robot.actuator_ids]
    assert names == ["m_yaw", "m_pitch", "m_reach", "m_wrist"]
    assert robot.torque_per_unit.tolist() == [10.0, 8.0, 20.0, -3.0]
    # symmetric limit inside ctrlrange and forcerange (actuator force, before the gear): yaw 10,
    # pitch 8 * min(1, 0.5), reach 20 * 0.5, wrist 3 * min(1, 2)
    assert robot.u_max.tolist() == [10.0, 4.0, 10.0, 3.0]
    assert robot.known_bodies == (m.body("base").id,)
    # reversed joint order: the basis is the permuted one
    rev = MujocoRobot(m, ARM3D_JOINTS[::-1], site="tool", scaled_bodies=ARM3D_GROUPS)
    q = np.array([0.3, -0.4, 0.05, 0.9])
    D0, Ds = robot.inertia_basis(q)
    R0, Rs = rev.inertia_basis(q[::-1])
    P = np.eye(4)[::-1]
    assert np.allclose(P @ D0 @ P, R0, atol=1e-15)
    assert all(np.allclose(P @ a @ P, b, atol=1e-15) for a, b in zip(Ds, Rs, strict=True))


def test_default_groups_are_one_scale_per_link():
    m = mujoco.MjModel.from_xml_string(ARM3D)
    robot = MujocoRobot(m, ARM3D_JOINTS, site="tool")
    assert robot.group_names == (("base",), ("upper", "motor"), ("fore",), ("hand",))


def test_robot_holds_its_own_copy_of_the_model():
    m, robot = _arm3d()
    q, dq = np.array([0.1, 0.2, 0.0, -0.3]), np.array([1.0, -1.0, 0.5, 2.0])
    before = model_dynamics(robot, np.ones(3), q, dq)
    m.body_mass[:] *= 7.0
    m.body_inertia[:] *= 7.0
    robot2_q = q + 1e-3  # a new state (no cache)
    robot.inertia_basis(robot2_q)
    after = model_dynamics(robot, np.ones(3), q, dq)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])


@pytest.mark.parametrize("xml_patch, match", [
    (("<motor name=\"m_yaw\" joint=\"yaw\" gear=\"10\"", "<position name=\"m_yaw\" joint=\"yaw\" kp=\"10\""),
     "activation dynamics, a non-fixed gain or a bias"),
    (("<option ", "<option density=\"1.2\" "), "fluid forces"),
])
def test_model_features_outside_the_protocol_are_rejected(xml_patch, match):
    m = mujoco.MjModel.from_xml_string(ARM3D.replace(*xml_patch))
    with pytest.raises(InvalidParameterError, match=match):
        MujocoRobot(m, ARM3D_JOINTS, site="tool", scaled_bodies=ARM3D_GROUPS)


def test_a_chain_with_an_unlisted_joint_is_rejected_naming_it():
    m = mujoco.MjModel.from_xml_string(ARM3D)
    with pytest.raises(InvalidParameterError, match="reach"):
        MujocoRobot(m, ["yaw", "pitch", "wrist"], site="tool")
    with pytest.raises(InvalidParameterError, match="exactly one task point"):
        MujocoRobot(m, ARM3D_JOINTS)
    with pytest.raises(InvalidParameterError, match="not moved by joints"):
        MujocoRobot(m, ARM3D_JOINTS, site="tool", scaled_bodies=[["other"]])


def test_mujoco_robot_of_the_mjcf_arm_equals_the_hand_written_two_link_arm():
    """No hand-written kinematics: the protocol read off the MJCF arm is the bundled TwoLinkArm's, term by term
    (to the 1e-12 kg m^2 rotational inertia MuJoCo requires per body)."""
    from safe_energy_gym.models.arm import TwoLinkArm

    _, robot = _mujoco_arm()
    arm = TwoLinkArm(length=1.0, g=9.81)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dq = rng.uniform(0.2, 3.0, 2), rng.uniform(-3.0, 3.0, 2)
        (D0, Ds), (A0, As) = robot.inertia_basis(q), arm.inertia_basis(q)
        (b0, bs), (B0, Bs) = robot.bias_basis(q, dq), arm.bias_basis(q, dq)
        assert np.allclose(D0, A0, atol=1e-11) and np.allclose(Ds, As, atol=1e-11)
        assert np.allclose(b0, B0, atol=1e-11) and np.allclose(bs, Bs, atol=1e-11)
        assert np.allclose(robot.task_point(q), arm.task_point(q), atol=1e-14)
        assert np.allclose(robot.task_jacobian(q), arm.task_jacobian(q), atol=1e-14)
        assert np.allclose(robot.task_jdot_qdot(q, dq), arm.task_jdot_qdot(q, dq), atol=1e-12)


@pytest.mark.parametrize("name", ["arm3d", "reacher", "mujoco-arm"])
def test_potential_basis_is_the_potential_of_the_gravity_and_spring_terms(name):
    """The general filter identifies the scales from energy balance with ``potential_basis``: each V_i must be
    the potential whose gradient is group i's bias at rest, and V0's the known part's (springs included)."""
    _, robot = ROBOTS[name]()
    rng = np.random.default_rng(9)
    eps = 1e-6
    zero = np.zeros(robot.n)
    for _ in range(5):
        q = rng.uniform(-1.2, 1.2, robot.n)
        b0, bs = robot.bias_basis(q, zero)
        grads = []
        for e in np.eye(robot.n):
            (Vp0, Vps), (Vm0, Vms) = robot.potential_basis(q + eps * e), robot.potential_basis(q - eps * e)
            grads.append((np.array([Vp0, *Vps]) - np.array([Vm0, *Vms])) / (2 * eps))
        G = np.array(grads).T  # (1 + p, n)
        assert np.allclose(G[0], b0, rtol=1e-6, atol=1e-7)
        for Gi, bi in zip(G[1:], bs, strict=True):
            assert np.allclose(Gi, bi, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("name", ["arm3d", "reacher"])
def test_tick_terms_equal_the_protocol_methods_at_random_states(name):
    _, robot = ROBOTS[name]()
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(-1.2, 1.2, robot.n)
        dq = rng.uniform(-3.0, 3.0, robot.n)
        D0, Ds, b0, bs, p, J, jd = robot.tick_terms(q, dq)
        robot2 = ROBOTS[name]()[1]  # a fresh robot: no cache shared with the first call
        rD0, rDs = robot2.inertia_basis(q)
        rb0, rbs = robot2.bias_basis(q, dq)
        ref = (rD0, np.array(rDs), rb0, np.array(rbs), robot2.task_point(q), robot2.task_jacobian(q),
               robot2.task_jdot_qdot(q, dq))
        for got, want in zip((D0, Ds, b0, bs, p, J, jd), ref, strict=True):
            assert got.shape == np.shape(want)
            assert np.array_equal(got, want)
        D0[0, 0] += 1.0  # fresh arrays: changing them leaves the robot's cache alone
        assert robot.inertia_basis(q)[0][0, 0] == rD0[0, 0]
