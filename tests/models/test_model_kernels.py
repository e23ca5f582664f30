"""Compiled model terms (:mod:`safe_energy_gym.models.kernels`): tick_terms equals the protocol methods, the
compiled enclosures contain every sampled value of random state boxes (wide angles included) and are no
looser than the plain-Python interval evaluation, the njit entries by kind agree, SAFE_ENERGY_GYM_JIT=0
gives the same numbers."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from reference_enclosures import reference_enclosure

from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models import Pendulum, PlanarChain, TwoLinkArm
from safe_energy_gym.models.compiled import (
    enclose_by_kind,
    enclose_into_by_kind,
    energies_by_kind,
    tick_terms_by_kind,
    tick_terms_into_by_kind,
)
from safe_energy_gym.models.interval import iv_cos, iv_sin, iv_sq
from safe_energy_gym.models.kernels import enclosure_from_flat, term_offsets, term_size, term_views

MODELS = {
    "pendulum": Pendulum(),
    "pendulum-short": Pendulum(length=0.4, g=3.7),
    "arm": TwoLinkArm(),
    "arm-0.6": TwoLinkArm(length=0.6),
    "chain1-rod": PlanarChain((0.7,), link="rod", armature=0.1, damping=0.2),
    "chain2-rod": PlanarChain((0.7, 0.3), link="rod", armature=(0.01, 0.03)),
    "chain3-point": PlanarChain((0.5, 0.4, 0.3), link="point"),
    "chain3-rod-armature-damping": PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.02, damping=0.3),
    "chain4-point-damping": PlanarChain((0.3, 0.2, 0.2, 0.1), damping=(0.1, 0.0, 0.2, 0.3), g=0.0),
}
TERMS = ("D0", "Ds", "b0", "bs", "p", "J", "jd")
#: equality of two float64 evaluations of the same formulas (the brief's 1e-12, relative to the magnitude)
RTOL = 1e-12


def _methods(m, q, dq):
    """The seven terms from the five protocol methods, as arrays."""
    D0, Ds = m.inertia_basis(q)
    b0, bs = m.bias_basis(q, dq)
    return D0, np.array(Ds), b0, np.array(bs), m.task_point(q), m.task_jacobian(q), m.task_jdot_qdot(q, dq)


def _states(m, rng, count):
    for _ in range(count):
        yield rng.uniform(-4.0, 4.0, m.n), rng.normal(0.0, 3.0, m.n)


@pytest.mark.parametrize("name", list(MODELS))
def test_tick_terms_equal_the_protocol_methods_on_random_states(name):
    m = MODELS[name]
    n, p = m.n, m.n_params
    k = 1 if isinstance(m, Pendulum) else 2  # theta, or the tip (x, y)
    shapes = ((n, n), (p, n, n), (n,), (p, n), (k,), (k, n), (k,))
    rng = np.random.default_rng(11)
    for q, dq in _states(m, rng, 40):
        got = m.tick_terms(q, dq)
        assert len(got) == 7
        for term, a, b, shape in zip(TERMS, got, _methods(m, q, dq), shapes, strict=True):
            assert a.dtype == np.float64 and a.shape == shape, (term, a.shape)
            np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL, err_msg=term)


@pytest.mark.parametrize("name", ["arm", "chain3-rod-armature-damping"])
def test_protocol_methods_keep_their_return_types_and_accept_lists(name):
    m = MODELS[name]
    q, dq = [0.3] * m.n, [0.1] * m.n
    D0, Ds = m.inertia_basis(q)
    b0, bs = m.bias_basis(q, dq)
    V0, Vs = m.potential_basis(q)
    assert isinstance(D0, np.ndarray) and isinstance(Ds, list) and len(Ds) == m.n_params
    assert isinstance(b0, np.ndarray) and isinstance(bs, list) and len(bs) == m.n_params
    assert isinstance(V0, float) and isinstance(Vs, list) and all(isinstance(v, float) for v in Vs)
    with pytest.raises(InvalidParameterError, match=r"q: got shape \(1,\); expected"):
        m.tick_terms(q[:1], dq)
    with pytest.raises(InvalidParameterError, match=r"out: got .* expected a writable C-contiguous float64"):
        m.tick_terms_into(q, dq, np.empty(3))


@pytest.mark.parametrize("name", list(MODELS))
def test_energy_basis_is_kinetic_plus_potential_energy_per_scale(name):
    m = MODELS[name]
    rng = np.random.default_rng(12)
    s = rng.uniform(0.1, 10.0, m.n_params)
    for q, dq in _states(m, rng, 20):
        e0, es = m.energy_basis(q, dq)
        D0, Ds, *_ = m.tick_terms(q, dq)
        V0, Vs = m.potential_basis(q)
        np.testing.assert_allclose(e0, 0.5 * dq @ D0 @ dq + V0, rtol=RTOL, atol=RTOL)
        np.testing.assert_allclose(es, 0.5 * np.einsum("i,pij,j->p", dq, Ds, dq) + np.asarray(Vs), rtol=RTOL, atol=1e-11)
        total = m.kinetic_energy(q, dq, s) + m.potential_energy(q, s)
        np.testing.assert_allclose(e0 + s @ es, total, rtol=1e-11, atol=1e-11)


def _boxes(m, rng, count):
    """Random state boxes: narrow, wide (angle ranges over pi and over 2 pi), zero width, straddling the
    extrema of cos / sin (k pi / 2 inside)."""
    n = m.n
    radii = [0.0, 1e-9, 0.01, 0.3, 1.0, 1.7, 3.5]
    for i in range(count):
        if i % 4 == 3:
            q0 = rng.integers(-4, 5, n) * (0.5 * math.pi) + rng.uniform(-1e-3, 1e-3, n)
        else:
            q0 = rng.uniform(-4.0, 4.0, n)
        dq0 = rng.normal(0.0, 3.0, n)
        rq = radii[i % len(radii)] * rng.uniform(0.5, 1.0, n)
        rv = rng.uniform(0.0, 3.0, n)
        yield q0 - rq, q0 + rq, dq0 - rv, dq0 + rv


def _flat_pairs(E):
    """The enclosure's (lo, hi) pairs in tick_terms order, D and b stacked."""
    return [E.D0, (np.array([d[0] for d in E.D]), np.array([d[1] for d in E.D])), E.b0,
            (np.array([b[0] for b in E.b]), np.array([b[1] for b in E.b])), E.p, E.J, E.jd]


