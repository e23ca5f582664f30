"""The general sampled-data filter (cbf/sampled/general.py): settings, torque box, guarantee report,
no access to the true masses, a user's own model used as given, and certified-flag honesty by
fine-step simulation at the corner scales."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from safe_energy_gym.cbf import PositionLimits, SafetySpec
from safe_energy_gym.cbf.constraints import JointLimits, JointVelocityLimits
from safe_energy_gym.cbf.sampled import GeneralSampledFilter, sampled_filter_class
from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models import PlanarChain, TwoLinkArm
from safe_energy_gym.models.protocol import forward_dynamics

CHAIN = PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.01)
JL = JointLimits((0.2, -2.6, -2.6), (2.9, -0.2, -0.2))
BOX = PositionLimits((-0.36, 0.3), (0.36, 0.9))
U3 = (400.0, 200.0, 80.0)


def chain_spec(constraint=(JL, BOX), mass_range=(0.1, 10.0), model=CHAIN):
    return SafetySpec(model, constraint, mass_range, 1e-3, U3)


@pytest.fixture(scope="module")
def chain_filter():
    return GeneralSampledFilter(chain_spec(), brake_samples=16)


def _inside_states(rng, f, N, speed=1.0):
    out = []
    while len(out) < N:
        q = rng.uniform(JL.lower, JL.upper)
        p = CHAIN.task_point(q)
        if not all(a < x < b for a, x, b in zip(BOX.lower, p, BOX.upper, strict=True)):
            continue
        dq = rng.normal(size=3)
        dq *= rng.uniform(0, speed) / np.linalg.norm(dq)
        out.append((q, dq))
    return out


@pytest.mark.parametrize("kw", [{"kappa": 0.0}, {"lam": 1.5}, {"h_smooth": -1.0}, {"eps_d": float("nan")},
                                {"a_b": -3.0}, {"splits": 0}, {"margins": "magic"}, {"kd": float("inf")},
                                {"brake_samples": 2}, {"backend": "cvx"}])
def test_every_numeric_setting_is_validated(kw):
    with pytest.raises(InvalidParameterError, match="got"):
        GeneralSampledFilter(chain_spec(), brake_samples=kw.pop("brake_samples", 8), **kw)


def test_default_dispatch_pendulum_fast_path_arm_legacy_chain_general():
    from safe_energy_gym.cbf.sampled_arm import SampledArmFilter

    arm = SafetySpec(TwoLinkArm(), PositionLimits((-0.4, 0.8), (0.4, 1.6)), (0.1, 10.0), 1e-3, (1e3, 1e3))
    assert sampled_filter_class(arm) is SampledArmFilter
    assert sampled_filter_class(arm, arm="general") is GeneralSampledFilter
    assert sampled_filter_class(chain_spec()) is GeneralSampledFilter


def test_torques_are_finite_and_inside_the_actuator_box_for_any_state(chain_filter):
    rng = np.random.default_rng(21)
    f = chain_filter
    for _ in range(40):
        f.reset()
        q, dq = rng.uniform(-4, 4, 3), rng.normal(0, 20, 3)  # inside or far outside the set
        u = f.filter_tick(q.tolist(), dq.tolist(), rng.uniform(-1e4, 1e4, 3).tolist())
        assert all(math.isfinite(v) for v in u)
        assert all(abs(v) <= um * (1 + 1e-12) for v, um in zip(u, U3, strict=True))


def test_guarantee_reports_each_condition_and_is_not_certified_when_a_step_is_unproven(chain_filter):
    g = chain_filter.guarantee
    assert set(g["conditions"]) >= {"worst_case_over_scales", "within_tick_drift", "identification",
                                    "braking_authority", "recursive_feasibility"}
    assert all(set(c) == {"holds", "why"} for c in g["conditions"].values())
    assert g["conditions"]["worst_case_over_scales"]["holds"]
    assert g["certified_config"] is False and "not proven" in g["reason"]
    assert g["a_b"] == chain_filter.a_b > 0


def test_filter_never_holds_the_true_masses_same_history_same_torque():
    """Two episodes with different true masses but the same measured history get the same torques."""
    f1, f2 = (GeneralSampledFilter(chain_spec(), brake_samples=8) for _ in range(2))
    rng = np.random.default_rng(22)
    states = _inside_states(rng, f1, 10)
    for (q, dq) in states:
        u = rng.uniform(-100, 100, 3).tolist()
        assert f1.filter_tick(q.tolist(), dq.tolist(), u) == f2.filter_tick(q.tolist(), dq.tolist(), u)
    assert not [k for k in vars(f1) if "mass" in k.lower()]


# ---------------------------------------------------------------------- a user's own model
class RelativeArm:
    """A user's 2-link arm: relative joint angles from the vertical, uniform rods, armature; scales: the two
    rod masses. Written from scratch here (not PlanarChain): the filter must follow it."""

    n = 2
    n_params = 2

    def __init__(self, l1=0.6, l2=0.45, armature=0.02, g=9.81):
        self.l1, self.l2, self.A, self.g = l1, l2, armature, g

    def _kin(self, q):
        a1, a2 = q[0], q[0] + q[1]
        s1, c1, s2, c2 = math.sin(a1), math.cos(a1), math.sin(a2), math.cos(a2)
        return s1, c1, s2, c2

    def task_point(self, q):
        s1, c1, s2, c2 = self._kin(q)
        return np.array([self.l1 * s1 + self.l2 * s2, self.l1 * c1 + self.l2 * c2])

    def task_jacobian(self, q):
        s1, c1, s2, c2 = self._kin(q)
        return np.array([[self.l1 * c1 + self.l2 * c2, self.l2 * c2], [-self.l1 * s1 - self.l2 * s2, -self.l2 * s2]])

    def task_jdot_qdot(self, q, dq):
        s1, c1, s2, c2 = self._kin(q)
        w1, w2 = dq[0], dq[0] + dq[1]
        return np.array([-self.l1 * s1 * w1 * w1 - self.l2 * s2 * w2 * w2, -self.l1 * c1 * w1 * w1 - self.l2 * c2 * w2 * w2])

    def inertia_basis(self, q):
        l1, l2 = self.l1, self.l2
        c = math.cos(q[1])
        D1 = np.array([[l1 * l1 / 3, 0.0], [0.0, 0.0]])
        m11 = l1 * l1 + l2 * l2 / 3 + l1 * l2 * c
        m12 = l2 * l2 / 3 + l1 * l2 * c / 2
        D2 = np.array([[m11, m12], [m12, l2 * l2 / 3]])
        return np.eye(2) * self.A, [D1, D2]

    def bias_basis(self, q, dq):
        l1, l2, g = self.l1, self.l2, self.g
        s1, _, s2, _ = self._kin(q)
        h = l1 * l2 * math.sin(q[1]) / 2
        w1, w2 = dq
        b1 = np.array([-g * l1 / 2 * s1, 0.0])
        b2 = np.array([-h * (2 * w1 * w2 + w2 * w2) - g * (l1 * s1 + l2 / 2 * s2), h * w1 * w1 - g * l2 / 2 * s2])
        return np.zeros(2), [b1, b2]

    def potential_basis(self, q):
        _, c1, _, c2 = self._kin(q)
        return 0.0, [self.g * self.l1 / 2 * c1, self.g * (self.l1 * c1 + self.l2 / 2 * c2)]


USER_BOX = PositionLimits((-0.5, 0.45), (0.5, 1.0))


def _user_spec(model):
    return SafetySpec(model, (JointLimits((-1.5, 0.1), (1.5, 2.8)), USER_BOX), (0.2, 5.0), 1e-3, (150.0, 60.0))


def test_user_model_dynamics_are_consistent_lagrange():
    m = RelativeArm()
    rng = np.random.default_rng(23)
    ms = (1.3, 0.7)
    for _ in range(10):
        q, dq = rng.uniform(-2, 2, 2), rng.normal(0, 2, 2)

        def T(x, dq=dq):
            D0, Ds = m.inertia_basis(x)
            return 0.5 * dq @ (D0 + ms[0] * Ds[0] + ms[1] * Ds[1]) @ dq

        def V(x):
            _, Vs = m.potential_basis(x)
            return ms[0] * Vs[0] + ms[1] * Vs[1]

        e = 1e-6
        D = lambda x: m.inertia_basis(x)[0] + ms[0] * m.inertia_basis(x)[1][0] + ms[1] * m.inertia_basis(x)[1][1]  # noqa: E731
        Ddot = sum(dq[i] * (D(q + e * v) - D(q - e * v)) / (2 * e) for i, v in enumerate(np.eye(2)))
        dT = np.array([(T(q + e * v) - T(q - e * v)) / (2 * e) for v in np.eye(2)])
        dV = np.array([(V(q + e * v) - V(q - e * v)) / (2 * e) for v in np.eye(2)])
        _b0, bs = m.bias_basis(q, dq)
        assert np.allclose(ms[0] * bs[0] + ms[1] * bs[1], Ddot @ dq - dT + dV, atol=1e-6)


def test_a_user_model_is_used_exactly_as_given_and_its_decisions_follow_it():
    """The filter calls only the user's methods (a spy counts them); a model with a heavier link gets other
    torques; certified ticks keep the user's own dynamics safe (fine-step simulation at corner scales)."""
    calls = {"inertia_basis": 0, "bias_basis": 0}

    class Spy(RelativeArm):
        def inertia_basis(self, q):
            calls["inertia_basis"] += 1
            return super().inertia_basis(q)

        def bias_basis(self, q, dq):
            calls["bias_basis"] += 1
            return super().bias_basis(q, dq)

    user = Spy()
    f = GeneralSampledFilter(_user_spec(user), brake_samples=16)
    assert f.guarantee["conditions"]["within_tick_drift"]["holds"] is False  # estimated margins
    other = GeneralSampledFilter(_user_spec(RelativeArm(l1=0.6, l2=0.45, armature=0.2)), brake_samples=16)
    rng = np.random.default_rng(24)
    differ = 0
    for _ in range(60):
        q = np.array([rng.uniform(-0.6, 0.6), rng.uniform(0.6, 2.2)])
        p = user.task_point(q)
        if not all(a < x < b for a, x, b in zip(USER_BOX.lower, p, USER_BOX.upper, strict=True)):
            continue
        dq = rng.normal(0, 1.5, 2)
        u_ref = rng.uniform(-150, 150, 2).tolist()
        f.reset()
        other.reset()
        u = f.filter_tick(q.tolist(), dq.tolist(), u_ref)
        differ += not np.allclose(u, other.filter_tick(q.tolist(), dq.tolist(), u_ref))
        # a certified tick, simulated with the user's own model at the corner scales, keeps d > 0
        for s in itertools.product((0.2, 5.0), repeat=2):
            d_min, _ = _fine_tick(user, q, dq, np.array(u), s, 1e-3, USER_BOX)
            assert d_min > 0.0
    assert calls["inertia_basis"] > 0 and calls["bias_basis"] > 0
    assert differ > 0


