"""Common base of the envs: actuator ticks, zero-order hold, RK4, the torque-filter hook, costs, masses.

Time. The agent acts at ``agent_hz`` (50 Hz). Each agent step runs ``ticks_per_step = tick_hz // agent_hz``
actuator ticks (20 at 1 kHz). At every tick:

1. ``u_ref`` = the agent's torque (action clipped to [-1, 1] times ``u_agent``, N m, held over the step);
2. if a torque filter is installed (:meth:`RobotEnv.set_torque_filter`),
   ``u = filter.filter_tick(q, dq, u_ref)`` with plain Python lists / tuples of floats, the state at the
   tick start;
3. ``u`` is clipped to the actuator limit ``|u_i| <= u_max[i]`` (the clipped ticks are counted);
4. ``u`` is held for the tick (zero-order hold) while ``physics_substeps`` RK4 steps integrate the true
   dynamics (the masses are known only here);
5. the constraint values h are computed from the true state at the tick end (and, for the first tick,
   at its start too).

Info (every step): ``cost`` (1.0 if any h <= 0 at any of those states, else 0.0), ``h_min`` (min over
those states and constraints), ``mass``, ``saturated`` (fraction of the step's ticks where the actuator
clipped), ``u_applied`` (last tick's torque, N m, shape (n,)), ``violation_ticks`` (ticks ending with
h <= 0) and ``is_success``.

The physics is compiled (:mod:`.vector_kernels`): each subclass's ``_advance`` calls its robot's per-env
function, the one the native vector env (:mod:`.vector`) loops over N envs.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._validate import _short, as_vector, check_mass_range, check_nonnegative, check_positive_vector
from ..cbf.spec import SafetySpec
from ..errors import InvalidInputError, InvalidParameterError, MassOutsideRangeWarning, NonFiniteStateError
from .render import Canvas, HumanWindow, check_pygame


def _check_int(value, name: str, minimum: int = 1) -> int:
    """An integer >= minimum (integral floats accepted), else :class:`InvalidParameterError`."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if not ok and isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        ok = True
    if not ok or int(value) < minimum:
        raise InvalidParameterError(f"{name}: got {value!r}; expected an integer >= {minimum}.")
    return int(value)


def _check_torques(value, n: int, name: str) -> tuple[float, ...]:
    """A positive torque (N m) per joint: a scalar (same for every joint) or a sequence of n."""
    return tuple(float(v) for v in check_positive_vector(value, n, name, "a torque in N m"))


