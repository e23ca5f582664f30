"""Train SB3 PPO with the safety filter: :func:`train` (what ``safe-energy-gym train`` runs).

Everything a run writes goes into one folder (see :mod:`~safe_energy_gym.agents.storage`), locked for
the whole call and, on ``resume=True``, checked whole before anything is written; ``resume=True``
loads the model and the VecNormalize statistics from it, continues the step count and appends to the
TensorBoard run and the Monitor CSVs. Every constraint violation during training (a step with
``info["cost"] > 0`` in any env) is counted; the total is in the returned summary and ``train_summary.json``.
With ``n_envs`` > 1 the envs are the id's native vector env (``gym.make_vec(...,
vectorization_mode="vector_entry_point")``: physics and filter batched over the envs) through
:class:`~safe_energy_gym.agents.vec_env.GymnasiumVecEnv`, else (one env, an id without a vector entry point, or
``vec="dummy"``) SB3's DummyVecEnv of scalar envs in Monitors; both write the same folder (one Monitor CSV per
env, the same TensorBoard tags). stable-baselines3 and torch are imported inside the functions.
"""

from __future__ import annotations

import importlib.util
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import __version__
from .callbacks import SafetyTally, make_callbacks
from .config import VEC_CHOICES, TrainConfig
from .deps import import_sb3
from .envs import EPISODE_INFO_KEYS, check_buildable, make_env_from_config
from .storage import (
    MODEL,
    MONITOR_DIR,
    SUMMARY,
    TB_DIR,
    RunDirError,
    check_can_create,
    check_out_dir_for_training,
    check_writable,
    load_run,
    lock_run_dir,
    make_dirs,
    remove_created_dirs,
    remove_stale_temporaries,
    save_config,
    save_model,
    save_vecnormalize,
    write_json_atomic,
)


def vector_env_id(config: TrainConfig) -> str:
    """The id whose native vector env ``config`` trains on: the env id, or its ``Safe...`` twin when filtered."""
    from ..safe_envs import safe_id

    return config.env_id if config.formulation is None else safe_id(config.env_id)


def resolve_vec(config: TrainConfig, vec: str = "auto") -> str:
    """``"native"`` or ``"dummy"``: which vectorization ``make_vec_env(config, vec=vec)`` builds."""
    from .. import register_envs
    from ..errors import InvalidParameterError

    if vec not in VEC_CHOICES:
        raise InvalidParameterError(f"--vec: got {vec!r}; expected one of {', '.join(VEC_CHOICES)}.")
    if vec == "dummy":
        return "dummy"
    register_envs()
    import_sb3(config.torch_threads)
    from .vec_env import has_vector_entry_point

    native_ok = has_vector_entry_point(vector_env_id(config))
    if vec == "native" and not native_ok:
        raise InvalidParameterError(
            f"--vec native: {vector_env_id(config)} has no native vector env (no vector_entry_point); "
            "pass --vec dummy (or auto) to train on SB3's DummyVecEnv of scalar envs."
        )
    return "native" if native_ok and (vec == "native" or config.n_envs > 1) else "dummy"


def make_vec_env(config: TrainConfig, monitor_dir: Path | None = None, append_monitor: bool = False,
                 vec: str = "auto") -> Any:
    """``config.n_envs`` filtered envs as one SB3 ``VecEnv`` recording the episode cost (``vec``: see
    :data:`VEC_CHOICES`): the native vector env in a
    :class:`~safe_energy_gym.agents.vec_env.GymnasiumVecEnv`, or a ``DummyVecEnv`` of envs each in an SB3
    ``Monitor``; with ``monitor_dir`` either writes one Monitor CSV per env there."""
    import_sb3(config.torch_threads)
    if resolve_vec(config, vec) == "native":
        from .vec_env import GymnasiumVecEnv, make_vector_env

        kwargs: dict[str, Any] = {"constraint": config.constraint, "mass_range": tuple(config.mass_range)}
        if config.formulation is not None:
            kwargs.update(formulation=config.formulation, backend=config.backend)
        venv = make_vector_env(vector_env_id(config), config.n_envs, **kwargs)
        try:
            return GymnasiumVecEnv(venv, monitor_dir=monitor_dir, append_monitor=append_monitor,
                                   env_id=config.env_id, info_keywords=EPISODE_INFO_KEYS)
        except BaseException:
            venv.close()
            raise
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    if monitor_dir is not None:
        Path(monitor_dir).mkdir(parents=True, exist_ok=True)

    def factory(rank: int):
        def init():
            env = make_env_from_config(config)
            filename = None if monitor_dir is None else str(Path(monitor_dir) / str(rank))
            return Monitor(env, filename=filename, info_keywords=EPISODE_INFO_KEYS,
                           override_existing=not append_monitor)

        return init

    return DummyVecEnv([factory(i) for i in range(config.n_envs)])


