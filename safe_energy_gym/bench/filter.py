"""``bench filter``: cost of one safety-filter call / one MFQP solve, closed form vs OSQP, and batched variants.

Every figure is the median over repeats (``timeit``) of the mean time per call over a fixed set of random
states inside the safe set (masses play no role: the filter never sees them). Units: microseconds per call
(per problem for the batched variant).

The default filter per model (``filter.default.<model>.p50`` / ``.p99``): the distribution over chunks of
calls of the mean time per call, so p99 shows the slow ticks (OSQP-free closed form, identification off on
random states). The batched default filter (``filter.default.<model>.batch-N<N>.per-env-tick``): one
``make_batch_filter("sampled", spec, N).filter_batch`` call over N envs divided by N (the registered compiled
kernel where there is one, else N scalar filters in turn), p50, p99 and min over repeats, at N = 1, 64, 1024
(or ``n_envs``). Import and first-call (compile or cache load) times of the pendulum's compiled filter are
measured in a fresh interpreter (``filter.default.pendulum.import_s`` / ``.first_call_s``).
"""

from __future__ import annotations

import math
import statistics
import timeit

import numpy as np

from ..cbf import (
    ModelBasedFilter,
    OSQPProjector,
    PaperFilter,
    PositionLimits,
    SafetySpec,
    SampledDataFilter,
    clf_row,
    composed_h,
    position_rows,
    position_rows_batch,
    project_position_batch,
    solve_mfqp,
)
from ..models import Pendulum, TwoLinkArm, arm_bounds, pendulum_bounds

PEND_LIMITS = PositionLimits((-math.pi / 2,), (math.pi / 2,))
ARM_BOX = PositionLimits((-0.4, 0.8), (0.4, 1.6))


def _specs():
    pend = SafetySpec(Pendulum(), PEND_LIMITS, u_max=(200.0,), nominal_masses=(1.0,))
    arm = SafetySpec(TwoLinkArm(), ARM_BOX, u_max=(1000.0, 1000.0), nominal_masses=(1.0, 1.0))
    return {"pendulum": pend, "arm": arm}


def _states(rng, spec, N):
    """N states strictly inside the position limits, speeds log-uniform in [1e-2, 5] rad/s."""
    model = spec.model
    out = []
    while len(out) < N:
        if model.n == 1:
            q = rng.uniform(-1.5, 1.5, 1)
        else:
            q = np.array([rng.uniform(0.3, 2.9), rng.uniform(-1.6, 1.6)])
            if not all(f > 0 for f in spec.constraint.axis_values(model.task_point(q))):
                continue
        d = rng.normal(size=model.n)
        dq = d / np.linalg.norm(d) * math.exp(rng.uniform(math.log(1e-2), math.log(5.0)))
        u = rng.uniform(-300, 300, model.n)
        out.append((q.tolist(), dq.tolist(), u.tolist()))
    return out


def _time_per_call(fn, items, repeats: int) -> float:
    """Median over ``repeats`` of the mean wall time (us) of fn(*item) over ``items``."""

    def loop():
        for it in items:
            fn(*it)

    loop()  # warm-up (OSQP factorisation, caches)
    times = timeit.repeat(loop, number=1, repeat=repeats)
    return statistics.median(times) / len(items) * 1e6


def _mfqp_tick_factory(spec, bounds, c, p, backend):
    """One MFQP control step from the state: position rows (24) + PD-CLF row ((52) / task-space (71))."""
    model = spec.model
    limits = spec.constraint
    target = [1.0] if model.n == 1 else [0.2, 1.3]
    proj = OSQPProjector(model.n, 3, slack_penalty=p) if backend == "osqp" else None

    def tick(q, dq, _u):
        if model.n == 1:
            p_pt, J = [q[0]], ((1.0,),)
            e, de, jinv_t = [q[0] - target[0]], dq, None
        else:
            p_arr, J = model.task_point(q), model.task_jacobian(q)
            p_pt = p_arr.tolist()
            e = [p_pt[0] - target[0], p_pt[1] - target[1]]
            de = (J @ np.asarray(dq)).tolist()
            jinv_t = np.linalg.inv(J).T.tolist()
            J = J.tolist()
        h, gq, _ = composed_h(limits, p_pt, J)
        lfh = sum(g * w for g, w in zip(gq, dq, strict=False))
        psi00, k01, k11 = position_rows(h, lfh, sum(w * w for w in dq), bounds, c)
        psi0, psi1 = clf_row(e, de, 100.0, 20.0, 0.5, jinv_t=jinv_t)
        if proj is None:
            return solve_mfqp(psi0, psi1, dq, min(-psi00 / k01, -psi00 / k11), p)
        A = [[*list(psi1), -1.0], [k01 * w for w in dq] + [0.0], [k11 * w for w in dq] + [0.0]]
        return proj.solve(A, [-psi0, -psi00, -psi00], [0.0] * model.n)

    return tick, proj


