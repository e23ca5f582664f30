"""The robot-model protocol and PlanarChain's truth: finite differences, SPD inertia, Property 1, energy."""

from __future__ import annotations

import numpy as np
import pytest

from safe_energy_gym.models import EnclosableModel, Pendulum, PlanarChain, RobotModel, TwoLinkArm, check_model
from safe_energy_gym.models.protocol import bias, forward_dynamics, inertia

CHAINS = {
    "point": PlanarChain((0.5, 0.4, 0.3), link="point"),
    "rod-armature": PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.02),
    "rod-2": PlanarChain((0.7, 0.3), link="rod", armature=(0.01, 0.03), damping=0.0),
}
MODELS = {"pendulum": Pendulum(), "arm": TwoLinkArm(), **CHAINS}
MASSES = {1: [1.7], 2: [0.3, 4.0], 3: [0.4, 2.0, 7.0]}
EPS = 1e-6


def _fd(f, x, eps=EPS):
    return np.array([(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(len(x))])


@pytest.mark.parametrize("name", list(MODELS))
def test_builtin_models_implement_the_protocol_with_consistent_shapes(name):
    m = MODELS[name]
    assert isinstance(m, RobotModel) and isinstance(m, EnclosableModel)
    n, p, k = check_model(m)
    assert (n, p) == (m.n, m.n_params) and k == len(m.task_point(np.zeros(n)))


@pytest.mark.parametrize("name", list(CHAINS))
def test_chain_inertia_is_spd_and_the_bias_follows_the_lagrange_equations(name):
    m = CHAINS[name]
    rng = np.random.default_rng(3)
    ms = MASSES[m.n]
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, m.n), rng.normal(0, 2, m.n)
        D = m.inertia(q, ms)
        assert np.allclose(D, D.T) and np.linalg.eigvalsh(D)[0] > 0
        # Lagrange: b = Ddot qd - dT/dq + dV/dq, with T = qd^T D qd / 2
        Ddot = sum(dq[i] * (m.inertia(q + EPS * e, ms) - m.inertia(q - EPS * e, ms)) / (2 * EPS)
                   for i, e in enumerate(np.eye(m.n)))
        dT = _fd(lambda x: m.kinetic_energy(x, dq, ms), q)  # noqa: B023
        dV = _fd(lambda x: m.potential_energy(x, ms), q)
        b_lagrange = Ddot @ dq - dT + dV + np.asarray(m.damping) * dq
        assert np.allclose(bias(m, q, dq, ms), b_lagrange, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", list(CHAINS))
def test_chain_Ddot_minus_2C_is_skew_symmetric(name):
    m = CHAINS[name]
    rng = np.random.default_rng(4)
    ms = MASSES[m.n]
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, m.n), rng.normal(0, 2, m.n)
        Ddot = sum(dq[i] * (m.inertia(q + EPS * e, ms) - m.inertia(q - EPS * e, ms)) / (2 * EPS)
                   for i, e in enumerate(np.eye(m.n)))
        S = Ddot - 2 * m.coriolis(q, dq, ms)
        assert np.abs(S + S.T).max() < 1e-6
        assert np.allclose(m.coriolis(q, dq, ms) @ dq + m.gravity(q, ms), bias(m, q, dq, ms) - np.asarray(m.damping) * dq)


@pytest.mark.parametrize("name", list(CHAINS))
def test_chain_tip_jacobian_and_jdot_qdot_match_finite_differences(name):
    m = CHAINS[name]
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, dq = rng.uniform(-3, 3, m.n), rng.normal(0, 2, m.n)
        assert np.allclose(m.task_jacobian(q), _fd(m.task_point, q).T, atol=1e-8)
        jdot = ((m.task_jacobian(q + EPS * dq) - m.task_jacobian(q - EPS * dq)) / (2 * EPS)) @ dq
        assert np.allclose(m.task_jdot_qdot(q, dq), jdot, atol=1e-7)


