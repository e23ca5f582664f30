"""``MujocoRobot``: the robot-model protocol (:mod:`safe_energy_gym.models.protocol`) from an ``MjModel``.

Dynamics of the chosen hinge / slide joints (MuJoCo's own equations, no hand-written kinematics):

    D(q, s) qdd + b(q, qd, s) = u,   D = D0 + sum_i s_i D_i,   b = b0 + sum_i s_i b_i,

with s_i the unknown scale of body group i (its masses and rotational inertias multiplied by s_i, the
centres of mass and inertia frames kept: s_i = 1 is the model as loaded). MuJoCo's mass matrix and
bias are linear in each body's spatial inertia (``cinert``: mass, first and second moments), so:

- D_i, b_i: MuJoCo's composite-rigid-body mass matrix (``mj_crb`` + ``mj_fullM``) and its recursive
  Newton-Euler bias (``mj_rne``, Coriolis, centrifugal, gyroscopic and gravity) evaluated with every
  body's ``cinert`` zeroed except group i's (one kinematics pass, ``mj_kinematics`` / ``mj_comPos`` /
  ``mj_comVel``, shared by every group): the exact contribution of group i at unit scale, to rounding;
- D0 = diag(dof_armature) + the same contribution of the moving bodies of the robot's trees that are in
  no group (known inertia); b0 = their bias + dof_damping qd + jnt_stiffness (q - qpos_spring) (MuJoCo's
  passive spring-damper, with the sign convention M qdd + qfrc_bias = qfrc_passive + qfrc_actuator).

The task point is a site (``site=``, ``mj_jacSite``) or a body origin (``body=``, ``mj_jacBody``), its
J_dot qd from ``mj_jacDot`` (exact, no finite differences); ``axes`` picks its world coordinates (e.g.
(0, 1) for a planar robot). Joint order is the order of ``joints``; MuJoCo's addresses
(``jnt_qposadr``, ``jnt_dofadr``) map them, and each joint's motor (a ``<motor>``-type actuator with
``trntype=joint``) gives the torque per action unit (``gear * gainprm[0]``, signed) and the actuator
limit u_max (ctrlrange and forcerange), so the user writes no mapping.

Not modelled (the adapter, :mod:`.env`, reports every physics step on which one acts as uncertified):
contacts, joint-limit and equality constraint forces, dof friction loss. Rejected at construction:
actuator dynamics / non-affine gains, fluid forces and gravity compensation (not affine in the scales
as assumed), and chosen joints whose bodies depend on joints that are not chosen.

The robot holds its own copy of the model at nominal inertia: scaling the simulator's model later (mass
randomisation) never reaches the filter. Shapes: q, dq (n,); D (n, n); b (n,); task point (k,), J (k, n).
Every call reuses preallocated MjData buffers; results are cached for the last state (the filter asks for
the basis, the bias and the task terms of one state in a row) and returned **read-only** (the arrays are
shared with the cache: copy one before changing it).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ..errors import InvalidParameterError

_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_OBJ_JOINT = mujoco.mjtObj.mjOBJ_JOINT
_OBJ_BODY = mujoco.mjtObj.mjOBJ_BODY
_OBJ_SITE = mujoco.mjtObj.mjOBJ_SITE


def _name(m, obj, i) -> str:
    return mujoco.mj_id2name(m, obj, int(i)) or f"#{int(i)}"


def _resolve(m, obj, ref, what: str) -> int:
    if isinstance(ref, (int, np.integer)) and not isinstance(ref, bool):
        count = {_OBJ_JOINT: m.njnt, _OBJ_BODY: m.nbody, _OBJ_SITE: m.nsite}[obj]
        if 0 <= int(ref) < count:
            return int(ref)
    elif isinstance(ref, str):
        i = mujoco.mj_name2id(m, obj, ref)
        if i >= 0:
            return int(i)
    names = [_name(m, obj, i) for i in range({_OBJ_JOINT: m.njnt, _OBJ_BODY: m.nbody, _OBJ_SITE: m.nsite}[obj])]
    raise InvalidParameterError(f"MujocoRobot: got {what} {ref!r}; expected one of the model's names {names}.")


def _ancestors(m, b: int) -> list[int]:
    out = []
    while b > 0:
        out.append(b)
        b = int(m.body_parentid[b])
    return out


class MujocoRobot:
    """The robot-model protocol for chosen joints of an ``MjModel`` (see the module docstring).

    Args:
        model: an ``mujoco.MjModel`` at nominal inertia (copied; later changes to it are not seen).
        joints: names (or ids) of the robot's hinge / slide joints, in the order of q.
        site / body: the task point (exactly one; a site, or a body's origin).
        scaled_bodies: groups of body names with one unknown scale each, e.g. ``[["body0"], ["body1",
            "fingertip"]]``; default: one group per joint, the joint's body and its descendants that carry
            no chosen joint (one scale per link).
        axes: world coordinates of the task point (default (0, 1, 2)).
        actuators: actuator names per joint (default: the one motor acting on each joint); None entries
            are not allowed.

    Attributes: ``n``, ``n_params``, ``joint_names``, ``group_names``, ``qpos_adr``, ``dof_adr`` (int arrays,
    (n,)), ``actuator_ids`` (n,), ``torque_per_unit`` (N m per action unit, signed, (n,)), ``u_max`` (N m,
    (n,)), ``nominal_mass`` (kg per group), ``axes``, ``mjmodel`` (the robot's own copy).
    """

    psd_basis = True  # D_i = sum over the group's bodies of J^T (spatial inertia) J: PSD by construction

    def __init__(self, model, joints, site=None, body=None, scaled_bodies=None, axes=(0, 1, 2), actuators=None):
        if not isinstance(model, mujoco.MjModel):
            raise InvalidParameterError(f"MujocoRobot.model: got {type(model).__name__}; expected a mujoco.MjModel.")
        m = self.mjmodel = _copy_model(model)
        if isinstance(joints, (str, int)) or not hasattr(joints, "__len__") or len(joints) == 0:
            raise InvalidParameterError(
                f"MujocoRobot.joints: got {joints!r}; expected a non-empty list of hinge/slide joint names.")
        jids = [_resolve(m, _OBJ_JOINT, j, "joint") for j in joints]
        if len(set(jids)) != len(jids):
            raise InvalidParameterError(f"MujocoRobot.joints: got {joints!r} with repeats; expected each joint once.")
        for j in jids:
            if int(m.jnt_type[j]) not in (_HINGE, _SLIDE):
                raise InvalidParameterError(
                    f"MujocoRobot.joints: joint {_name(m, _OBJ_JOINT, j)!r} is not a hinge or slide joint; expected "
                    "1-dof joints (hinge, slide).")
        self.n = len(jids)
        self.joint_ids = np.array(jids, dtype=int)
        self.joint_names = tuple(_name(m, _OBJ_JOINT, j) for j in jids)
        self.qpos_adr = np.array([m.jnt_qposadr[j] for j in jids], dtype=int)
        self.dof_adr = np.array([m.jnt_dofadr[j] for j in jids], dtype=int)
        chosen_dofs = set(self.dof_adr.tolist())
        jbody = [int(m.jnt_bodyid[j]) for j in jids]

        # the robot's trees: every body whose chain carries a chosen dof
        nv = m.nv
        robot_bodies = []
        for b in range(1, m.nbody):
            chain = _ancestors(m, b)
            dofs = [d for a in chain for d in range(m.body_dofadr[a], m.body_dofadr[a] + m.body_dofnum[a])]
            if any(d in chosen_dofs for d in dofs):
                extra = [d for d in dofs if d not in chosen_dofs]
                if extra:
                    jn = [_name(m, _OBJ_JOINT, m.dof_jntid[d]) for d in extra]
                    raise InvalidParameterError(
                        f"MujocoRobot: body {_name(m, _OBJ_BODY, b)!r} moves with joints {jn} that are not in "
                        f"joints={list(self.joint_names)}; expected the robot's whole chain. Add them to joints "
                        "(or remove / weld them in the model).")
                robot_bodies.append(b)
        self.robot_bodies = tuple(robot_bodies)

        # scale groups
        if scaled_bodies is None:
            owner = {}  # body -> the nearest body (itself or an ancestor) carrying a chosen joint
            for b in robot_bodies:
                owner[b] = next(a for a in _ancestors(m, b) if a in jbody)
            groups = []
            for jb in dict.fromkeys(jbody):  # joints on one body share it
                groups.append([b for b in robot_bodies if owner[b] == jb])
        else:
            if isinstance(scaled_bodies, str) or not hasattr(scaled_bodies, "__len__") or not scaled_bodies:
                raise InvalidParameterError(
                    f"MujocoRobot.scaled_bodies: got {scaled_bodies!r}; expected a list of body-name lists, e.g. "
                    "[['link1'], ['link2', 'hand']].")
            groups = []
            for g in scaled_bodies:
                if isinstance(g, (str, int)):
                    g = [g]
                groups.append([_resolve(m, _OBJ_BODY, b, "body") for b in g])
        flat = [b for g in groups for b in g]
        if len(set(flat)) != len(flat):
            raise InvalidParameterError("MujocoRobot.scaled_bodies: a body appears in two groups; expected disjoint groups.")
        for b in flat:
            if b not in robot_bodies:
                raise InvalidParameterError(
                    f"MujocoRobot.scaled_bodies: body {_name(m, _OBJ_BODY, b)!r} is not moved by joints "
                    f"{list(self.joint_names)}; expected bodies of the robot's chain {[_name(m, _OBJ_BODY, x) for x in robot_bodies]}.")
        for i, g in enumerate(groups):
            if not g or float(sum(m.body_mass[b] for b in g)) <= 0.0:
                raise InvalidParameterError(
                    f"MujocoRobot.scaled_bodies[{i}]: group {[_name(m, _OBJ_BODY, b) for b in g]} has no mass; expected "
                    "bodies with mass > 0 (a zero-mass group has no scale to bound).")
        self.groups = tuple(tuple(g) for g in groups)
        self.group_names = tuple(tuple(_name(m, _OBJ_BODY, b) for b in g) for g in groups)
        self.n_params = len(groups)
        self.nominal_mass = tuple(float(sum(m.body_mass[b] for b in g)) for g in groups)
        known = [b for b in robot_bodies if b not in flat and m.body_mass[b] > 0.0]
        self.known_bodies = tuple(known)

        # what the model cannot express
        if m.opt.density > 0.0 or m.opt.viscosity > 0.0:
            raise InvalidParameterError(
                "MujocoRobot: the model has fluid forces (opt.density / opt.viscosity > 0); expected none: they "
                "are not affine in the mass scales. Set them to 0.")
        if np.any(m.body_gravcomp[list(robot_bodies)] != 0.0):
            raise InvalidParameterError("MujocoRobot: gravity compensation (body gravcomp) on the robot is not supported.")

        # actuators
        self.actuator_ids, self.torque_per_unit, self.u_max = self._actuators(m, jids, actuators)

        # the task point
        if (site is None) == (body is None):
            raise InvalidParameterError(
                f"MujocoRobot: got site={site!r}, body={body!r}; expected exactly one task point (a site or a body).")
        if site is not None:
            self.site_id = _resolve(m, _OBJ_SITE, site, "site")
            self.point_body = int(m.site_bodyid[self.site_id])
        else:
            self.site_id = None
            self.point_body = _resolve(m, _OBJ_BODY, body, "body")
        try:
            ax = tuple(int(a) for a in axes)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"MujocoRobot.axes: got {axes!r}; expected world axes in 0..2, e.g. (0, 1).") from exc
        if not ax or any(a not in (0, 1, 2) for a in ax) or len(set(ax)) != len(ax):
            raise InvalidParameterError(f"MujocoRobot.axes: got {axes!r}; expected distinct world axes in 0..2, e.g. (0, 1).")
        self.axes = ax
        self._ax = np.array(ax, dtype=int)

        # passive (known): damping and stiffness on the chosen dofs
        self._damping = np.array(m.dof_damping[self.dof_adr], dtype=float)
        self._stiff = np.array([m.jnt_stiffness[j] for j in jids], dtype=float)
        self._spring_ref = np.array([m.qpos_spring[a] for a in self.qpos_adr], dtype=float)
        self._has_spring = bool(np.any(self._stiff != 0.0))
        self._armature = np.diag(np.array(m.dof_armature[self.dof_adr], dtype=float))

        # the internal model: no armature / damping / springs (added here), nominal inertia
        m.dof_armature[:] = 0.0
        m.dof_damping[:] = 0.0
        m.jnt_stiffness[:] = 0.0
        self._d = mujoco.MjData(m)
        self._qpos0 = np.array(m.qpos0, dtype=float)
        self._d.qpos[:] = self._qpos0
        self._M = np.zeros((nv, nv))
        self._rne = np.zeros(nv)
        self._jacp = np.zeros((3, nv))
        self._jacd = np.zeros((3, nv))
        self._ix = np.ix_(self.dof_adr, self.dof_adr)
        a0 = int(self.dof_adr[0])
        if np.array_equal(self.dof_adr, np.arange(a0, a0 + self.n)):  # contiguous dofs: slices, not fancy indexing
            self._ix = (slice(a0, a0 + self.n), slice(a0, a0 + self.n))
        # views into the MjData buffers (fixed for its lifetime): no attribute lookups on the hot path
        self._v_qpos, self._v_qvel, self._v_cinert = self._d.qpos, self._d.qvel, self._d.cinert
        self._jix = np.ix_(self._ax, self.dof_adr)
        self._armature.setflags(write=False)
        # cinert masks: one row of body weights per "slot" (slot 0: the known bodies, then the groups)
        slots = [list(known)] + [list(g) for g in groups]
        self._has_known = bool(known)
        self._masks = np.zeros((len(slots), m.nbody, 1))
        for i, g in enumerate(slots):
            self._masks[i, g, 0] = 1.0
        self._cinert = np.zeros((m.nbody, 10))
        self._key_pos = None
        self._key_vel = None
        self.evaluations = 0  # kinematics passes (for benchmarks)

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _actuators(m, jids, actuators):
        n = len(jids)
        if actuators is not None:
            if len(actuators) != n:
                raise InvalidParameterError(f"MujocoRobot.actuators: got {actuators!r}; expected one actuator per joint ({n}).")
            aids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) if isinstance(a, str) else int(a)
                    for a in actuators]
        else:
            aids = []
            for j in jids:
                acts = [a for a in range(m.nu) if int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
                        and int(m.actuator_trnid[a, 0]) == j]
                if len(acts) != 1:
                    raise InvalidParameterError(
                        f"MujocoRobot: joint {_name(m, _OBJ_JOINT, j)!r} has {len(acts)} joint actuators; expected exactly "
                        "one motor per joint (or pass actuators=[...]).")
                aids.append(acts[0])
        k, umax = [], []
        for a, j in zip(aids, jids, strict=True):
            an = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
            if not (0 <= a < m.nu) or int(m.actuator_trnid[a, 0]) != j:
                raise InvalidParameterError(f"MujocoRobot: actuator {an!r} does not drive joint {_name(m, _OBJ_JOINT, j)!r}.")
            if (int(m.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE)
                    or int(m.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED)
                    or int(m.actuator_biastype[a]) != int(mujoco.mjtBias.mjBIAS_NONE)):
                raise InvalidParameterError(
                    f"MujocoRobot: actuator {an!r} has activation dynamics, a non-fixed gain or a bias (e.g. a position "
                    "servo); expected a motor (torque = gear * gain * ctrl): its dynamics would lie outside the model.")
            gain = float(m.actuator_gear[a, 0]) * float(m.actuator_gainprm[a, 0])
            if gain == 0.0:
                raise InvalidParameterError(f"MujocoRobot: actuator {an!r} has zero gear or gain.")
            if m.actuator_ctrllimited[a]:
                lo, hi = (float(v) for v in m.actuator_ctrlrange[a])
                c = min(-lo, hi)
            else:
                c = math.inf
            lim = abs(gain) * c
            if m.actuator_forcelimited[a]:
                flo, fhi = (float(v) for v in m.actuator_forcerange[a])
                lim = min(lim, min(-flo, fhi) * abs(float(m.actuator_gear[a, 0])))
            if not (math.isfinite(lim) and lim > 0.0):
                raise InvalidParameterError(
                    f"MujocoRobot: actuator {an!r} has no finite symmetric torque limit (ctrlrange {m.actuator_ctrlrange[a]}, "
                    "ctrllimited, forcerange); expected a limited motor: the filter needs |u| <= u_max.")
            k.append(gain)
            umax.append(lim)
        return np.array(aids, dtype=int), np.array(k), np.array(umax)

    # ------------------------------------------------------------------ the MuJoCo passes
    def _set_pos(self, q) -> None:
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        if key == self._key_pos:
            return
        d, m = self._d, self.mjmodel
        self._v_qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        self._cinert[:] = self._v_cinert
        self._key_pos = key
        self._key_vel = None
        self._basis = None
        self._J = None
        self.evaluations += 1

    def _inertia(self):
        if self._basis is None:
            m, d, M = self.mjmodel, self._d, self._M
            out = []
            for i in range(self._masks.shape[0]):
                if i == 0 and not self._has_known:
                    out.append(None)
                    continue
                np.multiply(self._cinert, self._masks[i], out=self._v_cinert)
                mujoco.mj_crb(m, d)
                _full_m(m, d, M)
                out.append(_frozen(M[self._ix].copy()))
            D0 = _frozen(self._armature + out[0]) if out[0] is not None else self._armature
            self._basis = (D0, out[1:])
        return self._basis

    def _bias(self, dq):
        dq = np.asarray(dq, dtype=float)
        key = dq.tobytes()
        if key != self._key_vel:
            m, d, r = self.mjmodel, self._d, self._rne
            self._v_qvel[self.dof_adr] = dq
            mujoco.mj_comVel(m, d)
            out = []
            for i in range(self._masks.shape[0]):
                if i == 0 and not self._has_known:
                    out.append(None)
                    continue
                np.multiply(self._cinert, self._masks[i], out=self._v_cinert)
                mujoco.mj_rne(m, d, 0, r)
                out.append(_frozen(r[self.dof_adr]))
            b0 = self._damping * dq
            if out[0] is not None:
                b0 = b0 + out[0]
            self._b = (_frozen(b0), out[1:])
            self._jd = None
            self._key_vel = key
        return self._b

    def _passive_spring(self, q) -> np.ndarray:
        return self._stiff * (np.asarray(q, dtype=float) - self._spring_ref)

    # ------------------------------------------------------------------ protocol
    def inertia_basis(self, q) -> tuple[np.ndarray, list[np.ndarray]]:
        """(D0, [D_1, ..., D_p]), each (n, n), kg m^2 (or kg for slides) per unit scale."""
        self._set_pos(q)
        D0, Ds = self._inertia()
        return D0, list(Ds)

    def bias_basis(self, q, dq) -> tuple[np.ndarray, list[np.ndarray]]:
        """(b0, [b_1, ..., b_p]), each (n,), N m per unit scale: Coriolis, centrifugal, gyroscopic and gravity
        of each group; b0 = the known bodies' + damping qd + stiffness (q - qpos_spring)."""
        self._set_pos(q)
        b0, bs = self._bias(dq)
        if self._has_spring:
            b0 = _frozen(b0 + self._passive_spring(q))
        return b0, list(bs)

    def _jac(self):
        if self._J is None:
            m, d = self.mjmodel, self._d
            if self.site_id is not None:
                mujoco.mj_jacSite(m, d, self._jacp, None, self.site_id)
                self._pt = _frozen(d.site_xpos[self.site_id][self._ax])
            else:
                mujoco.mj_jacBody(m, d, self._jacp, None, self.point_body)
                self._pt = _frozen(d.xpos[self.point_body][self._ax])
            self._J = _frozen(self._jacp[self._jix])
        return self._J

    def task_point(self, q) -> np.ndarray:
        """The site's (or body origin's) world coordinates ``axes``, m, shape (k,)."""
        self._set_pos(q)
        self._jac()
        return self._pt

    def task_jacobian(self, q) -> np.ndarray:
        """d(task point)/dq, shape (k, n), m/rad (m/m for slides)."""
        self._set_pos(q)
        return self._jac()

    def task_jdot_qdot(self, q, dq) -> np.ndarray:
        """J_dot qd from ``mj_jacDot``, m/s^2, shape (k,)."""
        self._set_pos(q)
        self._bias(dq)  # runs mj_comVel for this velocity
        if self._jd is None:
            m, d = self.mjmodel, self._d
            self._jac()
            point = d.site_xpos[self.site_id] if self.site_id is not None else d.xpos[self.point_body]
            mujoco.mj_jacDot(m, d, self._jacd, None, point, self.point_body)
            self._jd = _frozen(self._jacd[self._jix] @ np.asarray(dq, dtype=float))
        return self._jd

    def tick_terms(self, q, dq):
        """Everything the general filter needs at one state, from one kinematics pass (the protocol's optional
        ``tick_terms``): ``(D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), task point (k,), J (k, n),
        J_dot qd (k,))``, the values of :meth:`inertia_basis`, :meth:`bias_basis`, :meth:`task_point`,
        :meth:`task_jacobian` and :meth:`task_jdot_qdot` (fresh arrays, not the read-only cache)."""
        D0, Ds = self.inertia_basis(q)
        b0, bs = self.bias_basis(q, dq)
        jd = self.task_jdot_qdot(q, dq)
        n, p = self.n, self.n_params
        return (np.array(D0, dtype=float), np.array(Ds, dtype=float).reshape(p, n, n),
                np.array(b0, dtype=float), np.array(bs, dtype=float).reshape(p, n), np.array(self._pt, dtype=float),
                np.array(self._J, dtype=float), np.array(jd, dtype=float))

    def potential_basis(self, q) -> tuple[float, list[float]]:
        """(V0, [V_1, ..., V_p]): gravitational energy of the known bodies and of each group at unit scale
        (J), -sum m_b g . x_b (+ the springs' energy in V0)."""
        self._set_pos(q)
        d, m = self._d, self.mjmodel
        W = getattr(self, "_pot_weights", None)
        if W is None:  # (p + 1, nbody): each group's body masses (kg), the known bodies first
            W = np.zeros((1 + len(self.groups), m.nbody))
            for r, grp in enumerate((self.known_bodies, *self.groups)):
                for b in grp:
                    W[r, b] = m.body_mass[b]
            self._pot_weights = W
        vals = (-(W @ (d.xipos @ np.asarray(m.opt.gravity, dtype=float)))).tolist()
        dqs = np.asarray(q, dtype=float) - self._spring_ref
        v0 = vals[0] + 0.5 * float(self._stiff @ (dqs * dqs))
        return v0, vals[1:]

    # ------------------------------------------------------------------ helpers for envs and tests
    def torque_to_ctrl(self, u) -> np.ndarray:
        """Action (ctrl, per actuator of ``actuator_ids``) giving joint torques u (N m)."""
        return np.asarray(u, dtype=float) / self.torque_per_unit

    def ctrl_to_torque(self, ctrl) -> np.ndarray:
        """Joint torques (N m) of the actuators' ctrl values (in the order of ``joints``)."""
        return np.asarray(ctrl, dtype=float) * self.torque_per_unit

    def __repr__(self) -> str:
        return (f"MujocoRobot(joints={list(self.joint_names)}, groups={[list(g) for g in self.group_names]}, "
                f"nominal_mass={self.nominal_mass}, u_max={self.u_max.tolist()}, axes={self.axes})")


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _full_m(m, d, dst) -> None:
    """Dense mass matrix into dst (nv, nv): ``mj_fullM(m, dst, d.qM)`` up to MuJoCo 3.x, ``mj_fullM(m, d, dst)``
    from 4.0."""
    if _FULLM_NEW:
        mujoco.mj_fullM(m, d, dst)
    else:  # pragma: no cover - MuJoCo 3.x
        mujoco.mj_fullM(m, dst, d.qM)


_FULLM_NEW = "MjData" in (mujoco.mj_fullM.__doc__ or "").split(",")[1] if "," in (mujoco.mj_fullM.__doc__ or "") \
    else not hasattr(mujoco.MjData, "qM")


def _copy_model(model):
    import copy

    return copy.deepcopy(model)


def scale_model(model, groups, scales, nominal_mass, nominal_inertia, scratch=None) -> None:
    """Set the bodies of each group to ``scales[i]`` x their nominal mass and rotational inertia, in place,
    and refresh MuJoCo's derived constants (``mj_setConst``: body_subtreemass, invweight, stat, ...), so that
    nothing stays stale. ``nominal_mass`` (nbody,), ``nominal_inertia`` (nbody, 3): the values to scale."""
    for g, s in zip(groups, scales, strict=True):
        for b in g:
            model.body_mass[b] = nominal_mass[b] * float(s)
            model.body_inertia[b] = nominal_inertia[b] * float(s)
    mujoco.mj_setConst(model, scratch if scratch is not None else mujoco.MjData(model))


__all__ = ["MujocoRobot", "scale_model"]