def _batch_record(name, spec, bounds, c, rng, repeats):
    """Vectorised rows (24) + projection for N = 1024 states at once (numpy), per problem."""
    N = 1024
    items = _states(rng, spec, N)
    q = np.array([it[0] for it in items])
    dq = np.array([it[1] for it in items])
    ur = np.array([it[2] for it in items])
    model = spec.model
    lo, hi = np.array(spec.constraint.lower), np.array(spec.constraint.upper)

    def run_batch():
        if model.n == 1:
            p = q
            J = np.ones((N, 1, 1))
        else:
            q1, q2 = q[:, 0], q[:, 1]
            a = q1 - q2
            ca, sa, c2, s2 = np.cos(a), np.sin(a), np.cos(q2), np.sin(q2)
            p = np.column_stack([s2 + sa, c2 - ca]) * model.length
            J = np.stack([np.column_stack([ca, c2 - ca]), np.column_stack([sa, -s2 - sa])], axis=1) * model.length
        hs = (hi - p) * (p - lo)
        dh = hi + lo - 2 * p
        h = np.prod(hs, axis=1)
        gp = dh if model.n == 1 else np.column_stack([dh[:, 0] * hs[:, 1], dh[:, 1] * hs[:, 0]])
        gq = np.einsum("nij,ni->nj", J, gp)
        lfh = np.einsum("ij,ij->i", gq, dq)
        psi00, k01, k11 = position_rows_batch(h, lfh, np.einsum("ij,ij->i", dq, dq), bounds, c)
        return project_position_batch(psi00, k01, k11, dq, ur)

    run_batch()
    t = statistics.median(timeit.repeat(run_batch, number=1, repeat=max(repeats, 5))) / N * 1e6
    return {"name": name, "value": t, "unit": "us/call",
            "context": f"numpy-vectorised rows (24) + projection, N = {N} states per batch, per problem"}


def run(quick: bool = False, n_envs=None) -> list[dict]:
    """Records {"name", "value", "unit", "context"} (unit "us/call"); ``n_envs``: the batch sizes of the
    batched default filter (default 1, 64, 1024; quick: 1, 64)."""
    from ..errors import InvalidParameterError

    sizes = ((1, 64) if quick else (1, 64, 1024)) if n_envs is None else tuple(n_envs)
    if not sizes or any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1 for n in sizes):
        raise InvalidParameterError(f"n_envs: got {n_envs!r}; expected positive integers, e.g. 1,64,1024.")
    rng = np.random.default_rng(0)
    n_states = 100 if quick else 400
    repeats = 3 if quick else 7
    records: list[dict] = []
    specs = _specs()
    bounds = {"pendulum": pendulum_bounds((0.1, 10.0)), "arm": arm_bounds((0.1, 10.0))}
    c = {"pendulum": 100.0, "arm": 1e4}
    for robot, spec in specs.items():
        items = _states(rng, spec, n_states)
        for backend in ("closed-form", "osqp"):
            f = PaperFilter(spec, backend=backend)
            t = _time_per_call(f.filter_tick, items, repeats)
            records.append({
                "name": f"filter.paper.{robot}.position.{backend}", "value": t, "unit": "us/call",
                "context": f"PaperFilter.filter_tick: rows (22)-(23) with derived bounds, projection of a random "
                           f"u_ref; {n_states} states, median of {repeats}; fallbacks={f.total_fallbacks}",
            })
            tick, proj = _mfqp_tick_factory(spec, bounds[robot], c[robot], 1000.0, backend)
            t = _time_per_call(tick, items, repeats)
            fb = "" if proj is None else f"; OSQP fallbacks={proj.fallbacks}/{proj.solves}"
            records.append({
                "name": f"mfqp.{robot}.position.{backend}", "value": t, "unit": "us/call",
                "context": f"MFQP (53)-(55), p = 1000: rows (24) + PD-CLF ({'52' if robot == 'pendulum' else '71'}) "
                           f"from the state, then the solve; {n_states} states, median of {repeats}{fb}",
            })
            fb_ = ModelBasedFilter(spec, backend=backend)
            t = _time_per_call(fb_.filter_tick, items, repeats)
            records.append({
                "name": f"filter.model-based.{robot}.position.{backend}", "value": t, "unit": "us/call",
                "context": f"ModelBasedFilter.filter_tick: nominal-mass HOCBF per face + torque box; "
                           f"{n_states} states, median of {repeats}",
            })
        records.append(_batch_record(f"filter.paper.{robot}.position.batch-numpy", spec, bounds[robot], c[robot],
                                     rng, repeats))
        for backend in ("closed-form", "osqp"):
            f = SampledDataFilter(spec, backend=backend, identify=False)
            t = _time_per_call(f.filter_tick, items, repeats)
            records.append({
                "name": f"filter.sampled.{robot}.position.{backend}", "value": t, "unit": "us/call",
                "context": f"SampledDataFilter.filter_tick (the default), mass set = the whole declared range "
                           f"(no identification), random states and u_ref; {n_states} states, median of {repeats}; "
                           f"target <= {'3' if robot == 'pendulum' else '10'} us (closed form)",
            })
    records += _sampled_in_episode_records(quick, repeats)
    records += _general_records(quick, repeats)
    records += _default_filter_records(quick, sizes)
    return records


