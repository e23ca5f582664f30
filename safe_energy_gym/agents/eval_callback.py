"""``SafetyEvalCallback``: SB3's ``EvalCallback`` that also logs the evaluation episodes' cost.

A drop-in replacement (same arguments, same ``eval/mean_reward``, best-model saving, early stopping):

    from safe_energy_gym.agents.eval_callback import SafetyEvalCallback
    eval_env = make_vec_env("safe_energy_gym/SafePendulum-v0", n_envs=1)
    model.learn(10_000, callback=SafetyEvalCallback(eval_env, eval_freq=2_000, n_eval_episodes=5))

At every evaluation it records (TensorBoard, stdout, CSV, whatever the model's logger writes), as the mean
over the evaluation episodes: ``eval/mean_episode_cost`` (violating steps per episode),
``eval/mean_episode_violation_ticks`` and ``eval/mean_episode_interventions``; their per-evaluation lists
are kept in :attr:`SafetyEvalCallback.evaluations_cost`. The values come from the episode-cost keys of
:mod:`safe_energy_gym.episode_cost` when the eval env has the tally (the ``Safe...`` ids do), else from
the callback's own sum of ``info["cost"]``, ``info["violation_ticks"]`` and ``info["safety"]["intervened"]``.
Importing this module imports stable-baselines3 (the ``train`` extra).
"""

from __future__ import annotations

from typing import Any

from ..episode_cost import EPISODE_INFO_KEYS
from .deps import import_sb3

import_sb3(threads=0)  # (0: leave torch's thread count as the caller set it)
from stable_baselines3.common.callbacks import EvalCallback  # noqa: E402

#: logger keys, in the order of :data:`~safe_energy_gym.episode_cost.EPISODE_INFO_KEYS`.
EVAL_LOG_KEYS: tuple[str, str, str] = ("eval/mean_episode_cost", "eval/mean_episode_violation_ticks",
                                       "eval/mean_episode_interventions")


class SafetyEvalCallback(EvalCallback):
    """``EvalCallback`` (all its arguments) plus the evaluation episodes' cost (see the module doc)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._running: dict[int, list[float]] = {}
        self._episodes: list[tuple[float, float, float]] = []
        #: per evaluation: the list of (episode_cost, violation_ticks, interventions) of its episodes.
        self.evaluations_cost: list[list[tuple[float, float, float]]] = []

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            self._running, self._episodes = {}, []
        cont = super()._on_step()
        if evaluating:
            self.evaluations_cost.append(list(self._episodes))
        return cont

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        i = int(locals_.get("i", 0))
        info = locals_["info"]
        run = self._running.setdefault(i, [0.0, 0.0, 0.0])
        run[0] += float(info.get("cost", 0.0))
        run[1] += float(info.get("violation_ticks", 0))
        safety = info.get("safety")
        run[2] += float(bool(isinstance(safety, dict) and safety.get("intervened")))
        if locals_["done"]:
            vals = tuple(float(info.get(key, run[j])) for j, key in enumerate(EPISODE_INFO_KEYS))
            self._running.pop(i, None)
            self._episodes.append(vals)  # type: ignore[arg-type]
            for key, v in zip(EVAL_LOG_KEYS, vals):
                self.logger.record_mean(key, v)  # averaged over the episodes, written at the eval's dump
