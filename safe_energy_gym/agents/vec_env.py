"""SB3 on Gymnasium vector envs: :class:`GymnasiumVecEnv`, a stable-baselines3 ``VecEnv`` over any
``gymnasium.vector.VectorEnv`` (the native ``gym.make_vec(..., vectorization_mode="vector_entry_point")``
envs, ``SyncVectorEnv``, ``AsyncVectorEnv``, or a ``VectorWrapper`` of one).

What SB3 expects of a ``VecEnv`` and a Gymnasium 1.x vector env does differently:

- **Auto-reset.** SB3 resets a finished env inside the same ``step``: the returned observation is the next
  episode's first one and the final one is in ``info["terminal_observation"]``. Gymnasium's
  ``metadata["autoreset_mode"]`` says how the vector env does it: ``SAME_STEP`` (the final observation and
  info are in ``infos["final_obs"]`` / ``infos["final_info"]``; used as given) or ``NEXT_STEP`` (default;
  the step after a done would be a reset step that ignores the action and returns reward 0) and ``DISABLED``:
  for both the adapter resets the finished envs at once with ``reset(options={"reset_mask": dones})``, so
  SB3 never sees a reset step.
- **Infos.** Gymnasium returns one dict of per-env arrays (with ``_key`` masks, nested for dict values such
  as ``info["safety"]``); SB3 and the callbacks of :mod:`~safe_energy_gym.agents.callbacks` read one dict
  per env. :func:`split_vector_infos` converts (numpy scalars become Python scalars; per-env rows of arrays
  stay arrays, e.g. ``u_applied`` of shape (n,)); values that are not per-env arrays (strings such as
  ``safety["solver"]``) are given to every env. The step's list is a :class:`VectorStepInfos`: on a step where
  no episode ended its dicts are built on first use and it carries the batched arrays (``vector_infos``) for
  the safety tally, so the common step builds no per-env dict at all (SB3's PPO asks each only for
  ``episode`` and ``is_success``). ``info["TimeLimit.truncated"]`` is ``truncated and not
  terminated`` as in SB3's ``DummyVecEnv``; the info of a reset is in :attr:`GymnasiumVecEnv.reset_infos`.
- **Episode statistics (Monitor-equivalent).** Each env's return, length and time are tallied and at its
  episode's end ``info["episode"] = {"r", "l", "t", "episode_cost", "episode_violation_ticks",
  "episode_interventions"}`` (exactly what ``Monitor(env, info_keywords=EPISODE_INFO_KEYS)`` writes, so
  SB3's ``ep_info_buffer``, the ``safety/ep_cost_mean`` tag and ``SafetyEvalCallback`` work unchanged).
  The episode-cost keys of :mod:`safe_energy_gym.episode_cost` are in every step's info (the running totals,
  like :class:`~safe_energy_gym.episode_cost.EpisodeCostWrapper`; taken from the env's info where it has
  them). With ``monitor_dir`` one SB3 Monitor CSV per env is written (``<dir>/<i>.monitor.csv``, the same
  files as ``Monitor(env, filename=<dir>/<i>)``).
- **Seeding.** ``seed(s)`` (SB3: env i gets ``s + i`` at the next ``reset()``) resets the vector env with
  ``seed=s``, which Gymnasium defines as ``s + i`` for env i (a list where the seeds are not consecutive).

``make_vector_env(env_id, n_envs, ...)`` builds the native vector env of an id (asking for ``SAME_STEP``
where its vector entry point takes ``autoreset_mode``); :func:`has_vector_entry_point` says whether an id has
one. Importing this module imports stable-baselines3 (the ``train`` extra).
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from ..episode_cost import EPISODE_INFO_KEYS
from ..errors import InvalidParameterError
from .deps import import_sb3
from .vector_infos import info_column, split_vector_infos

import_sb3(threads=0)  # (0: leave torch's thread count as the caller set it)
from stable_baselines3.common.monitor import Monitor, ResultsWriter  # noqa: E402
from stable_baselines3.common.vec_env.base_vec_env import VecEnv  # noqa: E402

__all__ = ["GymnasiumVecEnv", "VectorStepInfos", "autoreset_mode_of", "has_vector_entry_point", "make_vector_env",
           "split_vector_infos"]


def autoreset_mode_of(venv: gym.vector.VectorEnv) -> AutoresetMode:
    """The vector env's declared ``metadata["autoreset_mode"]`` (Gymnasium's default ``NEXT_STEP`` if absent)."""
    mode = (getattr(venv, "metadata", None) or {}).get("autoreset_mode", AutoresetMode.NEXT_STEP)
    try:
        return AutoresetMode(mode)
    except ValueError as exc:
        raise InvalidParameterError(
            f"metadata['autoreset_mode']: got {mode!r}; expected one of {[m.value for m in AutoresetMode]} "
            "(gymnasium.vector.AutoresetMode)."
        ) from exc


def _obs_row(obs: Any, i: int) -> Any:
    """Env ``i``'s observation out of a batched one (an array, or a dict of arrays for Dict spaces)."""
    if isinstance(obs, dict):
        return {k: _obs_row(v, i) for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(_obs_row(v, i) for v in obs)
    return np.array(obs[i], copy=True)


def _obs_copy(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {k: _obs_copy(v) for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(_obs_copy(v) for v in obs)
    return np.array(obs, copy=True)


class VectorStepInfos(list):
    """The per-env info dicts of one :meth:`GymnasiumVecEnv.step` (a ``list``, as SB3 expects), and, on a step
    where no episode ended, the vector env's batched infos they were split from in :attr:`vector_infos` (else
    None), so a consumer of whole columns (:class:`~safe_energy_gym.agents.callbacks.SafetyTally`) can read
    the arrays instead of the dicts. On such a step each env's dict is built from those arrays on its first
    use (all of the step's dicts at once), so a step whose infos nobody reads builds none; SB3's PPO reads
    only ``info.get("episode")`` and ``info.get("is_success")`` of an env whose episode goes on, which are
    answered from the arrays. The arrays must stay as the vector env returned them (Gymnasium's vector envs
    and the native ones build fresh arrays every step)."""

    __slots__ = ("vector_infos",)

    def __init__(self, infos: Sequence[dict[str, Any]] = (), vector_infos: dict[str, Any] | None = None) -> None:
        super().__init__(infos)
        self.vector_infos = vector_infos

    def __reduce_ex__(self, protocol: Any) -> Any:  # pickle / copy as the plain list of dicts
        return (list, (list(self),))


class _StepRows:
    """One step's batched ``infos`` and what the adapter adds to each env's dict (the running episode tallies
    with ``setdefault``, then ``TimeLimit.truncated = False``: a step where no episode ended), split into the
    per-env dicts once, on first use (:meth:`build`), or read one key for every env (:meth:`column`)."""

    __slots__ = ("columns", "infos", "num_envs", "rows", "tallies")

    def __init__(self, infos: dict[str, Any], num_envs: int, tallies: list[tuple]) -> None:
        self.infos, self.num_envs, self.tallies = infos, num_envs, tallies
        self.rows: list[dict[str, Any]] | None = None
        self.columns: dict[str, list | None] = {}  # (info_column of each key looked up so far)

    def build(self) -> list[dict[str, Any]]:
        if self.rows is None:
            rows = split_vector_infos(self.infos, self.num_envs)
            for row, tally in zip(rows, self.tallies):
                for key, value in zip(EPISODE_INFO_KEYS, tally):
                    row.setdefault(key, value)
                row["TimeLimit.truncated"] = False
            self.rows = rows
        return self.rows

    def column(self, key: Any) -> list | None:
        """What each env's dict holds for ``key`` (:data:`_ABSENT` where it has none), cached; None where only
        building the dicts tells (a nested dict or an n-D row, a key that is not a str)."""
        if not isinstance(key, str):
            return None
        column: list | None
        if key == "TimeLimit.truncated":
            column = [False] * self.num_envs
        else:
            column = info_column(self.infos, key, self.num_envs, _ABSENT)
            if column is not None and key in EPISODE_INFO_KEYS:  # the adapter's setdefault of its own tallies
                j = EPISODE_INFO_KEYS.index(key)
                column = [t[j] if v is _ABSENT else v for v, t in zip(column, self.tallies)]
        self.columns[key] = column
        return column


#: marks an absent entry in :meth:`_StepRows.column`
_ABSENT = object()


class _Info(dict):
    """A per-env info dict of :class:`VectorStepInfos` (a plain ``dict`` but for its type; pickles and copies
    as a ``dict``)."""

    __slots__ = ("_i", "_rows")
    _rows: _StepRows | None
    _i: int

    def __reduce_ex__(self, protocol: Any) -> Any:
        return (dict, (dict(self),))


def _filling(name: str):
    method = getattr(dict, name)

    def call(self, *args, **kwargs):
        return method(self._fill(), *args, **kwargs)

    call.__name__ = name
    return call


class _LazyInfo(_Info):
    """Env ``i``'s info of a step, empty until first used: then filled from the step's :class:`_StepRows`
    and turned into an :class:`_Info` (a plain dict from then on). ``get`` of a scalar entry is answered
    from the arrays without filling."""

    __slots__ = ()

    def __init__(self, rows: _StepRows, i: int) -> None:  # (no dict.__init__: nothing to insert yet)
        self._rows, self._i = rows, i

    def _fill(self) -> _Info:
        rows, self._rows = self._rows, None
        assert rows is not None  # (a filled info is an _Info: this method is no longer its own)
        dict.update(self, rows.build()[self._i])
        self.__class__ = _Info  # type: ignore[assignment]  # (same layout: the filled dict from now on)
        return self

    def get(self, key: Any, default: Any = None) -> Any:
        rows = self._rows
        assert rows is not None
        column: Any = rows.columns.get(key, _ABSENT) if type(key) is str else None
        if column is _ABSENT:
            column = rows.column(key)
        if column is None:
            return dict.get(self._fill(), key, default)
        value = column[self._i]
        return default if value is _ABSENT else value

    # every other read or write fills the dict first (pickling and copying too: _Info's dict(self) reads keys())
    __getitem__ = _filling("__getitem__")
    __contains__ = _filling("__contains__")
    __iter__ = _filling("__iter__")
    __reversed__ = _filling("__reversed__")
    __len__ = _filling("__len__")
    __repr__ = _filling("__repr__")
    __eq__ = _filling("__eq__")
    __ne__ = _filling("__ne__")
    __setitem__ = _filling("__setitem__")
    __delitem__ = _filling("__delitem__")
    __or__ = _filling("__or__")
    __ror__ = _filling("__ror__")
    __ior__ = _filling("__ior__")
    keys = _filling("keys")
    values = _filling("values")
    items = _filling("items")
    setdefault = _filling("setdefault")
    pop = _filling("pop")
    popitem = _filling("popitem")
    update = _filling("update")
    clear = _filling("clear")
    copy = _filling("copy")


class GymnasiumVecEnv(VecEnv):
    """An SB3 ``VecEnv`` over the Gymnasium vector env ``venv`` (see the module doc for the semantics).

    ``monitor_dir``: write one SB3 Monitor CSV per env there (``append_monitor``: append to existing ones,
    as on ``train --resume``); ``env_id``: the CSV header's env id (default ``venv.spec.id``);
    ``info_keywords``: the info keys copied into ``info["episode"]`` and the CSV rows at an episode's end
    (default: the episode-cost keys). Closing the adapter closes ``venv``.
    """

    def __init__(self, venv: gym.vector.VectorEnv, monitor_dir: str | Path | None = None,
                 append_monitor: bool = False, env_id: str | None = None,
                 info_keywords: Sequence[str] = EPISODE_INFO_KEYS) -> None:
        if not isinstance(venv, gym.vector.VectorEnv):
            raise InvalidParameterError(
                f"GymnasiumVecEnv: got {type(venv).__name__}; expected a gymnasium.vector.VectorEnv (e.g. "
                "gym.make_vec(id, num_envs=N)); wrap a single gymnasium.Env in SB3's DummyVecEnv instead."
            )
        self.venv = venv
        self.autoreset_mode = autoreset_mode_of(venv)
        self.info_keywords = tuple(info_keywords)
        n = int(venv.num_envs)
        super().__init__(n, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(n, dtype=np.float64)
        self._lengths = np.zeros(n, dtype=np.int64)
        #: per env: [episode cost, violating ticks, interventions] so far (Python numbers: cheap to update)
        self._tally: list[list] = [[0.0, 0, 0] for _ in range(n)]
        self._t_start = time.time()
        self._writers: list[ResultsWriter] | None = None
        if monitor_dir is not None:
            monitor_dir = Path(monitor_dir)
            monitor_dir.mkdir(parents=True, exist_ok=True)
            spec = getattr(venv, "spec", None)
            header_id = env_id if env_id is not None else (spec.id if spec is not None else None)
            self._writers = [ResultsWriter(str(monitor_dir / str(i)),
                                           header={"t_start": self._t_start, "env_id": str(header_id)},
                                           extra_keys=self.info_keywords, override_existing=not append_monitor)
                             for i in range(n)]

    # -- stepping ------------------------------------------------------------------------------------------

    def reset(self) -> Any:
        """Reset every env (with the seeds of :meth:`seed` and the options of ``set_options``, once)."""
        seeds = list(self._seeds)
        kwargs: dict[str, Any] = {}
        if all(s is not None for s in seeds):
            consecutive = all(s == seeds[0] + i for i, s in enumerate(seeds))  # type: ignore[operator]
            kwargs["seed"] = int(seeds[0]) if consecutive else [int(s) for s in seeds]  # type: ignore[arg-type]
        elif any(s is not None for s in seeds):
            kwargs["seed"] = seeds
        options = self._options[0] if self._options else {}
        if any(o != options for o in self._options):
            raise InvalidParameterError(
                "GymnasiumVecEnv.set_options: got different options per env; a Gymnasium vector env takes "
                "one options dict for all envs: pass a single dict."
            )
        if options:
            kwargs["options"] = dict(options)
        obs, infos = self.venv.reset(**kwargs)
        self.reset_infos = split_vector_infos(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._tally = [[0.0, 0, 0] for _ in range(self.num_envs)]
        return _obs_copy(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> Any:
        if self._actions is None:
            raise RuntimeError("GymnasiumVecEnv.step_wait: no actions; call step_async(actions) (or step) first.")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, infos = self.venv.step(actions)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        rewards = np.asarray(rewards, dtype=np.float64)  # tallied in float64, as Monitor does; SB3 gets float32
        dones = terminated | truncated
        if not any(dones.tolist()):  # the common step: no episode ended, so no dict needs to be built now
            if self._record_columns(rewards, infos):
                rows = _StepRows(infos, self.num_envs, [tuple(t) for t in self._tally])
                lazy = VectorStepInfos([_LazyInfo(rows, i) for i in range(self.num_envs)], vector_infos=infos)
                return _obs_copy(obs), rewards.astype(np.float32), dones, lazy
        per_env = split_vector_infos(infos, self.num_envs)
        done_idx = np.flatnonzero(dones)
        terminal: dict[int, Any] = {}
        if done_idx.size:
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                final_obs = infos.get("final_obs")
                if final_obs is None:
                    raise RuntimeError(
                        f"{type(self.venv.unwrapped).__name__} declares autoreset_mode SAME_STEP but a step with "
                        "finished envs has no infos['final_obs']; fix the vector env's step."
                    )
                final_info = split_vector_infos(infos.get("final_info", {}), self.num_envs)
                for i in done_idx.tolist():
                    terminal[i] = (_obs_row(final_obs, i) if isinstance(final_obs, (dict, tuple))
                                   else _obs_copy(final_obs[i]))
                    self.reset_infos[i] = per_env[i]
                    per_env[i] = final_info[i]
            else:  # NEXT_STEP / DISABLED: reset the finished envs now, so SB3 never sees a reset step
                for i in done_idx.tolist():
                    terminal[i] = _obs_row(obs, i)
                obs, reset_infos = self.venv.reset(options={"reset_mask": dones.copy()})
                reset_rows = split_vector_infos(reset_infos, self.num_envs)
                for i in done_idx.tolist():
                    self.reset_infos[i] = reset_rows[i]
        done_list = done_idx.tolist()
        self._record(rewards, dones, per_env, done_list)
        for info, time_limit in zip(per_env, (truncated & ~terminated).tolist()):
            info["TimeLimit.truncated"] = time_limit
        for i in done_list:
            per_env[i]["terminal_observation"] = terminal[i]
        return _obs_copy(obs), rewards.astype(np.float32), dones, VectorStepInfos(per_env)

    def _record_columns(self, rewards: np.ndarray, infos: dict[str, Any]) -> bool:
        """:meth:`_record` of a step where no episode ended, from the batched ``infos`` (no per-env dicts): the
        same tallies. False (nothing recorded) where a value it reads is not one scalar per env."""
        n = self.num_envs
        cost = info_column(infos, "cost", n, 0.0)
        ticks = info_column(infos, "violation_ticks", n, 0)
        intervened = info_column(infos, "safety", n, False, "intervened")
        if cost is None or ticks is None or intervened is None:
            return False
        self._returns += rewards
        self._lengths += 1
        for tally, c, v, x in zip(self._tally, cost, ticks, intervened):
            tally[0] += float(c)
            tally[1] += int(v)
            if x:
                tally[2] += 1
        return True

    def _record(self, rewards: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]],
                done_list: list[int] | None = None) -> None:
        """Monitor-equivalent tallies: running episode costs into every info, ``info["episode"]`` at the end
        (``done_list``: ``np.flatnonzero(dones).tolist()`` where the caller has it)."""
        self._returns += rewards
        self._lengths += 1
        for info, tally in zip(infos, self._tally):
            get = info.get
            tally[0] += float(get("cost", 0.0))
            tally[1] += int(get("violation_ticks", 0))
            safety = get("safety")
            if isinstance(safety, dict) and safety.get("intervened"):
                tally[2] += 1
            setdefault = info.setdefault
            setdefault("episode_cost", tally[0])
            setdefault("episode_violation_ticks", tally[1])
            setdefault("episode_interventions", tally[2])
        for i in (np.flatnonzero(dones).tolist() if done_list is None else done_list):
            info = infos[i]
            ep = {"r": round(float(self._returns[i]), 6), "l": int(self._lengths[i]),
                  "t": round(time.time() - self._t_start, 6)}
            for key in self.info_keywords:
                if key not in info:
                    raise KeyError(f"GymnasiumVecEnv: info_keywords names {key!r}, which the final step's info of "
                                   f"env {i} lacks (it has {sorted(info)}); drop it from info_keywords.")
                ep[key] = info[key]
            if self._writers is not None:
                self._writers[i].write_row(ep)
            info["episode"] = ep
            self._returns[i] = 0.0
            self._lengths[i] = 0
            self._tally[i] = [0.0, 0, 0]

    def close(self) -> None:
        if self._writers is not None:
            for w in self._writers:
                w.close()
            self._writers = None
        self.venv.close()

    # -- attributes and methods of the envs ---------------------------------------------------------------

    def _per_env(self, what: str | None = None) -> Any:
        """The ``SyncVectorEnv`` / ``AsyncVectorEnv`` under ``venv`` (with get_attr/set_attr/call); None if
        there is none, or (``what``: the call that needs one) an AttributeError naming ``what``."""
        base = self.venv.unwrapped
        if all(hasattr(base, m) for m in ("get_attr", "set_attr", "call")):
            return base
        if what is not None:
            raise AttributeError(
                f"GymnasiumVecEnv.{what}: {type(base).__name__} is one batched env with no per-env attributes or "
                "methods; use the vector env itself (adapter.venv) instead."
            )
        return None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of each env in ``indices`` (a native vector env: its own attribute, for every index)."""
        idx = self._get_indices(indices)
        base = self._per_env()
        if base is not None:
            values = base.get_attr(attr_name)
            return [values[i] for i in idx]
        value = getattr(self.venv, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        base = self._per_env(f"set_attr({attr_name!r})")
        idx = list(self._get_indices(indices))
        current = list(base.get_attr(attr_name)) if len(idx) < self.num_envs else [None] * self.num_envs
        for i in idx:
            current[i] = value
        base.set_attr(attr_name, current)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list:
        base = self._per_env(f"env_method({method_name!r})")
        idx = self._get_indices(indices)
        values = base.call(method_name, *method_args, **method_kwargs)
        return [values[i] for i in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        """``Monitor``: True (the adapter writes the Monitor's episode stats); else per sub-env where there are
        sub-envs, False for a native vector env."""
        from stable_baselines3.common.env_util import is_wrapped

        idx = self._get_indices(indices)
        if issubclass(wrapper_class, Monitor):
            return [True for _ in idx]
        envs = getattr(self.venv.unwrapped, "envs", None)
        if envs is None:
            return [False for _ in idx]
        return [is_wrapped(envs[i], wrapper_class) for i in idx]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        frames = self.venv.render()
        if frames is None:
            return [None for _ in range(self.num_envs)]
        return [np.asarray(f) for f in frames]


def has_vector_entry_point(env_id: str) -> bool:
    """True if ``env_id`` is registered with a ``vector_entry_point`` (so ``gym.make_vec(..., "vector_entry_point")``
    can build its native vector env)."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return False
    return spec.vector_entry_point is not None


def make_vector_env(env_id: str, n_envs: int, **env_kwargs: Any) -> gym.vector.VectorEnv:
    """``gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)``, asking
    for ``autoreset_mode=SAME_STEP`` where the vector entry point takes that keyword (the adapter handles either)."""
    from gymnasium.envs.registration import load_env_creator

    spec = gym.spec(env_id)
    if spec.vector_entry_point is None:
        raise InvalidParameterError(
            f"{env_id} has no vector_entry_point (no native vector env); use SB3's DummyVecEnv of scalar envs "
            "(train --vec dummy) or gym.make_vec(..., vectorization_mode='sync')."
        )
    creator: Any = spec.vector_entry_point
    if isinstance(creator, str):
        creator = load_env_creator(creator)
    kwargs = dict(env_kwargs)
    params: Any
    try:
        params = inspect.signature(creator).parameters
    except (TypeError, ValueError):
        params = {}
    if "autoreset_mode" in params and "autoreset_mode" not in kwargs:
        kwargs["autoreset_mode"] = AutoresetMode.SAME_STEP
    return gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs)