@pytest.mark.parametrize("name", list(MODELS))
def test_compiled_enclosure_contains_every_sampled_value_of_random_boxes(name):
    m = MODELS[name]
    rng = np.random.default_rng(13)
    n = m.n
    for q_lo, q_hi, dq_lo, dq_hi in _boxes(m, rng, 56):
        E = m.enclose(q_lo, q_hi, dq_lo, dq_hi)
        pairs = _flat_pairs(E)
        corners = [(np.where(rng.random(n) < 0.5, q_lo, q_hi), np.where(rng.random(n) < 0.5, dq_lo, dq_hi))
                   for _ in range(3)]
        inside = [(rng.uniform(q_lo, q_hi), rng.uniform(dq_lo, dq_hi)) for _ in range(12)]
        for q, dq in corners + inside:
            for term, (lo, hi), v in zip(TERMS, pairs, m.tick_terms(q, dq), strict=True):
                assert np.all(lo <= v) and np.all(v <= hi), (name, term, q, dq)


@pytest.mark.parametrize("name", list(MODELS))
def test_compiled_enclosure_is_no_looser_than_the_python_interval_evaluation(name):
    m = MODELS[name]
    rng = np.random.default_rng(14)
    for box in _boxes(m, rng, 40):
        ref = reference_enclosure(m, *box)
        ref_pairs = [ref["D0"], (np.array([d[0] for d in ref["Ds"]]), np.array([d[1] for d in ref["Ds"]])), ref["b0"],
                     (np.array([b[0] for b in ref["bs"]]), np.array([b[1] for b in ref["bs"]])), ref["p"], ref["J"], ref["jd"]]
        for term, (lo, hi), (rlo, rhi) in zip(TERMS, _flat_pairs(m.enclose(*box)), ref_pairs, strict=True):
            rounding = 4.0 * np.finfo(float).eps * (np.abs(rlo) + np.abs(rhi)) + 1e-300
            assert np.all(lo >= rlo - rounding) and np.all(hi <= rhi + rounding), (name, term)


@pytest.mark.parametrize("name", ["pendulum", "arm", "chain3-rod-armature-damping"])
def test_enclose_arrays_layout_is_tick_terms_order_lo_then_hi(name):
    m = MODELS[name]
    box = next(_boxes(m, np.random.default_rng(15), 1))
    arrays = m.enclose_arrays(*box)
    assert len(arrays) == 14
    terms = m.tick_terms(box[0], box[2])
    for i, (lo, hi) in enumerate(_flat_pairs(m.enclose(*box))):
        assert np.array_equal(arrays[2 * i], lo) and np.array_equal(arrays[2 * i + 1], hi)
        assert arrays[2 * i].shape == terms[i].shape == arrays[2 * i + 1].shape