def _default_specs() -> dict:
    """The spec of each bundled env's default configuration (position / box constraint), by model name."""
    import gymnasium as gym

    from .episodes import ENV_IDS

    out = {}
    for name, env_id in zip(("pendulum", "arm", "chain"), ENV_IDS, strict=True):
        env = gym.make(env_id, constraint="position")
        out[name] = env.unwrapped.safety_spec
        env.close()
    return out


def _inside_items(rng, spec, n_states: int) -> list:
    """Random (q, dq, u_ref) lists with the state strictly inside every limit of ``spec`` (rejection
    sampling over the joint box / ranges the bundled envs use)."""
    from ..cbf.constraints import JointLimits

    model = spec.model
    cons = spec.constraints
    joint = [c for c in cons if isinstance(c, JointLimits)]
    lo = np.array(joint[0].lower) if joint else np.full(model.n, -math.pi)
    hi = np.array(joint[0].upper) if joint else np.full(model.n, math.pi)
    if model.n == 1:
        lo, hi = np.array([-1.5]), np.array([1.5])
    u_max = np.asarray(spec.u_max)
    items = []
    while len(items) < n_states:
        q = rng.uniform(lo, hi)
        ok = True
        for c in cons:
            if isinstance(c, PositionLimits):
                p = model.task_point(q)
                ok = ok and bool(np.all(np.asarray(p) > np.asarray(c.lower)) and np.all(np.asarray(p) < np.asarray(c.upper)))
        if not ok:
            continue
        # speeds: log-uniform 0.01-3 rad/s (pendulum, arm); up to ~1 rad/s per joint for longer chains
        speed = math.exp(rng.uniform(math.log(1e-2), math.log(3.0))) if model.n <= 2 else rng.uniform(0.0, 1.0)
        dq = rng.normal(size=model.n) * speed
        items.append((q.tolist(), dq.tolist(), (rng.uniform(-1.5, 1.5, model.n) * u_max).tolist()))
    return items


def _percentiles_per_call(fn, items, chunk: int, rounds: int) -> tuple[float, float]:
    """p50 and p99 (us) over chunks of ``chunk`` consecutive calls fn(*item) of the mean time per call."""
    import time

    n = len(items)
    for it in items:  # warm-up
        fn(*it)
    samples = []
    clock = time.perf_counter
    for _ in range(rounds):
        for s in range(0, n - chunk + 1, chunk):
            part = items[s:s + chunk]
            t0 = clock()
            for it in part:
                fn(*it)
            samples.append((clock() - t0) / chunk * 1e6)
    return float(np.percentile(samples, 50)), float(np.percentile(samples, 99))


def _first_call_seconds() -> tuple[float, float]:
    """(import safe_energy_gym, first SampledPendulumFilter tick) in seconds, measured in a fresh interpreter
    (numba's cache loaded from disk, or compiled when absent)."""
    import json as _json
    import subprocess
    import sys

    code = (
        "import time, json, math\n"
        "t0 = time.perf_counter()\n"
        "import safe_energy_gym\n"
        "from safe_energy_gym.cbf import SafetySpec, PositionLimits, make_filter\n"
        "from safe_energy_gym.models import Pendulum\n"
        "t1 = time.perf_counter()\n"
        "f = make_filter('sampled', SafetySpec(Pendulum(), PositionLimits((-1.5,), (1.5,)), (0.1, 10.0), 1e-3, (200.0,)))\n"
        "t2 = time.perf_counter()\n"
        "f.filter_tick([0.1], [0.2], [1.0])\n"
        "t3 = time.perf_counter()\n"
        "print(json.dumps([t1 - t0, t3 - t1]))\n"
    )
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
        return tuple(_json.loads(out.stdout.strip().splitlines()[-1]))
    except (subprocess.SubprocessError, ValueError, IndexError, OSError):
        return (math.nan, math.nan)


