"""Gymnasium wrappers that put a safety filter between any agent and the robot.

``EnergyCBFSafetyWrapper(env)`` reads the env's declared :class:`~safe_energy_gym.cbf.spec.SafetySpec`
(kinematics, constraint, mass range, actuator tick and limit; never the masses), builds the filter
(``formulation="sampled"``, the default, safe under the env's zero-order-hold ticks; ``"paper"``, the
paper's continuous-time model-free RCBF; ``"model-based"``, the nominal-mass baseline) and installs it in
the env's actuator hook, so the filter acts at every tick. ``info["safety"]`` reports what it did.

A foreign env without the hook is wrapped by passing ``spec`` (its kinematic model, constraint, mass
range, ``tick_dt`` = its step period, ``u_max``) and ``read_state(env) -> (q, dq)``; the filter then acts
once per step (with a warning), treating the action times ``torque_scale`` as the joint torque. Its
action space must be a float ``Box`` wide enough for the filter's torques (``u_max / torque_scale``
inside the bounds), else the construction fails: an integer action would truncate the brake, and an
env that clips would silently cut it.

Lifecycle: one safety wrapper per env (wrapping an env that already has one raises: stack two filters
by composing them in one formulation instead); after ``close()`` the wrapper refuses to ``reset`` or
``step`` (:class:`~safe_energy_gym.errors.WrapperClosedError`), and a step on which the installed filter
is not this wrapper's raises instead of reporting an unfiltered step as certified.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from ._validate import as_vector, check_positive_vector
from .cbf.spec import SafetySpec
from .errors import InvalidParameterError, SafeEnergyGymError, WrapperClosedError

#: ``read_state(env) -> (q, dq)``: the joint state of a foreign env (rad, rad/s; n numbers each).
ReadState = Callable[[gym.Env], tuple[Any, Any]]

#: Old formulation names, accepted silently and mapped to the current one (``info["safety"]["formulation"]``
#: and ``repr`` always show the current name): ``"energy"`` was the CLI's name of ``"sampled"``.
FORMULATION_ALIASES: dict[str, str] = {"energy": "sampled"}


def canonical_formulation(formulation: str) -> str:
    """The current name of a formulation: ``"energy"`` -> ``"sampled"``; any other name unchanged."""
    return FORMULATION_ALIASES.get(formulation, formulation) if isinstance(formulation, str) else formulation


class FilteredOncePerStepWarning(UserWarning):
    """The wrapped env has no actuator hook: the filter acts once per agent step."""


def _make_filter(formulation: str, spec: SafetySpec, backend: str, **kwargs: Any) -> Any:
    from .cbf import make_filter

    return make_filter(formulation, spec, backend=backend, **kwargs)


def _safety_wrappers(env) -> list:
    """The EnergyCBFSafetyWrapper instances in ``env``'s wrapper chain (outermost first)."""
    out = []
    while isinstance(env, gym.Wrapper):
        if isinstance(env, EnergyCBFSafetyWrapper):
            out.append(env)
        env = env.env
    return out


class EnergyCBFSafetyWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Project every torque the agent commands through a model-free energy-CBF safety filter.

    Args:
        env: a safe_energy_gym env (or any env, with ``spec`` and ``read_state``).
        backend: ``"closed-form"`` (default) or ``"osqp"``.
        formulation: ``"sampled"`` (default: the paper's energy barrier made safe at the env's fixed actuator
            tick), ``"paper"`` or ``"model-based"``; ``"energy"`` is accepted as the old name of ``"sampled"``.
        spec: the robot as the filter may know it; default ``env.unwrapped.safety_spec``.
        read_state: for a foreign env, ``read_state(env) -> (q, dq)`` (rad, rad/s).
        torque_scale: for a foreign env, torque (N m) per action unit (scalar or per joint).
        **filter_kwargs: passed to the filter (e.g. ``bounds=`` for ``"paper"``); unknown names raise
            :class:`~safe_energy_gym.errors.InvalidParameterError` listing the accepted ones.

    ``info["safety"]`` after every step: ``intervened`` (bool: any tick changed the torque),
    ``intervention_ticks``, ``u_agent`` (N m), ``u_applied`` (N m, last tick), ``certified`` (bool: every
    tick of the step started inside the filter's safe set and its torque was proven to keep it there;
    never True for a formulation that proves nothing at the tick rate), ``uncertified_ticks``, ``solver``
    (backend), ``fallbacks`` (OSQP failures caught this step), ``formulation``, ``peak_torque`` (N m,
    applied), ``peak_command`` (N m, what the formulation asked for before the actuator clip).
    """

    def __init__(
        self,
        env: gym.Env,
        backend: str = "closed-form",
        formulation: str = "sampled",
        spec: SafetySpec | None = None,
        read_state: ReadState | None = None,
        torque_scale: ArrayLike = 1.0,
        **filter_kwargs: Any,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, backend=backend, formulation=formulation, spec=spec, read_state=read_state,
            torque_scale=torque_scale, **filter_kwargs,
        )
        gym.Wrapper.__init__(self, env)
        self._closed = False
        inner = _safety_wrappers(env)
        if inner:
            raise InvalidParameterError(
                f"EnergyCBFSafetyWrapper: got an env that already has a safety wrapper ({inner[0].formulation!r}, "
                f"{inner[0].backend!r}); expected an env without one: two wrappers would fight over the one "
                "actuator hook. Wrap the unwrapped env once, with the formulation you want."
            )
        base: Any = env.unwrapped
        hooked = callable(getattr(base, "set_torque_filter", None))
        if hooked and read_state is None and getattr(base, "torque_filter", None) is not None:
            raise InvalidParameterError(
                f"EnergyCBFSafetyWrapper: {type(base).__name__} already has a torque filter installed "
                f"({type(base.torque_filter).__name__}), e.g. by another wrapper around the same env; expected "
                "none. close() that wrapper first, or wrap a fresh env."
            )
        if spec is None:
            spec = getattr(base, "safety_spec", None)
            if spec is None:
                raise InvalidParameterError(
                    f"EnergyCBFSafetyWrapper: {type(base).__name__} declares no safety_spec; pass "
                    "spec=SafetySpec(model, constraint, mass_range, tick_dt, u_max) and read_state=fn(env)->(q, dq)."
                )
        if not isinstance(spec, SafetySpec):
            raise InvalidParameterError(f"spec: got {type(spec).__name__}; expected a SafetySpec.")
        self.safety_spec = spec
        formulation = canonical_formulation(formulation)
        self.formulation = formulation
        self.backend = backend
        self._hooked = hooked and read_state is None
        if not self._hooked:
            self._check_foreign(base, spec, read_state, torque_scale)
        self.filter = _make_filter(formulation, spec, backend, **filter_kwargs)
        if self._hooked:
            base.set_torque_filter(self.filter)
            self._ticks_per_step = int(getattr(base, "ticks_per_step", 1))
        else:
            self._ticks_per_step = 1
            warnings.warn(
                f"{type(base).__name__} has no actuator hook: the safety filter acts once per step "
                f"(tick_dt = {spec.tick_dt} s from the spec); its guarantee holds only if that is the env's "
                "control period.",
                FilteredOncePerStepWarning,
                stacklevel=2,
            )

    def _check_foreign(self, base, spec: SafetySpec, read_state, torque_scale) -> None:
        """Checks of the foreign-env path: read_state, a float Box action space wide enough for u_max."""
        if read_state is None or not callable(read_state):
            raise InvalidParameterError(
                f"EnergyCBFSafetyWrapper: {type(base).__name__} has no set_torque_filter hook; pass "
                "read_state=fn(env) -> (q, dq) so the filter can see the state."
            )
        self._read_state = read_state
        scale = check_positive_vector(torque_scale, spec.n, "torque_scale", "a torque per action unit in N m")
        self._scale = scale
        space = self.env.action_space
        if not (isinstance(space, gym.spaces.Box) and np.issubdtype(space.dtype, np.floating)
                and space.shape == (spec.n,)):
            raise InvalidParameterError(
                f"EnergyCBFSafetyWrapper: got action space {space}; expected a float Box of shape ({spec.n},): "
                "the filtered torque is continuous (an integer action would truncate the brake). Wrap an env "
                "with a float Box action space, e.g. through a wrapper that maps Box actions onto it."
            )
        need = np.asarray(spec.u_max, dtype=np.float64) / scale
        low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
        if np.any(high < need * (1 - 1e-6)) or np.any(low > -need * (1 - 1e-6)):
            raise InvalidParameterError(
                f"EnergyCBFSafetyWrapper: spec.u_max / torque_scale = {need.tolist()} action units does not fit the "
                f"env's action bounds [{low.tolist()}, {high.tolist()}]: the env would clip the filter's brake. "
                f"Pass torque_scale >= {(np.asarray(spec.u_max) / np.minimum(high, -low)).tolist()} N m per unit, "
                "or a spec with u_max within the env's actuator."
            )
        self._action_low, self._action_high = low, high

    def _check_open(self) -> None:
        if self._closed:
            raise WrapperClosedError(
                "EnergyCBFSafetyWrapper: got reset()/step() after close(); expected an open wrapper: close() "
                "removed the safety filter from the env. Create a new wrapper (or gym.make the env again)."
            )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset the env (the filter is reset by the env's hook, or here for a foreign env)."""
        self._check_open()
        obs, info = self.env.reset(seed=seed, options=options)
        if not self._hooked:
            self.filter.reset()
        self.filter.pop_stats()
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env with every tick's torque filtered; ``info["safety"]`` says what the filter did."""
        self._check_open()
        if self._hooked:
            base: Any = self.env.unwrapped
            if base.torque_filter is not self.filter:
                raise SafeEnergyGymError(
                    f"EnergyCBFSafetyWrapper: the env's installed torque filter is "
                    f"{type(base.torque_filter).__name__ if base.torque_filter is not None else None}, not this "
                    "wrapper's: it was removed or replaced (set_torque_filter called on the env); expected the "
                    "wrapper's own filter. Use one safety wrapper per env and do not change its hook."
                )
            obs, reward, terminated, truncated, info = self.env.step(action)
            st = self.filter.pop_stats()
            u_agent = np.array(st.last_ref, dtype=np.float64)
        else:
            a = as_vector(action, self.safety_spec.n, "action")
            q, dq = self._read_state(self.env)
            q = as_vector(q, self.safety_spec.n, "read_state(env)[0] (q)")
            dq = as_vector(dq, self.safety_spec.n, "read_state(env)[1] (dq)")
            u_ref = np.clip(a, self._action_low, self._action_high) * self._scale
            u = self.filter.project(q, dq, u_ref)
            st = self.filter.pop_stats()
            u_agent = u_ref
            act = (u / self._scale).astype(self.env.action_space.dtype)
            obs, reward, terminated, truncated, info = self.env.step(act)
        info = dict(info)
        info["safety"] = {
            "intervened": st.intervened > 0,
            "intervention_ticks": st.intervened,
            "u_agent": u_agent,
            "u_applied": np.array(st.last_u, dtype=np.float64),
            "certified": st.uncertified == 0 and st.ticks >= self._ticks_per_step,
            "uncertified_ticks": st.uncertified + max(0, self._ticks_per_step - st.ticks),
            "solver": self.backend,
            "fallbacks": st.fallbacks,
            "formulation": self.formulation,
            "peak_torque": st.peak_torque,
            "peak_command": st.peak_command,
        }
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        """Remove the filter from the env's hook and close the env; the wrapper refuses reset/step afterwards."""
        if self._hooked and not self._closed:
            base: Any = self.env.unwrapped
            if base.torque_filter is self.filter:
                base.set_torque_filter(None)
        self._closed = True
        super().close()

    def __repr__(self) -> str:
        spec = self.safety_spec
        cons = spec.constraint
        kind = getattr(cons, "kind", type(cons).__name__)
        return (f"<EnergyCBFSafetyWrapper formulation={self.formulation!r} backend={self.backend!r} "
                f"robot={type(spec.model).__name__} constraint={kind} mass_range={spec.mass_range} "
                f"tick_dt={spec.tick_dt:g}s{' closed' if self._closed else ''} {self.env}>")

    __str__ = __repr__


