"""Model-based baseline (``formulation="model-based"``): conventional zeroing / high-order CBFs with NOMINAL masses.

Position limits: one HOCBF per face of :class:`PositionLimits` (h_i = upper_k - p_k or p_k - lower_k, m or
rad): psi1 = h_dot + k1 h >= 0, enforced by psi1_dot + k2 psi1 >= 0, i.e.

    h_ddot + (k1 + k2) h_dot + k1 k2 h >= 0,   h_ddot = s (J_k qddot + (J_dot qdot)_k),   s = +-1,

with qddot = D_hat^-1 (u - C_hat qdot - G_hat) from the nominal model (``spec.nominal_masses``, default 1 kg).
Velocity limit h = v_d - J_v qdot: h_dot >= -k_v h. Each gives a row a . u <= b; the rows (and, by
default, the torque box |u_i| <= u_max_i) are projected with :mod:`.qp` (or OSQP). It holds nominal
masses (it is the baseline), never the true ones; with true masses far from nominal its condition fails
along the true dynamics (see tests).
"""

from __future__ import annotations

import math

from .._validate import check_flag, check_positive
from ..models.arm import TwoLinkArm
from ..models.pendulum import Pendulum
from .base import SafetyFilter
from .position import task_kinematics
from .qp import _solve
from .spec import SafetySpec


