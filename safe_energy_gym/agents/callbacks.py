"""Training callbacks: safety metrics per rollout (TensorBoard ``safety/*``) and atomic checkpoints.

:class:`SafetyTally` is plain Python (testable without SB3): it reads the ``infos`` of every vectorized
step (the per-env dicts, or the batched arrays where the vec env hands them over). :func:`make_callbacks`
wraps it in SB3 ``BaseCallback`` subclasses (SB3 is imported lazily).

TensorBoard tags written at the end of every rollout:
``safety/violations`` (steps with ``info["cost"] > 0`` so far, over all envs and runs of this folder),
``safety/violations_rollout``, ``safety/cost_rate`` (violating steps / steps in the rollout),
``safety/intervention_rate`` (steps where the filter changed the torque / steps), ``safety/h_min`` (min h
over the rollout), ``safety/fallbacks`` (OSQP failures caught in the rollout), ``safety/uncertified``
(ticks whose torque was not proven admissible, in the rollout) and ``safety/ep_cost_mean`` (mean violating
steps per episode over the last 100 episodes).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .vector_infos import info_column, info_columns, split_vector_infos

#: (key, default) of the entries of ``info["safety"]`` the tally reads (as :meth:`SafetyTally.update` reads them)
_SAFETY_DEFAULTS = (("intervened", None), ("fallbacks", 0), ("uncertified_ticks", 0), ("certified", True))


class SafetyTally:
    """Counts what the safety signals of ``info`` report, per rollout and in total.

    ``previous``: totals of earlier runs of the same folder (from ``train_summary.json``) to continue.
    """

    TOTAL_KEYS = ("steps", "violations", "violation_ticks", "interventions", "fallbacks", "uncertified_ticks",
                  "uncertified_steps", "episodes")

    #: steps of batched infos held before they are counted (the counts are read, or this many are waiting)
    PENDING_STEPS = 512

    def __init__(self, previous: dict | None = None) -> None:
        prev = previous or {}
        self.prev = {k: int(prev.get(k, 0)) for k in self.TOTAL_KEYS}
        self._run = dict.fromkeys(self.TOTAL_KEYS, 0)
        h = prev.get("h_min")
        self.h_min_prev = math.inf if h is None else float(h)
        self._h_min_run = math.inf
        #: (batched infos, num_envs, episodes ended) of steps not counted yet (:meth:`update`, :meth:`_flush`)
        self._pending: list[tuple[dict[str, Any], int, int]] = []
        self._new_rollout()

    def _new_rollout(self) -> None:
        self._roll = dict.fromkeys(self.TOTAL_KEYS, 0)
        self._h_min_roll = math.inf

    # the counts, with every step handed over so far counted
    @property
    def run(self) -> dict[str, int]:
        """This run's totals (keys :attr:`TOTAL_KEYS`)."""
        self._flush()
        return self._run

    @property
    def roll(self) -> dict[str, int]:
        """The current rollout's totals (keys :attr:`TOTAL_KEYS`)."""
        self._flush()
        return self._roll

    @property
    def h_min_run(self) -> float:
        self._flush()
        return self._h_min_run

    @property
    def h_min_roll(self) -> float:
        self._flush()
        return self._h_min_roll

    def update(self, infos: Sequence[dict[str, Any]], dones: Sequence[bool] | None = None) -> None:
        """Add one vectorized step: ``infos`` is the list of per-env info dicts, ``dones`` their done flags.

        Where ``infos`` carries the step's batched Gymnasium infos (``infos.vector_infos``, as
        :class:`~safe_energy_gym.agents.vec_env.GymnasiumVecEnv` gives on a step where no episode ended) the
        tally reads those arrays instead of the per-env dicts, and counts them with the next steps', at once,
        when its counts are read (or :attr:`PENDING_STEPS` steps wait): the same counts as :meth:`update_vector`
        step by step. Those arrays must stay as the vector env returned them (they do: see
        :class:`~safe_energy_gym.agents.vec_env.VectorStepInfos`)."""
        vector = getattr(infos, "vector_infos", None)
        if vector is not None:  # counted later, many steps at once (_flush): the same counts
            if dones is None:
                ended = 0
            else:
                ended = len([x for x in (dones.tolist() if isinstance(dones, np.ndarray) else dones)[:len(infos)] if x])
            self._pending.append((vector, len(infos), ended))
            if len(self._pending) >= self.PENDING_STEPS:
                self._flush()
            return
        d = dict.fromkeys(self.TOTAL_KEYS, 0)
        h_min = math.inf
        for i, info in enumerate(infos):
            d["steps"] += 1
            if info.get("cost", 0.0) > 0:
                d["violations"] += 1
            d["violation_ticks"] += int(info.get("violation_ticks", 0))
            h = info.get("h_min")
            if h is not None and h < h_min:
                h_min = float(h)
            s = info.get("safety")
            if s is not None:
                if s.get("intervened"):
                    d["interventions"] += 1
                d["fallbacks"] += int(s.get("fallbacks", 0))
                d["uncertified_ticks"] += int(s.get("uncertified_ticks", 0))
                if not s.get("certified", True):
                    d["uncertified_steps"] += 1
            if dones is not None and dones[i]:
                d["episodes"] += 1
        self._add(d, h_min)

    def update_vector(self, infos: dict[str, Any], num_envs: int, dones: Sequence[bool] | None = None) -> bool:
        """Add one vectorized step from Gymnasium's batched ``infos`` of ``num_envs`` envs (per-env arrays with
        ``"_key"`` masks), without per-env dicts: the same counts as :meth:`update` on
        ``split_vector_infos(infos, num_envs)``. Returns False (and adds nothing) where a value the tally reads
        is not one scalar per env (then pass the per-env dicts to :meth:`update`)."""
        cost = info_column(infos, "cost", num_envs, 0.0)
        ticks = info_column(infos, "violation_ticks", num_envs, 0)
        hs = info_column(infos, "h_min", num_envs)
        safety = info_columns(infos, "safety", num_envs, _SAFETY_DEFAULTS)
        if cost is None or ticks is None or hs is None or safety is None:
            return False
        intervened, fallbacks, uncertified, certified = safety
        if dones is not None and isinstance(dones, np.ndarray):
            dones = dones.tolist()
        d = {
            "steps": num_envs,
            "violations": len([c for c in cost if c > 0]),
            "violation_ticks": sum(map(int, ticks)),
            "interventions": len([x for x in intervened if x]),
            "fallbacks": sum(map(int, fallbacks)),
            "uncertified_ticks": sum(map(int, uncertified)),
            "uncertified_steps": len([x for x in certified if not x]),
            "episodes": 0 if dones is None else len([x for x in dones[:num_envs] if x]),
        }
        h_min = math.inf
        for h in hs:
            if h is not None and h < h_min:
                h_min = float(h)
        self._add(d, h_min)
        return True

    def _add(self, d: dict[str, int], h_min: float) -> None:
        """Add counts ``d`` (keys :attr:`TOTAL_KEYS`) and their minimum h."""
        for k, v in d.items():
            if v:
                self._roll[k] += v
                self._run[k] += v
        if h_min < self._h_min_roll:
            self._h_min_roll = h_min
            self._h_min_run = min(self._h_min_run, h_min)

    def _flush(self) -> None:
        """Count the pending steps: those whose read values are numeric 1-D arrays of one entry per env (with
        boolean masks) in one numpy pass, any other one by :meth:`update_vector` (or its per-env dicts)."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        batch = _ColumnBatch()
        slow = [step for step in pending if not batch.add(*step)]
        counted = batch.counts()
        if counted is None:
            slow = pending
        else:
            self._add(*counted)
        for infos, n, ended in slow:
            if not self.update_vector(infos, n):
                self.update(split_vector_infos(infos, n))
            self._add({"episodes": ended}, math.inf)

    @property
    def violations(self) -> int:
        """Violating steps so far, over all envs and all runs of the folder."""
        return self.prev["violations"] + self.run["violations"]

    def end_rollout(self) -> dict:
        """Return the rollout's metrics (the ``safety/*`` scalars) and start a new rollout."""
        r = self.roll  # (counts the pending steps)
        steps = max(r["steps"], 1)
        metrics = {
            "safety/violations": self.violations,
            "safety/violations_rollout": r["violations"],
            "safety/cost_rate": r["violations"] / steps,
            "safety/intervention_rate": r["interventions"] / steps,
            "safety/h_min": self.h_min_roll if math.isfinite(self.h_min_roll) else float("nan"),
            "safety/fallbacks": r["fallbacks"],
            "safety/uncertified": r["uncertified_ticks"],
        }
        self._new_rollout()
        return metrics

    def summary(self) -> dict:
        """Totals over all runs of the folder, and ``this_run`` (JSON-ready; h_min None if no step yet)."""
        def fin(x):
            return x if math.isfinite(x) else None

        return {
            **{k: self.prev[k] + self.run[k] for k in self.TOTAL_KEYS},
            "h_min": fin(min(self.h_min_prev, self.h_min_run)),
            "this_run": {**self.run, "h_min": fin(self.h_min_run)},
        }