class ModelBasedCBFSafetyWrapper(EnergyCBFSafetyWrapper):
    """The comparison baseline: a conventional high-order CBF with a nominal mass (default 1 kg)."""

    def __init__(self, env: gym.Env, backend: str = "closed-form", **kwargs: Any) -> None:
        kwargs.pop("formulation", None)
        super().__init__(env, backend=backend, formulation="model-based", **kwargs)


# ---------------------------------------------------------------------------------------------------- vector envs


def _vector_safety_wrappers(env) -> list:
    """The VectorEnergyCBFSafetyWrapper instances in a vector env's wrapper chain (outermost first)."""
    out = []
    while isinstance(env, gym.vector.VectorWrapper):
        if isinstance(env, VectorEnergyCBFSafetyWrapper):
            out.append(env)
        env = env.env
    return out


def _step_masks(info: dict[str, Any], n_envs: int) -> tuple[np.ndarray, np.ndarray]:
    """(envs whose ``info`` entries come from a step, envs that ended this step under SAME_STEP autoreset,
    whose step entries are in ``info["final_info"]``), each (N,) bool, from the ``"_cost"`` masks."""
    stepped = info.get("_cost")
    ended = info.get("_final_info")
    stepped = np.zeros(n_envs, dtype=bool) if stepped is None else np.asarray(stepped, dtype=bool)
    ended = np.zeros(n_envs, dtype=bool) if ended is None else np.asarray(ended, dtype=bool)
    return stepped, ended


