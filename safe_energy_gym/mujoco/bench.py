"""Benchmarks of the MuJoCo adapter, as ``bench.json`` records (``{"name", "value", "unit", "context"}``).

- :func:`cost_records`: per physics step, MuJoCo's own ``mj_step``, the robot model's terms (the five protocol
  calls the filter makes per tick), the hook without a filter, and the filtered step, in microseconds;
  ratios to ``mj_step``. Each figure is the best of ``repeats`` runs (the machine is shared).
- :func:`safety_records`: adversarial episodes (:mod:`safe_energy_gym.bench.policies`) at the corner scales
  and random scales, with and without the filter: episodes that violated, violation ticks, uncertified
  ticks, ticks with unmodelled forces, interventions, peak torque.

- :func:`train_records`: PPO env steps per second on Reacher with and without the filter.

``python -m safe_energy_gym.mujoco.bench [--quick] [--train | --only-train] [--out DIR]`` prints a markdown table and writes
``DIR/bench_mujoco.json``.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np

CORNERS = ((0.1, 0.1), (10.0, 10.0), (0.1, 10.0), (10.0, 0.1))
ENVS = ("safe_energy_gym/MujocoArmReach-v0", "safe_energy_gym/MujocoReacher-v5",
        "safe_energy_gym/MujocoReacherLowArmature-v5")


def _make(env_id: str, filtered: bool):
    import gymnasium as gym

    import safe_energy_gym  # noqa: F401
    from safe_energy_gym import EnergyCBFSafetyWrapper

    env = gym.make(env_id)
    if filtered:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = EnergyCBFSafetyWrapper(env)
    return env


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def cost_records(env_id: str, steps: int = 40, repeats: int = 3) -> list[dict]:
    """Microseconds per physics step (see the module docstring)."""
    import mujoco

    rng = np.random.default_rng(0)
    raw = _make(env_id, False)
    base = raw.unwrapped
    fs = base.frame_skip
    robot = base.safety_spec.model
    m, d = base.model, base.data
    raw.reset(seed=0)
    N = 2000

    def mj():
        for _ in range(N):
            mujoco.mj_step(m, d)
        return N

    Q = rng.uniform(-1.0, 1.0, (N, robot.n)).tolist()
    DQ = rng.uniform(-1.0, 1.0, (N, robot.n)).tolist()

    def terms():
        for q, dq in zip(Q, DQ, strict=True):
            robot.inertia_basis(q)
            robot.bias_basis(q, dq)
            robot.task_point(q)
            robot.task_jacobian(q)
            robot.task_jdot_qdot(q, dq)
        return N

    acts = rng.uniform(-0.3, 0.3, (steps, base.action_space.shape[0])).astype(np.float32)

    def episode(env):
        def run():
            env.reset(seed=1)
            for a in acts:
                env.step(a)
            return steps * fs
        return run

    t_mj = _best(mj, repeats)
    t_terms = _best(terms, repeats)
    t_hook = _best(episode(raw), repeats)
    filt = _make(env_id, True)
    t_filt = _best(episode(filt), repeats)
    ctx = {"env": env_id, "frame_skip": fs, "timestep_s": float(m.opt.timestep), "n": robot.n,
           "n_params": robot.n_params}
    rec = [
        ("mujoco_mj_step", t_mj, "us"),
        ("robot_terms_per_tick", t_terms, "us"),
        ("env_step_per_physics_step_hook_no_filter", t_hook, "us"),
        ("env_step_per_physics_step_filtered", t_filt, "us"),
        ("filter_cost_per_physics_step", t_filt - t_hook, "us"),
        ("filter_cost_over_mj_step", (t_filt - t_hook) / t_mj, "x"),
        ("robot_terms_over_mj_step", t_terms / t_mj, "x"),
    ]
    return [{"name": f"mujoco/{env_id.split('/')[-1]}/{n}", "value": float(v), "unit": u, "context": ctx}
            for n, v, u in rec]


def safety_records(env_id: str, steps: int, n_random: int = 1, policies=None) -> list[dict]:
    """Adversarial episodes with and without the filter (see the module docstring)."""
    from safe_energy_gym.bench.policies import POLICIES, make_policy

    from .hook import PolicyView

    names = sorted(POLICIES) if policies is None else list(policies)
    plans = [*CORNERS, *([None] * n_random)]
    out = []
    for filtered in (False, True):
        env = _make(env_id, filtered)
        tot = {"episodes": 0, "violating_episodes": 0, "violation_ticks": 0, "uncertified_ticks": 0,
               "unmodelled_ticks": 0, "intervention_ticks": 0, "ticks": 0, "peak_torque": 0.0}
        for i, name in enumerate(names):
            for j, scales in enumerate(plans):
                pol = make_policy(name)
                pol.reset(np.random.default_rng(100 * i + j))
                env.reset(seed=100 * i + j, options={"scales": scales} if scales is not None else None)
                view = PolicyView(env)
                cost = 0.0
                for _ in range(steps):
                    _, _, _, _, info = env.step(np.clip(pol(view), -1.0, 1.0).astype(np.float32))
                    cost += info["cost"]
                    tot["violation_ticks"] += info["violation_ticks"]
                    tot["unmodelled_ticks"] += info["unmodelled_ticks"]
                    tot["ticks"] += env.unwrapped.frame_skip
                    if filtered:
                        s = info["safety"]
                        tot["uncertified_ticks"] += s["uncertified_ticks"]
                        tot["intervention_ticks"] += s["intervention_ticks"]
                        tot["peak_torque"] = max(tot["peak_torque"], s["peak_torque"])
                tot["episodes"] += 1
                tot["violating_episodes"] += cost > 0
        ctx = {"env": env_id, "filtered": filtered, "steps": steps, "policies": names,
               "scales": "corners + random", "frame_skip": env.unwrapped.frame_skip}
        label = "filtered" if filtered else "unfiltered"
        for k, v in tot.items():
            unit = "N m" if k == "peak_torque" else "count"
            out.append({"name": f"mujoco/{env_id.split('/')[-1]}/{label}/{k}", "value": float(v), "unit": unit,
                        "context": ctx})
    return out


def train_records(env_id: str = "safe_energy_gym/MujocoReacher-v5", steps: int = 4096, n_envs: int = 4) -> list[dict]:
    """PPO (stable-baselines3, MLP, CPU, one torch thread) env steps per second on ``env_id`` without and with
    the filter (``Safe...`` id): one untimed warm-up rollout each, then ``steps`` timed steps each."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    import safe_energy_gym  # noqa: F401

    torch.set_num_threads(1)
    safe_id = env_id.replace("safe_energy_gym/", "safe_energy_gym/Safe")
    out = {}
    for label, eid in (("unfiltered", env_id), ("filtered", safe_id)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            venv = make_vec_env(eid, n_envs=n_envs, seed=0)
            model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=4, seed=0, device="cpu", verbose=0)
            model.learn(total_timesteps=n_envs * 256, progress_bar=False)
            t0 = time.perf_counter()
            model.learn(total_timesteps=steps, reset_num_timesteps=False, progress_bar=False)
            out[label] = steps / (time.perf_counter() - t0)
        venv.close()
    ctx = {"env": env_id, "n_envs": n_envs, "timed_steps": steps, "algo": "PPO MlpPolicy n_steps=256 n_epochs=4"}
    name = env_id.split("/")[-1]
    return [{"name": f"mujoco/{name}/ppo_steps_per_s_unfiltered", "value": out["unfiltered"], "unit": "steps/s", "context": ctx},
            {"name": f"mujoco/{name}/ppo_steps_per_s_filtered", "value": out["filtered"], "unit": "steps/s", "context": ctx},
            {"name": f"mujoco/{name}/ppo_ratio", "value": out["filtered"] / out["unfiltered"], "unit": "x", "context": ctx}]