class RobotEnv(gym.Env):
    """Base class of the safe_energy_gym envs (see the module docstring for the time model and info).

    Keyword arguments (common to every env):
        constraint: ``"position"`` or ``"velocity"``: which limit is declared in :attr:`safety_spec`.
        mass_range: (m_min, m_max) kg; each episode draws each link's mass log-uniformly from it.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (pygame).
        agent_hz: agent steps per second (50). tick_hz: actuator ticks per second (1000); a multiple of
            agent_hz. physics_substeps: RK4 steps per tick (default: as many as keep the RK4 step <= 1 ms,
            i.e. 1 at 1 kHz and above, tick_dt / 1 ms below: the plant's accuracy does not degrade with the
            actuator rate).
        u_agent: the agent's torque authority, N m (scalar or one per joint): action +-1 -> +-u_agent.
        u_max: the actuator limit, N m (scalar or one per joint): what reaches the plant is clipped to it.
        gravity: g in m/s^2 (>= 0; 0 for energy-conservation checks).

    Attributes: ``model`` (kinematic + dynamic model), ``safety_spec`` (:class:`SafetySpec`: everything
    a filter may know; never the masses), ``constraint``, ``ticks_per_step``, ``tick_dt`` (s),
    ``agent_dt`` (s), ``q`` / ``dq`` (copies of the joint state, rad and rad/s, shape (n,)).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}  # noqa: RUF012 (Gymnasium's convention)

    CONSTRAINTS = ("position", "velocity")
    RENDER_MODES = (None, "rgb_array", "human")
    RESET_OPTIONS = ("mass", "state", "target")
    #: joint velocities are clipped to +-this (rad/s) in the observation so the Box stays finite.
    VELOCITY_OBS_LIMIT = 100.0
    #: Size (px) of rendered frames.
    RENDER_SIZE = 400

    # Set by subclasses.
    DEFAULT_U_AGENT: tuple[float, ...] = ()
    DEFAULT_U_MAX: tuple[float, ...] = ()
    NOMINAL_MASSES: tuple[float, ...] = ()

    def __init__(
        self,
        *,
        constraint: str = "position",
        mass_range=(0.1, 10.0),
        render_mode: str | None = None,
        agent_hz: int = 50,
        tick_hz: int = 1000,
        physics_substeps: int | None = None,
        u_agent=None,
        u_max=None,
        gravity: float = 9.81,
    ) -> None:
        super().__init__()
        if not isinstance(constraint, str) or constraint not in self.CONSTRAINTS:
            raise InvalidParameterError(
                f"constraint: got {constraint!r}; expected one of {list(self.CONSTRAINTS)}."
            )
        if render_mode not in self.RENDER_MODES:
            raise InvalidParameterError(
                f"render_mode: got {render_mode!r}; expected one of {list(self.RENDER_MODES)}."
            )
        self.constraint_name = constraint
        self.mass_range = check_mass_range(mass_range)
        self.agent_hz = _check_int(agent_hz, "agent_hz")
        self.tick_hz = _check_int(tick_hz, "tick_hz")
        if self.tick_hz % self.agent_hz != 0:
            raise InvalidParameterError(
                f"tick_hz / agent_hz: got tick_hz={tick_hz!r}, agent_hz={agent_hz!r}; expected tick_hz to be a "
                f"multiple of agent_hz (e.g. tick_hz={self.agent_hz * max(1, round(self.tick_hz / self.agent_hz))})."
            )
        if physics_substeps is None:  # RK4 step <= 1 ms whatever the actuator rate
            physics_substeps = max(1, math.ceil(1000.0 / self.tick_hz - 1e-9))
        self.physics_substeps = _check_int(physics_substeps, "physics_substeps")
        self.ticks_per_step = self.tick_hz // self.agent_hz
        self.tick_dt = 1.0 / self.tick_hz
        self.agent_dt = 1.0 / self.agent_hz
        self.gravity = check_nonnegative(gravity, "gravity")

        self.model = self._make_model(self.gravity)
        n = self._n = int(self.model.n)
        self.u_agent = _check_torques(self.DEFAULT_U_AGENT if u_agent is None else u_agent, n, "u_agent")
        self.u_max = _check_torques(self.DEFAULT_U_MAX if u_max is None else u_max, n, "u_max")
        self.constraint = self._make_constraint(constraint)
        self.safety_spec = SafetySpec(
            model=self.model,
            constraint=self.constraint,
            mass_range=self.mass_range,
            tick_dt=self.tick_dt,
            u_max=self.u_max,
            nominal_masses=self.NOMINAL_MASSES,
            workspace=self._make_workspace(),
        )

        self.render_mode = render_mode
        if self.agent_hz != self.metadata["render_fps"]:
            self.metadata = {**self.metadata, "render_fps": self.agent_hz}
        self._window: HumanWindow | None = None
        self._background: Canvas | None = None
        if render_mode == "human":
            check_pygame()

        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self._act_shape = (n,)
        self.observation_space = self._make_observation_space()

        self._p = self._physics_params()  # the compiled physics' and task's parameters (.vector_kernels)
        self._tp = self._task_params()

        self._filter = None
        self._filter_tick = None
        self._filter_free = None  # optional filter.free_ticks(q, dq, u_ref, n) -> ticks it need not see
        # Episode state (Python floats); valid after reset().
        self._qs: list[float] = [0.0] * n
        self._dqs: list[float] = [0.0] * n
        self._masses: tuple[float, ...] = tuple(self.NOMINAL_MASSES)
        self._u_last: tuple[float, ...] = (0.0,) * n
        self._h_last = self._compute_h(self._qs, self._dqs)
        self._steps = 0
        self._needs_reset = True

    # ------------------------------------------------------------------ subclass interface
    def _make_model(self, gravity: float):
        raise NotImplementedError

    def _make_constraint(self, constraint: str):
        raise NotImplementedError

    def _make_workspace(self):
        """The region the robot is meant to stay in (``SafetySpec.workspace``), or None."""
        return None

    def _make_observation_space(self) -> spaces.Box:
        raise NotImplementedError

    def _sample_target(self):
        raise NotImplementedError

    def _check_target(self, value):
        raise NotImplementedError

    def _sample_state(self) -> tuple[list[float], list[float]]:
        raise NotImplementedError

    def _physics_params(self) -> np.ndarray:
        """The float64 parameter array of this robot's compiled physics (:mod:`.vector_kernels`)."""
        raise NotImplementedError

    def _advance(self, u_ref: tuple[float, ...]) -> tuple[float, int, int, tuple[float, ...]]:
        """Run one agent step of ticks; return (h_min, violation_ticks, saturated_ticks, last torque)."""
        raise NotImplementedError

    def _compute_h(self, q, dq) -> float:
        """Min over constraints of h at the state (q, dq) (floats)."""
        raise NotImplementedError

    def _task_params(self) -> np.ndarray:
        """The float64 parameter array ``tp`` of this robot's compiled task (:mod:`.vector_kernels`)."""
        raise NotImplementedError

    def _task(self, action) -> tuple[np.ndarray, float, bool]:
        """(observation, reward, is_success) at the current state for the clipped ``action`` (floats)."""
        raise NotImplementedError

    def _observation(self) -> np.ndarray:
        return self._task([0.0] * self._n)[0]

    def _draw(self, canvas: Canvas) -> None:
        raise NotImplementedError

    def _make_background(self) -> Canvas:
        raise NotImplementedError

    def _info_mass(self):
        raise NotImplementedError

    # ------------------------------------------------------------------ public API
    @property
    def q(self) -> np.ndarray:
        """Joint angles, rad, shape (n,) float64 (a copy)."""
        return np.array(self._qs, dtype=np.float64)

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities, rad/s, shape (n,) float64 (a copy)."""
        return np.array(self._dqs, dtype=np.float64)

    @property
    def torque_filter(self):
        """The installed torque filter, or None."""
        return self._filter

    def set_torque_filter(self, torque_filter) -> None:
        """Install ``torque_filter`` (an object with ``filter_tick(q, dq, u_ref) -> tuple`` and, optionally,
        ``reset()``), called at every actuator tick; ``None`` removes it. ``reset()`` calls its ``reset``.
        """
        if torque_filter is None:
            self._filter = self._filter_tick = self._filter_free = None
            return
        tick = getattr(torque_filter, "filter_tick", None)
        if not callable(tick):
            raise InvalidParameterError(
                f"set_torque_filter: got {type(torque_filter).__name__} without a callable filter_tick; expected "
                "an object with filter_tick(q, dq, u_ref) -> tuple of floats (e.g. a SafetyFilter), or None."
            )
        reset = getattr(torque_filter, "reset", None)
        if reset is not None and not callable(reset):
            raise InvalidParameterError("set_torque_filter: the filter's `reset` attribute must be callable.")
        self._filter = torque_filter
        self._filter_tick = tick
        free = getattr(torque_filter, "free_ticks", None)
        self._filter_free = free if callable(free) else None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options``: ``"mass"`` (kg; a scalar for every link, or one per link),
        ``"state"`` ((q, dq) in rad, rad/s), ``"target"`` (the task target). Returns (obs, info)."""
        # Validate everything before any state changes (the RNG included): a rejected reset leaves the
        # env exactly as it was, still usable.
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise InvalidParameterError(f"options: got {type(options).__name__}; expected a dict or None.")
        unknown = sorted(set(options) - set(self.RESET_OPTIONS))
        if unknown:
            raise InvalidParameterError(
                f"reset options: got unknown keys {unknown}; expected any of {list(self.RESET_OPTIONS)}."
            )
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise InvalidParameterError(f"seed: got {seed!r}; expected None or an integer >= 0.")
        forced = {}
        if options.get("mass") is not None:
            forced["mass"] = self._check_mass_option(options["mass"])
        if options.get("target") is not None:
            forced["target"] = self._check_target(options["target"])
        if options.get("state") is not None:
            forced["state"] = self._check_state_option(options["state"])
        super().reset(seed=seed)
        # Always draw in the same order so that options do not shift the random stream.
        masses = self._sample_masses()
        target = self._sample_target()
        qs, dqs = self._sample_state()
        masses = forced.get("mass", masses)
        target = forced.get("target", target)
        qs, dqs = forced.get("state", (qs, dqs))
        self._masses = masses
        self._target = target
        self._qs, self._dqs = qs, dqs
        self._u_last = (0.0,) * self._n
        self._steps = 0
        self._needs_reset = False
        self._h_last = self._compute_h(qs, dqs)
        if self._filter is not None:
            reset = getattr(self._filter, "reset", None)
            if reset is not None:
                reset()
        obs = self._observation()
        info = {"mass": self._info_mass(), "h_min": float(self._h_last)}
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        """Advance one agent step (``ticks_per_step`` actuator ticks). Returns (obs, reward, False, False, info)."""
        if self._needs_reset:
            raise gym.error.ResetNeeded("Call reset() before step().")
        a = self._check_action(action)
        ua = self.u_agent
        u_ref = tuple([a[i] * ua[i] for i in range(self._n)])
        h_min, viol, sat, u_last = self._advance(u_ref)
        self._u_last = u_last
        self._steps += 1
        for v in self._qs + self._dqs:
            if not math.isfinite(v):
                self._raise_non_finite(u_last)
        obs, reward, success = self._task(a)
        info = {
            "cost": 1.0 if h_min <= 0.0 else 0.0,
            "h_min": float(h_min),
            "mass": self._info_mass(),
            "saturated": sat / self.ticks_per_step,
            "u_applied": np.array(u_last, dtype=np.float64),
            "violation_ticks": int(viol),
            "is_success": bool(success),
        }
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), False, False, info

    def render(self):
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: show it in a pygame window; None: nothing."""
        if self.render_mode is None:
            return None
        if self._background is None:
            self._background = self._make_background()
        canvas = self._background.copy()
        self._draw(canvas)
        frame = canvas.to_uint8()
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(f"safe_energy_gym: {type(self).__name__}", self.metadata["render_fps"])
        self._window.show(frame)
        return None

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None

    # ------------------------------------------------------------------ helpers
    def _filter_torque(self, out) -> tuple[float, ...]:
        """A filter's ``filter_tick`` output as n finite floats (N m), else :class:`InvalidInputError`."""
        n = self._n
        try:
            vals = tuple([float(v) for v in out])
        except (TypeError, ValueError, OverflowError):
            vals = None
        if vals is None or len(vals) != n:
            raise InvalidInputError(
                f"torque filter: filter_tick returned {out!r}; expected a tuple of {n} float{'s' if n > 1 else ''} (N m)."
            )
        for v in vals:
            if not math.isfinite(v):
                raise InvalidInputError(
                    f"torque filter: filter_tick returned {vals!r}; expected finite torques (N m)."
                )
        return vals

    def _raise_non_finite(self, u_last) -> None:
        self._needs_reset = True
        raise NonFiniteStateError(
            f"{type(self).__name__}: the state became non-finite at step {self._steps} "
            f"(q={self._qs}, dq={self._dqs}, masses={self._masses}, last torque={tuple(u_last)}); expected a "
            "finite state. Lower u_max, raise physics_substeps or tick_hz, or check the torque filter."
        )

    def _check_action(self, action) -> list[float]:
        """Action -> list of floats clipped to [-1, 1]; NaN/inf, wrong shape or dtype raise InvalidInputError."""
        if type(action) is np.ndarray and action.dtype.kind == "f" and action.shape == self._act_shape:
            vals = action.tolist()
        else:
            vals = self._check_action_slow(action)
        out = vals
        for i, v in enumerate(vals):
            if not (-1.0 <= v <= 1.0):
                if not math.isfinite(v):
                    raise InvalidInputError(
                        f"action: got {list(vals)} with NaN or inf; expected finite values in [-1, 1] "
                        f"(shape {self._act_shape}). Check the policy output."
                    )
                out[i] = 1.0 if v > 1.0 else -1.0
        return out

    def _check_action_slow(self, action) -> list[float]:
        n = self._n
        try:
            arr = np.asarray(action)
        except Exception as exc:  # ragged lists and the like
            raise InvalidInputError(
                f"action: got {_short(action)}; expected a float array of shape ({n},). Pass np.asarray(a, np.float32)."
            ) from exc
        if arr.dtype.kind not in "fiu":
            raise InvalidInputError(
                f"action: got dtype {arr.dtype} ({_short(action)}); expected a real (float) array of shape ({n},). "
                "Pass a numeric array, e.g. env.action_space.sample()."
            )
        if arr.ndim == 0 and n == 1:
            arr = arr.reshape(1)
        if arr.shape != (n,):
            raise InvalidInputError(
                f"action: got shape {arr.shape}; expected ({n},). Reshape it, e.g. np.reshape(a, ({n},))."
            )
        return [float(v) for v in arr.tolist()]

    def _sample_masses(self) -> tuple[float, ...]:
        lo, hi = self.mass_range
        k = int(self.model.n_masses)
        draws = self.np_random.uniform(math.log(lo), math.log(hi), size=k)
        return tuple(min(max(math.exp(float(v)), lo), hi) for v in draws)

    def _check_mass_option(self, value) -> tuple[float, ...]:
        k = int(self.model.n_masses)
        arr = check_positive_vector(value, k, "options['mass']", "a mass in kg" + (" (one per link)" if k > 1 else ""))
        lo, hi = self.mass_range
        tol = 1e-12
        if np.any(arr < lo * (1 - tol)) or np.any(arr > hi * (1 + tol)):
            warnings.warn(
                f"options['mass']={arr.tolist()} kg lies outside mass_range={self.mass_range}: a safety filter "
                "built for that range has no guarantee for it (the episode still runs).",
                MassOutsideRangeWarning,
                stacklevel=3,
            )
        return tuple(float(v) for v in arr)

    def _check_state_option(self, value) -> tuple[list[float], list[float]]:
        n = self._n
        try:
            q, dq = value
        except (TypeError, ValueError, OverflowError) as exc:
            raise InvalidParameterError(
                f"options['state']: got {value!r}; expected a pair (q, dq) of arrays of shape ({n},) (rad, rad/s)."
            ) from exc
        qv = as_vector(q, n, "options['state'][0] (q)")
        dqv = as_vector(dq, n, "options['state'][1] (dq)")
        return [float(v) for v in qv], [float(v) for v in dqv]