def _every(mask: np.ndarray) -> bool:
    """``mask.all()`` for a (N,) bool array (for small N through a list: a fraction of the ufunc's call cost)."""
    return all(mask.tolist()) if mask.size <= 256 else bool(mask.all())


def _some(mask: np.ndarray) -> bool:
    """``mask.any()`` for a (N,) bool array (as :func:`_every`)."""
    return any(mask.tolist()) if mask.size <= 256 else bool(mask.any())


def _put_masked(target: dict[str, Any], values: dict[str, np.ndarray], mask: np.ndarray) -> None:
    """Write ``values`` (arrays over all envs, freshly built by the caller and not used after: with an
    all-True ``mask`` they are stored as they are) into ``target`` as Gymnasium vector infos: zeros where
    ``mask`` is False, and a ``"_key"`` mask per key (each its own copy of ``mask``)."""
    if _every(mask):
        # one (K, N) copy of the mask, its K rows handed out (separate memory each, like K copies: cheaper)
        rows = mask[None, :].repeat(len(values), 0)
        for (key, vals), row in zip(values.items(), rows):
            target[key] = vals
            target["_" + key] = row
        return
    for key, vals in values.items():
        out = np.full(vals.shape, None, dtype=object) if vals.dtype == object else np.zeros_like(vals)
        out[mask] = vals[mask]
        target[key] = out
        target["_" + key] = mask.copy()