class _ColumnBatch:
    """The values :class:`SafetyTally` reads, gathered over many steps of batched infos and counted at once
    (:meth:`counts`: the same counts as :meth:`SafetyTally.update_vector` step by step)."""

    #: (key, sub) read, in the order of :meth:`counts`
    KEYS = (("cost", None), ("violation_ticks", None), ("h_min", None), ("safety", "intervened"),
            ("safety", "fallbacks"), ("safety", "uncertified_ticks"), ("safety", "certified"))
    #: entries the per-step path reads with int()
    INTS = frozenset((1, 4, 5))

    def __init__(self) -> None:
        self.values: list[list[np.ndarray]] = [[] for _ in self.KEYS]
        self.masks: list[list[np.ndarray | None]] = [[] for _ in self.KEYS]  # each value's own "_key" mask
        self.outer: list[np.ndarray | None] = []  # each step's info["_safety"] (where it has info["safety"])
        self.env_steps = 0
        self.episodes = 0

    def add(self, infos: dict[str, Any], n: int, ended: int) -> bool:
        """Gather one step (``n`` envs, ``ended`` episodes ended); False (nothing gathered) where a read value or
        its mask is not a 1-D numpy array of ``n`` entries (dtypes are checked by :meth:`counts`), or where the
        step has ``info["safety"]`` but not every one of its read entries."""
        shape = (n,)
        got = []
        for k, name in _TOP_KEYS:
            value = infos.get(name, _NONE)
            if value is _NONE:  # absent: its default, which counts nothing
                continue
            mask = infos.get("_" + name)
            if type(value) is not np.ndarray or value.shape != shape or (
                    mask is not None and (type(mask) is not np.ndarray or mask.shape != shape)):
                return False
            got.append((k, value, mask))
        safety = infos.get("safety", _NONE)
        if safety is not _NONE:
            outer = infos.get("_safety")
            if type(safety) is not dict or (outer is not None and (type(outer) is not np.ndarray
                                                                    or outer.shape != shape)):
                return False
            for k, name in _SAFETY_KEYS:
                value = safety.get(name, _NONE)
                mask = safety.get("_" + name)
                if type(value) is not np.ndarray or value.shape != shape or (
                        mask is not None and (type(mask) is not np.ndarray or mask.shape != shape)):
                    return False  # (an absent entry too: the per-step path counts such a step)
                got.append((k, value, mask))
            self.outer.append(outer)
        for k, value, mask in got:
            self.values[k].append(value)
            self.masks[k].append(mask)
        self.env_steps += n
        self.episodes += ended
        return True

    def counts(self) -> tuple[dict[str, int], float] | None:
        """(counts by :attr:`SafetyTally.TOTAL_KEYS`, minimum h) of the gathered steps; None where a value is
        not numeric (bool, int, float; a count finite) or a mask not boolean: count those steps one by one."""
        outer = _join_masks(self.outer)
        if outer is False:
            return None
        present = []
        for k, (values, masks) in enumerate(zip(self.values, self.masks)):
            if not values:
                present.append(np.zeros(0))
                continue
            v = np.concatenate(values)
            if v.dtype.kind not in "biuf" or (k in self.INTS and v.dtype.kind == "f" and not np.isfinite(v).all()):
                return None  # (int() of a non-finite count raises in the per-step path)
            m = _join_masks(masks)
            if m is False:
                return None
            if k >= len(_TOP_KEYS) and outer is not None:
                m = outer if m is None else m & outer
            present.append(v if m is None else v[m])
        cost, ticks, hs, intervened, fallbacks, uncertified, certified = present
        h_min = math.inf
        if hs.size:
            h = float(np.fmin.reduce(hs))  # (NaN never lowers the minimum, as in the per-step path)
            if h < h_min:
                h_min = h
        d = {
            "steps": self.env_steps,
            "violations": int(np.count_nonzero(cost > 0)),
            "violation_ticks": int(ticks.astype(np.int64).sum()),
            "interventions": int(np.count_nonzero(intervened)),
            "fallbacks": int(fallbacks.astype(np.int64).sum()),
            "uncertified_ticks": int(uncertified.astype(np.int64).sum()),
            "uncertified_steps": int(np.count_nonzero(certified == 0)),
            "episodes": self.episodes,
        }
        return d, h_min