class ModelBasedFilter(SafetyFilter):
    """Nominal-model HOCBF/ZCBF filter. k1, k2: HOCBF gains (1/s); k_v: velocity ZCBF gain (1/s);
    torque_box: include |u_i| <= u_max_i in the QP (infeasible -> least-violating, uncertified)."""

    formulation = "model-based"

    def __init__(self, spec: SafetySpec, backend: str = "closed-form", k1: float = 20.0, k2: float = 20.0,
                 k_v: float = 50.0, torque_box: bool = True) -> None:
        super().__init__(spec, backend)
        self.k1 = check_positive(k1, "ModelBasedFilter.k1")
        self.k2 = check_positive(k2, "ModelBasedFilter.k2")
        self.k_v = check_positive(k_v, "ModelBasedFilter.k_v")
        self.kind = self._single_task_constraint().kind
        self.nominal = tuple(spec.nominal_masses)
        self.u_max = tuple(spec.u_max)
        self._box = list(self.u_max) if check_flag(torque_box, "ModelBasedFilter.torque_box") else None
        n_rows = 2 * spec.constraint.dim if self.kind == "position" else 1
        self._proj = None
        if backend == "osqp":
            from .osqp_backend import OSQPProjector

            self._proj = OSQPProjector(self.n, n_rows, u_max=self._box)
        self.guarantee = {
            "certified_config": False,
            "reason": "formulation 'model-based' is the nominal-mass baseline: it assumes the masses "
                      f"{self.nominal} kg and continuous feedback, so nothing is proven for the declared "
                      f"mass range {spec.mass_range} and no tick is certified",
            "conditions": {},
        }
        self._check_guarantee_config()

    def reset(self) -> None:
        self._reset_solvers()

    def _nominal_terms(self, q, dq):
        """(D_hat^-1 as rows, n_hat = C_hat qdot + G_hat) with the nominal masses; plain floats."""
        model = self.spec.model
        D0, basis = model.inertia_basis(q)  # robot-model protocol: (known part, [one per scale])
        b0, bias = model.bias_basis(q, dq)
        n = self.n
        D = [[float(D0[i][j]) + sum(m * float(A[i][j]) for m, A in zip(self.nominal, basis, strict=False))
              for j in range(n)] for i in range(n)]
        nh = [float(b0[i]) + sum(m * float(b[i]) for m, b in zip(self.nominal, bias, strict=False)) for i in range(n)]
        if n == 1:
            return [[1.0 / D[0][0]]], nh
        if n == 2:
            det = D[0][0] * D[1][1] - D[0][1] * D[1][0]
            return [[D[1][1] / det, -D[0][1] / det], [-D[1][0] / det, D[0][0] / det]], nh
        import numpy as np

        return np.linalg.inv(np.array(D)).tolist(), nh

    def _terms(self, q, dq):
        """(p, J, J_dot qdot, D_hat^-1, n_hat) as plain floats; inlined formulas for Pendulum / TwoLinkArm."""
        model = self.spec.model
        if isinstance(model, Pendulum):
            m = self.nominal[0]
            return (q[0],), ((1.0,),), (0.0,), ((1.0 / m,),), (-(m * model.g / model.length) * math.sin(q[0]),)
        if isinstance(model, TwoLinkArm):
            lv, g = model.length, model.g
            q1, q2, w1, w2 = q[0], q[1], dq[0], dq[1]
            a, wa = q1 - q2, w1 - w2
            ca, sa, c2, s2, c1, s1 = math.cos(a), math.sin(a), math.cos(q2), math.sin(q2), math.cos(q1), math.sin(q1)
            p = (lv * (s2 + sa), lv * (c2 - ca))
            J = ((lv * ca, lv * (c2 - ca)), (lv * sa, lv * (-s2 - sa)))
            jd = (lv * (-s2 * w2 * w2 - sa * wa * wa), lv * (-c2 * w2 * w2 + ca * wa * wa))
            m1, m2 = self.nominal
            l2 = lv * lv
            d11, d12, d22 = m2 * l2, m2 * l2 * (c1 - 1.0), m1 * l2 + m2 * l2 * (2.0 - 2.0 * c1)
            det = d11 * d22 - d12 * d12
            Dinv = ((d22 / det, -d12 / det), (-d12 / det, d11 / det))
            nh = (m2 * l2 * s1 * (-w2 * w2) + g * lv * m2 * sa,
                  m2 * l2 * s1 * (-w1 * w1 + 2.0 * w1 * w2) + g * lv * (-(m1 + m2) * s2 - m2 * sa))
            return p, J, jd, Dinv, nh
        p, J = task_kinematics(model, q)
        jd = [float(v) for v in model.task_jdot_qdot(q, dq)]
        Dinv, nh = self._nominal_terms(q, dq)
        return p, J, jd, Dinv, nh

    def compute_rows(self, q, dq) -> tuple[list[list[float]], list[float], tuple[float, ...]]:
        """Rows (A (m, n), b (m,)) of the nominal-model CBF conditions and the h values (m or rad / (m/s))."""
        n = self.n
        p, J, jd, Dinv, nh = self._terms(q, dq)
        cons = self.spec.constraint
        A, b, hs = [], [], []
        axes = range(cons.dim) if self.kind == "position" else (cons.axis,)
        for k in axes:
            Mk = [sum(J[k][i] * Dinv[i][j] for i in range(n)) for j in range(n)]  # J_k D^-1
            drift = jd[k] - sum(Mk[j] * nh[j] for j in range(n))  # p_ddot_k at u = 0
            pdot = sum(J[k][j] * dq[j] for j in range(n))
            if self.kind == "position":
                K1, K0 = self.k1 + self.k2, self.k1 * self.k2
                for s, h in ((-1.0, cons.upper[k] - p[k]), (1.0, p[k] - cons.lower[k])):
                    A.append([-s * v for v in Mk])
                    b.append(s * (drift + K1 * pdot) + K0 * h)
                    hs.append(h)
            else:
                h = cons.v_max - pdot
                A.append(Mk)
                b.append(-drift + self.k_v * h)
                hs.append(h)
        return A, b, tuple(hs)

    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        try:
            A, b, _ = self.compute_rows(q, dq)
            fb = False
            if self._proj is None:
                sol = _solve(A, b, [float(v) for v in u_ref], self._box, 1.0)
            else:
                sol, fb = self._proj.solve(A, b, u_ref)
            u = tuple(sol.x)
        except (OverflowError, ZeroDivisionError, ValueError):  # an extreme state broke the float math
            u, fb = self._brake_torque(dq), False
        # the nominal model's condition (sol.feasible, h >= 0) proves nothing for the true masses: the
        # tick is recorded uncertified; _record clips the torque to the actuator box
        return self._record(u_ref, u, False, fb, dq)


__all__ = ["ModelBasedFilter"]