class VectorEnergyCBFSafetyWrapper(gym.vector.VectorWrapper, gym.utils.RecordConstructorArgs):
    """:class:`EnergyCBFSafetyWrapper` for a native vector env (:mod:`safe_energy_gym.envs.vector`): one
    batched filter (:func:`~safe_energy_gym.cbf.batch.make_batch_filter`: a compiled kernel where one is
    registered, else N scalar filters) in the env's per-tick hook, for all N envs at once.

    Args: ``env`` (a vector env with ``safety_spec`` and ``set_torque_filter_batch``, e.g.
    ``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``), ``backend``,
    ``formulation`` and ``**filter_kwargs`` as :class:`EnergyCBFSafetyWrapper`; ``batch``: ``"auto"``
    (default: the compiled kernel where one is registered) or ``"loop"`` (N scalar filters: the scalar
    wrapper's decisions env by env, at the scalar cost). Either way the decisions equal the scalar
    env's, env by env (the compiled pendulum kernel batches the scalar filter's tick skip too).

    ``info["safety"]`` after every step: the scalar wrapper's keys, each an array over the envs with its
    ``"_key"`` mask (and ``info["_safety"]``), env by env the same meaning: ``intervened`` (N,) bool,
    ``intervention_ticks`` (N,) int, ``u_agent`` / ``u_applied`` (N, n) N m, ``certified`` (N,) bool,
    ``uncertified_ticks`` (N,) int, ``fallbacks`` (N,) int, ``peak_torque`` / ``peak_command`` (N,) N m,
    ``solver`` and ``formulation`` (N,) object arrays of str. The envs that reset in this step under
    NEXT_STEP autoreset have no entry (mask False), as in ``SyncVectorEnv``; under SAME_STEP the entries
    of the envs that ended are in ``info["final_info"]["safety"]``.

    Lifecycle as the scalar wrapper: one per env (a second raises), ``reset``/``step`` after ``close()``
    raise :class:`~safe_energy_gym.errors.WrapperClosedError`, and a step whose installed batch filter is
    not this wrapper's raises.
    """

    def __init__(self, env: gym.vector.VectorEnv, backend: str = "closed-form", formulation: str = "sampled",
                 batch: str = "auto", **filter_kwargs: Any) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, backend=backend, formulation=formulation, batch=batch,
                                                 **filter_kwargs)
        if batch not in ("auto", "loop"):
            raise InvalidParameterError(
                f"batch: got {batch!r}; expected 'auto' (a compiled batch kernel where one is registered) or 'loop' "
                "(N scalar filters: exactly the scalar wrapper's filter, env by env)."
            )
        gym.vector.VectorWrapper.__init__(self, env)
        self._closed = False
        inner = _vector_safety_wrappers(env)
        if inner:
            raise InvalidParameterError(
                f"VectorEnergyCBFSafetyWrapper: got a vector env that already has a safety wrapper "
                f"({inner[0].formulation!r}, {inner[0].backend!r}); expected one without: two wrappers would fight "
                "over the one actuator hook. Wrap the unwrapped vector env once, with the formulation you want."
            )
        base: Any = env.unwrapped
        if not callable(getattr(base, "set_torque_filter_batch", None)) or getattr(base, "safety_spec", None) is None:
            raise InvalidParameterError(
                f"VectorEnergyCBFSafetyWrapper: {type(base).__name__} has no set_torque_filter_batch hook or no "
                "safety_spec; expected a safe_energy_gym native vector env (gym.make_vec(id, num_envs=N, "
                "vectorization_mode='vector_entry_point')). For other vector envs wrap each scalar env with "
                "EnergyCBFSafetyWrapper (gym.make_vec(..., vectorization_mode='sync', wrappers=[...]))."
            )
        if base.torque_filter_batch is not None:
            raise InvalidParameterError(
                f"VectorEnergyCBFSafetyWrapper: {type(base).__name__} already has a batch torque filter installed "
                f"({type(base.torque_filter_batch).__name__}); expected none. close() that wrapper first, or wrap "
                "a fresh vector env."
            )
        from .cbf.batch import BatchFilter, LoopBatchFilter, make_batch_filter

        self.safety_spec: SafetySpec = base.safety_spec
        self.formulation = canonical_formulation(formulation)
        self.backend = backend
        self.filter: BatchFilter
        if batch == "loop":
            self.filter = LoopBatchFilter(self.formulation, self.safety_spec, base.num_envs, backend=backend,
                                          **filter_kwargs)
        else:
            self.filter = make_batch_filter(self.formulation, self.safety_spec, base.num_envs, backend=backend,
                                            **filter_kwargs)
        self.formulation = getattr(self.filter, "formulation", self.formulation)
        base.set_torque_filter_batch(self.filter)
        self._ticks_per_step = int(base.ticks_per_step)
        self._rows_of: tuple[str, str] | None = None  # (backend, formulation) of _solver_row, _formulation_row

    def _check_open(self) -> None:
        if self._closed:
            raise WrapperClosedError(
                "VectorEnergyCBFSafetyWrapper: got reset()/step() after close(); expected an open wrapper: close() "
                "removed the safety filter from the env. Create a new wrapper (or gym.make_vec the env again)."
            )

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset the vector env (it resets the filter of the envs that reset)."""
        self._check_open()
        obs, info = self.env.reset(seed=seed, options=options)  # type: ignore[arg-type]  # seed lists: Gymnasium's own API
        self.filter.pop_stats()
        return obs, info

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env with every tick's torque filtered; ``info["safety"]`` says what the filter did."""
        self._check_open()
        base: Any = self.env.unwrapped
        if base.torque_filter_batch is not self.filter:
            installed = base.torque_filter_batch
            raise SafeEnergyGymError(
                f"VectorEnergyCBFSafetyWrapper: the env's installed batch torque filter is "
                f"{type(installed).__name__ if installed is not None else None}, not this wrapper's: it was removed or "
                "replaced (set_torque_filter_batch called on the env); expected the wrapper's own filter. Use one "
                "safety wrapper per env and do not change its hook."
            )
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        st = self.filter.pop_stats()
        N, T = self.num_envs, self._ticks_per_step
        if self._rows_of != (self.backend, self.formulation):
            # info["safety"]["solver"] / ["formulation"]: copied each step (a copy is cheaper than np.full)
            self._solver_row = np.full(N, self.backend, dtype=object)
            self._formulation_row = np.full(N, self.formulation, dtype=object)
            self._rows_of = (self.backend, self.formulation)
        # every array fresh: the popped counters are the caller's (BatchFilter.pop_stats starts new ones), so
        # they are used as they are where their dtype is already the reported one (np.asarray: no copy), and
        # the rest is computed here; _put_masked stores them as they are
        intervened = np.asarray(st.intervened, dtype=np.int64)
        # ticks short of T count as uncertified; a step is certified iff none is (the counters are >= 0)
        uncertified = np.asarray(st.uncertified + np.maximum(T - np.asarray(st.ticks), 0), dtype=np.int64)
        safety = {
            "intervened": intervened > 0,
            "intervention_ticks": intervened,
            "u_agent": np.asarray(st.last_ref, dtype=np.float64),
            "u_applied": np.asarray(st.last_u, dtype=np.float64),
            "certified": uncertified == 0,
            "uncertified_ticks": uncertified,
            "solver": self._solver_row.copy(),
            "fallbacks": np.asarray(st.fallbacks, dtype=np.int64),
            "formulation": self._formulation_row.copy(),
            "peak_torque": np.asarray(st.peak_torque, dtype=np.float64),
            "peak_command": np.asarray(st.peak_command, dtype=np.float64),
        }
        stepped, ended = _step_masks(info, N)
        info = dict(info)
        if _some(stepped):  # as SyncVectorEnv: no key when no env reports one
            info["safety"] = {}
            _put_masked(info["safety"], safety, stepped)
            info["_safety"] = stepped.copy()
        if _some(ended):
            final = dict(info["final_info"])
            final["safety"] = {}
            _put_masked(final["safety"], safety, ended)
            final["_safety"] = ended.copy()
            info["final_info"] = final
        return obs, rewards, terminated, truncated, info

    def close(self, **kwargs: Any) -> None:
        """Remove the filter from the env's hook and close the env; the wrapper refuses reset/step afterwards."""
        if not self._closed:
            base: Any = self.env.unwrapped
            if getattr(base, "torque_filter_batch", None) is self.filter:
                base.set_torque_filter_batch(None)
        self._closed = True
        super().close(**kwargs)

    def __repr__(self) -> str:
        spec = self.safety_spec
        kind = getattr(spec.constraint, "kind", type(spec.constraint).__name__)
        return (f"<VectorEnergyCBFSafetyWrapper formulation={self.formulation!r} backend={self.backend!r} "
                f"filter={type(self.filter).__name__} robot={type(spec.model).__name__} constraint={kind} "
                f"num_envs={self.num_envs}{' closed' if self._closed else ''} {self.env}>")

    __str__ = __repr__