def _rk4_energy(m, ms, q, dq, dt, steps):
    x = np.concatenate([q, dq])
    n = m.n

    def f(x):
        return np.concatenate([x[n:], m.forward_dynamics(x[:n], x[n:], np.zeros(n), ms)])

    energies = []
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        energies.append(m.kinetic_energy(x[:n], x[n:], ms) + m.potential_energy(x[:n], ms))
    return np.array(energies)


@pytest.mark.parametrize("link", ["point", "rod"])
def test_chain_energy_is_conserved_without_damping_and_decreases_with_it(link):
    ms = MASSES[3]
    q0, dq0 = np.array([0.3, -0.8, 1.1]), np.array([1.0, -0.5, 0.7])
    free = PlanarChain((0.5, 0.4, 0.3), link=link, armature=0.01)
    E = _rk4_energy(free, ms, q0, dq0, 1e-3, 400)
    E0 = free.kinetic_energy(q0, dq0, ms) + free.potential_energy(q0, ms)
    assert np.abs(E - E0).max() < 1e-6 * (1 + abs(E0))
    damped = PlanarChain((0.5, 0.4, 0.3), link=link, armature=0.01, damping=0.5)
    Ed = _rk4_energy(damped, ms, q0, dq0, 1e-3, 400)
    assert np.all(np.diff(Ed) <= 1e-9) and Ed[-1] < E0 - 1e-3


@pytest.mark.parametrize("name", list(MODELS))
def test_enclosures_contain_every_function_on_random_state_boxes(name):
    m = MODELS[name]
    rng = np.random.default_rng(6)
    n = m.n
    for _ in range(60):
        q0, dq0 = rng.uniform(-3, 3, n), rng.normal(0, 3, n)
        rq, rv = rng.uniform(0, 0.3), rng.uniform(0, 2)
        E = m.enclose(q0 - rq, q0 + rq, dq0 - rv, dq0 + rv)
        for _ in range(5):
            q, dq = q0 + rng.uniform(-rq, rq, n), dq0 + rng.uniform(-rv, rv, n)
            D0, Ds = m.inertia_basis(q)
            b0, bs = m.bias_basis(q, dq)
            pairs = [(E.D0, D0), (E.b0, b0), (E.p, m.task_point(q)), (E.J, m.task_jacobian(q)),
                     (E.jd, m.task_jdot_qdot(q, dq)), *zip(E.D, Ds, strict=True), *zip(E.b, bs, strict=True)]
            for (lo, hi), v in pairs:
                assert np.all(lo <= v) and np.all(v <= hi)


@pytest.mark.parametrize("model", [Pendulum(), TwoLinkArm()], ids=["pendulum", "arm"])
def test_pendulum_and_arm_protocol_basis_reproduces_their_dynamics(model):
    rng = np.random.default_rng(7)
    ms = MASSES[model.n]
    for _ in range(20):
        q, dq, u = rng.uniform(-3, 3, model.n), rng.normal(0, 2, model.n), rng.normal(0, 50, model.n)
        assert np.allclose(inertia(model, q, ms), model.inertia(q, ms))
        assert np.allclose(forward_dynamics(model, q, dq, u, ms), model.forward_dynamics(q, dq, u, ms), rtol=1e-9)


def test_potential_basis_gives_the_gravity_torque():
    for m in MODELS.values():
        ms = MASSES[m.n]
        q = np.linspace(-1, 1, m.n) + 0.3

        def V(x, m=m, ms=ms):
            V0, Vs = m.potential_basis(x)
            return V0 + sum(s * v for s, v in zip(ms, Vs, strict=True))

        G = bias(m, q, np.zeros(m.n), ms) - (np.asarray(getattr(m, "damping", 0.0)) * 0.0)
        assert np.allclose(_fd(V, q), G, atol=1e-6)


@pytest.mark.parametrize("bad", [dict(lengths=()), dict(lengths=(0.5, -1.0)), dict(link="cable"),
                                 dict(armature=-1.0), dict(damping=(0.1,)), dict(g=float("nan"))])
def test_chain_rejects_bad_parameters_with_a_clear_error(bad):
    from safe_energy_gym.errors import InvalidParameterError

    kw = {"lengths": (0.5, 0.4)} | bad
    with pytest.raises(InvalidParameterError, match="got"):
        PlanarChain(**kw)
