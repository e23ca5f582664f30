"""``bench train``: PPO env steps per second with the energy filter and without it (same env, same run).

Two PPO models (the pendulum recipe, position constraint) first learn one untimed rollout each (warm-up),
then in alternating chunks (the order flips every chunk), so machine noise hits both alike: 2 chunks of
1024 steps each with ``quick`` (2048 steps), else 4 chunks of 5120 (20480 steps each).
Records ``train/Pendulum-v0/steps_per_s_filtered``, ``..._unfiltered``, ``..._ratio`` (filtered /
unfiltered, target >= 0.9) and the violations each run had (steps with cost > 0).
"""

from __future__ import annotations

import time


def _learner(safety: str, n_envs: int, seed: int):
    from ..agents.callbacks import SafetyTally, make_callbacks
    from ..agents.config import make_config
    from ..agents.train import build_ppo, make_vec_env, normalize

    cfg = make_config("pendulum", constraint="position", safety=safety, n_envs=n_envs, seed=seed,
                      checkpoint_every=0)
    env = normalize(make_vec_env(cfg), cfg)
    model = build_ppo(cfg, env)
    tally = SafetyTally()
    callbacks = make_callbacks(tally)
    return cfg, env, model, tally, callbacks


def run(quick: bool = False, n_envs=None) -> list[dict]:
    if n_envs is not None:  # being built (issue 13)
        from ..errors import InvalidParameterError

        raise InvalidParameterError("--n-envs: not available yet for this benchmark part.")
    """Records of PPO training throughput with and without the energy filter (see the module docstring)."""
    from ..agents.deps import import_sb3

    import_sb3(threads=1)
    chunks, chunk = (2, 1024) if quick else (4, 5120)
    learners = {s: _learner(s, n_envs=4, seed=0) for s in ("energy", "none")}
    for _, _, model, _, callbacks in learners.values():  # warm-up: one rollout + update, not timed
        model.learn(total_timesteps=1, callback=callbacks, progress_bar=False)
    wall = dict.fromkeys(learners, 0.0)
    cpu = dict.fromkeys(learners, 0.0)
    steps = dict.fromkeys(learners, 0)
    order = list(learners)
    for c in range(chunks):
        for s in order if c % 2 == 0 else order[::-1]:
            _, _, model, _, callbacks = learners[s]
            start = model.num_timesteps
            t0, c0 = time.perf_counter(), time.process_time()
            model.learn(total_timesteps=chunk, callback=callbacks, reset_num_timesteps=False, progress_bar=False)
            wall[s] += time.perf_counter() - t0
            cpu[s] += time.process_time() - c0
            steps[s] += model.num_timesteps - start
    for _, env, _, _, _ in learners.values():
        env.close()
    cfg = learners["energy"][0]
    p = cfg.ppo
    ctx = (f"Pendulum-v0 position, SB3 PPO MlpPolicy {list(p.net_arch)}, {cfg.n_envs} DummyVecEnv envs, "
           f"n_steps {p.n_steps}, batch {p.batch_size}, {p.n_epochs} epochs, 1 torch thread, VecNormalize; "
           f"warm-up rollout, then {chunks} alternating chunks of {chunk} steps each; energy = EnergyCBFSafetyWrapper (sampled, "
           "closed-form) at every actuator tick")
    sps_f = steps["energy"] / wall["energy"]
    sps_u = steps["none"] / wall["none"]
    name = "train/Pendulum-v0"
    return [
        {"name": f"{name}/steps_per_s_filtered", "value": sps_f, "unit": "steps/s", "context": ctx},
        {"name": f"{name}/steps_per_s_unfiltered", "value": sps_u, "unit": "steps/s", "context": ctx},
        {"name": f"{name}/steps_per_s_ratio", "value": sps_f / sps_u, "unit": "x",
         "context": ctx + "; filtered / unfiltered, target >= 0.9"},
        {"name": f"{name}/steps_per_cpu_s_ratio", "value": (steps["energy"] / cpu["energy"])
         / (steps["none"] / cpu["none"]), "unit": "x",
         "context": ctx + "; the same ratio in process CPU time (less sensitive to other load on the machine)"},
        {"name": f"{name}/violations_filtered", "value": learners["energy"][3].violations, "unit": "steps",
         "context": ctx + f"; steps with cost > 0 in {steps['energy']} training steps"},
        {"name": f"{name}/violations_unfiltered", "value": learners["none"][3].violations, "unit": "steps",
         "context": ctx + f"; steps with cost > 0 in {steps['none']} training steps"},
    ]
