"""``bench train``: PPO env steps per second with the sampled filter and without it (same env, same run).

Without ``n_envs`` (the default): two PPO models (the pendulum recipe, position constraint, 4 DummyVecEnv
envs) first learn one untimed rollout each (warm-up: compiles, allocates), then in alternating chunks (the
order flips every chunk), so machine noise hits both alike: 2 chunks of 1024 steps each with ``quick``
(2048 steps), else 4 chunks of 5120 (20480 steps each). Records ``train/Pendulum-v0/steps_per_s_filtered``,
``..._unfiltered``, ``..._ratio`` (filtered / unfiltered, target >= 0.9) and the violations each run had
(steps with cost > 0).

With ``n_envs=[8, ...]`` (``bench train --n-envs 8``): for each count N and each of the pendulum and the arm
(position constraint, their recipes), four PPO models learn side by side the same way: {native vector env
(``gym.make_vec(..., vectorization_mode="vector_entry_point")`` through
:class:`~safe_energy_gym.agents.vec_env.GymnasiumVecEnv`), SB3 DummyVecEnv of scalar envs} x {sampled filter,
no filter}. Each chunk is whole rollouts (``quick``: rollouts of 64 steps per env, 2 chunks of one rollout;
else the recipe's ``n_steps``, >= 10 chunks of >= 2048 steps, >= 20480 steps per learner). Records, under
``train/<Env>/n<N>/``:
``<vec>/steps_per_s_filtered`` / ``..._unfiltered`` (vec: native, dummy), ``<vec>/violations_filtered`` /
``..._unfiltered``, and the ratios ``native_filtered_over_dummy_unfiltered`` (the issue's target: >= 1.0),
``native_filtered_over_native_unfiltered``, ``dummy_filtered_over_dummy_unfiltered``,
``native_over_dummy_filtered`` (each also in process CPU time, ``..._cpu``, and as the median over the chunks
of the ratio of neighbouring chunks, ``..._p50`` and ``..._cpu_p50``, which load that changes during the run
hits less, and as the ratio of the learners' fastest chunks, ``..._best``). A cell
whose vector env cannot be built (e.g. an id without a native vector env) is left out with a warning.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
import warnings

#: bench name and recipe key of each env of the ``n_envs`` part
ENVS = {"Pendulum-v0": "pendulum", "ArmReach-v0": "arm"}
VECS = ("native", "dummy")
SAFETIES = {"filtered": "sampled", "unfiltered": "none"}


def _learner(safety: str, n_envs: int, seed: int, env: str = "pendulum", vec: str = "dummy",
             n_steps: int | None = None):
    """(config, env, model, tally, callbacks) of one PPO learner (``n_steps``: override the recipe's rollout)."""
    from ..agents.callbacks import SafetyTally, make_callbacks
    from ..agents.config import make_config
    from ..agents.train import build_ppo, make_vec_env, normalize

    cfg = make_config(env, constraint="position", safety=safety, n_envs=n_envs, seed=seed, checkpoint_every=0)
    if n_steps is not None:
        p = cfg.ppo
        cfg = cfg.replace(ppo=dataclasses.replace(p, n_steps=n_steps, batch_size=min(p.batch_size, n_steps * n_envs)))
    venv = make_vec_env(cfg, vec=vec)
    env_ = normalize(venv, cfg)
    model = build_ppo(cfg, env_)
    tally = SafetyTally()
    callbacks = make_callbacks(tally)
    return cfg, env_, model, tally, callbacks


def _time_alternating(learners: dict, chunks: int, chunk: int,
                      per_chunk: dict | None = None) -> tuple[dict, dict, dict]:
    """Warm up each learner (one untimed rollout + update), then ``chunks`` chunks of ``chunk`` steps each,
    in an order that reverses every chunk; returns (wall s, process CPU s, steps) per learner key
    (``per_chunk``: filled with each learner's list of (wall s, steps, process CPU s) per chunk)."""
    for _, _, model, _, callbacks in learners.values():
        model.learn(total_timesteps=1, callback=callbacks, progress_bar=False)
    wall = dict.fromkeys(learners, 0.0)
    cpu = dict.fromkeys(learners, 0.0)
    steps = dict.fromkeys(learners, 0)
    if per_chunk is not None:
        per_chunk.update({key: [] for key in learners})
    order = list(learners)
    for c in range(chunks):
        for key in order if c % 2 == 0 else order[::-1]:
            _, _, model, _, callbacks = learners[key]
            start = model.num_timesteps
            t0, c0 = time.perf_counter(), time.process_time()
            model.learn(total_timesteps=chunk, callback=callbacks, reset_num_timesteps=False, progress_bar=False)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            wall[key] += dt
            cpu[key] += dc
            steps[key] += model.num_timesteps - start
            if per_chunk is not None:
                per_chunk[key].append((dt, model.num_timesteps - start, dc))
    for _, env, _, _, _ in learners.values():
        env.close()
    return wall, cpu, steps


def run(quick: bool = False, n_envs=None, envs=None) -> list[dict]:
    """Records of PPO training throughput with and without the sampled filter (see the module docstring).

    ``envs``: with ``n_envs``, a subset of :data:`ENVS` (default: all)."""
    from ..agents.deps import import_sb3
    from ..errors import InvalidParameterError

    import_sb3(threads=1)
    if n_envs is not None:
        names = list(ENVS) if envs is None else list(envs)
        unknown = [e for e in names if e not in ENVS]
        if unknown:
            raise InvalidParameterError(f"bench train envs: got {unknown}; expected a subset of {list(ENVS)}.")
        return [r for n in n_envs for name in names for r in _run_vec(quick, int(n), name, ENVS[name])]
    chunks, chunk = (2, 1024) if quick else (4, 5120)
    learners = {s: _learner(s, n_envs=4, seed=0) for s in ("energy", "none")}
    wall, cpu, steps = _time_alternating(learners, chunks, chunk)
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


def _run_vec(quick: bool, n: int, name: str, env: str) -> list[dict]:
    """The four learners {native, dummy} x {filtered, unfiltered} of ``env`` at ``n`` envs (module docstring)."""
    from ..agents.recipes import get_recipe

    if n < 1:
        from ..errors import InvalidParameterError

        raise InvalidParameterError(f"--n-envs: got {n}; expected positive env counts, e.g. 8.")
    n_steps = 64 if quick else get_recipe(env).ppo.n_steps
    rollout = n_steps * n
    # full: chunks of one rollout (>= 2048 steps) each, >= 20480 steps per learner in all, so the per-chunk
    # ratios of neighbouring chunks (run next to each other, order flipped every chunk) give a median that
    # machine load hits less than the totals
    per = max(1, -(-2048 // rollout))
    chunks, chunk = (2, rollout) if quick else (max(10, -(-20480 // (rollout * per))), rollout * per)
    learners = {}
    for vec in VECS:
        for label, safety in SAFETIES.items():
            try:
                learners[(vec, label)] = _learner(safety, n_envs=n, seed=0, env=env, vec=vec, n_steps=n_steps)
            except Exception as exc:  # e.g. no native vector env for this id: leave the cell out, say why
                warnings.warn(f"bench train: {name} n_envs={n} {vec} {label} left out: {exc}", stacklevel=2)
    if not learners:
        return []
    per_chunk: dict = {}
    wall, cpu, steps = _time_alternating(learners, chunks, chunk, per_chunk)
    cfg = next(iter(learners.values()))[0]
    p = cfg.ppo
    ctx = (f"{name} position, SB3 PPO MlpPolicy {list(p.net_arch)}, {n} envs, n_steps {p.n_steps}, batch "
           f"{p.batch_size}, {p.n_epochs} epochs, 1 torch thread, VecNormalize; warm-up rollout, then {chunks} "
           f"alternating chunks of {chunk} steps per learner; native = gym.make_vec(vector_entry_point) through "
           "GymnasiumVecEnv, dummy = SB3 DummyVecEnv of scalar envs; filtered = the sampled filter (closed-form) "
           "at every actuator tick")
    base = f"train/{name}/n{n}"
    sps = {k: steps[k] / wall[k] for k in learners}
    cps = {k: steps[k] / cpu[k] for k in learners}
    recs = []
    for (vec, label), (_, _, _, tally, _) in learners.items():
        recs.append({"name": f"{base}/{vec}/steps_per_s_{label}", "value": sps[(vec, label)], "unit": "steps/s",
                     "context": ctx})
        recs.append({"name": f"{base}/{vec}/violations_{label}", "value": tally.violations, "unit": "steps",
                     "context": ctx + f"; steps with cost > 0 in {steps[(vec, label)]} timed training steps "
                                      "(and the warm-up)"})
    ratios = {"native_filtered_over_dummy_unfiltered": (("native", "filtered"), ("dummy", "unfiltered"),
                                                        "target >= 1.0"),
              "native_filtered_over_native_unfiltered": (("native", "filtered"), ("native", "unfiltered"), ""),
              "dummy_filtered_over_dummy_unfiltered": (("dummy", "filtered"), ("dummy", "unfiltered"), ""),
              "native_over_dummy_filtered": (("native", "filtered"), ("dummy", "filtered"), "")}
    for rname, (a, b, note) in ratios.items():
        if a in learners and b in learners:
            what = f"; {'/'.join(a)} steps/s over {'/'.join(b)}" + (f", {note}" if note else "")
            recs.append({"name": f"{base}/{rname}", "value": sps[a] / sps[b], "unit": "x", "context": ctx + what})
            recs.append({"name": f"{base}/{rname}_cpu", "value": cps[a] / cps[b], "unit": "x",
                         "context": ctx + what + "; in process CPU time (less sensitive to other load)"})
            for suffix, col, how in (("_p50", 0, ""), ("_cpu_p50", 2, " in process CPU time")):
                rounds = sorted((ca[1] / ca[col]) / (cb[1] / cb[col]) for ca, cb in zip(per_chunk[a], per_chunk[b]))
                recs.append({"name": f"{base}/{rname}{suffix}", "value": statistics.median(rounds), "unit": "x",
                             "context": ctx + what + f"; median over the {len(rounds)} chunks of the per-chunk "
                             f"ratio{how} (min {rounds[0]:.3f}, max {rounds[-1]:.3f}): neighbouring chunks, less "
                             "sensitive to load that changes during the run"})
            best_a, best_b = (max(c[1] / c[0] for c in per_chunk[k]) for k in (a, b))
            recs.append({"name": f"{base}/{rname}_best", "value": best_a / best_b, "unit": "x",
                         "context": ctx + what + "; steps/s of each learner's fastest chunk (other load only "
                         "slows a chunk down: the least disturbed chunks compared)"})
    return recs
