"""The per-physics-step filter hook for a Gymnasium MuJoCo env, its costs, and mass randomisation.

:func:`install_hook` turns ``env.unwrapped`` (a ``gymnasium.envs.mujoco.MujocoEnv``) into an env with the
actuator-hook protocol the bundled envs use (:class:`~safe_energy_gym.envs.base.RobotEnv`), so that
``EnergyCBFSafetyWrapper(env, spec=spec)`` works unchanged: it adds, on the instance,

- ``set_torque_filter(filter)`` / ``torque_filter``: the filter's ``filter_tick(q, dq, u_ref)`` is called at
  **every physics step** (each of the env's ``frame_skip`` MuJoCo steps, ``ticks_per_step = frame_skip``,
  ``tick_dt = model.opt.timestep``) with the robot's joint state (MuJoCo's addresses, the order of
  ``joints``) and the agent's torque u_ref = ctrl x gear x gain (held over the env step); its torque is
  written back as ctrl = u / (gear x gain) for that one step (zero-order hold);
- ``safety_spec``: the spec (kinematics, constraints, scale box; never the true scales);
- ``do_simulation`` (wrapped): the loop above, ``mj_rnePostConstraint`` at the end as Gymnasium does;
- ``step`` (wrapped): ``info`` gains ``"cost"`` (1.0 if any constraint had h <= 0 after any physics step),
  ``"h_min"`` (the smallest h: signed distance to the nearest limit face, m or rad, or v_max - v),
  ``"violation_ticks"``, ``"scales"``, ``"unmodelled_ticks"`` and ``"unmodelled"`` (per kind: physics steps on
  which a force the filter's model does not contain acted on the robot's joints: ``contact``, ``limit``
  (MuJoCo joint-limit constraint), ``equality``, ``friction`` (dof friction loss), and ``unstable``: MuJoCo
  found a non-finite or huge acceleration and reset the state (its "simulation is unstable" warning)). Such a step is counted
  **uncertified** in the filter's statistics (so ``info["safety"]["certified"]`` is False and
  ``uncertified_ticks`` includes it), never trusted: the filter's certificate assumes the model; a filter
  with a ``discard_tick()`` method is also told to keep that tick out of its identification;
- ``reset`` (wrapped): a fresh scale per body group, log-uniform over ``scale_range``, every episode
  (``randomize=True``), or ``reset(options={"scales": [...]})`` (or ``{"mass": kg}``, per group); the bodies' masses and inertias are set
  from their nominal values and ``mj_setConst`` refreshes MuJoCo's derived constants (body_subtreemass,
  invweight, ...), so nothing is stale. ``info["scales"]`` reports them; the filter never sees them.

Detection: MuJoCo computes constraint forces at the start of each ``mj_step`` (``qfrc_constraint``); a
step is flagged when that force is nonzero on a robot dof, or when a robot joint ends the step at or
beyond its MuJoCo range (the limit acts from the next evaluation on). A contact that starts and ends
inside one RK4 step is not seen (sub-step resolution).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .._validate import check_positive_vector
from ..cbf.constraints import JointLimits, JointVelocityLimits, PositionLimits, VelocityLimit
from ..errors import InvalidInputError, InvalidParameterError
from .robot import scale_model

_EFC_KIND = {}
for _name, _kind in (("mjCNSTR_EQUALITY", "equality"), ("mjCNSTR_FRICTION_DOF", "friction"),
                     ("mjCNSTR_FRICTION_TENDON", "friction"), ("mjCNSTR_LIMIT_JOINT", "limit"),
                     ("mjCNSTR_LIMIT_TENDON", "limit"), ("mjCNSTR_CONTACT_FRICTIONLESS", "contact"),
                     ("mjCNSTR_CONTACT_PYRAMIDAL", "contact"), ("mjCNSTR_CONTACT_ELLIPTIC", "contact")):
    if hasattr(mujoco.mjtConstraint, _name):
        _EFC_KIND[int(getattr(mujoco.mjtConstraint, _name))] = _kind
KINDS = ("contact", "limit", "equality", "friction", "unstable")


def _constraint_h(robot, constraints):
    """h(q, dq) -> min over constraints (signed distance to the nearest face, or v_max - v); plain floats on
    the hot path (it runs after every physics step)."""
    boxes = [(c.lower, c.upper) for c in constraints if isinstance(c, PositionLimits)]
    vel = [(int(c.axis), float(c.v_max)) for c in constraints if isinstance(c, VelocityLimit)]
    joint = [(j, lo, hi) for c in constraints if isinstance(c, JointLimits)
             for j, (lo, hi) in enumerate(zip(c.lower, c.upper, strict=True))]
    jvel = [(j, v) for c in constraints if isinstance(c, JointVelocityLimits)
            for j, v in enumerate(c.per_joint(robot.n)) if math.isfinite(v)]
    task = bool(boxes or vel)

    def h(q, dq) -> float:
        out = math.inf
        if task:
            p = robot.task_point(q).tolist()
            for lo, hi in boxes:
                for x, a, b in zip(p, lo, hi, strict=True):
                    out = min(out, b - x, x - a)
            if vel:
                v = (robot.task_jacobian(q) @ dq).tolist()
                for axis, vmax in vel:
                    out = min(out, vmax - v[axis])
        if joint or jvel:
            ql, dql = q.tolist(), dq.tolist()
            for j, lo, hi in joint:
                out = min(out, hi - ql[j], ql[j] - lo)
            for j, vmax in jvel:
                out = min(out, vmax - abs(dql[j]))
        return out

    return h


class MujocoHook:
    """State of the hook installed on one MuJoCo env (``env.unwrapped.mujoco_hook``); see the module docstring."""

    def __init__(self, base, spec, randomize: bool = True) -> None:
        robot = spec.model
        self.base = base
        self.spec = spec
        self.robot = robot
        m = base.model
        self.model = m
        for name, expect in (("nq", robot.mjmodel.nq), ("nv", robot.mjmodel.nv), ("nbody", robot.mjmodel.nbody),
                             ("nu", robot.mjmodel.nu)):
            if getattr(m, name) != expect:
                raise InvalidParameterError(
                    f"MujocoSafetySpec: the env's model has {name}={getattr(m, name)}, the robot's {expect}; expected the "
                    "robot built from this env's model.")
        self.nominal_mass = np.array(m.body_mass, dtype=float)
        self.nominal_inertia = np.array(m.body_inertia, dtype=float)
        self.groups = robot.groups
        self.scale_box = np.array(spec.scale_box, dtype=float)
        self.randomize = bool(randomize)
        self.scales = np.ones(len(self.groups))
        self._scratch = mujoco.MjData(m)
        self.qadr = robot.qpos_adr
        self.dadr = robot.dof_adr
        self.act = robot.actuator_ids
        self.k = robot.torque_per_unit
        self._h = _constraint_h(robot, spec.constraints)
        lim = [(j, a) for j, a in zip(robot.joint_ids, robot.qpos_adr, strict=True) if m.jnt_limited[j]]
        self._lim_adr = np.array([a for _, a in lim], dtype=int)
        # a robot joint at (or within MuJoCo's margin of) its range: the limit constraint is active
        self._lims = [(float(m.jnt_range[j, 0] + m.jnt_margin[j]), float(m.jnt_range[j, 1] - m.jnt_margin[j]))
                      for j, _ in lim]
        self.filter = None
        self._tick = None
        self.total_unmodelled = dict.fromkeys(KINDS, 0)
        self._orig_do_simulation = base.do_simulation
        self._orig_step = base.step
        self._orig_reset = base.reset
        self._new_step_counters()
        self.h_last = math.inf
        self._pending = False  # a robot joint ended the last step on its MuJoCo limit
        self._t_next = -math.inf

    # ------------------------------------------------------------------ the actuator hook
    def set_torque_filter(self, torque_filter) -> None:
        if torque_filter is None:
            self.filter = self._tick = None
            self.base.torque_filter = None
            return
        tick = getattr(torque_filter, "filter_tick", None)
        if not callable(tick):
            raise InvalidParameterError(
                f"set_torque_filter: got {type(torque_filter).__name__} without a callable filter_tick; expected an "
                "object with filter_tick(q, dq, u_ref) -> tuple of floats (e.g. a SafetyFilter), or None.")
        self.filter = torque_filter
        self._tick = tick
        self.base.torque_filter = torque_filter

    def _new_step_counters(self) -> None:
        self.step_h_min = math.inf
        self.step_violations = 0
        self.step_unmodelled = dict.fromkeys(KINDS, 0)
        self.step_unmodelled_ticks = 0

    def _unmodelled(self, d) -> tuple[str, ...]:
        """Kinds of constraint force that acted on a robot dof in the step just taken (+ a limit reached)."""
        kinds = ()
        if d.nefc and any(f != 0.0 for f in d.qfrc_constraint[self.dadr].tolist()):
            force = np.asarray(d.efc_force)
            types = np.asarray(d.efc_type)[force != 0.0]
            kinds = tuple(sorted({_EFC_KIND.get(int(t), "contact") for t in types})) or ("contact",)
        if d.time < self._t_next:  # MuJoCo found a bad acceleration and reset the data (time back to 0)
            kinds = (*kinds, "unstable")
        if self._pending and "limit" not in kinds:
            kinds = (*kinds, "limit")
        self._pending = False
        if self._lims:
            qa = d.qpos[self._lim_adr].tolist()
            self._pending = any(x <= lo or x >= hi for x, (lo, hi) in zip(qa, self._lims, strict=True))
        return kinds

    def do_simulation(self, ctrl, n_frames) -> None:
        m, d = self.model, self.base.data
        ctrl = np.asarray(ctrl, dtype=np.float64)
        if ctrl.shape != (m.nu,):
            raise ValueError(f"Action dimension mismatch. Expected {(m.nu,)}, found {ctrl.shape}")
        lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
        ctrl = np.where(m.actuator_ctrllimited.astype(bool), np.clip(ctrl, lo, hi), ctrl)
        d.ctrl[:] = ctrl
        tick, filt = self._tick, self.filter
        u_ref = tuple((ctrl[self.act] * self.k).tolist())
        h = self._h
        for _ in range(int(n_frames)):
            if tick is not None:
                st = getattr(filt, "stats", None)
                before = st.uncertified if st is not None else 0
                out = tick(d.qpos[self.qadr].tolist(), d.qvel[self.dadr].tolist(), u_ref)
                u = np.asarray(out, dtype=np.float64)
                if u.shape != (self.robot.n,) or not np.all(np.isfinite(u)):
                    raise InvalidInputError(
                        f"torque filter: filter_tick returned {out!r}; expected {self.robot.n} finite torques (N m).")
                d.ctrl[self.act] = u / self.k
            self._t_next = d.time + 0.5 * m.opt.timestep
            mujoco.mj_step(m, d)
            kinds = self._unmodelled(d)
            if kinds:
                self.step_unmodelled_ticks += 1
                for kd in kinds:
                    self.step_unmodelled[kd] += 1
                    self.total_unmodelled[kd] += 1
                if tick is not None:
                    if st is not None and st.uncertified == before:
                        # the filter certified a tick its model did not describe: revoke it
                        revoke = getattr(filt, "revoke_certificate", None)
                        if callable(revoke):
                            revoke()
                        else:
                            st.uncertified += 1
                    discard = getattr(filt, "discard_tick", None)
                    if callable(discard):  # keep the tick out of the filter's identification, if it has one
                        discard()
            hv = h(d.qpos[self.qadr], d.qvel[self.dadr])
            if hv < self.step_h_min:
                self.step_h_min = hv
            if hv <= 0.0:
                self.step_violations += 1
        self.h_last = hv if n_frames else self.h_last
        mujoco.mj_rnePostConstraint(m, d)

    # ------------------------------------------------------------------ step / reset
    def step(self, action):
        self._new_step_counters()
        h0 = self.h_last
        obs, reward, terminated, truncated, info = self._orig_step(action)
        info = dict(info)
        h_min = min(self.step_h_min, h0)
        info["cost"] = 1.0 if h_min <= 0.0 else 0.0
        info["h_min"] = float(h_min)
        info["violation_ticks"] = int(self.step_violations)
        info["scales"] = self.scales.copy()
        info["mass"] = self.scales * np.asarray(self.robot.nominal_mass)
        info["unmodelled_ticks"] = int(self.step_unmodelled_ticks)
        info["unmodelled"] = dict(self.step_unmodelled)
        return obs, reward, terminated, truncated, info

    def check_scales(self, value) -> np.ndarray:
        groups = [list(g) for g in self.robot.group_names]
        return check_positive_vector(value, len(self.groups), "options['scales']",
                                     f"a mass scale (one per body group {groups})")

    def reset(self, *, seed=None, options=None):
        options = {} if options is None else dict(options)
        forced = options.pop("scales", None)
        mass = options.pop("mass", None)
        if forced is not None and mass is not None:
            raise InvalidParameterError("reset options: got both 'scales' and 'mass'; expected one of them.")
        if mass is not None:  # kg per group: scale = mass / the group's nominal mass
            p = len(self.groups)
            try:
                mv = np.broadcast_to(np.asarray(mass, dtype=np.float64), (p,))
            except (TypeError, ValueError) as exc:
                raise InvalidParameterError(f"options['mass']: got {mass!r}; expected a mass in kg or {p} of them.") from exc
            forced = mv / np.asarray(self.robot.nominal_mass)
        forced = self.check_scales(forced) if forced is not None else None
        obs, info = self._orig_reset(seed=seed, options=options or None)
        if forced is not None:
            s = forced
        elif self.randomize:
            lo, hi = np.log(self.scale_box[:, 0]), np.log(self.scale_box[:, 1])
            s = np.exp(self.base.np_random.uniform(lo, hi))
            s = np.clip(s, self.scale_box[:, 0], self.scale_box[:, 1])
        else:
            s = np.ones(len(self.groups))
        self.set_scales(s)
        d = self.base.data
        self._pending = False
        self.h_last = self._h(d.qpos[self.qadr], d.qvel[self.dadr])
        if self.filter is not None:
            r = getattr(self.filter, "reset", None)
            if callable(r):
                r()
        info = dict(info)
        info["scales"] = self.scales.copy()
        info["mass"] = self.scales * np.asarray(self.robot.nominal_mass)
        info["h_min"] = float(self.h_last)
        return obs, info

    def set_scales(self, scales) -> None:
        """Scale each body group's mass and inertia (from the nominal values) and refresh MuJoCo's constants."""
        s = self.check_scales(scales)
        scale_model(self.model, self.groups, s, self.nominal_mass, self.nominal_inertia, self._scratch)
        mujoco.mj_forward(self.model, self.base.data)
        self.scales = s


def install_hook(env, spec, randomize: bool = True) -> MujocoHook:
    """Install the hook on ``env.unwrapped`` (idempotent: a second call replaces the spec)."""
    base = env.unwrapped
    old = getattr(base, "mujoco_hook", None)
    if old is not None:
        if getattr(base, "torque_filter", None) is not None:
            raise InvalidParameterError(
                "MujocoSafetySpec.from_env: the env already has a torque filter installed; expected a fresh env "
                "(close the safety wrapper first).")
        base.do_simulation, base.step, base.reset = old._orig_do_simulation, old._orig_step, old._orig_reset
        old.set_scales(np.ones(len(old.groups)))
    for name in ("model", "data", "do_simulation", "frame_skip"):
        if not hasattr(base, name):
            raise InvalidParameterError(
                f"MujocoSafetySpec.from_env: got {type(base).__name__} without {name!r}; expected a Gymnasium MuJoCo env "
                "(gymnasium.envs.mujoco.MujocoEnv).")
    hook = MujocoHook(base, spec, randomize=randomize)
    base.mujoco_hook = hook
    base.do_simulation = hook.do_simulation
    base.step = hook.step
    base.reset = hook.reset
    base.set_torque_filter = hook.set_torque_filter
    base.torque_filter = None
    base.ticks_per_step = int(base.frame_skip)
    base.tick_dt = float(base.model.opt.timestep)
    base.safety_spec = spec
    return hook





class PolicyView:
    """What :mod:`safe_energy_gym.bench.policies` reads from an env (``model`` = the robot's kinematics, ``q``,
    ``dq``, ``safety_spec`` with its first task-space constraint), for a MuJoCo env whose ``.model`` is the
    ``MjModel``: ``policy(PolicyView(env))``."""

    def __init__(self, env) -> None:
        base = env.unwrapped
        self._hook = base.mujoco_hook
        spec = self._hook.spec
        self.model = spec.model
        first = next((c for c in spec.constraints if isinstance(c, (PositionLimits, VelocityLimit))), spec.constraints[0])

        class _Spec:
            constraint = first

        self.safety_spec = _Spec()

    @property
    def q(self) -> np.ndarray:
        return np.array(self._hook.base.data.qpos[self._hook.qadr], dtype=float)

    @property
    def dq(self) -> np.ndarray:
        return np.array(self._hook.base.data.qvel[self._hook.dadr], dtype=float)
__all__ = ["KINDS", "MujocoHook", "PolicyView", "install_hook"]
