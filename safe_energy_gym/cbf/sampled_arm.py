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
- the within-tick drift margin e_f (the change of a_f while the state moves during a tick) is a
  margin scaled from the measured motion, not a rigorous bound;
- the identification's integration-error margin uses the measured velocity change of the tick to
  bound the acceleration inside the tick;
- the braking authority a_b is a constant chosen for the default box, arm and actuator (it must hold
  against gravity and the centrifugal terms at the speeds the barrier allows); it is not derived.
When no admissible torque exists the filter returns the least-violating one with certified=False.
"""

from __future__ import annotations

import math

from .._validate import check_count, check_flag, check_real
from ..errors import InvalidParameterError
from .base import SafetyFilter
from .braking import max_face_acceleration
from .constraints import PositionLimits, VelocityLimit
from .qp2 import project_polygon
from .spec import SafetySpec


class SampledArmFilter(SafetyFilter):
    """Sampled-data filter for :class:`~safe_energy_gym.models.TwoLinkArm` (see module docstring).

    a_b: braking deceleration of the barrier (m/s^2). lam in (0, 1]: discrete decay rate. eps_d (m),
    eps_v (m/s): margins. drift: scale of the within-tick drift margin. identify: online mass box.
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
        drift: float = 0.3,
        identify: bool = True,
        max_exchange: int = 8,
        lam_v: float = 0.2,
    ) -> None:
        super().__init__(spec, backend)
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
        self._osqp = None
        self.exchange_rounds = 0
        self.not_converged = 0  # ticks where the cutting planes did not converge (counted, uncertified)
        self.infeasible = 0  # ticks with no admissible torque (counted, uncertified)
        self.reset()
        self.guarantee = {
            "certified_config": False,  # see "what is NOT proven" in the module docstring
            "reason": "the arm's within-tick drift margin, identification error margin and braking authority "
                      "a_b are heuristic (measured safe in the adversarial bench, not proven)",
            "a_b": a_b,
            "tick_dt": self.dt,
            "u_max": self.U,
            "mass_range": spec.mass_range,
            "initial_set": "every face: |v toward it| <= sqrt(2 a_b (d - eps_d)); x_e_dot <= v_d - eps_v",
            "proven": "exact worst case over the mass box of every face acceleration; rigorous cuts",
            "heuristic": "within-tick drift margin, identification error margin, braking authority a_b",
        }
        self._check_guarantee_config()

    def reset(self) -> None:
        self._reset_solvers()
        self.box = self.box0  # (m1_lo, m1_hi, m2_lo, m2_hi) kg
        self._prev = None
        self._tick_no = 0

    @property
    def mass_box(self) -> tuple[float, float, float, float]:
        """Identified (m1_lo, m1_hi, m2_lo, m2_hi) in kg."""
        return self.box

    # ---------------------------------------------------------------- joint-space functionals
    def _tick_terms(self, q1, q2, w1, w2):
        """Per-tick constants of (A2): c = cos q1, s^2, E2-hat entries, H and E2-hat b2, J, J_dot qdot."""
        lv, g = self.l, self.g
        c, s = math.cos(q1), math.sin(q1)
        a = q1 - q2
        ca, sa, c2, s2 = math.cos(a), math.sin(a), math.cos(q2), math.sin(q2)
        b1y = -g * lv * s2
        b2x = lv * lv * s * (-w2 * w2) + g * lv * sa
        b2y = lv * lv * s * (-w1 * w1 + 2.0 * w1 * w2) + g * lv * (-s2 - sa)
        oc = 1.0 - c
        H = (b2x + oc * b1y, b1y)
        E2b2 = (2.0 * oc * b2x + oc * b2y, oc * b2x + b2y)
        J = ((lv * ca, lv * (c2 - ca)), (lv * sa, lv * (-s2 - sa)))
        wa = w1 - w2
        jd = (lv * (-s2 * w2 * w2 - sa * wa * wa), lv * (-c2 * w2 * w2 + ca * wa * wa))
        p = (lv * s2 + lv * sa, lv * c2 - lv * ca)
        pd = (J[0][0] * w1 + J[0][1] * w2, J[1][0] * w1 + J[1][1] * w2)
        return oc, s * s, H, E2b2, J, jd, p, pd

    def _functional(self, cx, cy, c0, oc, s2, H, E2b2):
        """Mass-free pieces of L = c^T qddot + c0 (A2): (cx, e20, e21, beta, gamma, c0)."""
        e20 = 2.0 * oc * cx + oc * cy
        e21 = oc * cx + cy
        beta = cx * H[0] + cy * H[1]
        gamma = cx * E2b2[0] + cy * E2b2[1]
        return (cx, e20, e21, beta, gamma, c0)

    def _row(self, f, m1, m2, s2):
        """(kx, ky, k0) with L = kx u0 + ky u1 + k0 at masses (m1, m2)."""
        cx, e20, e21, beta, gamma, c0 = f
        den = self.l * self.l * (m1 + s2 * m2)
        return ((cx * m1 + e20 * m2) / (m2 * den), e21 / den, (-beta * m1 - gamma * m2) / den + c0)

    def _worst(self, f, u0, u1, s2):
        """Exact max over the mass box of L(u, m) and its argmax: m1 at an end (L is monotone in m1),
        m2 at an end or at a root of (a2 m1 - a1 s^2) m2^2 - 2 a0 s^2 m2 - a0 m1 = 0."""
        cx, e20, e21, beta, gamma, c0 = f
        al1 = cx * u0
        al2 = e20 * u0 + e21 * u1
        l2 = self.l * self.l
        m1lo, m1hi, m2lo, m2hi = self.box
        best, arg = -math.inf, (m1lo, m2lo)
        for m1 in (m1lo, m1hi):
            a0 = al1 * m1
            a1 = al2 - beta * m1
            a2 = -gamma
            cands = [m2lo, m2hi]
            A = a2 * m1 - a1 * s2
            B = -2.0 * a0 * s2
            C = -a0 * m1
            if A != 0.0:
                disc = B * B - 4.0 * A * C
                if disc >= 0.0:
                    sq = math.sqrt(disc)
                    for root in ((-B + sq) / (2.0 * A), (-B - sq) / (2.0 * A)):
                        if m2lo < root < m2hi:
                            cands.append(root)
            elif B != 0.0:
                root = -C / B
                if m2lo < root < m2hi:
                    cands.append(root)
            for m2 in cands:
                val = (a0 + a1 * m2 + a2 * m2 * m2) / (l2 * m2 * (m1 + s2 * m2)) + c0
                if val > best:
                    best, arg = val, (m1, m2)
        return best, arg

    def _scale(self, f, s2):
        """Cheap upper bound on |L| over the torque box and the mass box (for screening and drift)."""
        cx, e20, e21, beta, gamma, c0 = f
        m1lo, _, m2lo, m2hi = self.box
        l2 = self.l * self.l
        den = m1lo + s2 * m2lo
        g_ratio = min(1.0 / max(s2, 1e-300), m2hi / m1lo)  # bounds m2 / (m1 + s^2 m2)
        return (
            (abs(cx) / m2lo + abs(e20) / den) * self.U[0] + abs(e21) / den * self.U[1]
            + abs(beta) + abs(gamma) * g_ratio
        ) / l2 + abs(c0)

    # ---------------------------------------------------------------- face machinery
    def _a_star(self, d0: float, v0: float) -> float:
        return max_face_acceleration(d0, v0, self.dt, self.a_b, self.eps_d, self.lam, self.h_smooth)

    def _phi(self, q1, q2, w1, w2):
        lv, g = self.l, self.g
        s = math.sin(q1)
        sq2, sa = math.sin(q2), math.sin(q1 - q2)
        return (0.0, g * lv * sq2), (lv * lv * s * (w2 * w2 - w1 * w2) - g * lv * sa, g * lv * (sq2 + sa))

    def _mom(self, q1, w1, w2):
        l2 = self.l * self.l
        c = math.cos(q1)
        return (0.0, l2 * w2), (l2 * (w1 + (c - 1.0) * w2), l2 * ((c - 1.0) * w1 + (2.0 - 2.0 * c) * w2))

    def _identify(self, q1, q2, w1, w2) -> None:
        p1, p2, v1, v2, u = self._prev
        dt, lv, g = self.dt, self.l, self.g
        if (abs(v1) + abs(v2) + abs(w1) + abs(w2)) * dt > 0.04:
            return  # the tick turns too far for the plant's own integrator to match the model
        m0a, m0b = self._mom(p1, v1, v2)
        m1a, m1b = self._mom(q1, w1, w2)
        f0a, f0b = self._phi(p1, p2, v1, v2)
        f1a, f1b = self._phi(q1, q2, w1, w2)
        # c_i (vector over joints j) for mass i
        c1 = [m1a[j] - m0a[j] - 0.5 * dt * (f0a[j] + f1a[j]) for j in range(2)]
        c2 = [m1b[j] - m0b[j] - 0.5 * dt * (f0b[j] + f1b[j]) for j in range(2)]
        # error margin of the trapezoid: dt * osc(phi) over the tick, with the acceleration inside the
        # tick taken as 2x the measured mean plus 1 rad/s^2 (not a proof, see module docstring)
        acc = 2.0 * max(abs(w1 - v1), abs(w2 - v2)) / dt + 1.0
        V = max(abs(v1), abs(v2), abs(w1), abs(w2)) + acc * dt
        dq = V * dt
        dqd = acc * dt
        osc1 = g * lv * dq
        osc2 = lv * lv * (2.5 * V * dqd + 1.5 * V * V * dq) + 4.0 * g * lv * dq
        m1hi, m2hi = self.box[1], self.box[3]
        err = dt * (m1hi * osc1 + m2hi * osc2) + 1e-9 + 1e-6 * (abs(u[0]) + abs(u[1])) * dt
        strips = []
        for j in range(2):
            a, b, rhs = c1[j], c2[j], u[j] * dt
            strips.append((a, b, rhs + err))
            strips.append((-a, -b, -rhs + err))
        box = _clip_box(self.box, strips)
        if box is not None:
            self.box = box

    # ---------------------------------------------------------------- the filter
    def _limits(self, q1, q2, w1, w2):
        """The tick's functionals with their bounds: (list of (f, rhs) meaning max_m L(u, m) <= rhs, s^2,
        inside), inside: the tick starts in the invariant set (h_s >= 0 for every face, and
        x_e_dot <= v_d - eps_v for the velocity limit)."""
        oc, s2, H, E2b2, J, jd, p, pd = self._tick_terms(q1, q2, w1, w2)
        dt, lv = self.dt, self.l
        speed = math.hypot(w1, w2)
        out = []
        specs = []
        inside = True
        inv_2ab = 0.5 / self.a_b
        for k, sig, bound in self.faces:
            d, v = sig * (bound - p[k]), sig * pd[k]
            if not d - self.eps_d - (v * v * inv_2ab if v > 0.0 else 0.0) >= 0.0:
                inside = False
            specs.append((sig * J[k][0], sig * J[k][1], sig * jd[k], self._a_star(d, v)))
        if self.velocity is not None:
            k, v_max = self.velocity
            if not pd[k] <= v_max - self.eps_v:
                inside = False
            specs.append((J[k][0], J[k][1], jd[k], self.lam_v * (v_max - self.eps_v - pd[k]) / dt))
        for cx, cy, c0, a_star in specs:
            f = self._functional(cx, cy, c0, oc, s2, H, E2b2)
            S = self._scale(f, s2)
            e = self.drift * S * (speed * dt + 0.5 * S * dt * dt / lv)
            if a_star - e >= S:
                continue  # cannot bind for any torque in the box and any mass
            out.append((f, a_star - e))
        return out, s2, inside

    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        q1, q2, w1, w2 = q[0], q[1], dq[0], dq[1]
        b = self.box
        if self.identify and self._prev is not None:
            # every tick while a mass is known to worse than 5 %, then every 8th tick (any subset of
            # ticks keeps the set rigorous; this only trades learning speed for time)
            self._tick_no += 1
            if b[1] > b[0] * 1.05 or b[3] > b[2] * 1.05 or not self._tick_no & 7:
                self._identify(q1, q2, w1, w2)
        fallback = False
        try:
            u, certified, fallback = self._solve_tick(q1, q2, w1, w2, u_ref)
        except (OverflowError, ZeroDivisionError, ValueError, FloatingPointError):
            # an extreme state (e.g. speeds of 1e6 rad/s) broke the float math: brake, uncertified
            u, certified = self._brake_torque(dq), False
        u = self._record(u_ref, u, certified, fallback, dq)
        self._prev = (q1, q2, w1, w2, u)
        return u

    def _solve_tick(self, q1, q2, w1, w2, u_ref):
        """(u, certified, fallback) for one tick: cutting planes on the semi-infinite QP; when they fail,
        the candidate with the least exact worst-case violation (:meth:`_least_violating`)."""
        active, s2, inside = self._limits(q1, q2, w1, w2)
        U0, U1 = self.U
        rows = [(1.0, 0.0, U0), (-1.0, 0.0, U0), (0.0, 1.0, U1), (0.0, -1.0, U1)]
        x, y = min(max(u_ref[0], -U0), U0), min(max(u_ref[1], -U1), U1)
        fallback = False
        backoff = 1e-4
        rounds = 0
        converged = True
        # Cutting planes on the semi-infinite QP: every row is the exact constraint at one mass of the
        # box, so the projection onto the rows found so far is a relaxation; stop when the exact worst
        # case over the box (_worst) holds for the current point.
        while active:
            added = False
            for f, rhs in active:
                val, (m1, m2) = self._worst(f, x, y, s2)
                if val != val or rhs != rhs:
                    raise FloatingPointError("non-finite worst case")
                if val > rhs:
                    # the cut is tightened by a small back-off so that the cutting planes stop after
                    # finitely many rounds with a point that satisfies the exact constraint
                    kx, ky, k0 = self._row(f, m1, m2, s2)
                    rows.append((kx, ky, rhs - k0 - backoff * (1.0 + abs(rhs))))
                    added = True
            if not added:
                break
            rounds += 1
            if rounds > self.max_exchange:
                converged = False  # not converged: the point is not proven admissible
                self.not_converged += 1
                break
            x, y, feas, fb = self._project(u_ref, rows)
            fallback = fallback or fb
            if not feas:
                converged = False
                self.infeasible += 1
                break
        self.exchange_rounds = max(self.exchange_rounds, rounds)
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


def _clip_box(box, halfplanes):
    """Bounding box of {m in box : a m1 + b m2 <= c for (a, b, c)}, or None if empty (Sutherland-Hodgman)."""
    m1lo, m1hi, m2lo, m2hi = box
    poly = [(m1lo, m2lo), (m1hi, m2lo), (m1hi, m2hi), (m1lo, m2hi)]
    for a, b, c in halfplanes:
        out = []
        n = len(poly)
        for i in range(n):
            P, Q = poly[i], poly[(i + 1) % n]
            fp = a * P[0] + b * P[1] - c
            fq = a * Q[0] + b * Q[1] - c
            if fp <= 0.0:
                out.append(P)
            if (fp < 0.0 < fq) or (fq < 0.0 < fp):
                t = fp / (fp - fq)
                out.append((P[0] + t * (Q[0] - P[0]), P[1] + t * (Q[1] - P[1])))
        poly = out
        if not poly:
            return None
    xs = [v[0] for v in poly]
    ys = [v[1] for v in poly]
    return (max(m1lo, min(xs)), min(m1hi, max(xs)), max(m2lo, min(ys)), min(m2hi, max(ys)))