class VectorEpisodeCostWrapper(gym.vector.VectorWrapper, gym.utils.RecordConstructorArgs):
    """:class:`~safe_energy_gym.episode_cost.EpisodeCostWrapper` for vector envs: per-env running totals
    ``episode_cost`` (N,) float, ``episode_violation_ticks`` (N,) int and ``episode_interventions`` (N,)
    int in every info (with ``"_key"`` masks), laid out as ``SyncVectorEnv`` of scalar envs with
    ``EpisodeCostWrapper`` lays them out (an env that resets reports zeros; under SAME_STEP the ended
    episode's totals are in ``info["final_info"]``)."""

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.vector.VectorWrapper.__init__(self, env)
        N = self.num_envs
        self.episode_cost = np.zeros(N)
        self.episode_violation_ticks = np.zeros(N, dtype=np.int64)
        self.episode_interventions = np.zeros(N, dtype=np.int64)

    def _totals(self) -> dict[str, np.ndarray]:
        return {"episode_cost": self.episode_cost.copy(), "episode_violation_ticks": self.episode_violation_ticks.copy(),
                "episode_interventions": self.episode_interventions.copy()}

    def _zero(self, mask: np.ndarray) -> None:
        self.episode_cost[mask] = 0.0
        self.episode_violation_ticks[mask] = 0
        self.episode_interventions[mask] = 0

    def _accumulate(self, info: dict[str, Any], mask: np.ndarray, every: bool | None = None) -> None:
        """Add the step entries of the envs where ``mask`` is True (``every``: ``_every(mask)``, if known)."""
        safety = info.get("safety")
        has_safety = isinstance(safety, dict) and "intervened" in safety
        if _every(mask) if every is None else every:  # every env stepped (the common step): no index copies
            # (casting="unsafe": cast into the totals' dtype as the masked assignment below does)
            if "cost" in info:
                np.add(self.episode_cost, info["cost"], out=self.episode_cost, casting="unsafe")
            if "violation_ticks" in info:
                np.add(self.episode_violation_ticks, info["violation_ticks"], out=self.episode_violation_ticks,
                       casting="unsafe")
            if has_safety:
                self.episode_interventions += np.asarray(safety["intervened"], dtype=np.int64)  # type: ignore[index]
            return
        self.episode_cost[mask] += np.asarray(info.get("cost", np.zeros(self.num_envs)))[mask]
        self.episode_violation_ticks[mask] += np.asarray(info.get("violation_ticks", np.zeros(self.num_envs, int)))[mask]
        if has_safety:
            self.episode_interventions[mask] += np.asarray(safety["intervened"], dtype=np.int64)[mask]  # type: ignore[index]

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset the vector env; the totals of the envs that reset start again at 0."""
        mask = None if options is None else options.get("reset_mask")
        obs, info = self.env.reset(seed=seed, options=options)  # type: ignore[arg-type]  # seed lists: Gymnasium's own API
        mask = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        self._zero(mask)
        info = dict(info)
        _put_masked(info, self._totals(), mask)
        return obs, info

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step the vector env; every env's info gets its episode's totals so far."""
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        N = self.num_envs
        stepped, ended = _step_masks(info, N)
        info = dict(info)
        every = _every(stepped)
        self._accumulate(info, stepped, every)
        if _some(ended):
            final = dict(info["final_info"])
            self._accumulate(final, ended)
            _put_masked(final, self._totals(), ended)
            info["final_info"] = final
        if every:  # (then no env reset: the all-True mask is stepped's)
            _put_masked(info, self._totals(), stepped)
            return obs, rewards, terminated, truncated, info
        reset_now = ~stepped  # NEXT_STEP resets and SAME_STEP ends: the info entry is the reset's
        if _some(reset_now):
            self._zero(reset_now)
        _put_masked(info, self._totals(), np.ones(N, dtype=bool))
        return obs, rewards, terminated, truncated, info
