"""``bench env``: env steps per second, unfiltered vs filtered (same env, same run), and filter calls/s."""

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
    if n_envs is not None:  # being built (issue 13)
        from ..errors import InvalidParameterError

        raise InvalidParameterError("--n-envs: not available yet for this benchmark part.")
    """Records: steps/s unfiltered and filtered, their ratio, real-time factor, filter calls/s."""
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
