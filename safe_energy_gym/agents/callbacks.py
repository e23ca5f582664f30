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

from .vector_infos import split_vector_infos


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
        when its counts are read (or :attr:`PENDING_STEPS` steps wait): the same counts as the per-env dicts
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
        """Count the pending steps: in one numpy pass where every value read is a numeric 1-D array of one entry
        per env (with boolean masks) and every step has the same number of envs (:func:`_count_steps`), else
        step by step from the per-env dicts."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        n = pending[0][1]
        counted = _count_steps([p[0] for p in pending], n) if all(p[1] == n for p in pending) else None
        if counted is not None:
            d, h_min = counted
            d["episodes"] = sum(p[2] for p in pending)
            self._add(d, h_min)
            return
        for infos, n, ended in pending:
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


def _count_steps(steps: list[dict[str, Any]], n: int) -> tuple[dict[str, int], float] | None:
    """(counts by :attr:`SafetyTally.TOTAL_KEYS` but ``episodes``, minimum h) of the batched infos ``steps`` of
    ``n`` envs each, all at once: the same counts as :meth:`SafetyTally.update` on their per-env dicts. None where
    a value read or its mask is not a 1-D numpy array of ``n`` entries, a value not numeric (bool, int, float;
    a count finite) or a mask not boolean."""
    shape = (n,)
    ones = np.ones(n, dtype=bool)
    safeties = [(info["safety"], info.get("_safety")) for info in steps if "safety" in info]
    if not all(type(sf) is dict for sf, _ in safeties) or not _all_columns([o for _, o in safeties], shape, True):
        return None
    present = []
    for k, (key, sub) in enumerate(_BATCH_KEYS):
        if sub is None:  # (an absent entry counts nothing: its default)
            got = [(info[key], info.get("_" + key), None) for info in steps if key in info]
        else:
            got = [(sf[sub], sf.get("_" + sub), outer) for sf, outer in safeties if sub in sf]
        if not got:
            present.append(np.zeros(0))
            continue
        values = [g[0] for g in got]
        masks = [g[1] for g in got]
        outers = [g[2] for g in got]
        if not _all_columns(values, shape, False) or not _all_columns(masks, shape, True):
            return None
        v = np.concatenate(values)
        if v.dtype.kind not in "biuf" or (k in _INT_KEYS and v.dtype.kind == "f" and not np.isfinite(v).all()):
            return None  # (int() of a non-finite count raises in the per-step path)
        mask = None
        for ms in (masks, outers):
            if any(m is not None for m in ms):
                m = np.concatenate([ones if m is None else m for m in ms])
                if m.dtype.kind != "b":
                    return None
                mask = m if mask is None else mask & m
        present.append(v if mask is None else v[mask])
    cost, ticks, hs, intervened, fallbacks, uncertified, certified = present
    h_min = math.inf
    if hs.size:
        h = float(np.fmin.reduce(hs))  # (NaN never lowers the minimum, as in the per-step path)
        if h < h_min:
            h_min = h
    d = {
        "steps": n * len(steps),
        "violations": int(np.count_nonzero(cost > 0)),
        "violation_ticks": int(ticks.astype(np.int64).sum()),
        "interventions": int(np.count_nonzero(intervened)),
        "fallbacks": int(fallbacks.astype(np.int64).sum()),
        "uncertified_ticks": int(uncertified.astype(np.int64).sum()),
        "uncertified_steps": int(np.count_nonzero(certified == 0)),
    }
    return d, h_min


#: (key, sub) of the values :func:`_count_steps` reads, and the indices of those the per-step path reads with int()
_BATCH_KEYS = (("cost", None), ("violation_ticks", None), ("h_min", None), ("safety", "intervened"),
               ("safety", "fallbacks"), ("safety", "uncertified_ticks"), ("safety", "certified"))
_INT_KEYS = frozenset((1, 4, 5))


def _all_columns(xs: list, shape: tuple[int], none_ok: bool) -> bool:
    """Every entry of ``xs`` is a numpy array of ``shape`` (or None, with ``none_ok``)."""
    if none_ok:
        xs = [x for x in xs if x is not None]
    return set(map(type, xs)) <= {np.ndarray} and all(x.shape == shape for x in xs)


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
