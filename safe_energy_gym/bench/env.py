"""``bench env``: env steps per second, unfiltered vs filtered (same env, same run), and filter calls/s;
``bench env --n-envs 1,8,64,256``: the native vector envs (:mod:`safe_energy_gym.envs.vector`), filtered and
unfiltered, against ``gymnasium.vector.SyncVectorEnv`` (and SB3's ``DummyVecEnv`` when installed) of the
scalar envs, all in one run. Also :func:`run_vector_episodes`: adversarial episodes through a vector env."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from .episodes import ENV_IDS


def _steps_per_second(env, n_steps: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed, options={"mass": 1.0})
    actions = rng.uniform(-1, 1, size=(n_steps, env.action_space.shape[0])).astype(np.float32)
    t0 = time.perf_counter()
    for k in range(n_steps):
        _, _, term, trunc, _ = env.step(actions[k])
        if term or trunc:
            env.reset(seed=seed + k, options={"mass": 1.0})
    return n_steps / (time.perf_counter() - t0)


def run(quick: bool = False, formulation: str = "sampled", repeats: int = 3, n_envs=None) -> list[dict]:
    """Records: steps/s unfiltered and filtered, their ratio, real-time factor, filter calls/s; with
    ``n_envs`` (a list of env counts) the vector-env records of :func:`run_vector` instead."""
    if n_envs is not None:
        return run_vector(list(n_envs), quick=quick, formulation=formulation, repeats=repeats)
    from ..wrappers import EnergyCBFSafetyWrapper

    n_steps = 50 if quick else 400
    out = []
    for env_id in ENV_IDS:
        name = env_id.split("/")[-1]
        for constraint in ("position", "velocity"):
            plain = gym.make(env_id, constraint=constraint, max_episode_steps=10**9)
            wrapped = EnergyCBFSafetyWrapper(
                gym.make(env_id, constraint=constraint, max_episode_steps=10**9), formulation=formulation
            )
            ticks = plain.unwrapped.ticks_per_step
            agent_dt = plain.unwrapped.agent_dt
            # interleave the two so that machine noise hits both alike; keep the median
            raw, filt = [], []
            for r in range(repeats):
                raw.append(_steps_per_second(plain, n_steps, seed=r))
                filt.append(_steps_per_second(wrapped, n_steps, seed=r))
            sps_raw, sps_f = float(np.median(raw)), float(np.median(filt))
            ctx = f"{name} {constraint}, {formulation} filter at every one of {ticks} ticks/step, random actions, 1 kg"
            out += [
                {"name": f"env/{name}/{constraint}/steps_per_s_unfiltered", "value": sps_raw, "unit": "steps/s", "context": ctx},
                {"name": f"env/{name}/{constraint}/steps_per_s_filtered", "value": sps_f, "unit": "steps/s", "context": ctx},
                {"name": f"env/{name}/{constraint}/filtered_step_time_ratio", "value": sps_raw / sps_f, "unit": "x", "context": ctx + "; target <= 1.5"},
                {"name": f"env/{name}/{constraint}/realtime_factor_filtered", "value": sps_f * agent_dt, "unit": "sim s / wall s", "context": ctx + "; target >= 50 (pendulum)"},
                {"name": f"env/{name}/{constraint}/filter_calls_per_s", "value": sps_f * ticks, "unit": "calls/s", "context": ctx},
            ]
            plain.close()
            wrapped.close()
    return out


# ---------------------------------------------------------------------------------------------------- vector envs
#: the envs of ``bench env --n-envs`` (the chain's default filter is the general one, ~ms per tick: left out)
VECTOR_ENV_IDS = ("safe_energy_gym/Pendulum-v0", "safe_energy_gym/ArmReach-v0")


def _make_variant(env_id: str, variant: str, n: int, constraint: str, formulation: str):
    """One vector env of ``n`` envs: ``native`` / ``native+filter`` (the native vector env, with
    :class:`~safe_energy_gym.wrappers.VectorEnergyCBFSafetyWrapper`), ``sync`` / ``sync+filter``
    (``SyncVectorEnv`` of scalar envs, with :class:`~safe_energy_gym.wrappers.EnergyCBFSafetyWrapper`),
    ``dummy`` / ``dummy+filter`` (SB3's ``DummyVecEnv`` of the same scalar envs)."""
    from ..wrappers import EnergyCBFSafetyWrapper, VectorEnergyCBFSafetyWrapper

    kw = {"constraint": constraint, "max_episode_steps": 10**9}
    filtered = variant.endswith("+filter")
    kind = variant.split("+")[0]
    if kind == "native":
        env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
        return VectorEnergyCBFSafetyWrapper(env, formulation=formulation) if filtered else env

    def make_one():
        e = gym.make(env_id, **kw)
        return EnergyCBFSafetyWrapper(e, formulation=formulation) if filtered else e

    if kind == "sync":
        return gym.vector.SyncVectorEnv([make_one for _ in range(n)])
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([make_one for _ in range(n)])


def _step_times(venv, n_steps: int, seed: int) -> tuple[np.ndarray, float]:
    """Wall time (s) of each of ``n_steps`` vector steps with random actions (after one warm-up step), and
    the process CPU time (s) of all of them."""
    sb3 = not hasattr(venv, "single_action_space")
    space = venv.action_space if sb3 else venv.single_action_space
    n = int(getattr(venv, "num_envs", 1))
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(n_steps + 1, n, space.shape[0])).astype(np.float32)
    if sb3:
        venv.seed(seed)
        venv.reset()
    else:
        venv.reset(seed=seed)
    venv.step(actions[0])
    out = np.empty(n_steps)
    c0 = time.process_time()
    for k in range(n_steps):
        t0 = time.perf_counter()
        venv.step(actions[k + 1])
        out[k] = time.perf_counter() - t0
    return out, time.process_time() - c0


