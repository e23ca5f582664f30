"""The compiled general filter takes the decisions the numpy filter took: a replay of recorded ticks.

``tests/cbf/data/general_decisions.npz`` holds, per scenario (arm rigorous/estimated, 3-link chain rod and
point estimated, the chain rigorous on a few hundred ticks; identification on and off), the inputs
(q, dq, u_ref per tick, episodes separated by resets) and what the filter decided before its per-tick math
was compiled: the torque u, the certified flag, the counters after each tick (total uncertified,
infeasible, margin failures, identified ticks, interventions, fallbacks), the identified scale box and
the braking authority a_b estimated at construction. The inputs mix random states inside the set,
states near faces (inside and outside the barrier set: infeasible ticks, fallbacks), box corners and
closed-loop episodes (the model's own dynamics by RK4 at corner and random true scales under outward,
bang-bang, chatter and along-velocity reference torques).

Regenerate (only for a decision change that is justified in the commit message):
``python tests/cbf/test_general_decisions_fixture.py``.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
import pytest

from safe_energy_gym.cbf import PositionLimits, SafetySpec
from safe_energy_gym.cbf.constraints import JointLimits
from safe_energy_gym.cbf.sampled import GeneralSampledFilter
from safe_energy_gym.models import PlanarChain, TwoLinkArm
from safe_energy_gym.models.protocol import forward_dynamics

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "general_decisions.npz")
#: relative tolerance of the torque and the scale box (float64 rounding of reordered sums and LAPACK vs
#: hand-written small solves; every discrete decision must be equal)
RTOL = 1e-9

ARM_BOX = PositionLimits((-0.4, 0.8), (0.4, 1.6))
JL = JointLimits((0.2, -2.6, -2.6), (2.9, -0.2, -0.2))
CHAIN_BOX = PositionLimits((-0.36, 0.3), (0.36, 0.9))
U3 = (400.0, 200.0, 80.0)


def _spec(model_name: str) -> SafetySpec:
    if model_name == "arm":
        return SafetySpec(TwoLinkArm(), ARM_BOX, (0.1, 10.0), 1e-3, (1e3, 1e3))
    link = model_name.split("-")[1]
    return SafetySpec(PlanarChain((0.5, 0.4, 0.3), link=link, armature=0.01), (JL, CHAIN_BOX), (0.1, 10.0), 1e-3, U3)


#: name -> (model, margins, identify, open-loop ticks, closed-loop episodes x ticks)
SCENARIOS = {
    "arm-auto-id": ("arm", "auto", True, 600, (6, 150)),
    "arm-auto-noid": ("arm", "auto", False, 900, (4, 150)),
    "arm-est-id": ("arm", "estimated", True, 600, (6, 150)),
    "arm-est-noid": ("arm", "estimated", False, 900, (4, 150)),
    "chain-rod-est-id": ("chain-rod", "estimated", True, 600, (6, 150)),
    "chain-rod-est-noid": ("chain-rod", "estimated", False, 900, (4, 150)),
    "chain-point-est-id": ("chain-point", "estimated", True, 600, (6, 150)),
    "chain-point-est-noid": ("chain-point", "estimated", False, 900, (4, 150)),
    "chain-rod-rig-noid": ("chain-rod", "rigorous", False, 100, (1, 60)),
    "chain-point-rig-id": ("chain-point", "rigorous", True, 60, (1, 80)),
}
COUNTERS = ("total_uncertified", "infeasible", "margin_failures", "identified_ticks", "intervened", "fallbacks")


def _build(name: str) -> GeneralSampledFilter:
    model_name, margins, identify, _, _ = SCENARIOS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return GeneralSampledFilter(_spec(model_name), margins=margins, identify=identify)


def _counters(f) -> list[int]:
    return [f.total_uncertified, f.infeasible, f.margin_failures, f.identified_ticks, f.stats.intervened,
            f.stats.fallbacks]


def _open_loop_states(rng, f, N: int) -> list:
    """Random states inside the set, near one face, near two faces (box corners), with speeds from
    0.01 to 5 rad/s (some outside the barrier set), u_ref uniform in +-1.5 u_max."""
    model = f.model
    n = f.n
    lo = np.array([0.3, -1.6]) if n == 2 else np.array(JL.lower)
    hi = np.array([2.9, 1.6]) if n == 2 else np.array(JL.upper)
    box = ARM_BOX if n == 2 else CHAIN_BOX
    out = []
    while len(out) < N:
        kind = len(out) % 3  # 0: inside, 1: near a face, 2: near a corner
        q = rng.uniform(lo, hi)
        pt = model.task_point(q)
        dist = np.concatenate([np.asarray(pt) - box.lower, box.upper - np.asarray(pt)])
        if n == 3:
            dist = np.concatenate([dist, q - JL.lower, JL.upper - q])
        if dist.min() <= 0.0:
            continue
        srt = np.sort(dist)
        if kind == 1 and srt[0] > 0.03:
            continue
        if kind == 2 and srt[1] > 0.06:
            continue
        d = rng.normal(size=n)
        dq = d / np.linalg.norm(d) * math.exp(rng.uniform(math.log(1e-2), math.log(5.0)))
        u = rng.uniform(-1.5, 1.5, n) * f.U
        out.append((q, dq, u))
    return out


def _rk4(model, q, dq, u, s, dt: float, sub: int = 4):
    h = dt / sub
    n = q.shape[0]

    def fn(x):
        return np.concatenate([x[n:], forward_dynamics(model, x[:n], x[n:], u, s)])

    for _ in range(sub):
        x = np.concatenate([q, dq])
        k1 = fn(x)
        k2 = fn(x + 0.5 * h * k1)
        k3 = fn(x + 0.5 * h * k2)
        k4 = fn(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        q, dq = x[:n], x[n:]
    return q, dq


def _record(name: str, seed: int) -> dict:
    """Run the filter of ``name`` on its inputs (open loop, then closed-loop episodes) and record."""
    _, _, _, n_open, (n_ep, ep_len) = SCENARIOS[name]
    f = _build(name)
    rng = np.random.default_rng(seed)
    n = f.n
    rows: dict[str, list] = {k: [] for k in ("q", "dq", "u_ref", "u", "cert", "counters", "s_lo", "s_hi", "reset")}

    def tick(q, dq, u_ref, reset):
        if reset:
            f.reset()
        before = f.total_uncertified
        u = np.array(f.filter_tick(np.asarray(q).tolist(), np.asarray(dq).tolist(), np.asarray(u_ref).tolist()))
        for k, v in (("q", q), ("dq", dq), ("u_ref", u_ref), ("u", u), ("cert", f.total_uncertified == before),
                     ("counters", _counters(f)), ("s_lo", f.s_lo.copy()), ("s_hi", f.s_hi.copy()), ("reset", reset)):
            rows[k].append(v)
        return u

    for i, (q, dq, u) in enumerate(_open_loop_states(rng, f, n_open)):
        tick(q, dq, u, reset=(i % 50 == 0))  # identification pairs consecutive ticks: reset every 50
    p = f.p
    corners = [np.full(p, 0.1), np.full(p, 10.0), np.array([0.1 if i % 2 else 10.0 for i in range(p)])]
    for ep in range(n_ep):
        s = corners[ep] if ep < len(corners) else np.exp(rng.uniform(math.log(0.1), math.log(10.0), p))
        q, dq, _ = _open_loop_states(rng, f, 1)[0]
        dq = dq * 0.2
        policy = ep % 4  # 0: constant bang-bang, 1: chatter, 2: along velocity, 3: uniform random
        sign = rng.choice([-1.0, 1.0], n)
        for t in range(ep_len):
            if policy == 0:
                ur = 1.5 * f.U * sign
            elif policy == 1:
                ur = 1.5 * f.U * rng.choice([-1.0, 1.0], n)
            elif policy == 2:
                ur = 1.5 * f.U * np.where(dq >= 0.0, 1.0, -1.0)
            else:
                ur = rng.uniform(-1.5, 1.5, n) * f.U
            u = tick(q, dq, ur, reset=(t == 0))
            q, dq = _rk4(f.model, q, dq, u, s, f.dt)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):  # pragma: no cover
                break
    out = {k: np.array(v) for k, v in rows.items()}
    out["a_b"] = np.array(f.a_b)
    return out


def generate(path: str = DATA) -> None:
    """Record every scenario (the numpy filter's decisions) into ``path``."""
    arrays = {}
    for i, name in enumerate(SCENARIOS):
        rec = _record(name, 100 + i)
        for k, v in rec.items():
            if k in ("cert", "reset"):
                v = v.astype(bool)
            elif k == "counters":
                v = v.astype(np.int32)
            arrays[f"{name}/{k}"] = v
        print(name, len(rec["u"]), "ticks; uncertified", int(rec["counters"][-1, 0]),
              "infeasible", int(rec["counters"][-1, 1]), "identified", int(rec["counters"][:, 3].max()))
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez_compressed(path, **arrays)


def _load():
    if not os.path.exists(DATA):  # pragma: no cover
        pytest.fail(f"{DATA} is missing; regenerate it with python tests/cbf/test_general_decisions_fixture.py")
    return np.load(DATA)


def _anchor(f, rec, t: int) -> None:
    """Start tick t + 1 from the recorded filter state after tick t (identified box, applied torque).

    The identification's slab comes from an energy difference of two ticks (cancellation: the energies are
    1e3-1e6 times their difference) divided by small per-scale coefficients, and its box feeds the next
    torques, which feed the next slab: a relative 1e-16 change (a reordered sum) grows along a closed loop
    of identified ticks to a different box after ~1,000 ticks. So every tick is compared from the same
    state, the recorded one (within RTOL of the replayed one, checked at every tick)."""
    if not (np.array_equal(f.s_lo, rec["s_lo"][t]) and np.array_equal(f.s_hi, rec["s_hi"][t])):
        f._set_box(rec["s_lo"][t], rec["s_hi"][t])
    if f._prev is not None:
        f._prev = (f._prev[0], f._prev[1], np.array(rec["u"][t], dtype=float), f._prev[3])


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_compiled_filter_replays_the_recorded_decisions(name):
    data = _load()
    rec = {k.split("/", 1)[1]: data[k] for k in data.files if k.startswith(name + "/")}
    f = _build(name)
    np.testing.assert_allclose(f.a_b, rec["a_b"], rtol=RTOL, err_msg=f"{name}: a_b")
    for t in range(rec["u"].shape[0]):
        if rec["reset"][t]:
            f.reset()
        elif f.identify and t > 0:
            _anchor(f, rec, t - 1)
        before = f.total_uncertified
        u = np.array(f.filter_tick(rec["q"][t].tolist(), rec["dq"][t].tolist(), rec["u_ref"][t].tolist()))
        where = f"{name}, tick {t}"
        np.testing.assert_allclose(u, rec["u"][t], rtol=RTOL, atol=RTOL * float(f.U.max()), err_msg=where)
        assert (f.total_uncertified == before) == bool(rec["cert"][t]), where
        assert _counters(f) == rec["counters"][t].tolist(), where
        np.testing.assert_allclose(f.s_lo, rec["s_lo"][t], rtol=RTOL, err_msg=where)
        np.testing.assert_allclose(f.s_hi, rec["s_hi"][t], rtol=RTOL, err_msg=where)


def test_plain_python_kernels_take_the_same_decisions():
    """SAFE_ENERGY_GYM_JIT=0 runs the kernels as plain Python: the first 60 recorded ticks of the arm with
    estimated margins (12 of them infeasible: the fallback) replayed in a fresh process."""
    import subprocess
    import sys

    here = os.path.dirname(os.path.abspath(__file__))
    code = (
        "import sys, numpy as np\n"
        f"sys.path[:0] = [{here!r}, {os.path.dirname(here)!r}]\n"
        "import test_general_decisions_fixture as T\n"
        "from safe_energy_gym.cbf import _jit\n"
        "assert _jit.DISABLED\n"
        "data = np.load(T.DATA)\n"
        "rec = {k.split('/', 1)[1]: data[k] for k in data.files if k.startswith('arm-est-noid/')}\n"
        "f = T._build('arm-est-noid')\n"
        "np.testing.assert_allclose(f.a_b, rec['a_b'], rtol=T.RTOL)\n"
        "for t in range(60):\n"
        "    if rec['reset'][t]:\n"
        "        f.reset()\n"
        "    u = f.filter_tick(rec['q'][t].tolist(), rec['dq'][t].tolist(), rec['u_ref'][t].tolist())\n"
        "    np.testing.assert_allclose(u, rec['u'][t], rtol=T.RTOL, atol=T.RTOL * float(f.U.max()), err_msg=str(t))\n"
        "    assert T._counters(f) == rec['counters'][t].tolist(), t\n"
        "assert rec['counters'][59][1] > 0\n"
    )
    env = dict(os.environ, SAFE_ENERGY_GYM_JIT="0")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]


def test_the_recorded_ticks_cover_infeasible_identified_and_closed_loop_ticks():
    data = _load()
    total = {"arm": 0, "chain-rod": 0, "chain-point": 0}
    for name, (model_name, *_rest) in SCENARIOS.items():
        total[model_name] += data[f"{name}/u"].shape[0]
        c = data[f"{name}/counters"]
        assert c[-1, 1] > 0 or name.startswith("chain-rod-rig"), f"{name}: no infeasible tick recorded"
        if name.endswith("-id"):
            assert c[:, 3].max() > 0, f"{name}: identification never narrowed the box"
    assert min(total.values()) >= 3000, total


if __name__ == "__main__":  # pragma: no cover
    generate()