#: marks an absent entry
_NONE = object()
#: (index in _ColumnBatch.KEYS, name) of the top-level entries and of info["safety"]'s
_TOP_KEYS = ((0, "cost"), (1, "violation_ticks"), (2, "h_min"))
_SAFETY_KEYS = ((3, "intervened"), (4, "fallbacks"), (5, "uncertified_ticks"), (6, "certified"))


def _join_masks(masks: list[np.ndarray | None]) -> np.ndarray | bool | None:
    """The masks of the gathered steps end to end (all True for a step without one); None where no step has
    one; False where one is not boolean."""
    if all(m is None for m in masks):
        return None
    n = next(m for m in masks if m is not None).shape[0]
    joined = np.concatenate([np.ones(n, dtype=bool) if m is None else m for m in masks])
    return joined if joined.dtype.kind == "b" else False


def make_callbacks(tally: SafetyTally, checkpoint: Callable[[], object] | None = None,
                   checkpoint_every: int = 0) -> list[Any]:
    """SB3 callbacks: the safety metrics, and (if ``checkpoint``) ``checkpoint()`` every ``checkpoint_every`` steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class SafetyMetricsCallback(BaseCallback):
        """Feeds ``self.locals["infos"]`` to the tally; records ``safety/*`` at each rollout end."""

        def _on_step(self) -> bool:
            tally.update(self.locals["infos"], self.locals.get("dones"))
            return True

        def _on_rollout_end(self) -> None:
            for key, value in tally.end_rollout().items():
                self.logger.record(key, value)
            costs = [ep["episode_cost"] for ep in (self.model.ep_info_buffer or ()) if "episode_cost" in ep]
            if costs:
                self.logger.record("safety/ep_cost_mean", sum(costs) / len(costs))

    class AtomicCheckpointCallback(BaseCallback):
        """Calls ``checkpoint()`` every ``checkpoint_every`` env steps (model + stats + summary, atomically)."""

        def _init_callback(self) -> None:
            self._last = self.model.num_timesteps

        def _on_step(self) -> bool:
            if self.model.num_timesteps - self._last >= checkpoint_every:
                self._last = self.model.num_timesteps
                checkpoint()  # type: ignore[misc]  # not None: only added with a checkpoint
            return True

    out: list[BaseCallback] = [SafetyMetricsCallback()]
    if checkpoint is not None and checkpoint_every > 0:
        out.append(AtomicCheckpointCallback())
    return out