def run_vector(n_envs: list[int], quick: bool = False, formulation: str = "sampled", repeats: int = 3,
               env_ids=VECTOR_ENV_IDS) -> list[dict]:
    """Env steps/s (N x vector steps per second, from the median step time; p99 step time too) per env
    count N for each variant of :func:`_make_variant`, interleaved over ``repeats`` rounds, with the ratios
    that matter: native with the filter vs the scalar envs without it (target >= 10 at N = 64), native
    filtered vs unfiltered, native vs SyncVectorEnv unfiltered; each ratio also in process CPU time
    (``*_cpu``: env steps per CPU second, total steps over total CPU time, less sensitive to other load)."""
    from ..errors import InvalidParameterError

    if not n_envs or any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1 for v in n_envs):
        raise InvalidParameterError(f"--n-envs: got {n_envs!r}; expected positive integers, e.g. 1,8,64,256.")
    try:
        import stable_baselines3  # noqa: F401

        have_sb3 = True
    except ImportError:
        have_sb3 = False
    variants = ["native", "native+filter", "sync", "sync+filter"] + (["dummy"] if have_sb3 else [])
    budget = 400 if quick else 4000  # env steps per measurement (scalar-filtered variants: a tenth)
    constraints = ("position",) if quick else ("position", "velocity")
    out: list[dict] = []
    for env_id in env_ids:
        name = env_id.split("/")[-1]
        for constraint in constraints:
            for n in n_envs:
                n = int(n)
                envs = {v: _make_variant(env_id, v, n, constraint, formulation) for v in variants}
                kernel = type(envs["native+filter"].filter).__name__
                times: dict[str, list] = {v: [] for v in variants}
                cpu = dict.fromkeys(variants, 0.0)
                for r in range(1 if quick else repeats):
                    for v in variants:
                        steps = max(2, (budget // 10 if v == "sync+filter" else budget) // n)
                        t, c = _step_times(envs[v], steps, seed=r)
                        times[v].append(t)
                        cpu[v] += c
                for e in envs.values():
                    e.close()
                sps, cps = {}, {}
                ctx = (f"{name} {constraint}, N = {n} envs, random actions, {formulation} filter ({kernel} in the native "
                       "vector env; scalar filters in sync+filter) at every tick; env steps/s = N / median step time")
                for v in variants:
                    t = np.concatenate(times[v])
                    sps[v] = n / float(np.median(t))
                    cps[v] = n * t.size / max(cpu[v], 1e-9)
                    key = f"env/{name}/{constraint}/n{n}/{v.replace('+', '_')}"
                    out += [
                        {"name": f"{key}/env_steps_per_s", "value": sps[v], "unit": "env steps/s", "context": ctx},
                        {"name": f"{key}/step_time_p50", "value": float(np.percentile(t, 50)) * 1e6, "unit": "us", "context": ctx},
                        {"name": f"{key}/step_time_p99", "value": float(np.percentile(t, 99)) * 1e6, "unit": "us", "context": ctx},
                        {"name": f"{key}/env_steps_per_cpu_s", "value": cps[v], "unit": "env steps/CPU s",
                         "context": ctx + "; total env steps over total process CPU time"},
                    ]
                base = f"env/{name}/{constraint}/n{n}"
                pairs = {
                    "native_filter_vs_sync_unfiltered": ("native+filter", "sync", "target >= 10 at N = 64"),
                    "native_filter_vs_native_unfiltered": ("native+filter", "native", "cost of the filter"),
                    "native_vs_sync_unfiltered": ("native", "sync", "batched physics"),
                    "native_filter_vs_sync_filter": ("native+filter", "sync+filter", "batched filter"),
                }
                if have_sb3:
                    pairs["native_filter_vs_dummy_unfiltered"] = ("native+filter", "dummy", "target >= 10 at N = 64")
                for k, (a, b, note) in pairs.items():
                    out.append({"name": f"{base}/{k}", "value": sps[a] / sps[b], "unit": "x", "context": f"{ctx}; {note}"})
                    out.append({"name": f"{base}/{k}_cpu", "value": cps[a] / cps[b], "unit": "x",
                                "context": f"{ctx}; {note}; in process CPU time"})
    return out


def run_vector_episodes(venv, plan, steps: int) -> list:
    """Adversarial episodes through a vector env: env i runs ``plan[i] = (mass, policy name, seed)``
    exactly as :func:`~safe_energy_gym.bench.episodes.run_episode` runs it on a scalar env (the policy's RNG
    and the env seeded with ``seed``, mass fixed by ``reset(options={"mass": ...})``), for ``steps`` steps.
    ``venv``: a native vector env (optionally with the vector safety wrapper), ``len(plan)`` envs, with
    ``max_episode_steps >= steps`` (no autoreset inside). Returns one
    :class:`~safe_energy_gym.bench.episodes.EpisodeResult` per env."""
    import math

    from ..bench.episodes import EpisodeResult
    from ..bench.policies import make_policy
    from ..errors import InvalidParameterError, NonFiniteStateError

    base = venv.unwrapped
    N = base.num_envs
    if len(plan) != N:
        raise InvalidParameterError(f"run_vector_episodes: got {len(plan)} episodes for {N} envs; expected one per env.")
    k_m = base.masses.shape[1]
    masses = np.array([np.broadcast_to(np.asarray(m, dtype=np.float64), (k_m,)) for m, _, _ in plan])
    policies = []
    for _, name, seed in plan:
        pol = make_policy(name)
        pol.reset(np.random.default_rng(seed))
        policies.append(pol)
    venv.reset(seed=[int(s) for _, _, s in plan], options={"mass": masses})
    views = [base.view(i) for i in range(N)]
    viol = np.zeros(N, dtype=np.int64)
    h_min = np.full(N, math.inf)
    peak = np.zeros(N)
    interv = np.zeros(N, dtype=np.int64)
    unc = np.zeros(N, dtype=np.int64)
    fb = np.zeros(N, dtype=np.int64)
    k = 0
    diverged = np.zeros(N, dtype=bool)
    for _ in range(steps):
        k += 1
        actions = np.stack([pol(view) for pol, view in zip(policies, views, strict=True)])
        try:
            _, _, _, _, info = venv.step(actions)
        except NonFiniteStateError:
            diverged = ~(np.isfinite(base.q).all(axis=1) & np.isfinite(base.dq).all(axis=1))
            break
        viol += info["cost"] > 0.0
        h_min = np.minimum(h_min, info["h_min"])
        s = info.get("safety")
        if s is not None:
            peak = np.maximum(peak, s["peak_command"])
            interv += s["intervened"]
            unc += s["uncertified_ticks"]
            fb += s["fallbacks"]
        else:
            peak = np.maximum(peak, np.max(np.abs(info["u_applied"]), axis=1))
    return [EpisodeResult(int(viol[i]), float(h_min[i]), float(peak[i]), int(interv[i]) / max(k, 1), int(unc[i]),
                          int(fb[i]), bool(diverged[i]), k) for i in range(N)]