def _default_filter_records(quick: bool, sizes) -> list[dict]:
    """p50/p99 of the default filter per model (scalar), and the batched default filter per env-tick."""
    import time
    import warnings

    from ..cbf import (
        make_filter,
        sampled_pendulum,  # noqa: F401  (registers the pendulum's batch kernel)
    )
    from ..cbf.batch import make_batch_filter

    rng = np.random.default_rng(2)
    out = []
    n_states = 200 if quick else 1000
    rounds = 3 if quick else 10
    imp, first = _first_call_seconds()
    ctx_first = "fresh interpreter; numba cache on disk (compiled on the very first run)"
    out.append({"name": "filter.default.pendulum.import_s", "value": imp, "unit": "s",
                "context": f"import safe_energy_gym (numba included); {ctx_first}"})
    out.append({"name": "filter.default.pendulum.first_call_s", "value": first, "unit": "s",
                "context": f"SampledPendulumFilter construction + first filter_tick; {ctx_first}"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for model, spec in _default_specs().items():
            chain = model == "chain"
            items = _inside_items(rng, spec, (30 if quick else 200) if chain else n_states)
            f = make_filter("sampled", spec, identify=False)
            chunk = 5 if chain else 20
            p50, p99 = _percentiles_per_call(f.filter_tick, items, chunk, 1 if chain else rounds)
            ctx = (f"{type(f).__name__}.filter_tick (the default filter of the env's position/box spec), whole mass box "
                   f"(no identification), {len(items)} random states inside the limits and u_ref up to 1.5 u_max; "
                   f"distribution over chunks of {chunk} calls")
            out.append({"name": f"filter.default.{model}.p50", "value": p50, "unit": "us/call", "context": ctx})
            out.append({"name": f"filter.default.{model}.p99", "value": p99, "unit": "us/call", "context": ctx})
            for N in sizes:
                if chain and quick and N > 1:
                    continue  # the chain has no compiled batch kernel yet: N scalar filters in turn
                bf = make_batch_filter("sampled", spec, int(N), identify=False)
                idx = rng.integers(len(items), size=int(N))
                q = np.array([items[i][0] for i in idx])
                dq = np.array([items[i][1] for i in idx])
                u = np.array([items[i][2] for i in idx])
                bf.filter_batch(q, dq, u)  # warm-up (compile / cache load)
                t0 = time.perf_counter()
                bf.filter_batch(q, dq, u)
                t_call = time.perf_counter() - t0
                budget = 0.3 if quick else 2.0  # seconds per (model, N): N scalar chain filters take ms each
                reps = max(2, min(200, int(budget / max(t_call, 1e-9))))
                ts = []
                for _ in range(reps):
                    t0 = time.perf_counter()
                    bf.filter_batch(q, dq, u)
                    ts.append((time.perf_counter() - t0) / N * 1e6)
                ctx = (f"{type(bf).__name__}.filter_batch over N = {N} envs (random states inside the limits), per env and "
                       f"tick; {reps} repeats")
                for pct in (50, 99):
                    out.append({"name": f"filter.default.{model}.batch-N{N}.per-env-tick.p{pct}",
                                "value": float(np.percentile(ts, pct)), "unit": "us/env-tick", "context": ctx})
                # the fastest repeat: on a shared machine a call of milliseconds (N = 1024 arms) is often
                # preempted, which inflates even the median; the minimum is the cost of the work itself
                out.append({"name": f"filter.default.{model}.batch-N{N}.per-env-tick.min", "value": float(min(ts)),
                            "unit": "us/env-tick", "context": ctx + "; the fastest repeat (robust to other load)"})
    return out


def _general_records(quick: bool, repeats: int) -> list[dict]:
    """The general sampled-data filter (cbf/sampled/general.py) on the arm's box (against the arm's legacy
    filter, same states) and on 3-link chains (rod / point links), random states inside the safe set."""
    import warnings

    from ..cbf.constraints import JointLimits
    from ..cbf.sampled import GeneralSampledFilter
    from ..cbf.sampled_arm import SampledArmFilter
    from ..models import PlanarChain

    rng = np.random.default_rng(1)
    n_states = 40 if quick else 200
    out = []
    arm = _specs()["arm"]
    items = _states(rng, arm, n_states)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for label, f in (("legacy", SampledArmFilter(arm, identify=False)), ("general", GeneralSampledFilter(arm, identify=False))):
            t = _time_per_call(f.filter_tick, items, repeats)
            out.append({"name": f"filter.sampled-{label}.arm.position.closed-form", "value": t, "unit": "us/call",
                        "context": f"{type(f).__name__}.filter_tick on the arm's box, whole mass box (no identification), "
                                   f"{n_states} random states and u_ref; median of {repeats}"})
        jl = JointLimits((0.2, -2.6, -2.6), (2.9, -0.2, -0.2))
        for link in ("rod", "point"):
            model = PlanarChain((0.5, 0.4, 0.3), link=link, armature=0.01)
            spec = SafetySpec(model, (jl, PositionLimits((-0.36, 0.3), (0.36, 0.9))), (0.1, 10.0), 1e-3, (400.0, 200.0, 80.0))
            f = GeneralSampledFilter(spec, identify=False)
            chain_items = []
            while len(chain_items) < n_states:
                q = rng.uniform(jl.lower, jl.upper)
                p = model.task_point(q)
                if not (-0.36 < p[0] < 0.36 and 0.3 < p[1] < 0.9):
                    continue
                dq = rng.normal(size=3) * rng.uniform(0.0, 1.0)
                chain_items.append((q.tolist(), dq.tolist(), (rng.uniform(-1, 1, 3) * np.array(spec.u_max)).tolist()))
            t = _time_per_call(f.filter_tick, chain_items, repeats)
            out.append({"name": f"filter.sampled-general.chain3-{link}.position.closed-form", "value": t, "unit": "us/call",
                        "context": f"GeneralSampledFilter.filter_tick, 3-link chain ({link} links, armature 0.01), joint "
                                   f"limits + tip box, whole mass box (no identification), {n_states} random states; "
                                   f"median of {repeats}; uncertified {f.total_uncertified}"})
    return out


def _sampled_in_episode_records(quick: bool, repeats: int) -> list[dict]:
    """The default filter timed on the inputs it sees in real adversarial episodes (identification on)."""
    import gymnasium as gym

    from .episodes import ENV_IDS
    from .policies import make_policy

    class _Recorder:
        def __init__(self, inner):
            self.inner, self.items = inner, []

        def reset(self):
            self.inner.reset()

        def filter_tick(self, q, dq, u_ref):
            self.items.append((list(q), list(dq), tuple(u_ref)))
            return self.inner.filter_tick(q, dq, u_ref)

    out = []
    steps = 10 if quick else 50
    for env_id in ENV_IDS:
        name = env_id.split("/")[-1]
        for constraint in ("position", "velocity"):
            env = gym.make(env_id, constraint=constraint)
            spec = env.unwrapped.safety_spec
            rec = _Recorder(SampledDataFilter(spec))
            env.unwrapped.set_torque_filter(rec)
            episodes = []
            for i, (mass, pol_name) in enumerate([(0.1, "outward"), (1.0, "bang-bang"), (10.0, "uniform")]):
                rec.items = []
                pol = make_policy(pol_name)
                pol.reset(np.random.default_rng(i))
                env.reset(seed=i, options={"mass": mass})
                for _ in range(steps):
                    env.step(pol(env.unwrapped))
                episodes.append(rec.items)
            env.close()
            for backend in ("closed-form", "osqp"):
                f = SampledDataFilter(spec, backend=backend)
                n = sum(len(e) for e in episodes)

                def replay(f=f, episodes=episodes):
                    for items in episodes:
                        f.reset()
                        for it in items:
                            f.filter_tick(*it)

                replay()
                t = statistics.median(timeit.repeat(replay, number=1, repeat=repeats)) / n * 1e6
                out.append({
                    "name": f"filter.sampled.{name}.{constraint}.in-episode.{backend}", "value": t,
                    "unit": "us/call",
                    "context": f"the default filter replayed on the {n} ticks of adversarial episodes (outward at 0.1 kg, "
                               f"bang-bang at 1 kg, uniform at 10 kg; {steps} steps each), identification on; "
                               f"median of {repeats}; fallbacks={f.total_fallbacks}",
                })
    return out


__all__ = ["run"]
