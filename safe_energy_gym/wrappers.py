"""Gymnasium wrappers that put a safety filter between any agent and the robot.

``EnergyCBFSafetyWrapper(env)`` reads the env's declared :class:`~safe_energy_gym.cbf.spec.SafetySpec`
(kinematics, constraint, mass range, actuator tick and limit; never the masses), builds the filter
(``formulation="sampled"``, the default, safe under the env's zero-order-hold ticks; ``"paper"``, the
paper's continuous-time model-free RCBF; ``"model-based"``, the nominal-mass baseline) and installs it in
the env's actuator hook, so the filter acts at every tick. ``info["safety"]`` reports what it did.

A foreign env without the hook is wrapped by passing ``spec`` (its kinematic model, constraint, mass
range, ``tick_dt`` = its step period, ``u_max``) and ``read_state(env) -> (q, dq)``; the filter then acts
once per step (with a warning), treating the action times ``torque_scale`` as the joint torque.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np

from .cbf.spec import SafetySpec
from .errors import InvalidParameterError


class FilteredOncePerStepWarning(UserWarning):
    """The wrapped env has no actuator hook: the filter acts once per agent step."""


def _make_filter(formulation: str, spec: SafetySpec, backend: str, **kwargs):
    from .cbf import make_filter

    return make_filter(formulation, spec, backend=backend, **kwargs)


class EnergyCBFSafetyWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Project every torque the agent commands through a model-free energy-CBF safety filter.

    Args:
        env: a safe_energy_gym env (or any env, with ``spec`` and ``read_state``).
        backend: ``"closed-form"`` (default) or ``"osqp"``.
        formulation: ``"sampled"`` (default), ``"paper"`` or ``"model-based"``.
        spec: the robot as the filter may know it; default ``env.unwrapped.safety_spec``.
        read_state: for a foreign env, ``read_state(env) -> (q, dq)`` (rad, rad/s).
        torque_scale: for a foreign env, torque (N m) per action unit (scalar or per joint).
        **filter_kwargs: passed to the filter (e.g. ``bounds=`` for ``"paper"``).

    ``info["safety"]`` after every step: ``intervened`` (bool: any tick changed the torque),
    ``intervention_ticks``, ``u_agent`` (N m), ``u_applied`` (N m, last tick), ``certified`` (bool: every
    tick's torque was proven admissible), ``uncertified_ticks``, ``solver`` (backend), ``fallbacks``
    (OSQP failures caught this step), ``formulation``, ``peak_torque`` (N m).
    """

    def __init__(
        self,
        env: gym.Env,
        backend: str = "closed-form",
        formulation: str = "sampled",
        spec: SafetySpec | None = None,
        read_state=None,
        torque_scale=1.0,
        **filter_kwargs,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, backend=backend, formulation=formulation, spec=spec, read_state=read_state,
            torque_scale=torque_scale, **filter_kwargs,
        )
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        hooked = callable(getattr(base, "set_torque_filter", None))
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
        self.formulation = formulation
        self.backend = backend
        self.filter = _make_filter(formulation, spec, backend, **filter_kwargs)
        self._hooked = hooked and read_state is None
        if self._hooked:
            base.set_torque_filter(self.filter)
        else:
            if read_state is None or not callable(read_state):
                raise InvalidParameterError(
                    f"EnergyCBFSafetyWrapper: {type(base).__name__} has no set_torque_filter hook; pass "
                    "read_state=fn(env) -> (q, dq) so the filter can see the state."
                )
            self._read_state = read_state
            self._scale = np.broadcast_to(np.asarray(torque_scale, dtype=np.float64), (spec.n,)).copy()
            if not np.all(np.isfinite(self._scale)) or np.any(self._scale <= 0):
                raise InvalidParameterError(f"torque_scale: got {torque_scale!r}; expected positive finite values.")
            warnings.warn(
                f"{type(base).__name__} has no actuator hook: the safety filter acts once per step "
                f"(tick_dt = {spec.tick_dt} s from the spec); its guarantee holds only if that is the env's "
                "control period.",
                FilteredOncePerStepWarning,
                stacklevel=2,
            )

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        if not self._hooked:
            self.filter.reset()
        self.filter.pop_stats()
        return obs, info

    def step(self, action):
        if self._hooked:
            obs, reward, terminated, truncated, info = self.env.step(action)
            st = self.filter.pop_stats()
            u_agent = np.array(st.last_ref, dtype=np.float64)
        else:
            from ._validate import as_vector

            a = as_vector(action, self.safety_spec.n, "action")
            q, dq = self._read_state(self.env)
            u_ref = a * self._scale
            u = self.filter.project(q, dq, u_ref)
            st = self.filter.pop_stats()
            u_agent = u_ref
            obs, reward, terminated, truncated, info = self.env.step((u / self._scale).astype(np.asarray(action).dtype))
        info = dict(info)
        info["safety"] = {
            "intervened": st.intervened > 0,
            "intervention_ticks": st.intervened,
            "u_agent": u_agent,
            "u_applied": np.array(st.last_u, dtype=np.float64),
            "certified": st.uncertified == 0,
            "uncertified_ticks": st.uncertified,
            "solver": self.backend,
            "fallbacks": st.fallbacks,
            "formulation": self.formulation,
            "peak_torque": st.peak_torque,
        }
        return obs, reward, terminated, truncated, info

    def close(self):
        if self._hooked:
            self.env.unwrapped.set_torque_filter(None)
        super().close()


class ModelBasedCBFSafetyWrapper(EnergyCBFSafetyWrapper):
    """The comparison baseline: a conventional high-order CBF with a nominal mass (default 1 kg)."""

    def __init__(self, env: gym.Env, backend: str = "closed-form", **kwargs) -> None:
        kwargs.pop("formulation", None)
        super().__init__(env, backend=backend, formulation="model-based", **kwargs)