@pytest.mark.parametrize("name", ["pendulum", "arm", "chain3-point", "chain3-rod-armature-damping"])
def test_compiled_entries_by_kind_equal_the_model_methods(name):
    m = MODELS[name]
    rng = np.random.default_rng(16)
    P, kind = m.kernel_params, m.kernel_kind
    for q_lo, q_hi, dq_lo, dq_hi in _boxes(m, rng, 8):
        q, dq = 0.5 * (q_lo + q_hi), 0.5 * (dq_lo + dq_hi)
        for a, b in zip(tick_terms_by_kind(kind, P, q, dq), m.tick_terms(q, dq), strict=True):
            assert np.array_equal(a, b)
        for a, b in zip(enclose_by_kind(kind, P, q_lo, q_hi, dq_lo, dq_hi), m.enclose_arrays(q_lo, q_hi, dq_lo, dq_hi),
                        strict=True):
            assert np.array_equal(a, b)
        e0, es = energies_by_kind(kind, P, q, dq)
        assert (e0, es.tolist()) == (m.energy_basis(q, dq)[0], m.energy_basis(q, dq)[1].tolist())


@pytest.mark.parametrize("name", list(MODELS))
def test_into_kernels_fill_the_documented_flat_layout_with_the_same_values(name):
    m = MODELS[name]
    rng = np.random.default_rng(18)
    n, p, k = m.term_dims
    size = term_size(n, p, k)
    assert term_offsets(n, p, k)[-1] + k == size
    out = np.full(size, np.nan)
    lo, hi = np.full(size, np.nan), np.full(size, np.nan)
    for q_lo, q_hi, dq_lo, dq_hi in _boxes(m, rng, 6):
        q, dq = 0.5 * (q_lo + q_hi), 0.5 * (dq_lo + dq_hi)
        tick_terms_into_by_kind(m.kernel_kind, m.kernel_params, q, dq, out)
        m.kernels.tick_terms_into(m.kernel_params, q, dq, out)
        flat = np.concatenate([t.ravel() for t in m.tick_terms(q, dq)])
        assert np.array_equal(out, flat)
        for a, b in zip(term_views(out, n, p, k), m.tick_terms(q, dq), strict=True):
            assert a.shape == b.shape and np.array_equal(a, b)
        views = term_views(out, n, p, k)
        m.tick_terms_into(q, dq, out)  # the method: the same buffer, views made once
        for a, b in zip(views, m.tick_terms(q, dq), strict=True):
            assert np.array_equal(a, b)
        enclose_into_by_kind(m.kernel_kind, m.kernel_params, q_lo, q_hi, dq_lo, dq_hi, lo, hi)
        arrays = m.enclose_arrays(q_lo, q_hi, dq_lo, dq_hi)
        lo2, hi2 = np.empty(size), np.empty(size)
        m.enclose_into(q_lo, q_hi, dq_lo, dq_hi, lo2, hi2)
        assert np.array_equal(lo, lo2) and np.array_equal(hi, hi2)
        assert np.array_equal(lo, np.concatenate([a.ravel() for a in arrays[0::2]]))
        assert np.array_equal(hi, np.concatenate([a.ravel() for a in arrays[1::2]]))


@pytest.mark.parametrize("name", ["pendulum", "arm", "chain3-rod-armature-damping", "chain4-point-damping"])
def test_enclose_batch_rows_are_the_per_box_enclosures(name):
    m = MODELS[name]
    boxes = list(_boxes(m, np.random.default_rng(19), 9))
    q_lo, q_hi, dq_lo, dq_hi = (np.array([b[i] for b in boxes]) for i in range(4))
    lo, hi = m.enclose_batch(q_lo, q_hi, dq_lo, dq_hi)
    assert lo.shape == hi.shape == (9, term_size(*m.term_dims))
    for b, box in enumerate(boxes):
        got, want = enclosure_from_flat(lo[b], hi[b], m.term_dims), m.enclose(*box)
        for (a1, a2), (w1, w2) in zip(_flat_pairs(got), _flat_pairs(want), strict=True):
            assert np.array_equal(a1, w1) and np.array_equal(a2, w2)
    with pytest.raises(InvalidParameterError, match="enclose_batch: got shapes"):
        m.enclose_batch(q_lo[:, :1] if m.n > 1 else q_lo[:, :0], q_hi, dq_lo, dq_hi)