def normalize(vec: Any, config: TrainConfig, stats: Any = None) -> Any:
    """Wrap ``vec`` in VecNormalize per ``config`` (or re-attach the saved ``stats``); no-op if disabled."""
    from stable_baselines3.common.vec_env import VecNormalize

    if not (config.normalize_obs or config.normalize_reward):
        return vec
    if stats is not None:
        stats.set_venv(vec)
        stats.training = True
        stats.norm_reward = config.normalize_reward
        return stats
    return VecNormalize(vec, norm_obs=config.normalize_obs, norm_reward=config.normalize_reward,
                        clip_obs=config.clip_obs, gamma=config.ppo.gamma)


def build_ppo(config: TrainConfig, env: Any, tensorboard_log: str | None = None, verbose: int = 0) -> Any:
    """SB3 ``PPO("MlpPolicy", env, ...)`` with the hyperparameters of ``config.ppo``."""
    import_sb3(config.torch_threads)
    import torch
    from stable_baselines3 import PPO

    p = config.ppo
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[p.activation]
    policy_kwargs = {
        "net_arch": {"pi": list(p.net_arch), "vf": list(p.net_arch)},
        "activation_fn": activation,
        "log_std_init": p.log_std_init,
    }
    return PPO(
        "MlpPolicy", env, learning_rate=p.learning_rate, n_steps=p.n_steps, batch_size=p.batch_size,
        n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
        ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, use_sde=p.use_sde,
        sde_sample_freq=p.sde_sample_freq, policy_kwargs=policy_kwargs, tensorboard_log=tensorboard_log,
        seed=config.seed, device=config.device, verbose=verbose,
    )


def _tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


def _progress_bar_ok(requested: bool) -> bool:
    from .deps import has_progress_bar_deps

    if requested and not has_progress_bar_deps():
        warnings.warn('the progress bar needs tqdm and rich (pip install "safe-energy-gym[train]"); '
                      "training without it.", stacklevel=3)
        return False
    return requested


def _episode_stats(model) -> dict:
    eps = list(model.ep_info_buffer or [])
    if not eps:
        return {"mean_return_last100": None, "mean_episode_cost_last100": None}
    return {
        "mean_return_last100": sum(e["r"] for e in eps) / len(eps),
        "mean_episode_cost_last100": sum(e.get("episode_cost", 0.0) for e in eps) / len(eps),
    }


def train(config: TrainConfig, out: str | os.PathLike[str], resume: bool = False, progress_bar: bool = True,
          verbose: int = 0, log: Callable[[str], object] | None = None, vec: str = "auto") -> dict[str, Any]:
    """Train (or, with ``resume``, continue) PPO per ``config``; write the run into ``out``; return the summary.

    ``config.timesteps`` env steps are added to the model's count (so a resumed run continues it).
    ``log(msg)`` (optional) receives one-line progress notes. ``vec`` (:data:`VEC_CHOICES`): the native vector
    env (default when ``config.n_envs`` > 1 and the id has one) or SB3's DummyVecEnv; either gives the same run
    folder, and a run may be resumed with the other. The summary (also ``train_summary.json``):
    ``timesteps_total``, ``timesteps_this_run``, ``violations_total`` / ``violations_this_run`` (steps with
    cost > 0, all envs), ``safety`` (the :class:`SafetyTally` totals), ``vec_env`` (native | dummy), timing
    and episode statistics.

    ``out`` is locked (exclusively) for the whole call: another process training or evaluating into it
    gets a :class:`~safe_energy_gym.agents.storage.RunDirBusyError`. With ``resume`` the whole folder is
    read and checked (:func:`~safe_energy_gym.agents.storage.load_run`) before anything is written; a
    damaged or incomplete folder is a :class:`RunDirError` and is left unchanged.
    """
    out = Path(out)
    what = "train --resume" if resume else "train"
    if resume:
        check_out_dir_for_training(out, resume)
    else:
        check_can_create(out)
    import_sb3(config.torch_threads)
    import torch

    if config.device == "cuda" and not torch.cuda.is_available():
        from ..errors import InvalidParameterError

        raise InvalidParameterError("--device cuda: torch sees no CUDA device here; pass --device cpu (or auto).")
    kind = resolve_vec(config, vec)  # an unknown --vec, or native for an id without one, fails before anything
    if not resume:  # (on resume, load_run builds the env: a damaged folder is reported before any env warning)
        check_buildable(config)  # fails on an unsupported env/filter combination before anything is written
    created = None if resume else make_dirs(out)
    with lock_run_dir(out, exclusive=True, what=what):
        try:
            check_out_dir_for_training(out, resume)  # again, now that no other process can change it
            folder = load_run(out, what, config) if resume else None
            check_writable(out)
            remove_stale_temporaries(out)
            return _train_locked(config, out, folder, progress_bar, verbose, log, kind)
        except BaseException:
            remove_created_dirs(out, created)  # only if still empty: a failure before anything was written
            raise


