"""Native vector envs (``gymnasium.vector.VectorEnv``) of the bundled robots: N envs, one compiled call per tick.

``gym.make_vec("safe_energy_gym/Pendulum-v0", num_envs=N, vectorization_mode="vector_entry_point", ...)``
builds :class:`PendulumVectorEnv` (likewise :class:`ArmReachVectorEnv`, :class:`ChainReachVectorEnv`);
every keyword the scalar env takes (``constraint``, ``mass_range``, ``tick_hz``, ...) works the same.

Same env as the scalar one, env by env. The physics is the scalar env's own compiled function
(:mod:`.vector_kernels`), looped over the N envs in one compiled call per step: unfiltered, and with the
compiled sampled filters of the pendulum and the arm (the fused steps ``pendulum_fused_step`` /
``arm_fused_step``: free ticks, filter, actuator clip, RK4 and the per-tick bookkeeping in one call, the
same compiled functions in the same order as the Python tick loop, bit-identical); with any other batched
torque filter one filter call and one physics call per tick; masses, targets and initial states are drawn by N scalar envs of the
same kwargs, used only to reset (so env i seeded with ``seed + i`` draws exactly what the scalar env
reset with ``seed + i`` draws, as in ``SyncVectorEnv``). Observation, reward, ``max_episode_steps``
truncation (the scalar envs never terminate) and the info keys are the scalar env's: ``info["cost"]``,
``"h_min"``, ``"mass"``, ``"saturated"``, ``"u_applied"``, ``"violation_ticks"``, ``"is_success"``, each an
array over the envs with its ``"_key"`` mask, laid out exactly as ``SyncVectorEnv`` lays out the scalar
envs' infos (on an autoreset step the reset env reports its reset info: ``mass`` and ``h_min``).

Autoreset (``autoreset_mode``, Gymnasium 1.x, in ``metadata["autoreset_mode"]``): ``NEXT_STEP`` (default:
the step after an episode ends resets that env, reward 0, its action ignored), ``SAME_STEP`` (the env
resets within the step that ends it; ``info["final_obs"]`` and ``info["final_info"]`` hold the end) and
``DISABLED`` (reset envs yourself with ``reset(options={"reset_mask": mask})``).

Reset options: ``seed`` (int: env i gets seed + i; or a list of N), ``options`` as the scalar env's
(``"mass"``, ``"state"``, ``"target"``; the same for every env) plus ``"reset_mask"`` ((N,) bool).
``options["mass"]`` may also be an (N, n_masses) array: one row per env.

Torque filter hook: :meth:`RobotVectorEnv.set_torque_filter_batch` installs a
:class:`~safe_energy_gym.cbf.batch.BatchFilter` (``filter_batch(q, dq, u_ref)`` over (N, n) arrays),
called at every actuator tick for all N envs; the envs that reset get ``filter.reset(mask)``. A filter
that skips ticks it certifies in advance (the scalar pendulum filter's ``free_ticks``, which the scalar
env honours) is honoured the same way, env by env, when the batch filter offers it: the scalar filters
of a ``LoopBatchFilter``, or a compiled one with ``free_ticks_batch(q, dq, u_ref, n)`` and
``filter_batch(q, dq, u_ref, mask=...)``; a batch filter without it is called at every tick (its
decisions then differ from the scalar env's where the skip changes the filter's identification).
:class:`~safe_energy_gym.wrappers.VectorEnergyCBFSafetyWrapper` installs one.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..cbf.batch import LoopBatchFilter
from ..cbf.sampled_arm import SampledArmBatchFilter
from ..cbf.sampled_pendulum import BatchSampledPendulumFilter
from ..errors import InvalidInputError, InvalidParameterError, NonFiniteStateError
from . import vector_kernels as K
from .arm_reach import ArmReachEnv
from .base import RobotEnv, _check_int
from .chain_reach import ChainReachEnv
from .pendulum import PendulumEnv

#: info keys a reset reports (the rest are step keys), in the scalar env's order
_RESET_KEYS = ("mass", "h_min")


def _as_autoreset_mode(value) -> AutoresetMode:
    try:
        return value if isinstance(value, AutoresetMode) else AutoresetMode(value)
    except ValueError:
        raise InvalidParameterError(
            f"autoreset_mode: got {value!r}; expected one of {[m.value for m in AutoresetMode]} "
            "(gymnasium.vector.AutoresetMode)."
        ) from None


class RobotVectorEnv(VectorEnv):
    """N envs of one bundled robot, batched (see the module docstring). Subclasses set ``SCALAR_CLS``,
    ``RUN_BATCH`` and ``TASK_BATCH`` (the compiled batch loops of :mod:`.vector_kernels` over the scalar
    env's own per-env physics and task functions).

    Args:
        num_envs: N >= 1.
        max_episode_steps: truncation after this many steps (``gym.make_vec`` passes the registered 200);
            None: never.
        autoreset_mode: ``"NextStep"`` (default), ``"SameStep"`` or ``"Disabled"`` (or the enum).
        **env_kwargs: the scalar env's keywords (``constraint``, ``mass_range``, ``render_mode``, ...).

    Attributes: ``q``, ``dq`` (N, n) joint state (rad, rad/s; copies), ``masses`` (N, n_masses) kg
    (the truth: the simulator's, never the filter's), ``safety_spec`` (shared by every env),
    ``ticks_per_step``, ``tick_dt``, ``agent_dt``, ``envs`` (the N scalar envs used for resets).
    """

    SCALAR_CLS: type[RobotEnv] = RobotEnv
    RUN_BATCH = None
    TASK_BATCH = None

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, **env_kwargs: Any) -> None:
        N = self.num_envs = _check_int(num_envs, "num_envs")
        self.max_episode_steps = None if max_episode_steps is None else _check_int(max_episode_steps, "max_episode_steps")
        self.autoreset_mode = _as_autoreset_mode(autoreset_mode)
        if env_kwargs.get("render_mode") == "human":
            raise InvalidParameterError(
                "render_mode: got 'human' for a vector env; expected None or 'rgb_array' (render() returns one "
                "frame per env)."
            )
        self.envs = [self.SCALAR_CLS(**env_kwargs) for _ in range(N)]
        env0 = self.envs[0]
        self.render_mode = env0.render_mode
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode,
                         "render_fps": env0.metadata["render_fps"]}
        self.single_observation_space = env0.observation_space
        self.single_action_space = env0.action_space
        self.observation_space = batch_space(self.single_observation_space, N)
        self.action_space = batch_space(self.single_action_space, N)
        self.model = env0.model
        self.safety_spec = env0.safety_spec
        self.constraint = env0.constraint
        self.ticks_per_step = env0.ticks_per_step
        self.tick_dt = env0.tick_dt
        self.agent_dt = env0.agent_dt
        self.u_agent = np.array(env0.u_agent, dtype=np.float64)
        self.u_max = env0.u_max
        n = self._n = int(self.model.n)
        k = int(self.model.n_masses)
        self._p = env0._p
        self._tp = env0._tp
        self._q = np.zeros((N, n))
        self._dq = np.zeros((N, n))
        self._masses = np.ones((N, k))
        self._targets = np.zeros((N, self._target_dim()))
        self._h_last = np.zeros(N)
        self._u_last = np.zeros((N, n))
        self._steps = np.zeros(N, dtype=np.int64)
        self._obs = np.zeros((N, *self.single_observation_space.shape), dtype=np.float32)
        self._autoreset = np.zeros(N, dtype=bool)
        self._filter_reset_pending = np.zeros(N, dtype=bool)
        # the `active` mask and env indices of a step without resets (never written: writeable only so that
        # the compiled kernels see one array type)
        self._all_envs = np.ones(N, dtype=bool)
        self._env_index = np.arange(N)
        self._needs_reset = True
        self._filter = None
        self._closed = False

    # ------------------------------------------------------------------ subclass interface
    def _target_dim(self) -> int:
        return 2

    # ------------------------------------------------------------------ public API
    @property
    def q(self) -> np.ndarray:
        """Joint angles, rad, shape (N, n) (a copy)."""
        return self._q.copy()

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities, rad/s, shape (N, n) (a copy)."""
        return self._dq.copy()

    @property
    def masses(self) -> np.ndarray:
        """The true masses, kg, shape (N, n_masses) (a copy; the simulator's truth)."""
        return self._masses.copy()

    def view(self, i: int) -> EnvView:
        """A read-only view of env ``i`` with the scalar env's ``model``, ``safety_spec``, ``q``, ``dq``,
        ``masses``: for code written against one scalar env (e.g. the policies of
        :mod:`safe_energy_gym.bench.policies`)."""
        if not 0 <= int(i) < self.num_envs:
            raise InvalidParameterError(f"view: got env index {i!r}; expected 0 <= i < {self.num_envs}.")
        return EnvView(self, int(i))

    @property
    def torque_filter_batch(self):
        """The installed batched torque filter, or None."""
        return self._filter

    def set_torque_filter_batch(self, batch_filter) -> None:
        """Install ``batch_filter`` (a :class:`~safe_energy_gym.cbf.batch.BatchFilter` of ``num_envs``
        envs: ``filter_batch(q, dq, u_ref) -> (N, n)`` and ``reset(mask)``), called at every actuator
        tick for all envs; ``None`` removes it."""
        if batch_filter is None:
            self._filter = None
            return
        if not callable(getattr(batch_filter, "filter_batch", None)) or not callable(getattr(batch_filter, "reset", None)):
            raise InvalidParameterError(
                f"set_torque_filter_batch: got {type(batch_filter).__name__} without callable filter_batch and reset; "
                "expected a BatchFilter (safe_energy_gym.cbf.batch.make_batch_filter), or None."
            )
        n_envs = getattr(batch_filter, "n_envs", self.num_envs)
        if n_envs != self.num_envs:
            raise InvalidParameterError(
                f"set_torque_filter_batch: got a batch filter for {n_envs} envs; expected {self.num_envs} "
                f"(make_batch_filter(formulation, spec, n_envs={self.num_envs}))."
            )
        self._filter = batch_filter

    def reset(self, *, seed: int | list | None = None, options: dict[str, Any] | None = None):
        """Reset every env (or those of ``options["reset_mask"]``); env i gets ``seed + i``. Returns (obs, info)."""
        self._check_open()
        N = self.num_envs
        options = {} if options is None else dict(options)
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(N, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (N,) or mask.dtype != np.bool_ or not mask.any():
                raise InvalidParameterError(
                    f"options['reset_mask']: got {mask!r}; expected a bool array of shape ({N},) with at least one True."
                )
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise InvalidParameterError(f"seed: got {len(seeds)} seeds; expected one per env ({N}) or an int.")
        per_env_mass = None
        if options.get("mass") is not None and np.ndim(options["mass"]) == 2:
            per_env_mass = np.asarray(options.pop("mass"), dtype=np.float64)
            if per_env_mass.shape[0] != N:
                raise InvalidParameterError(
                    f"options['mass']: got shape {per_env_mass.shape}; expected (N, n_masses) = ({N}, {self._masses.shape[1]}) "
                    "for one row per env, or a scalar / (n_masses,) for every env."
                )
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            opts = options if per_env_mass is None else {**options, "mass": per_env_mass[i]}
            info = self._reset_one(i, seed=seeds[i], options=opts or None)
            self._add_info(infos, info, i)
        self._autoreset[mask] = False
        self._filter_reset_pending[mask] = False
        if self._filter is not None:
            self._filter.reset(mask)
        self._needs_reset = False
        return self._obs.copy(), infos

    def step(self, actions):
        """Advance every env one agent step (``ticks_per_step`` ticks). Returns batched
        (obs, rewards, terminations, truncations, info)."""
        self._check_open()
        if self._needs_reset:
            raise gym.error.ResetNeeded("Call reset() before step().")
        N = self.num_envs
        a = self._check_actions(actions)
        mode = self.autoreset_mode
        resetting = self._autoreset.copy() if mode == AutoresetMode.NEXT_STEP else np.zeros(N, dtype=bool)
        if mode == AutoresetMode.DISABLED and self._autoreset.any():
            i = int(np.flatnonzero(self._autoreset)[0])
            raise gym.error.ResetNeeded(
                f"env {i} ended its episode (autoreset_mode=Disabled): reset it with "
                "reset(options={'reset_mask': mask}) before stepping it again."
            )
        if self._filter is not None and self._filter_reset_pending.any():
            self._filter.reset(self._filter_reset_pending)
            self._filter_reset_pending[:] = False
        infos: dict[str, Any] = {}
        any_reset = bool(resetting.any())
        if any_reset:
            for i in np.flatnonzero(resetting):
                self._add_info(infos, self._reset_one(i, seed=None, options=None), i)
            active = ~resetting
            idx = np.flatnonzero(active)
        else:  # the common step: every env steps (no index arrays to build)
            active, idx = self._all_envs, self._env_index
        h_min, viol, sat = self._advance(a, active)
        if self._filter is not None and any_reset:
            self._filter.reset(resetting)  # the reset envs' ticks of this step are discarded
        self._check_finite(active)
        rewards = np.zeros(N)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        if idx.size:
            success = np.zeros(N, dtype=bool)
            type(self).TASK_BATCH(self._q, self._dq, self._targets, a, idx, self._tp, self._obs, rewards, success)
            if any_reset:
                self._steps[idx] += 1
                if self.max_episode_steps is not None:
                    truncated[idx] = self._steps[idx] >= self.max_episode_steps
            else:
                self._steps += 1
                if self.max_episode_steps is not None:
                    np.greater_equal(self._steps, self.max_episode_steps, out=truncated)
            step_info = self._step_info(idx, h_min, viol, sat, success)
        done = terminated | truncated
        if mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(N, None, dtype=object)
            final_info: dict[str, Any] = {}
            ended = np.flatnonzero(done)
            for i in ended:
                final_obs[i] = self._obs[i].copy()
            self._put_infos(final_info, step_info, idx, ended)
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["final_info"] = final_info
            infos["_final_info"] = done.copy()
            kept = np.setdiff1d(idx, ended)
            self._put_infos(infos, step_info, idx, kept)
            for i in ended:
                self._add_info(infos, self._reset_one(i, seed=None, options=None), i)
            # the filter of the ended envs is reset before their next tick, after the wrapper read its stats
            self._filter_reset_pending |= done
        elif idx.size:
            self._put_infos(infos, step_info, idx, idx)
        self._autoreset = done if mode != AutoresetMode.SAME_STEP else np.zeros(N, dtype=bool)
        return self._obs.copy(), rewards, terminated, truncated, infos

    def render(self) -> tuple | None:
        """``rgb_array``: a tuple of N frames (H, W, 3) uint8; None when render_mode is None."""
        if self.render_mode is None:
            return None
        frames = []
        for i, env in enumerate(self.envs):
            env._qs, env._dqs = self._q[i].tolist(), self._dq[i].tolist()
            env._h_last = float(self._h_last[i])
            frames.append(env.render())
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
        self._closed = True

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise gym.error.ClosedEnvironmentError(f"{type(self).__name__}: reset()/step() after close().")

    def _reset_one(self, i: int, seed, options) -> dict[str, Any]:
        env = self.envs[i]
        obs, info = env.reset(seed=seed, options=options)
        self._q[i] = env._qs
        self._dq[i] = env._dqs
        self._masses[i] = env._masses
        self._targets[i] = env._target
        self._h_last[i] = env._h_last
        self._u_last[i] = 0.0
        self._steps[i] = 0
        self._obs[i] = obs
        return info

    def _check_actions(self, actions) -> np.ndarray:
        N, n = self.num_envs, self._n
        try:
            a = np.asarray(actions)
        except Exception as exc:  # ragged lists
            raise InvalidInputError(f"actions: got {type(actions).__name__}; expected a float array of shape ({N}, {n}).") from exc
        if a.dtype.kind not in "fiu":
            raise InvalidInputError(f"actions: got dtype {a.dtype}; expected a real (float) array of shape ({N}, {n}).")
        if a.shape != (N, n):
            raise InvalidInputError(
                f"actions: got shape {a.shape}; expected ({N}, {n}) (one row per env). Reshape it, e.g. "
                f"np.reshape(a, ({N}, {n}))."
            )
        # a fresh array each step (the task kernel reads it; callers may keep theirs): the check and the clip
        # in one compiled call (np.clip's values; np.clip's Python wrapper alone costs ~3 us)
        out = np.empty((N, n))
        if not K.clip_actions(a, out):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise InvalidInputError(
                f"actions: got NaN or inf at env {bad[0]}, joint {bad[1]}; expected finite values in [-1, 1]. "
                "Check the policy output."
            )
        return out

    def _advance(self, a: np.ndarray, active: np.ndarray):
        """Run one agent step of ticks on the ``active`` envs; returns (h_min, violation ticks, saturated
        ticks), each (N,). With a compiled batch filter the robot's fused kernel runs the whole step in one
        call (:meth:`_fused_step`); otherwise, or from where it stopped, the Python tick loop
        (:meth:`_advance_ticks`) calls the filter and the physics tick by tick."""
        N = self.num_envs
        u_ref = a * self.u_agent
        h_min = self._h_last.copy()
        viol = np.zeros(N, dtype=np.int64)
        sat = np.zeros(N, dtype=np.int64)
        bf = self._filter
        if bf is None:
            type(self).RUN_BATCH(self._q, self._dq, self._masses, u_ref, self._p, self.ticks_per_step, active,
                                 self._u_last, sat, viol, h_min, self._h_last)
            return h_min, viol, sat
        T = self.ticks_per_step
        stop = self._fused_step(bf, u_ref, active, h_min, viol, sat)
        if stop is None or stop == -1:  # no fused kernel, or non-finite inputs: the Python loop (it raises)
            self._advance_ticks(bf, u_ref, active, h_min, viol, sat)
        elif stop < -1:  # the filter returned a non-finite torque at tick -(stop + 2)
            self._checked(self._fused_torque)
            raise AssertionError("fused step: non-finite torque reported but not found")  # pragma: no cover
        elif stop < T:  # a filter call at tick `stop` would get a non-finite state: resume there (it raises)
            self._advance_ticks(bf, u_ref, active, h_min, viol, sat, start=stop, free=self._fused_free, resume=True)
        return h_min, viol, sat

    def _fused_step(self, bf, u_ref: np.ndarray, active: np.ndarray, h_min: np.ndarray, viol: np.ndarray,
                    sat: np.ndarray) -> int | None:
        """The whole agent step in one compiled call when ``bf`` is a batch filter this robot has a fused
        kernel for (:mod:`.vector_kernels`: ``*_fused_step``); returns that kernel's stop code (T: done), or
        None (no fused kernel: the Python tick loop runs). Subclasses override it. Sets
        ``_fused_torque`` (the filter's last output, (N, n)) and ``_fused_free`` (the granted free ticks, or
        None) for the resume."""
        return None

    def _fused_work(self, key: str, shape: tuple, dtype=np.float64) -> np.ndarray:
        """A work array of the fused kernels, allocated once per env."""
        arrs = self.__dict__.setdefault("_fused_arrays", {})
        a = arrs.get(key)
        if a is None:
            a = arrs[key] = np.zeros(shape, dtype=dtype)
        return a

    def _advance_ticks(self, bf, u_ref: np.ndarray, active: np.ndarray, h_min: np.ndarray, viol: np.ndarray,
                       sat: np.ndarray, start: int = 0, free: np.ndarray | None = None, resume: bool = False) -> None:
        """The Python tick loop: the filter at every tick, honouring a free-tick skip the filter offers;
        ``resume``: from tick ``start`` of a step whose free ticks (``free``, or None) were already granted."""
        run = type(self).RUN_BATCH
        T = self.ticks_per_step
        if not resume:
            free = self._free_ticks(bf, u_ref, T, active)
        if free is None:
            for _ in range(start, T):
                u = self._checked(bf.filter_batch(self._q, self._dq, u_ref))
                run(self._q, self._dq, self._masses, u, self._p, 1, active, self._u_last, sat, viol, h_min,
                    self._h_last)
            return
        # the filter skips the first free[i] ticks of env i (it accounts them itself): the reference is
        # held there, as in the scalar env; the other ticks are filtered env by env
        t = start
        while t < T:
            need = active & (free <= t)
            if not need.any():
                k = int(min(T, free[active].min())) - t if active.any() else T - t
                run(self._q, self._dq, self._masses, u_ref, self._p, k, active, self._u_last, sat, viol, h_min,
                    self._h_last)
                t += k
                continue
            u = self._filter_some(bf, need, u_ref)
            run(self._q, self._dq, self._masses, u, self._p, 1, active, self._u_last, sat, viol, h_min, self._h_last)
            t += 1

    def _checked(self, u) -> np.ndarray:
        """A batch filter's output as a finite (N, n) float64 array, else InvalidInputError."""
        N, n = self.num_envs, self._n
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (N, n) or not K.all_finite(u):
            raise InvalidInputError(
                f"torque filter: filter_batch returned {'shape ' + str(u.shape) if u.shape != (N, n) else 'non-finite torques'}; "
                f"expected finite torques of shape ({N}, {n}) (N m)."
            )
        return u

    def _free_ticks(self, bf, u_ref: np.ndarray, n_ticks: int, active: np.ndarray):
        """Per env, the ticks at the step's start the filter certifies at once (the scalar filter's
        ``free_ticks``: it accounts them itself and is not called for them), (N,) int; None when the
        filter has no such skip. Sources: ``bf.free_ticks_batch(q, dq, u_ref, n)`` (a batch filter that
        also takes ``filter_batch(q, dq, u_ref, mask=...)``), or the scalar filters of a
        :class:`~safe_energy_gym.cbf.batch.LoopBatchFilter`."""
        fn = getattr(bf, "free_ticks_batch", None)
        if callable(fn):
            return np.asarray(fn(self._q, self._dq, u_ref, n_ticks), dtype=np.int64)
        filters = getattr(bf, "filters", None)
        if not isinstance(bf, LoopBatchFilter) or not all(callable(getattr(f, "free_ticks", None)) for f in filters):
            return None
        free = np.zeros(self.num_envs, dtype=np.int64)
        for i in np.flatnonzero(active):
            free[i] = filters[i].free_ticks(self._q[i].tolist(), self._dq[i].tolist(), tuple(u_ref[i].tolist()), n_ticks)
        return free

    def _filter_some(self, bf, need: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        """Torques for one tick: the filter's for the envs ``need``, the reference for the others."""
        if not isinstance(bf, LoopBatchFilter):
            u = self._checked(bf.filter_batch(self._q, self._dq, u_ref, mask=need))
            return np.where(need[:, None], u, u_ref)
        u = u_ref.copy()
        for i in np.flatnonzero(need):
            f = bf.filters[i]
            unc, intv = f.stats.uncertified, f.stats.intervened
            u[i] = f.filter_tick(self._q[i].tolist(), self._dq[i].tolist(), tuple(u_ref[i].tolist()))
            bf.certified[i] = f.stats.uncertified == unc
            bf.intervened[i] = f.stats.intervened != intv
        return self._checked(u)

    def _check_finite(self, active: np.ndarray) -> None:
        if K.all_finite(self._q) and K.all_finite(self._dq):
            return
        ok = np.isfinite(self._q).all(axis=1) & np.isfinite(self._dq).all(axis=1)
        bad = np.flatnonzero(active & ~ok)
        if bad.size:
            i = int(bad[0])
            self._autoreset[bad] = True
            self._needs_reset = True
            raise NonFiniteStateError(
                f"{type(self).__name__}: the state of env {i} became non-finite (q={self._q[i].tolist()}, "
                f"dq={self._dq[i].tolist()}, masses={self._masses[i].tolist()}, last torque={self._u_last[i].tolist()}); "
                "expected a finite state. Lower u_max, raise physics_substeps or tick_hz, or check the torque filter."
            )

    def _step_info(self, idx, h_min, viol, sat, success) -> dict[str, np.ndarray]:
        """The scalar env's step info keys for the envs ``idx``, as arrays over idx (h_min, viol, sat,
        success: this step's fresh (N,) arrays, used as they are when every env stepped)."""
        if idx.size == self.num_envs:  # every env: no index copies (h_min, viol, success are this step's own)
            hm, v, ok, masses, u = h_min, viol, success, self._masses, self._u_last
        else:
            hm, v, ok, masses, u = h_min[idx], viol[idx], success[idx], self._masses[idx], self._u_last[idx]
        return {
            "cost": np.where(hm <= 0.0, 1.0, 0.0),
            "h_min": hm,
            "mass": masses[:, 0].copy() if isinstance(self.envs[0], PendulumEnv) else masses.copy(),
            "saturated": (sat if idx.size == self.num_envs else sat[idx]) / self.ticks_per_step,
            "u_applied": u.copy(),
            "violation_ticks": v,
            "is_success": ok,
        }

    def _put_infos(self, infos: dict, step_info: dict, idx: np.ndarray, which: np.ndarray) -> None:
        """Write the rows of ``step_info`` (over ``idx``) for the envs ``which`` into ``infos`` with masks."""
        if which.size == 0:
            return
        N = self.num_envs
        if which.size == N and not infos:  # every env stepped: the arrays as they are, all-True masks
            ones = self._all_envs
            for key, vals in step_info.items():
                infos[key] = vals
                infos["_" + key] = ones.copy()  # one array per key, as SyncVectorEnv (copy: ~3x faster than np.ones)
            return
        rows = np.searchsorted(idx, which)
        for key, vals in step_info.items():
            if key not in infos:
                dtype = vals.dtype if key != "violation_ticks" else np.int_
                infos[key] = np.zeros((N, *vals.shape[1:]), dtype=dtype)
                infos["_" + key] = np.zeros(N, dtype=bool)
            infos[key][which] = vals[rows]
            infos["_" + key][which] = True

    def __repr__(self) -> str:
        return f"{type(self).__name__}(num_envs={self.num_envs}, constraint={self.envs[0].constraint_name!r})"


class EnvView:
    """Env ``i`` of a :class:`RobotVectorEnv`, read-only: ``model``, ``safety_spec``, ``u_agent``,
    ``u_max``, ``ticks_per_step``, and ``q``, ``dq`` (n,) rad, rad/s and ``masses`` kg (copies, current)."""

    def __init__(self, venv: RobotVectorEnv, i: int) -> None:
        self._venv, self.index = venv, i
        self.model, self.safety_spec = venv.model, venv.safety_spec
        self.u_agent, self.u_max, self.ticks_per_step = venv.u_agent, venv.u_max, venv.ticks_per_step

    @property
    def q(self) -> np.ndarray:
        return self._venv._q[self.index].copy()

    @property
    def dq(self) -> np.ndarray:
        return self._venv._dq[self.index].copy()

    @property
    def masses(self) -> np.ndarray:
        return self._venv._masses[self.index].copy()


# ---------------------------------------------------------------------------------------------------- robots


class PendulumVectorEnv(RobotVectorEnv):
    """N :class:`~.pendulum.PendulumEnv` (``safe_energy_gym/Pendulum-v0``), batched."""

    SCALAR_CLS = PendulumEnv
    RUN_BATCH = staticmethod(K.pendulum_run_batch)
    TASK_BATCH = staticmethod(K.pendulum_task_batch)

    def _target_dim(self) -> int:
        return 1

    def _fused_step(self, bf, u_ref, active, h_min, viol, sat):
        """:func:`.vector_kernels.pendulum_fused_step` when ``bf`` is the compiled
        :class:`~safe_energy_gym.cbf.sampled_pendulum.BatchSampledPendulumFilter` (free ticks included)."""
        if type(bf) is not BatchSampledPendulumFilter:
            return None
        N = self.num_envs
        granted = self._fused_work("granted", (N,), np.int64)
        need = self._fused_work("need", (N,), np.bool_)
        out = self._fused_work("out", (N, 1))
        self._fused_torque, self._fused_free = out, granted
        P, S, *stats = bf.kernel_arrays()
        return K.pendulum_fused_step(P, S, self._q, self._dq, self._masses, u_ref, self._p, self.ticks_per_step,
                                     active, self._u_last, sat, viol, h_min, self._h_last, granted, need, out,
                                     self._fused_work("u", (N, 1)), *stats)


class ArmReachVectorEnv(RobotVectorEnv):
    """N :class:`~.arm_reach.ArmReachEnv` (``safe_energy_gym/ArmReach-v0``), batched."""

    SCALAR_CLS = ArmReachEnv
    RUN_BATCH = staticmethod(K.arm_run_batch)
    TASK_BATCH = staticmethod(K.arm_task_batch)

    def _fused_step(self, bf, u_ref, active, h_min, viol, sat):
        """:func:`.vector_kernels.arm_fused_step` when ``bf`` is the compiled
        :class:`~safe_energy_gym.cbf.sampled_arm.SampledArmBatchFilter`."""
        if type(bf) is not SampledArmBatchFilter:
            return None
        cfg, st, work, res, counts, flags = bf.kernel_arrays()
        self._fused_torque, self._fused_free = res[:, :2], None
        return K.arm_fused_step(cfg, st, work, self._q, self._dq, self._masses, u_ref, self._p, self.ticks_per_step,
                                active, self._u_last, sat, viol, h_min, self._h_last, res, counts, flags,
                                self._fused_work("u", (self.num_envs, 2)))


class ChainReachVectorEnv(RobotVectorEnv):
    """N :class:`~.chain_reach.ChainReachEnv` (``safe_energy_gym/ChainReach-v0``), batched."""

    SCALAR_CLS = ChainReachEnv
    RUN_BATCH = staticmethod(K.chain_run_batch)
    TASK_BATCH = staticmethod(K.chain_task_batch)


__all__ = ["ArmReachVectorEnv", "ChainReachVectorEnv", "EnvView", "PendulumVectorEnv", "RobotVectorEnv"]