def test_interval_sin_cos_and_square_contain_sampled_points_and_handle_wide_and_odd_ranges():
    rng = np.random.default_rng(17)
    for i in range(400):
        lo = rng.uniform(-12.0, 12.0) if i % 3 else rng.integers(-6, 7) * 0.5 * math.pi
        hi = lo + [0.0, 1e-12, 0.2, 1.5, 3.2, 6.0, 6.3][i % 7] * rng.uniform(0.9, 1.0)
        xs = np.concatenate([[lo, hi], rng.uniform(lo, hi, 50), np.arange(math.ceil(lo / (0.5 * math.pi)),
                                                                          math.floor(hi / (0.5 * math.pi)) + 1) * 0.5 * math.pi])
        xs = xs[(xs >= lo) & (xs <= hi)]
        for f, enc in ((np.cos, iv_cos), (np.sin, iv_sin), (np.square, iv_sq)):
            a, b = enc(lo, hi)
            assert np.all(a <= f(xs)) and np.all(f(xs) <= b), (f, lo, hi)
    # large angles (below the 1e8 rad cut-off) with an extremum of the named function inside
    for lo, has_extremum in ((1e7 * math.pi - 0.05, np.cos), ((3e7 + 0.5) * math.pi - 0.05, np.sin)):
        for f, enc in ((np.cos, iv_cos), (np.sin, iv_sin)):
            a, b = enc(lo, lo + 0.1)
            xs = np.linspace(lo, lo + 0.1, 2001)
            assert np.all(a <= f(xs)) and np.all(f(xs) <= b)
            if f is has_extremum:
                assert a == -1.0 or b == 1.0
    assert iv_cos(0.0, 2.0 * math.pi) == (-1.0, 1.0) and iv_sin(2e8, 2e8) == (-1.0, 1.0)
    assert all(math.isnan(v) for v in iv_cos(math.nan, 1.0) + iv_sin(0.0, math.nan))


_JIT_OFF_SCRIPT = r"""
import json, numpy as np
from safe_energy_gym.cbf import _jit
from safe_energy_gym.models import Pendulum, PlanarChain, TwoLinkArm
assert _jit.DISABLED
out = []
for m in (Pendulum(), TwoLinkArm(), PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.02, damping=0.3)):
    q, dq = np.linspace(-2.0, 2.5, m.n), np.linspace(1.5, -0.7, m.n)
    terms = m.tick_terms(q, dq) + m.enclose_arrays(q - 0.4, q + 0.9, dq - 1.0, dq + 0.5)
    e0, es = m.energy_basis(q, dq)
    out.append([t.tolist() for t in terms] + [e0, es.tolist()])
print(json.dumps(out))
"""


def test_jit_disabled_gives_the_same_terms_and_enclosures():
    env = dict(os.environ, SAFE_ENERGY_GYM_JIT="0")
    res = subprocess.run([sys.executable, "-c", _JIT_OFF_SCRIPT], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    plain = json.loads(res.stdout.strip().splitlines()[-1])
    for m, got in zip((Pendulum(), TwoLinkArm(), PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.02, damping=0.3)),
                      plain, strict=True):
        q, dq = np.linspace(-2.0, 2.5, m.n), np.linspace(1.5, -0.7, m.n)
        terms = m.tick_terms(q, dq) + m.enclose_arrays(q - 0.4, q + 0.9, dq - 1.0, dq + 0.5)
        e0, es = m.energy_basis(q, dq)
        for a, b in zip([t.tolist() for t in terms] + [e0, es.tolist()], got, strict=True):
            np.testing.assert_allclose(np.array(a), np.array(b), rtol=RTOL, atol=RTOL)


class _WrongTickTerms:
    """A user's model whose tick_terms disagrees with its methods (J_dot qdot sign flipped)."""

    def __init__(self):
        self._arm = TwoLinkArm()
        self.n, self.n_params = 2, 2

    def __getattr__(self, name):
        return getattr(self._arm, name)

    def tick_terms(self, q, dq):
        D0, Ds, b0, bs, p, J, jd = self._arm.tick_terms(q, dq)
        return D0, Ds, b0, bs, p, J, -jd


def test_check_model_rejects_a_tick_terms_that_disagrees_with_the_methods():
    from safe_energy_gym.models import check_model

    assert check_model(TwoLinkArm()) == (2, 2, 2)
    with pytest.raises(InvalidParameterError, match="tick_terms: its jd"):
        check_model(_WrongTickTerms())


def test_cache_stamps_are_aligned_to_the_newest_compiled_file(tmp_path):
    from safe_energy_gym.cbf._jit import align_cache_stamps

    caller, callee = tmp_path / "caller.py", tmp_path / "callee.py"
    caller.write_text("x = 1\n")
    callee.write_text("y = 2\n")
    os.utime(caller, (1_000_000, 1_000_000))
    os.utime(callee, (2_000_000, 2_000_000))
    assert align_cache_stamps([str(caller), str(callee)])  # the callee was edited after the caller's cache
    assert caller.stat().st_mtime == callee.stat().st_mtime == 2_000_000
    assert not align_cache_stamps([str(caller), str(callee)])  # up to date: left alone
    assert not align_cache_stamps([str(caller), str(tmp_path / "missing.py")])  # unreadable: no error


def test_every_file_with_compiled_functions_is_in_the_stamp_list():
    import pathlib

    import safe_energy_gym
    from safe_energy_gym.cbf._jit import COMPILED_FILES

    root = pathlib.Path(safe_energy_gym.__file__).parent
    found = sorted(str(p.relative_to(root)) for p in root.rglob("*.py")
                   if p.name != "_jit.py" and "import njit" in p.read_text())
    assert found == sorted(COMPILED_FILES)