def _train_locked(config: TrainConfig, out: Path, folder, progress_bar: bool, verbose: int, log,
                  vec: str = "dummy") -> dict:
    """The body of :func:`train`, with ``out`` locked and (``folder``: the loaded run on resume) checked."""
    from stable_baselines3 import PPO

    resume = folder is not None
    previous = folder.summary if resume else {}
    tb = str(out / TB_DIR) if _tensorboard_available() else None
    if tb is None:
        warnings.warn('TensorBoard is not installed: no logs (pip install "safe-energy-gym[train]").', stacklevel=3)
    try:
        venv = make_vec_env(config, monitor_dir=out / MONITOR_DIR, append_monitor=resume, vec=vec)
    except OSError as exc:
        raise RunDirError(f"--out: cannot write the Monitor logs into {out / MONITOR_DIR} ({exc}); fix the "
                          "folder's permissions, or choose another --out.") from exc
    env = normalize(venv, config, folder.stats if resume else None)
    try:
        if resume:
            model = PPO.load(out / MODEL, env=env, device=config.device, tensorboard_log=tb, verbose=verbose)
            model.set_random_seed(config.seed + model.num_timesteps)
        else:
            model = build_ppo(config, env, tensorboard_log=tb, verbose=verbose)
    except BaseException:
        env.close()
        raise
    start_steps = int(model.num_timesteps)
    tally = SafetyTally(previous.get("safety"))
    runs = int(previous.get("runs", 0)) + 1
    t0 = time.perf_counter()

    def summary(finished: bool) -> dict:
        wall = time.perf_counter() - t0
        steps = int(model.num_timesteps) - start_steps
        s = tally.summary()
        return {
            "library_version": __version__, "env_id": config.env_id, "constraint": config.constraint,
            "safety_filter": config.safety, "backend": config.backend, "finished": finished, "runs": runs,
            "vec_env": vec, "n_envs": config.n_envs,
            "timesteps_total": int(model.num_timesteps), "timesteps_this_run": steps,
            "violations_total": s["violations"], "violations_this_run": s["this_run"]["violations"],
            "wall_s_this_run": wall, "steps_per_s_this_run": steps / wall if wall > 0 else None,
            **_episode_stats(model), "safety": s,
        }

    def checkpoint(finished: bool = False) -> dict:
        # config first: a folder with a model.zip always has the config.json that goes with it
        s = summary(finished)
        try:
            save_config(out, config)
            if env is not venv:
                save_vecnormalize(out, env)
            save_model(out, model)
            write_json_atomic(out / SUMMARY, s)
        except OSError as exc:
            raise RunDirError(f"--out: cannot write the checkpoint into {out} ({exc}); the files already there "
                              "are whole (each is replaced atomically): free space or fix permissions, then "
                              "--resume.") from exc
        return s

    callbacks = make_callbacks(tally, checkpoint, config.checkpoint_every)
    if log:
        log(f"training {config.env_id} ({config.constraint}), safety filter: {config.safety}, "
            f"{config.timesteps} steps from step {start_steps}, {config.n_envs} envs ({vec} vector env) -> {out}")
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="rich is experimental")  # tqdm.rich, used by SB3's bar
            model.learn(total_timesteps=config.timesteps, callback=callbacks, tb_log_name="PPO",
                        reset_num_timesteps=not resume, progress_bar=_progress_bar_ok(progress_bar))
    except KeyboardInterrupt:
        checkpoint(finished=False)
        raise
    finally:
        env.close()
    return checkpoint(finished=True)
