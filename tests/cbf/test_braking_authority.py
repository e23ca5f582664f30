"""The certified braking authority (cbf/sampled/authority.py): a rigorous lower bound, tried against sampling.

Small configurations keep the branch and bound fast: the paper arm (u_max 1000 N m, masses 0.1-10 kg per
link, the full scale box with its corners) in a 0.1 m task box around (0, 1.2) m.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from safe_energy_gym.cbf.constraints import JointLimits, PositionLimits
from safe_energy_gym.cbf.sampled import authority as A
from safe_energy_gym.cbf.spec import SafetySpec
from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models.arm import TwoLinkArm
from safe_energy_gym.models.chain import PlanarChain
from safe_energy_gym.models.protocol import bias, inertia

#: tolerances in one place: float slack of a sampled comparison (m/s^2), and the stated non-vacuity factor
TOL = 1e-6
FACTOR = 8.0
#: the rate verified on the small arm configuration (m/s^2); its sampled minimum is about 60 m/s^2
A_VERIFY = 10.0
#: the branch and bound's budget in boxes (deterministic; the time limit is only a safety net, never reached)
MAX_BOXES = 4000
BIG_TIME = 600.0
SCALE_LO, SCALE_HI = np.array([0.1, 0.1]), np.array([10.0, 10.0])
U_ARM = (1000.0, 1000.0)


def _arm_faces(half: float = 0.05):
    """The arm in a task box of side 2 half (m) centred at (0, 1.2) m: (model, position faces)."""
    spec = SafetySpec(TwoLinkArm(), PositionLimits((-half, 1.2 - half), (half, 1.2 + half)), mass_range=(0.1, 10.0),
                      tick_dt=1e-3, u_max=U_ARM)
    return spec.model, A.position_faces(spec)


def _scales(p: int = 2):
    """Corner scales, a log grid and seeded random scales of the box."""
    g = np.geomspace(0.1, 10.0, 4)
    rng = np.random.default_rng(7)
    rand = np.exp(rng.uniform(np.log(0.1), np.log(10.0), (12, p)))
    return np.vstack([np.array(list(itertools.product(g, repeat=p))), rand])


@pytest.fixture(scope="module")
def arm_result():
    """Single faces verified at A_VERIFY; the pairs: a box corner (x upper + y upper) and opposite faces."""
    model, faces = _arm_faces()
    a_b, rep = A.certified_braking_authority(model, faces, U_ARM, SCALE_LO, SCALE_HI, a_reg=A_VERIFY,
                                             pairs=[(0, 2), (0, 1)], pair_distance=0.03, time_limit=BIG_TIME, max_boxes=MAX_BOXES)
    return model, faces, a_b, rep


def _speed(model, face, q, dq) -> float:
    """Speed toward a task face, m/s."""
    _, k, _j, sg, _bound = face
    return sg * float(np.asarray(model.task_jacobian(q))[k] @ dq)


def _barrier(model, face, q, dq, a_b: float, eps_d: float = 1e-4) -> float:
    """h_s = d - eps_d - v_+^2 / (2 a_b) of a task face at (q, dq)."""
    _, k, _j, sg, bound = face
    d = sg * (bound - float(model.task_point(q)[k]))
    return d - eps_d - max(_speed(model, face, q, dq), 0.0) ** 2 / (2.0 * a_b)


def _face_decel(model, face, u, q, dq, s) -> float:
    """-L(u, s; x) for one face, from the protocol functions (float)."""
    _, k, j, sg, _ = face
    qdd = np.linalg.solve(inertia(model, q, s), np.asarray(u, dtype=float) - bias(model, q, dq, s))
    if k is None:
        return -sg * qdd[j]
    J = np.asarray(model.task_jacobian(q))
    return -sg * (float(J[k] @ qdd) + float(model.task_jdot_qdot(q, dq)[k]))


def test_certified_bound_is_below_the_sampled_deceleration_at_states_of_the_region(arm_result):
    model, faces, a_b, rep = arm_result
    assert rep["status"] == "certified" and a_b > 0.0
    step = rep["single_faces"]["steps"][-1]
    q, dq = A.sample_region(model, faces, step["target"], 25, seed=3)
    assert q.shape[0] == 25
    for f, bound in zip(faces, step["per_face"], strict=True):
        sampled = A.sampled_braking_authority(model, [f], U_ARM, q, dq, _scales())
        assert bound <= sampled.min() + TOL, (A._face_name(f), bound, sampled.min())


def test_certified_bound_is_not_vacuous_on_the_arm(arm_result):
    model, faces, a_b, _rep = arm_result
    q, dq = A.sample_region(model, faces, a_b, 20, seed=4)
    sampled = min(A.sampled_braking_authority(model, [f], U_ARM, q, dq, _scales()).min() for f in faces)
    assert 0.0 < a_b <= sampled
    assert a_b >= sampled / FACTOR, (a_b, sampled)


def test_pair_bound_is_below_the_sampled_deceleration_of_one_torque_for_both(arm_result):
    model, faces, a_b, rep = arm_result
    corner = f"{A._face_name(faces[0])} + {A._face_name(faces[2])}"  # x upper + y upper: a box corner
    st = rep["pairs"][corner]
    assert st["verified"] and not st["empty"]
    opposite = f"{A._face_name(faces[0])} + {A._face_name(faces[1])}"
    assert rep["pairs"][opposite]["empty"]  # both x faces approached at once: impossible
    q, dq = A.sample_region(model, faces, a_b, 100, seed=5)
    near = [i for i in range(q.shape[0]) if all(_barrier(model, f, q[i], dq[i], a_b) <= 0.03 for f in (faces[0], faces[2]))
            and all(_speed(model, f, q[i], dq[i]) > 0.0 for f in (faces[0], faces[2]))]
    assert len(near) >= 5
    sampled = A.sampled_braking_authority(model, [faces[0], faces[2]], U_ARM, q[near], dq[near], _scales())
    assert st["bound"] <= sampled.min() + TOL


@pytest.mark.parametrize("form", ["centred", "interval"])
def test_box_enclosure_is_below_the_deceleration_at_sampled_points_of_the_box(form):
    model, faces = _arm_faces()
    cls = A._CentredEvaluator if form == "centred" else A._Evaluator
    ev = cls(model, U_ARM, SCALE_LO, SCALE_HI, 4)
    rng = np.random.default_rng(11)
    q, dq = A.sample_region(model, faces, 2.0, 6, seed=6)
    rq, rd = 0.01, 0.3
    bx = A._Boxes(model, q - rq, q + rq, dq - rd, dq + rd)
    vals = ev.decelerations(bx, faces)  # (F, C, N)
    checked = 0
    for b in range(q.shape[0]):
        cands = ev.last_candidates[b]
        for fi, f in enumerate(faces):
            for ci in np.flatnonzero(np.isfinite(vals[fi, :, b])):
                bound = vals[fi, ci, b]
                for _ in range(8):
                    x = q[b] + rng.uniform(-rq, rq, 2)
                    v = dq[b] + rng.uniform(-rd, rd, 2)
                    s = _scales()[rng.integers(0, 28)]
                    assert _face_decel(model, f, cands[ci], x, v, s) >= bound - TOL
                    checked += 1
    assert checked > 50


def test_too_little_torque_against_gravity_is_reported_as_no_braking_authority():
    model, faces = _arm_faces(half=0.4)  # the ArmReach-v0 box: 5 N m against about 100 N m of gravity at 10 kg
    a_b, rep = A.certified_braking_authority(model, faces, (5.0, 5.0), [9.0, 9.0], [10.0, 10.0], pairs="none",
                                             time_limit=BIG_TIME, max_boxes=MAX_BOXES)
    assert a_b <= 0.0
    assert rep["status"] == "no braking authority"


def test_verifying_a_rate_above_the_authority_fails_and_below_it_succeeds(arm_result):
    model, faces, a_b, _rep = arm_result
    ok, rep_ok = A.certified_braking_authority(model, faces, U_ARM, SCALE_LO, SCALE_HI, a_reg=0.5 * a_b, pairs="none",
                                               time_limit=BIG_TIME, max_boxes=MAX_BOXES)
    assert ok == 0.5 * a_b and rep_ok["status"] == "certified"
    q, dq = A.sample_region(model, faces, 1.0, 20, seed=8)
    sampled = min(A.sampled_braking_authority(model, [f], U_ARM, q, dq, _scales()).min() for f in faces)
    bad, rep_bad = A.certified_braking_authority(model, faces, U_ARM, SCALE_LO, SCALE_HI, a_reg=4.0 * sampled,
                                                 pairs="none", time_limit=BIG_TIME, max_boxes=MAX_BOXES)
    assert bad < 4.0 * sampled and rep_bad["status"] != "certified"


def test_joint_limit_faces_of_a_chain_get_a_certified_bound_below_sampling():
    """Joint faces only (c = e_j, c0 = 0), rods with armature: 100 rad/s^2 verified (sampled: about 400)."""
    chain = PlanarChain((0.5, 0.4), link="rod", armature=0.01)
    spec = SafetySpec(chain, JointLimits((0.9, -1.6), (1.1, -1.4)), mass_range=(0.5, 2.0), tick_dt=1e-3,
                      u_max=(200.0, 100.0))
    faces = A.position_faces(spec)
    a_b, rep = A.certified_braking_authority(chain, faces, spec.u_max, [0.5, 0.5], [2.0, 2.0], a_reg=100.0,
                                             pairs="none", time_limit=BIG_TIME, max_boxes=MAX_BOXES)
    assert rep["status"] == "certified" and a_b > 0.0
    q, dq = A.sample_region(chain, faces, a_b, 25, seed=9)
    g = np.geomspace(0.5, 2.0, 3)
    scales = np.array(list(itertools.product(g, repeat=2)))
    for f, bound in zip(faces, rep["single_faces"]["steps"][-1]["per_face"], strict=True):
        assert bound <= A.sampled_braking_authority(chain, [f], spec.u_max, q, dq, scales).min() + TOL


def test_unbounded_joint_speeds_and_models_without_enclosures_are_rejected():
    chain = PlanarChain((0.5, 0.4, 0.3))
    spec = SafetySpec(chain, PositionLimits((-0.3, 0.3), (0.3, 0.9)), mass_range=(0.1, 10.0), tick_dt=1e-3,
                      u_max=(400.0, 200.0, 80.0))
    with pytest.raises(InvalidParameterError, match="JointLimits"):
        A.certified_braking_authority_for_spec(spec)

    class NoEnclose:
        n, n_params = 2, 2

        def __getattr__(self, name):
            return getattr(TwoLinkArm(), name) if name != "enclose" else None

    with pytest.raises(InvalidParameterError, match="enclose"):
        A.certified_braking_authority(NoEnclose(), A.position_faces(_arm_spec()), U_ARM, SCALE_LO, SCALE_HI)


def _arm_spec():
    return SafetySpec(TwoLinkArm(), PositionLimits((-0.05, 1.15), (0.05, 1.25)), mass_range=(0.1, 10.0),
                      tick_dt=1e-3, u_max=U_ARM)


def test_cached_result_is_returned_for_the_same_configuration(tmp_path):
    spec = SafetySpec(TwoLinkArm(), PositionLimits((-0.4, 0.8), (0.4, 1.6)), mass_range=(9.0, 10.0),
                      tick_dt=1e-3, u_max=(5.0, 5.0))
    a1, r1 = A.certified_braking_authority_for_spec(spec, cache_dir=tmp_path, pairs="none", time_limit=BIG_TIME, max_boxes=MAX_BOXES)
    a2, r2 = A.certified_braking_authority_for_spec(spec, cache_dir=tmp_path, pairs="none", time_limit=BIG_TIME, max_boxes=MAX_BOXES)
    assert not r1["cached"] and r2["cached"] and a1 == a2 and r2["status"] == r1["status"]
    _a3, r3 = A.certified_braking_authority_for_spec(spec, cache_dir=tmp_path, pairs="none", time_limit=BIG_TIME, max_boxes=MAX_BOXES + 1)
    assert not r3["cached"]


def _arm_reach_filter(constraint="position", **kw):
    import gymnasium as gym

    import safe_energy_gym  # noqa: F401  (registers the ids)

    env = gym.make("safe_energy_gym/SafeArmReach-v0", constraint=constraint, **kw)
    while not hasattr(env, "filter"):
        env = env.env
    return env.filter


def test_arm_default_filter_reports_its_shipped_single_face_certificate_and_the_unproven_pairs():
    from safe_energy_gym.cbf.sampled.authority import shipped_certificate

    for constraint in ("position", "velocity"):
        f = _arm_reach_filter(constraint)
        cert = shipped_certificate(f.spec, f.a_b)
        assert cert is not None and cert["status"] == "certified" and cert["a_b"] == f.a_b == 3.0
        statement = f.guarantee["braking_authority"]
        assert statement["single_faces"].startswith("certified")
        assert statement["pairs"].startswith("not proven")
        assert f.guarantee["certified_config"] is False


def test_a_configuration_without_a_shipped_certificate_says_not_checked():
    from safe_energy_gym.cbf.sampled.authority import shipped_certificate

    f = _arm_reach_filter("position", u_max=500.0)
    assert shipped_certificate(f.spec, f.a_b) is None
    assert f.guarantee["braking_authority"]["single_faces"].startswith("not checked")


def test_shipped_certificate_is_reproduced_by_a_fresh_branch_and_bound(tmp_path):
    """The shipped file is what the computation gives (a budget in boxes: the same under any load)."""
    from safe_energy_gym.cbf.sampled.authority import (
        SHIPPED_SETTINGS,
        certified_braking_authority_for_spec,
        shipped_certificate,
    )

    f = _arm_reach_filter("position")
    shipped = shipped_certificate(f.spec, f.a_b)
    a, rep = certified_braking_authority_for_spec(f.spec, cache_dir=tmp_path, a_reg=f.a_b, **SHIPPED_SETTINGS)
    assert not rep["cached"]
    assert a == shipped["a_b"] and rep["status"] == shipped["status"]
    got = rep["single_faces"]["steps"][-1]["per_face"]
    want = shipped["single_faces"]["steps"][-1]["per_face"]
    assert np.allclose(got, want, rtol=1e-9)