def _fine_tick(model, q, dq, u, s, dt, box, n=50):
    """One zero-order-hold tick with RK4 at dt/n; returns (min task-box face distance, end state)."""
    x = np.concatenate([q, dq])
    k = model.n
    h = dt / n

    def fn(x):
        return np.concatenate([x[k:], forward_dynamics(model, x[:k], x[k:], u, s)])

    d_min = math.inf
    for _ in range(n):
        k1 = fn(x)
        k2 = fn(x + h / 2 * k1)
        k3 = fn(x + h / 2 * k2)
        k4 = fn(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        p = model.task_point(x[:k])
        d_min = min(d_min, *(min(b - v, v - a) for a, v, b in zip(box.lower, p, box.upper, strict=True)))
    return d_min, x


def _near_face_state(rng, model, box, q, a_b, max_dist):
    """(q, dq) with the task point within max_dist (m) of the box's nearest face and a task speed up to what
    the barrier allows there (sqrt(2 a_b d)), or None if q is not that close."""
    p = model.task_point(q)
    dist = min(min(b - v, v - a) for a, v, b in zip(box.lower, p, box.upper, strict=True))
    if not 0.0 < dist < max_dist:
        return None
    dq = rng.normal(size=model.n)
    dq *= rng.uniform(0.0, 1.0) * math.sqrt(2 * a_b * dist) / np.linalg.norm(model.task_jacobian(q) @ dq)
    return q, dq


@pytest.mark.parametrize("link", ["rod", "point"])
def test_certified_ticks_keep_every_face_budget_at_the_corner_scales_by_fine_step_simulation(link):
    """Independent check of `certified` (the margins of the default formulation are estimated, so this
    measures them): random states near the box faces and random reference torques."""
    model = PlanarChain((0.5, 0.4, 0.3), link=link, armature=0.01)
    f = GeneralSampledFilter(chain_spec(model=model))
    rng = np.random.default_rng(25 if link == "rod" else 26)
    corners = list(itertools.product((0.1, 10.0), repeat=3))
    n_cert = 0
    for _ in range(400):
        if n_cert >= 12:
            break
        f.reset()
        st = _near_face_state(rng, model, BOX, rng.uniform(JL.lower, JL.upper), f.a_b, 0.08)
        if st is None:
            continue
        q, dq = st
        unc = f.total_uncertified
        u = np.array(f.filter_tick(q.tolist(), dq.tolist(), rng.uniform(-1, 1, 3) * np.array(U3)))
        if f.total_uncertified > unc:
            continue
        n_cert += 1
        for s in corners:
            d_min, x = _fine_tick(model, q, dq, u, s, 1e-3, BOX)
            assert d_min > 0.0
            # every position face's braking budget h_s >= 0 at the tick end (joint faces too)
            q1, dq1 = x[:3], x[3:]
            p1, v1 = model.task_point(q1), model.task_jacobian(q1) @ dq1
            for _kind, k, j, sig, bound in f.faces:
                pos, vel = (p1[k], v1[k]) if k is not None else (q1[j], dq1[j])
                dd, vv = sig * (bound - pos), sig * vel
                assert dd - f.eps_d - max(vv, 0.0) ** 2 / (2 * f.a_b) >= -1e-6
    assert n_cert >= 5


def test_joint_velocity_limits_are_enforced_tick_by_tick():
    spec = chain_spec(constraint=(JL, JointVelocityLimits(3.0)))
    f = GeneralSampledFilter(spec, brake_samples=16)
    q = np.array([1.2, -1.2, -1.0])
    dq = np.array([2.99, 0.0, -2.99])
    u = np.array(f.filter_tick(q.tolist(), dq.tolist(), [400.0, 0.0, -80.0]))
    for s in itertools.product((0.1, 10.0), repeat=3):
        _, x = _fine_tick(CHAIN, q, dq, u, s, 1e-3, PositionLimits((-9, -9), (9, 9)))
        assert np.all(np.abs(x[3:]) <= 3.0)


def test_identification_narrows_the_box_keeps_the_truth_and_skips_discarded_ticks():
    """Energy-balance identification on a simulated chain (true masses inside the box): the box shrinks,
    always contains the truth, and a discarded tick is not used."""
    f = GeneralSampledFilter(chain_spec(), brake_samples=8)
    truth = np.array([0.3, 4.0, 1.5])
    q, dq = np.array([1.3, -1.2, -1.1]), np.zeros(3)
    rng = np.random.default_rng(27)
    for k in range(60):
        u = np.array(f.filter_tick(q.tolist(), dq.tolist(), (rng.uniform(-0.3, 0.3, 3) * np.array(U3)).tolist()))
        if k == 30:
            f.discard_tick()
            assert f._prev is None
        _, x = _fine_tick(CHAIN, q, dq, u, truth, 1e-3, PositionLimits((-9, -9), (9, 9)))
        q, dq = x[:3], x[3:]
        lo, hi = np.array(f.scale_box).T
        assert np.all(lo <= truth * (1 + 1e-9)) and np.all(truth <= hi * (1 + 1e-9))
    assert f.identified_ticks > 0 and np.all(np.array(f.scale_box)[:, 1] / np.array(f.scale_box)[:, 0] < 100.0)


def test_rigorous_margins_never_certify_a_tick_that_leaves_the_barrier_set_at_the_light_arm():
    """Regression (a 180-step bang-bang arm episode at 0.1/0.1 kg): with the identified box ~[0.1, 0.10002]^2 and
    u_ref = (-400, -400), a certified tick must keep every face's budget h_s >= 0 at the tick end for every corner
    of the box (fine-step RK4); a tick certified as 'free' once accelerated past the barrier (h_s 0.28 -> -2.5)."""
    arm_box = PositionLimits((-0.4, 0.8), (0.4, 1.6))
    model = TwoLinkArm()
    f = GeneralSampledFilter(SafetySpec(model, arm_box, (0.1, 10.0), 1e-3, (1e3, 1e3)), margins="rigorous",
                             identify=False, a_b=6.560819002656115)  # the episode's estimated a_b
    lo, hi = np.array([0.1, 0.1]), np.array([0.100021022113362, 0.10001943558048491])
    f._set_box(lo, hi)
    q, dq = np.array([1.3501788815900204, -0.8013516734231749]), np.array([-1.2055633639138668, -0.8858452618725465])
    unc = f.total_uncertified
    u = np.array(f.filter_tick(q.tolist(), dq.tolist(), [-400.0, -400.0]))
    assert f.total_uncertified == unc  # certified
    for s in itertools.product(*zip(lo, hi, strict=True)):
        d_min, x = _fine_tick(model, q, dq, u, np.array(s), 1e-3, arm_box)
        assert d_min > 0.0
        p1, v1 = model.task_point(x[:2]), model.task_jacobian(x[:2]) @ x[2:]
        for _kind, k, _j, sig, bound in f.faces:
            dd, vv = sig * (bound - p1[k]), sig * v1[k]
            assert dd - f.eps_d - max(vv, 0.0) ** 2 / (2 * f.a_b) >= 0.0


def test_rigorous_certified_arm_ticks_keep_every_face_budget_at_the_corner_scales_by_fine_step_simulation():
    """The arm under margins='rigorous' (the 'auto' choice): states near the box faces at speeds up to what the
    barrier allows, reference torques up to the full actuator box; every certified tick, simulated at the four
    corners of the scale box, keeps the tip inside the box and every face's budget h_s >= 0 at the tick end."""
    arm_box = PositionLimits((-0.4, 0.8), (0.4, 1.6))
    model = TwoLinkArm()
    f = GeneralSampledFilter(SafetySpec(model, arm_box, (0.1, 10.0), 1e-3, (1e3, 1e3)), identify=False,
                             a_b=6.560819002656115)
    assert f.margins == "rigorous"
    rng = np.random.default_rng(28)
    n_cert = 0
    for _ in range(20000):
        if n_cert >= 10:
            break
        st = _near_face_state(rng, model, arm_box, np.array([rng.uniform(0.3, 2.8), rng.uniform(-1.0, 1.0)]), f.a_b, 0.12)
        if st is None:
            continue
        q, dq = st
        unc = f.total_uncertified
        u = np.array(f.filter_tick(q.tolist(), dq.tolist(), (rng.uniform(-1, 1, 2) * 1e3).tolist()))
        if f.total_uncertified > unc:
            continue
        n_cert += 1
        for s in itertools.product((0.1, 10.0), repeat=2):
            d_min, x = _fine_tick(model, q, dq, u, np.array(s), 1e-3, arm_box)
            assert d_min > 0.0
            p1, v1 = model.task_point(x[:2]), model.task_jacobian(x[:2]) @ x[2:]
            for _kind, k, _j, sig, bound in f.faces:
                dd, vv = sig * (bound - p1[k]), sig * v1[k]
                assert dd - f.eps_d - max(vv, 0.0) ** 2 / (2 * f.a_b) >= -1e-9
    assert n_cert >= 8