def run(quick: bool = False, train: bool = False) -> list[dict]:
    recs = []
    for env_id in ENVS:
        recs += cost_records(env_id, steps=10 if quick else 40, repeats=2 if quick else 3)
    steps = {"safe_energy_gym/MujocoReacher-v5": 50}
    for env_id in ENVS:
        recs += safety_records(env_id, steps=15 if quick else steps.get(env_id, 50), n_random=1 if quick else 2)
    if train:
        recs += train_records(steps=1024 if quick else 4096)
    return recs


def format_table(recs: list[dict]) -> str:
    lines = ["| name | value | unit |", "|---|---:|---|"]
    for r in recs:
        lines.append(f"| {r['name']} | {r['value']:.4g} | {r['unit']} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m safe_energy_gym.mujoco.bench")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--train", action="store_true", help="also PPO throughput (needs the [train] extra)")
    ap.add_argument("--only-train", action="store_true")
    args = ap.parse_args(argv)
    recs = train_records(steps=1024 if args.quick else 4096) if args.only_train else run(quick=args.quick, train=args.train)
    print(format_table(recs))
    if args.out:
        p = Path(args.out)
        p.mkdir(parents=True, exist_ok=True)
        (p / "bench_mujoco.json").write_text(json.dumps(recs, indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())


__all__ = ["cost_records", "format_table", "run", "safety_records", "train_records"]
