"""Sampled-data energy barrier for the 2-link arm: end-effector box (66)-(67) and x_e_dot limit (72).

Task-space dynamics with only kinematics and the point-mass structure known (masses m1 at the elbow,
m2 at the tip, unknown in a box). With F = J^-T u, r = J^-T e_2, nu = l^2 |r|^2,
gamma = g sin(q2) + l r^T J_dot qdot, the end-effector acceleration is exactly

    p_ddot = w (F - mu l^2 r r^T F) - g e_y + mu l r (l g r_y + gamma),                      (A1)
    w = 1 / m2,   mu = m1 / (m2 + m1 nu),

(derived from D_e = J^-T D J^-1 = m2 I + m1 l^2 r r^T, the Sherman-Morrison inverse, and
J^-T (C qdot + G) split by mass; checked against the forward dynamics to 1e-13). It shows the structure
but needs J invertible, so the filter evaluates the same accelerations in joint space, valid at every
configuration: with D = m1 A1 + m2 A2, adj D = l^2 (m1 E1 + m2 E2) and det D = l^4 m2 (m1 + m2 s^2)
(s = sin q1), every functional L = c^T qddot + c0 (a face acceleration n^T (J qddot + J_dot qdot), or
x_e_ddot) is

    L(u, m) = (al1 m1 + al2 m2 - beta m1 m2 - gamma m2^2) / (l^2 m2 (m1 + s^2 m2)) + c0,       (A2)

with al1, al2 linear in u and beta, gamma from the bias C qdot + G (E1 b1 = 0 removes the m1^2 term).
For fixed m2, L is a Moebius function of m1 (monotone: the worst m1 is an end); for fixed m1 its
stationary points in m2 solve (a2 m1 - a1 s^2) m2^2 - 2 a0 s^2 m2 - a0 m1 = 0. Hence the worst case over
the mass box is one of <= 8 candidates (4 corners + <= 2 roots per edge m1 in {lo, hi}): **proven, not
sampled**. The semi-infinite constraint "L(u, m) <= A* for every m in the box" is solved by cutting
planes: project u_ref onto the cuts found so far (plus the torque box), add the exact row at the worst
mass of the current point (tightened by a 1e-4 relative back-off so the loop ends), repeat.

Per face the barrier is the braking budget of the pendulum formulation (a per-face kinetic-energy
budget, eq. (S1) there): h_s = d - eps_d - v_+^2 / (2 a_b), and the tick conditions (S3) give A*_f.
The velocity limit x_e_dot <= v_d uses v + A dt <= v_d - eps_v.

Online identification: the momentum balance over a tick,
    sum_i m_i [A_i(q(dt)) qdot(dt) - A_i(q0) qdot0 - int phi_i dt] = u dt,
(phi_i = dT_i/dq - dV_i/dq per unit mass) gives two strips in (m1, m2); intersected with the box, their
bounding box is the new mass box.

What is NOT proven here (stated plainly, measured instead by the adversarial bench and tests):
- the within-tick drift margin e_f (the change of a_f = n^T p_ddot while the state moves during a tick)
  is a model, not a rigorous bound: p_ddot turns at a rate drift |qdot(t)| with |qdot(t)| <= |qdot| +
  S(u) t / l, S(u) >= |p_ddot|_1 the bound at the *chosen* torque u, hence
  e_f(u) = drift S(u) (|qdot| dt + S(u) dt^2 / (2 l)): its dependence on dt and u is derived, the
  factor ``drift`` (1.0) is chosen. e_f is convex in u, so the cutting planes linearize it (supporting
  planes: still a relaxation). Before, the margin used the bound over the whole torque box, which grows
  as (U / m_lo)^2 dt^2 and made every tick infeasible at 200 Hz (each within-tick change was bounded by
  the largest acceleration any torque could give the lightest arm);
- the identification's integration-error margin uses the measured velocity change of the tick to
  bound the acceleration inside the tick (the error, linear in the unknown masses, stays on the mass
  side of each strip: for every mass in the box, not only at the box's heaviest); ticks that turn
  more than ``kernels_arm.ID_MAX_TURN`` rad are skipped;
- the braking authority a_b is a constant chosen for the default box, arm and actuator (it must hold
  against gravity and the centrifugal terms at the speeds the barrier allows). For ArmReach-v0's default
  configuration it is *certified for single faces* (:mod:`.sampled.authority`: branch and bound over the
  region the barrier admits, a shipped certificate, ``guarantee["braking_authority"]``), but not for two
  faces at once: at the box's lower corners one torque braking both faces reaches only about 1.9 m/s^2
  for every mass at sampled states, so recursive feasibility at those corners is not proven.
When no admissible torque exists the filter returns the least-violating one with certified=False.

The per-tick decision is compiled (:mod:`.kernels_arm`, one copy of the math): the scalar filter calls
it once per tick, :class:`SampledArmBatchFilter` loops it over N envs (``make_batch_filter("sampled",
spec, N)``). The OSQP backend keeps its projection in Python around the same compiled pieces.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import check_count, check_flag, check_real
from ..errors import InvalidParameterError
from . import kernels_arm as K
from .base import SafetyFilter, warn_guarantee
from .batch import BATCH_KERNELS, BatchFilter, BatchStats, check_batch
from .constraints import PositionLimits, VelocityLimit
from .qp2 import project_polygon
from .spec import SafetySpec

#: what the adversarial bench measured per actuator rate (plant RK4 at 1e-4 s and at the tick, the filter fed
#: the measured state each tick; 140 episodes per rate and limit: outward, along-velocity, bang-bang, uniform
#: policies x grid and random masses 0.1-10 kg, 100 agent steps); tests/safety/test_arm_rates.py re-checks it
MEASURED_RATES = {
    1000: "measured: 0 violations and 0 uncertified ticks in 560 adversarial episodes (two plans; box and x_e_dot "
          "limit)",
    500: "measured: 0 violations and 0 uncertified ticks in 560 adversarial episodes (two plans; box and x_e_dot "
         "limit)",
    200: "measured: 0 violations in 560 adversarial episodes (two plans; box and x_e_dot limit); 3 ticks in 2 "
         "episodes reported uncertified",
    100: "known failures: 2 of 560 adversarial episodes violate (box 1, x_e_dot limit 1), after ticks reported "
         "uncertified",
    50: "known failures: 244 of 560 adversarial episodes violate, after ticks reported uncertified",
}
#: the condition that fails below 200 Hz (named in ``guarantee["rate"]``)
FAILING_AT_LOW_RATE = (
    "robust feasibility of the braking barrier over the identified mass box: within one tick a light arm (0.1 kg) "
    "gains a speed from which no torque brakes at a_b for every mass still in the box once the drift margin "
    "(quadratic in dt) is added; those ticks are infeasible and reported uncertified (least-violating torque)"
)


def braking_statement(spec, a_b: float) -> dict:
    """``guarantee["braking_authority"]``: the shipped certificate of a_b for this configuration (single faces:
    some torque decelerates toward each face by >= a_b for every mass, from every state the barrier admits;
    :mod:`.sampled.authority`, branch and bound, computed offline) and what it does not cover."""
    from .sampled.authority import shipped_certificate

    cert = shipped_certificate(spec, a_b)
    if cert is None:
        single = ("not checked for this configuration (certified_braking_authority_for_spec in "
                  "cbf/sampled/authority.py checks it, about 10-100 s)")
    elif cert.get("status") == "certified":
        single = f"certified (branch and bound, shipped certificate: {cert.get('covered', 'single faces')})"
    else:
        single = f"not certified: {cert.get('status')}"
    return {"a_b": float(a_b), "single_faces": single,
            "pairs": "not proven: at ArmReach-v0's default box the lower corners (an x face with the lower y face) "
                     "have, at sampled states, at most about 1.9 m/s^2 of deceleration toward both from one torque "
                     "for every mass, below a_b = 3 (the branch and bound certifies the upper corners at 1.5, "
                     "not at 3)",
            "not_covered": (cert or {}).get("not_covered", "")}


def rate_statement(dt: float) -> dict:
    """``guarantee["rate"]``: what holds at the tick dt (s), from :data:`MEASURED_RATES` (the nearest measured
    rate at or below 1 / dt; nothing is proven at any rate: see the module docstring)."""
    hz = 1.0 / dt
    below = [r for r in sorted(MEASURED_RATES) if r <= hz + 1e-9]
    out = {"tick_hz": hz, "proven": False}
    if not below:
        out["status"] = f"not measured below {min(MEASURED_RATES)} Hz: expect more failures than there"
        out["failing_condition"] = FAILING_AT_LOW_RATE
        return out
    r = below[-1]
    out["status"] = MEASURED_RATES[r] + ("" if abs(hz - r) < 1e-9 else f" (at {r} Hz; {hz:g} Hz not measured itself)")
    out["failing_condition"] = None if r >= 200 else FAILING_AT_LOW_RATE
    return out


class _ArmSettings:
    """Validated settings of the arm filter and their compiled form (cfg, faces arrays), shared by the
    scalar and the batched filter."""

    def _init_settings(self, spec, a_b, lam, h_smooth, eps_d, eps_v, drift, identify, max_exchange, lam_v):
        if spec.n != 2 or not hasattr(spec.model, "jacobian"):
            raise InvalidParameterError("SampledArmFilter: expected the TwoLinkArm model (2 joints).")
        name = "SampledArmFilter."
        self.a_b = check_real(a_b, name + "a_b (m/s^2)", 0.0, lo_open=True)
        self.lam = check_real(lam, name + "lam", 0.0, 1.0, lo_open=True)
        self.h_smooth = check_real(h_smooth, name + "h_smooth (m)", 0.0, lo_open=True)
        self.eps_d = check_real(eps_d, name + "eps_d (m)", 0.0, 0.1)
        self.eps_v = check_real(eps_v, name + "eps_v (m/s)", 0.0, 1.0)
        self.drift = check_real(drift, name + "drift", 0.0, 100.0)
        self.identify = check_flag(identify, name + "identify")
        self.max_exchange = check_count(max_exchange, name + "max_exchange", 1, 1000)
        self.lam_v = check_real(lam_v, name + "lam_v", 0.0, 1.0, lo_open=True)
        self.dt = spec.tick_dt
        self.l = spec.model.length
        self.g = spec.model.g
        self.U = spec.u_max
        c = spec.constraint
        self.faces: list[tuple[int, float, float]] = []  # (axis k, sigma, bound)
        if isinstance(c, PositionLimits):
            for k in range(2):
                self.faces.append((k, 1.0, c.upper[k]))
                self.faces.append((k, -1.0, c.lower[k]))
            self.velocity = None
        elif isinstance(c, VelocityLimit):
            self.velocity = (int(c.axis), float(c.v_max))
            ws = spec.workspace
            if ws is None:
                raise InvalidParameterError(
                    "SampledArmFilter: a velocity limit needs spec.workspace (a PositionLimits box for the end "
                    "effector, away from the singularities) so that x_e_dot stays controllable; pass "
                    "SafetySpec(..., workspace=PositionLimits(lower, upper))."
                )
            for k in range(2):
                self.faces.append((k, 1.0, ws.upper[k]))
                self.faces.append((k, -1.0, ws.lower[k]))
        self.box0 = (spec.mass_range[0], spec.mass_range[1], spec.mass_range[0], spec.mass_range[1])
        self._cfg = K.make_cfg(self.l, self.g, self.U, self.dt, self.a_b, self.lam, self.h_smooth, self.eps_d,
                               self.eps_v, self.drift, self.lam_v, self.max_exchange, self.identify,
                               self.velocity, self.box0, self.faces)
        self._work = K.make_work(self.max_exchange)
        self._faces, self._act, self._poly, self._rows = K.work_views(self._cfg, self._work)
        self.guarantee = {
            "certified_config": False,  # see "what is NOT proven" in the module docstring
            "reason": "the arm's within-tick drift margin and identification error margin are heuristic, and the "
                      "braking authority a_b is not proven for two faces at once (measured safe in the "
                      "adversarial bench, not proven)",
            "braking_authority": braking_statement(spec, a_b),
            "a_b": a_b,
            "tick_dt": self.dt,
            "u_max": self.U,
            "mass_range": spec.mass_range,
            "initial_set": "every face: |v toward it| <= sqrt(2 a_b (d - eps_d)); x_e_dot <= v_d - eps_v",
            "proven": "exact worst case over the mass box of every face acceleration; rigorous cuts",
            "heuristic": "within-tick drift margin (its dependence on dt and the torque derived, the factor drift "
                         "chosen), identification error margin, braking authority a_b for two faces at once (a box "
                         "corner; single faces: see braking_authority)",
            "rate": rate_statement(self.dt),
        }


class SampledArmFilter(_ArmSettings, SafetyFilter):
    """Sampled-data filter for :class:`~safe_energy_gym.models.TwoLinkArm` (see module docstring).

    a_b: braking deceleration of the barrier (m/s^2). lam in (0, 1]: discrete decay rate. eps_d (m),
    eps_v (m/s): margins. drift: the factor of the within-tick drift margin (the turning rate of the
    end-effector acceleration per rad/s of joint speed; 1.5). identify: online mass box. max_exchange:
    cutting-plane rounds per tick before the least-violating fallback (32). ``guarantee["rate"]`` says
    what was measured at the spec's tick rate and, below 200 Hz, the condition that fails.
    """

    formulation = "sampled"
    OSQP_MAX_CUTS = 48

    def __init__(
        self,
        spec: SafetySpec,
        backend: str = "closed-form",
        a_b: float = 3.0,
        lam: float = 0.05,
        h_smooth: float = 0.02,
        eps_d: float = 1e-4,
        eps_v: float = 1e-4,
        drift: float = 1.5,
        identify: bool = True,
        max_exchange: int = 32,
        lam_v: float = 0.2,
    ) -> None:
        super().__init__(spec, backend)
        self._init_settings(spec, a_b, lam, h_smooth, eps_d, eps_v, drift, identify, max_exchange, lam_v)
        self._osqp = None
        self._st = np.zeros(K.ST_SIZE)  # the per-env state (kernels_arm: box, previous tick, counters)
        self.reset()
        self._check_guarantee_config()

    def reset(self) -> None:
        self._reset_solvers()
        K.reset_state(self._cfg, self._st)

    # ---------------------------------------------------------------- state (views of the state array)
    @property
    def mass_box(self) -> tuple[float, float, float, float]:
        """Identified (m1_lo, m1_hi, m2_lo, m2_hi) in kg."""
        return tuple(float(x) for x in self._st[K.S_BOX:K.S_BOX + 4])

    @property
    def box(self) -> tuple[float, float, float, float]:
        """The identified mass box (m1_lo, m1_hi, m2_lo, m2_hi), kg (settable, e.g. to test known masses)."""
        return self.mass_box

    @box.setter
    def box(self, value) -> None:
        self._st[K.S_BOX:K.S_BOX + 4] = [float(x) for x in value]

    @property
    def _prev(self):
        """The previous tick (q1, q2, w1, w2, (u0, u1)) the identification uses, or None."""
        st = self._st
        if not st[K.S_HASPREV]:
            return None
        p = [float(x) for x in st[K.S_PREV:K.S_PREV + 6]]
        return (p[0], p[1], p[2], p[3], (p[4], p[5]))

    @_prev.setter
    def _prev(self, value) -> None:
        if value is None:
            self._st[K.S_HASPREV] = 0.0
            return
        q1, q2, w1, w2, u = value
        self._st[K.S_PREV:K.S_PREV + 6] = (q1, q2, w1, w2, u[0], u[1])
        self._st[K.S_HASPREV] = 1.0

    @property
    def _tick_no(self) -> int:
        return int(self._st[K.S_TICKNO])

    @property
    def not_converged(self) -> int:
        """Ticks where the cutting planes did not converge (counted, uncertified)."""
        return int(self._st[K.S_NOTCONV])

    @property
    def infeasible(self) -> int:
        """Ticks with no admissible torque (counted, uncertified)."""
        return int(self._st[K.S_INFEAS])

    @property
    def exchange_rounds(self) -> int:
        """The most cutting-plane rounds any tick needed."""
        return int(self._st[K.S_ROUNDS])

    # ---------------------------------------------------------------- the compiled pieces, one at a time
    def _limits(self, q1, q2, w1, w2):
        """The tick's functionals with their bounds: (list of (f, rhs) meaning max_m L(u, m) <= rhs, s^2,
        inside), f the 6 mass-free pieces of (A2); inside: the tick starts in the invariant set (h_s >= 0
        for every face, and x_e_dot <= v_d - eps_v for the velocity limit)."""
        n, s2, inside = K.limits(self._cfg, self._faces, self._st[K.S_BOX:K.S_BOX + 4], float(q1), float(q2),
                                 float(w1), float(w2), self._act)
        act = self._act
        rows = []
        for i in range(n):
            a = [float(x) for x in act[i]]
            rows.append((tuple(a[:6] + a[7:]), a[6]))
        return rows, float(s2), bool(inside)

    @staticmethod
    def _act_row(f, rhs=math.nan):
        a = np.zeros(K.ACT_W)
        a[:6] = f[:6]
        a[6] = rhs
        a[7:7 + len(f) - 6] = f[6:]
        return a

    def _worst(self, f, u0, u1, s2):
        """The left side of the tick constraint at torque u for a functional f of :meth:`_limits`: the exact
        max over the mass box of L(u, m) (<= 8 candidates) plus f's drift margin at u (none for the 6 bare
        pieces of (A2)); returns (val, (m1, m2)) with the argmax masses."""
        val, m1, m2 = K.tick_lhs(self._act_row(f), float(u0), float(u1), float(s2),
                                 self._st[K.S_BOX:K.S_BOX + 4], self.l)
        return float(val), (float(m1), float(m2))

    def _cut(self, f, rhs, x, m1, m2, s2):
        """The cutting plane (kx, ky, b) of :func:`.kernels_arm.cut_row` for f, bound rhs, at the point x."""
        kx, ky, b = K.cut_row(self._act_row(f, rhs), float(x[0]), float(x[1]), float(m1), float(m2), float(s2),
                              self.l, 1e-4)
        return float(kx), float(ky), float(b)

    def _row(self, f, m1, m2, s2):
        """(kx, ky, k0) with L = kx u0 + ky u1 + k0 at masses (m1, m2)."""
        kx, ky, k0 = K.row_at(np.asarray(f[:6], dtype=np.float64), float(m1), float(m2), float(s2), self.l)
        return float(kx), float(ky), float(k0)

    # ---------------------------------------------------------------- the filter
    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        q1, q2, w1, w2 = float(q[0]), float(q[1]), float(dq[0]), float(dq[1])
        if self.backend != "osqp":
            u0, u1, certified = K.arm_tick(self._cfg, self._st, self._work, q1, q2, w1, w2, float(u_ref[0]),
                                           float(u_ref[1]))
            return self._record(u_ref, (u0, u1), certified, False, dq)
        st = self._st
        K.begin_tick(self._cfg, st, q1, q2, w1, w2, self._rows[:4], self._poly)
        fallback = False
        try:
            u, certified, fallback = self._solve_tick(q1, q2, w1, w2, u_ref)
        except (OverflowError, ZeroDivisionError, ValueError, FloatingPointError):
            # an extreme state (e.g. speeds of 1e6 rad/s) broke the float math: brake, uncertified
            u, certified = self._brake_torque(dq), False
        K.end_tick(self._cfg, st, q1, q2, w1, w2, float(u[0]), float(u[1]))
        return self._record(u_ref, u, certified, fallback, dq)

    def _solve_tick(self, q1, q2, w1, w2, u_ref):
        """(u, certified, fallback) for one tick with the OSQP projection: the cutting planes of
        :func:`.kernels_arm.solve_tick` around :meth:`_project`; when they fail, the candidate with the
        least exact worst-case violation (:meth:`_least_violating`)."""
        active, s2, inside = self._limits(q1, q2, w1, w2)
        U0, U1 = self.U
        rows = [(1.0, 0.0, U0), (-1.0, 0.0, U0), (0.0, 1.0, U1), (0.0, -1.0, U1)]
        x, y = min(max(u_ref[0], -U0), U0), min(max(u_ref[1], -U1), U1)
        fallback = False
        rounds = 0
        converged = True
        st = self._st
        while active:
            added = False
            for f, rhs in active:
                val, (m1, m2) = self._worst(f, x, y, s2)
                if val != val or rhs != rhs:
                    raise FloatingPointError("non-finite worst case")
                if val > rhs:
                    rows.append(self._cut(f, rhs, (x, y), m1, m2, s2))
                    added = True
            if not added:
                break
            rounds += 1
            if rounds > self.max_exchange:
                converged = False  # not converged: the point is not proven admissible
                st[K.S_NOTCONV] += 1
                break
            x, y, feas, fb = self._project(u_ref, rows)
            fallback = fallback or fb
            if not feas:
                converged = False
                st[K.S_INFEAS] += 1
                break
        st[K.S_ROUNDS] = max(st[K.S_ROUNDS], rounds)
        u = (min(max(x, -U0), U0), min(max(y, -U1), U1))
        if converged:
            return u, inside, fallback
        u, worst = self._least_violating(active, s2, u, u_ref, (w1, w2))
        return u, inside and worst <= 0.0, fallback

    def _least_violating(self, active, s2, u_lv, u_ref, dq):
        """(u, violation): among the cutting planes' last point, the agent's torque clipped to the box,
        zero and the joint-space full brake, the one whose exact worst-case violation over the mass box,
        max over the limits of (max_m L(u, m) - A*), is smallest (ties: the earlier one)."""
        U0, U1 = self.U
        cands = (u_lv, (min(max(u_ref[0], -U0), U0), min(max(u_ref[1], -U1), U1)), (0.0, 0.0),
                 self._brake_torque(dq))
        best, best_v = u_lv, math.inf
        for c in cands:
            v = -math.inf
            for f, rhs in active:
                v = max(v, self._worst(f, c[0], c[1], s2)[0] - rhs)
            if v < best_v:
                best, best_v = c, v
        return best, best_v

    def _project(self, u_ref, rows):
        """Project u_ref onto the rows: exact 2-D closed form, or OSQP (fallback to it counted)."""
        if self.backend != "osqp" or len(rows) - 4 > self.OSQP_MAX_CUTS:
            x, y, feas = project_polygon(u_ref[0], u_ref[1], rows)
            return x, y, feas, False
        from .osqp_backend import OSQPProjector

        cuts = rows[4:]  # the first four rows are the torque box, passed to OSQP as its box
        size = next(m for m in (4, 12, self.OSQP_MAX_CUTS) if len(cuts) <= m)
        if self._osqp is None:
            self._osqp = {}
        solver = self._osqp.get(size)
        if solver is None:  # one warm-started solver per padded size, set up once
            solver = self._osqp[size] = OSQPProjector(2, size, u_max=self.U)
        pad = size - len(cuts)
        A = [[r[0], r[1]] for r in cuts] + [[0.0, 0.0]] * pad
        b = [r[2] for r in cuts] + [1.0] * pad
        sol, fb = solver.solve(A, b, u_ref)
        if not sol.feasible:
            return sol.x[0], sol.x[1], False, fb
        return sol.x[0], sol.x[1], True, fb


class SampledArmBatchFilter(_ArmSettings, BatchFilter):
    """N arm filters of one spec (closed-form backend) in arrays: ``filter_batch`` is one compiled loop
    over the envs calling the scalar filter's own per-tick function (:func:`.kernels_arm.arm_tick`), so
    its decisions equal :class:`SampledArmFilter`'s env by env. Settings as :class:`SampledArmFilter`.

    Per env: the identified mass box (``mass_box``, (N, 4) kg), the previous tick, the counters;
    ``certified`` / ``intervened`` (N,) bool for the last call; ``pop_stats()``; ``reset(mask)``.
    """

    formulation = "sampled"
    backend = "closed-form"

    def __init__(self, spec: SafetySpec, n_envs: int, a_b: float = 3.0, lam: float = 0.05, h_smooth: float = 0.02,
                 eps_d: float = 1e-4, eps_v: float = 1e-4, drift: float = 1.5, identify: bool = True,
                 max_exchange: int = 32, lam_v: float = 0.2) -> None:
        BatchFilter.__init__(self, spec, n_envs)
        self._init_settings(spec, a_b, lam, h_smooth, eps_d, eps_v, drift, identify, max_exchange, lam_v)
        N = self.n_envs
        self._st = np.zeros((N, K.ST_SIZE))
        self._flags = np.zeros((2, N), dtype=bool)
        self.certified, self.intervened = self._flags[0], self._flags[1]  # views: the kernel writes them
        self._new_stats()
        self.reset()
        if not self.guarantee["certified_config"]:
            warn_guarantee("SampledArmFilter", self.guarantee["reason"])

    def _new_stats(self) -> None:
        N = self.n_envs
        self._counts = np.zeros((N, 4), dtype=np.int64)  # ticks, intervened, uncertified, fallbacks
        # applied torque (2), peak_torque, peak_command (N m), last applied torque (2), last reference (2)
        self._res = np.zeros((N, 8))

    @property
    def mass_box(self) -> np.ndarray:
        """Identified (m1_lo, m1_hi, m2_lo, m2_hi) per env, kg, shape (N, 4) (a copy)."""
        return self._st[:, K.S_BOX:K.S_BOX + 4].copy()

    @mass_box.setter
    def mass_box(self, value) -> None:
        """Set every env's mass box (e.g. known corner masses in tests): array (N, 4), kg."""
        self._st[:, K.S_BOX:K.S_BOX + 4] = check_batch(value, self.n_envs, 4, "mass_box")

    def reset(self, mask=None) -> None:
        K.batch_reset(self._cfg, self._st, self._mask(mask))

    def _inputs(self, x, name):
        """x as the float64 (N, 2) C array the kernel reads (no copy when it already is one)."""
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (self.n_envs, 2) and x.flags.c_contiguous:
            return x
        return check_batch(x, self.n_envs, 2, name)

    def filter_batch(self, q, dq, u_ref) -> np.ndarray:
        """The torques to hold for the tick, (N, 2) N m, for joint angles q (rad), rates dq (rad/s) and
        reference torques u_ref (N m), each (N, 2); sets ``certified`` and ``intervened`` per env."""
        q, dq, u_ref = self._inputs(q, "q"), self._inputs(dq, "dq"), self._inputs(u_ref, "u_ref")
        if K.first_non_finite(q, dq, u_ref) >= 0:
            for x, name in ((q, "q"), (dq, "dq"), (u_ref, "u_ref")):
                check_batch(x, self.n_envs, 2, name)  # raises, naming the array, env and joint
        K.arm_batch_tick(self._cfg, self._st, self._work, q, dq, u_ref, self._res, self._counts, self._flags)
        return self._res[:, :2].copy()

    def kernel_arrays(self) -> tuple:
        """The arrays :func:`.kernels_arm.arm_batch_tick` reads and writes besides its inputs, in its
        argument order: (cfg, st, work, res, counts, flags) (live: a compiled caller that runs whole agent
        steps, e.g. :func:`safe_energy_gym.envs.vector_kernels.arm_fused_step`, updates this filter through
        them; fetch them again after :meth:`pop_stats`, which starts new counters)."""
        return self._cfg, self._st, self._work, self._res, self._counts, self._flags

    def pop_stats(self) -> BatchStats:
        c, r = self._counts, self._res
        ticked = c[:, :1] > 0
        st = BatchStats(c[:, 0].copy(), c[:, 1].copy(), c[:, 2].copy(), c[:, 3].copy(), r[:, 2].copy(),
                        np.maximum(r[:, 2], r[:, 3]), np.where(ticked, r[:, 4:6], 0.0),
                        np.where(ticked, r[:, 6:8], 0.0))
        self._new_stats()
        return st


def _batch_factory(spec: SafetySpec, n_envs: int, backend: str = "closed-form", **kw):
    """BATCH_KERNELS["sampled"] entry: the compiled arm batch filter where the scalar default is
    :class:`SampledArmFilter` with the closed-form backend, else None."""
    from .sampled import sampled_filter_class

    if backend != "closed-form" or sampled_filter_class(spec) is not SampledArmFilter:
        return None
    return SampledArmBatchFilter(spec, n_envs, **kw)  # settings checked by make_batch_filter


if _batch_factory not in BATCH_KERNELS.setdefault("sampled", []):
    BATCH_KERNELS["sampled"].append(_batch_factory)
