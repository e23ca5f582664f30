"""The sampled-data energy barrier for any robot of the model protocol (one filter, every model).

Model (:mod:`safe_energy_gym.models.protocol`): D(q, s) qdd + b(q, qd, s) = u, D and b affine in the
unknown scales s (a box), kinematics known. Torque held over each tick of length dt (zero-order hold),
|u_i| <= u_max_i.

**Limits.** Every limit is a face with a functional L = c^T qdd + c0 (notes, section 1):
- task-box face (PositionLimits, and the spec's workspace): d = sigma (bound - p_k), v = sigma J_k qd,
  c = sigma J_k^T, c0 = sigma (J_dot qd)_k;
- joint-limit face (JointLimits): d = sigma (bound - q_j), v = sigma qd_j, c = sigma e_j, c0 = 0;
- task velocity (VelocityLimit, v = J_k qd <= v_max) and joint velocity (JointVelocityLimits,
  sigma qd_j <= v_max_j): L is the acceleration of the limited velocity.

**Barrier and one-tick condition** (today's braking barrier, :mod:`safe_energy_gym.cbf.braking`):
position faces h_s = d - eps_d - v_+^2 / (2 a_b) (S1); with A an upper bound of L over the whole tick,
the tick is admissible if (S3) (i) d(t) >= eps_d on the tick and (ii) h_s(end) >= (1 - lam_eff) h_s
(braking.max_face_acceleration gives the largest admissible A = A*). Velocity faces: v + A dt <=
v + lam_v (v_max - eps_v - v), i.e. A <= lam_v (v_max - eps_v - v) / dt (h_s = v_max - eps_v - v).
A = max_{s in S} L(u, s; x0) + e, where e bounds the change of L while the state moves during the
tick (:mod:`.margins`, derived from the model's interval enclosures, (M1)-(M3) for the whole torque box).
With ``margins="rigorous"``, when those leave no admissible torque (the light corner: the torque box's
accelerations are 1e4 rad/s^2), the filter bounds e relative to the torque's own acceleration
((M4')-(M5)): per sub-box and joint caps |qdd_j(x0, u, s)| <= Q_Bj become extra Bernstein rows (linear in
u), and e_B follows from the caps; the caps are tried in rounds around those of a seed torque (the
projection with the estimated margins).

**Worst case over the scales** (:mod:`.bernstein`): multiplied by det D(s) > 0, "L(u, s) <= A* - e for
every s" is a polynomial condition in s, affine in u; its Bernstein coefficients on each sub-box of S
are rows linear in u whose non-positivity is *sufficient* (rigorous, never sampled; exact when the
worst case is at a corner). The torque is the projection of u_ref onto those rows and the actuator box
(exact dual active set, :mod:`.qpn`): a certified torque by construction. Faces that cannot bind for
any torque in the box (|c| abar + |c0| <= A* - e) are skipped.

**certified** (per tick) = the state is inside the safe set (h_s >= 0 for every face) AND the torque
satisfies every row AND the reachable box converged. It is a proof when the margins are rigorous
(``margins="rigorous"``, the model implements ``enclose``; ``"auto"`` picks it for such models with
<= 2 scales); with ``margins="estimated"`` it rests on the estimated drift margin, and
``guarantee["conditions"]["within_tick_drift"]`` says so. Otherwise the tick is recorded uncertified. With no admissible torque, the fallback is
the candidate (agent torque clipped, zero, each face's brake, the projection's last iterate) with the
smallest rigorous upper bound of the worst-case violation.

**Braking authority a_b.** Default: *estimated* at construction (:meth:`GeneralSampledFilter._estimate_braking`):
kappa times the smallest, over sampled states of the position set (with speeds up to what the barrier
allows) and every position face, of the rigorous worst-case deceleration of that face's brake torque
minus its (estimated) drift margin. It is a sampled estimate, not a certified lower bound over the region, and it
treats faces one at a time; so ``guarantee["certified_config"]`` is False and recursive feasibility
(an admissible torque exists at every tick from the initial set) is *not proven*: it is measured
(bench safety: uncertified ticks). What is proven, tick by tick: a certified tick keeps the state in the
safe set until the next tick for every s in the box (assumptions: the plant follows the model under
zero-order hold; D_i PSD and s >= 0; the enclosures are rigorous).

**Compiled.** The per-tick math is in :mod:`.kernels` (numba, ``SAFE_ENERGY_GYM_JIT=0``: the same functions
as plain Python): the tick terms come from the model (one ``tick_terms`` call where the model has it, else its
protocol functions), then with ``margins="estimated"`` one compiled call per scale partition
(:func:`.kernels.estimated_solve`) and, on an infeasible tick, one for the fallback; the rigorous margins keep
their fixed-point loops in Python around the model's ``enclose`` (compiled rung math). The decisions equal
those of the numpy code this replaced on a recorded fixture (tests/cbf/test_general_decisions_fixture.py).

Identification (``identify``, default on where the model has ``potential_basis``): the energy balance of
each tick narrows the scale box (:meth:`GeneralSampledFilter._identify`); off, the box is never narrowed.
"""

from __future__ import annotations

import math

import numpy as np

from ..._validate import check_count, check_flag, check_real
from ...errors import InvalidParameterError
from ..base import SafetyFilter
from ..constraints import JointLimits, JointVelocityLimits, PositionLimits, VelocityLimit
from ..spec import SafetySpec
from . import kernels as _k
from .bernstein import BernsteinGrid, ScalePartition
from .margins import capped_tick_margins, estimated_enclosure, tick_margins, tick_margins_estimated

POS, VEL = 0, 1
_NO_ROWS = np.zeros(0, dtype=np.int64)


class FaceData:
    """Per-face data of one tick (:func:`.kernels.face_data`): normals ``C`` (F, n), ``c0`` (F,), the largest
    admissible worst-case functional ``a_star`` (F,), ``h`` (F,) (h_s), ``axes`` (F,) (task axis or -1).
    ``data[i]`` is the tuple (c (n,), c0, A*, h_s, task axis or None)."""

    __slots__ = ("C", "a_star", "axes", "c0", "h")

    def __init__(self, C, c0, a_star, h, axes) -> None:
        self.C, self.c0, self.a_star, self.h, self.axes = C, c0, a_star, h, axes

    def __len__(self) -> int:
        return self.C.shape[0]

    def __getitem__(self, i: int):
        k = int(self.axes[i])
        return self.C[i], float(self.c0[i]), float(self.a_star[i]), float(self.h[i]), (k if k >= 0 else None)

    def __iter__(self):
        return (self[i] for i in range(len(self)))


def _entries(cols, sg, c0, thr, K: int):
    """Row entries of the projection as arrays: columns (E,) int, signs (E,), c0 (E,), thresholds (E, K)."""
    E = len(cols)
    return (np.asarray(cols, dtype=np.int64).reshape(E), np.asarray(sg, dtype=float).reshape(E),
            np.asarray(c0, dtype=float).reshape(E), np.asarray(thr, dtype=float).reshape(E, K))


def _concat(a, b):
    return tuple(np.concatenate([x, y]) for x, y in zip(a, b, strict=True))


def _check(value, name: str, lo: float, hi: float, lo_open: bool = True) -> float:
    """A setting of the filter as a finite float in (lo, hi] (or [lo, hi]), else InvalidParameterError."""
    return check_real(value, f"GeneralSampledFilter.{name}", lo, hi, lo_open=lo_open)


class GeneralSampledFilter(SafetyFilter):
    """Sampled-data filter for any model of the protocol (see the module docstring).

    backend: "closed-form" or "osqp" (accepted for the common interface; both use the exact dual
    active-set projection of :mod:`.qpn`, so no OSQP fallback is ever counted).
    margins: "auto" (default: "rigorous" for a model with ``enclose`` and at most 2 scales, e.g. the arm;
    else "estimated"), "rigorous" ((M3)-(M5) from ``model.enclose``; measured on the 3-link chain: 30-60x
    slower and more uncertified ticks than "estimated", its enclosures are too loose there) or "estimated".
    identify: energy-based identification (needs ``model.potential_basis``); energy_tol: its assumed
    per-tick relative energy error of the plant.

    a_b (m/s^2 or rad/s^2 toward each position face; None: estimated at construction), kappa in (0, 1]:
    share of the estimated braking authority used; lam in (0, 1], h_smooth (> 0): the decay rate of (S3);
    eps_d, eps_v (>= 0): margins to the limits; lam_v in (0, 1]: velocity approach rate; splits (>= 1):
    sub-boxes per scale for the Bernstein rows (None: 2 for p <= 3, else 1); brake_samples (>= 8):
    states sampled for the a_b estimate; seed: of that sampling.
    """

    formulation = "sampled"
    #: acceleration caps of the rigorous margins (M4): rounds, growth over the seed's own |qdd_j| bound, the
    #: floor (share of the sub-box's largest seed bound) added to every cap, and the factor per round
    cap_exponents = (0, -1, 1, -2, -3, -4)
    cap_growth = 2.0
    cap_floor = 0.05
    cap_shrink = 4.0
    #: enclosure rungs tried for the whole-torque-box margins (M3) before the capped ones
    box_margin_levels = 3

    def __init__(self, spec: SafetySpec, backend: str = "closed-form", a_b: float | None = None,
                 kappa: float = 0.8, lam: float = 0.05, h_smooth: float = 0.02, eps_d: float = 1e-4,
                 eps_v: float = 1e-4, lam_v: float = 0.2, splits: int | None = None, brake_samples: int = 48,
                 seed: int = 0, margins: str = "auto", kd: float = 0.5, identify: bool = True,
                 energy_tol: float = 1e-6) -> None:
        super().__init__(spec, backend)
        from ...models.protocol import REQUIRED, check_model

        if not all(hasattr(spec.model, a) for a in REQUIRED):
            check_model(spec.model)  # raises, naming what is missing
        self.kappa = _check(kappa, "kappa", 0.0, 1.0)
        self.lam = _check(lam, "lam", 0.0, 1.0)
        self.h_smooth = _check(h_smooth, "h_smooth", 0.0, math.inf)
        self.eps_d = _check(eps_d, "eps_d", 0.0, math.inf, lo_open=False)
        self.eps_v = _check(eps_v, "eps_v", 0.0, math.inf, lo_open=False)
        self.lam_v = _check(lam_v, "lam_v", 0.0, 1.0)
        if margins not in ("auto", "rigorous", "estimated"):
            raise InvalidParameterError(
                f"GeneralSampledFilter.margins: got {margins!r}; expected 'auto', 'rigorous' or 'estimated'.")
        self.margins_setting = margins
        if margins == "auto":  # measured choice (README / issue 10 note): rigorous where it is fast and feasible
            margins = "rigorous" if callable(getattr(spec.model, "enclose", None)) and int(spec.model.n_params) <= 2 \
                else "estimated"
        self.margins = margins
        self.kd = _check(kd, "kd", 0.0, math.inf)
        self.energy_tol = _check(energy_tol, "energy_tol", 0.0, 1.0, lo_open=False)
        self.identify = check_flag(identify, "GeneralSampledFilter.identify") and callable(getattr(spec.model, "potential_basis", None))
        model = spec.model
        self.model = model
        self.p = int(model.n_params)
        box = spec.scale_box
        self.s_lo0 = np.array([b[0] for b in box])
        self.s_hi0 = np.array([b[1] for b in box])
        self.s_lo, self.s_hi = self.s_lo0.copy(), self.s_hi0.copy()
        self.s_nom = np.sqrt(self.s_lo * self.s_hi)
        self.dt = spec.tick_dt
        self.U = np.array(spec.u_max, dtype=float)
        self.u_norm = float(np.linalg.norm(self.U))
        if splits is None:
            splits = 4 if self.p <= 2 else (2 if self.p == 3 else 1)
        splits = check_count(splits, "GeneralSampledFilter.splits", 1, 8)
        self.splits = int(splits)
        brake_samples = check_count(brake_samples, "GeneralSampledFilter.brake_samples", 8, 100000)
        seed = check_count(seed, "GeneralSampledFilter.seed", 0, 2**63 - 1)
        self.rigorous = callable(getattr(model, "enclose", None))
        arrays = getattr(model, "enclose_arrays", None)  # the bundled models' compiled enclosure, as 14 arrays
        self._enclose = (arrays if callable(arrays) else model.enclose) if self.rigorous else (
            lambda a, b, c, d: estimated_enclosure(model, a, b, c, d))
        self.psd = bool(getattr(model, "psd_basis", False))
        tick_terms = getattr(model, "tick_terms", None)
        self._tick_terms = tick_terms if callable(tick_terms) else None
        self.grid = BernsteinGrid(self.p, int(model.n))
        self._set_box(self.s_lo0, self.s_hi0)
        self._faces_from_spec(spec)
        self._box_rows = np.vstack([np.eye(self.n), -np.eye(self.n)])
        self._box_rhs = np.concatenate([self.U, self.U])
        self.infeasible = 0
        self.margin_failures = 0
        self.psd_checked = self._check_psd(seed)
        if a_b is None:
            self.a_b, self.brake_report = self._estimate_braking(brake_samples, seed)
            self.a_b_source = "estimated"
        else:
            self.a_b = _check(a_b, "a_b", 0.0, math.inf)
            self.brake_report = {}
            self.a_b_source = "given"
        self.guarantee = self._guarantee()
        self.reset()
        hook = getattr(self, "_check_guarantee_config", None)
        if callable(hook):
            hook()

    # ------------------------------------------------------------------ identification
    def reset(self) -> None:
        """Forget the episode: the scale box back to the declared one."""
        super().reset()
        self._set_box(self.s_lo0, self.s_hi0)
        self._prev = None
        self.identified_ticks = 0

    def discard_tick(self) -> None:
        """The last tick is not described by the model (e.g. a contact, reported by the MuJoCo hook): keep
        it out of the identification (the next tick does not use it as the start of an energy balance)."""
        self._prev = None

    def _set_box(self, lo, hi) -> None:
        self.s_lo, self.s_hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
        self.s_nom = np.sqrt(self.s_lo * self.s_hi)
        self.part = ScalePartition(self.s_lo, self.s_hi, self.splits)
        self.part_fine = None  # built on the first infeasible tick
        self._box_vertices = np.array([[self.s_hi[i] if (v >> i) & 1 else self.s_lo[i] for i in range(self.p)]
                                       for v in range(2 ** self.p)])

    @property
    def scale_box(self) -> tuple[tuple[float, float], ...]:
        """The identified scale box (always contains the true scales, see :meth:`_identify`)."""
        return tuple(zip(self.s_lo.tolist(), self.s_hi.tolist(), strict=True))

    def _energies(self, q, dq, D0, Ds, b0):
        """(T0 + V0, [T_i + V_i], |b0|): kinetic plus potential energy per unit scale (J) at (q, dq)
        (:func:`.kernels.energies`)."""
        V0, Vs = self.model.potential_basis(q)
        e0, a = _k.energies(dq, D0, Ds, float(V0), np.asarray(Vs, dtype=float))
        return e0, a, float(np.abs(b0).max())

    def _identify(self, q1, dq1, E1) -> None:
        """Energy balance over the last tick (notes, section 4): with the torque u held (zero-order hold),
        int qd^T u dt = u^T (q1 - q0) exactly, so by Property 1

            sum_i s_i [T_i + V_i]_0^1 = u^T (q1 - q0) - [T0 + V0]_0^1,

        one linear equation in s from the two measured states. Used only when the known bias b0 vanishes at
        both ends (no unmodelled work from b0; e.g. no viscous damping while moving) and no joint turns more
        than 0.02 rad in the tick (a plant integrated at the tick rate is accurate to ~1e-8 below that). The slab
        |a^T s - r| <= tol (|u^T dq| + sum_i s_hi_i |a_i| + |[T0 + V0]|) + 1e-9 J (tol = ``energy_tol``, the
        assumed per-tick energy error of the plant's integration and measurement) is intersected with the
        box by interval propagation (each s_i's range from the others'); the box only shrinks and always
        contains the truth under that assumption. An empty intersection (the measurement left the model)
        leaves the box unchanged."""
        q0, dq0, u, E0 = self._prev
        e00, a0, b0m = E0
        e01, a1, b1m = E1
        if b0m > 1e-12 or b1m > 1e-12:
            return
        if max(float(np.abs(dq0).max()), float(np.abs(dq1).max())) * self.dt > 0.02:
            return  # over 0.02 rad per tick a plant simulated at this rate departs from the energy balance
        status, lo, hi = _k.identify_box(a1 - a0, float(u @ (q1 - q0)), e01 - e00, self.s_lo, self.s_hi,
                                         self.energy_tol)
        if status == 3:  # narrowed (status 0: too little information, 1: empty, 2: no real narrowing)
            self.identified_ticks += 1
            self._set_box(lo, hi)

    # ------------------------------------------------------------------ setup
    def _faces_from_spec(self, spec: SafetySpec) -> None:
        """faces: (kind POS/VEL, task axis k or None, joint j or None, sigma, bound)."""
        faces = []
        cons = list(spec.constraints)
        if spec.workspace is not None and spec.workspace not in cons:
            cons.append(spec.workspace)
        for c in cons:
            if isinstance(c, PositionLimits):
                for k in range(c.dim):
                    faces.append((POS, k, None, 1.0, c.upper[k]))
                    faces.append((POS, k, None, -1.0, c.lower[k]))
            elif isinstance(c, JointLimits):
                for j in range(c.dim):
                    if math.isfinite(c.upper[j]):
                        faces.append((POS, None, j, 1.0, c.upper[j]))
                    if math.isfinite(c.lower[j]):
                        faces.append((POS, None, j, -1.0, c.lower[j]))
            elif isinstance(c, VelocityLimit):
                faces.append((VEL, int(c.axis), None, 1.0, float(c.v_max)))
            elif isinstance(c, JointVelocityLimits):
                for j, v in enumerate(c.per_joint(self.n)):
                    if math.isfinite(v):
                        faces.append((VEL, None, j, 1.0, v))
                        faces.append((VEL, None, j, -1.0, v))
        self.faces = faces
        self._f_kind = np.array([f[0] for f in faces], dtype=np.int64)
        self._f_axis = np.array([-1 if f[1] is None else f[1] for f in faces], dtype=np.int64)
        self._f_joint = np.array([-1 if f[2] is None else f[2] for f in faces], dtype=np.int64)
        self._f_sig = np.array([f[3] for f in faces], dtype=float)
        self._f_bound = np.array([f[4] for f in faces], dtype=float)
        # spans of the position faces (for the braking estimate's speeds)
        spans = {}
        for c in cons:
            if isinstance(c, PositionLimits):
                for k in range(c.dim):
                    spans[("t", k)] = c.upper[k] - c.lower[k]
            elif isinstance(c, JointLimits):
                for j in range(c.dim):
                    spans[("j", j)] = c.upper[j] - c.lower[j]
        self._spans = spans
        self._cons = cons

    def _check_psd(self, seed: int) -> bool:
        """D_i >= 0 (needed by the margins): structural if the model says so, else checked on 64 random
        configurations (an estimate)."""
        if self.psd:
            return True
        rng = np.random.default_rng(seed + 17)
        for _ in range(64):
            q = rng.uniform(-math.pi, math.pi, self.n)
            _, Ds = self.model.inertia_basis(q)
            if any(np.linalg.eigvalsh(0.5 * (np.asarray(D) + np.asarray(D).T))[0] < -1e-12 for D in Ds):
                return False
        return True

    # ------------------------------------------------------------------ per-tick terms
    def _terms(self, q: np.ndarray, dq: np.ndarray):
        """(D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), p (m,), J (m, n), jd (m,)) at (q, dq): one call of
        the model's ``tick_terms`` where it has one, else its protocol functions one by one."""
        m = self.model
        if self._tick_terms is not None:
            D0, Ds, b0, bs, p, J, jd = self._tick_terms(q, dq)
        else:
            D0, Ds = m.inertia_basis(q)
            b0, bs = m.bias_basis(q, dq)
            p = m.task_point(q)
            J = m.task_jacobian(q)
            jd = m.task_jdot_qdot(q, dq)
        f = np.ascontiguousarray
        return (f(D0, dtype=float), f(Ds, dtype=float), f(b0, dtype=float), f(bs, dtype=float), f(p, dtype=float),
                f(J, dtype=float), f(jd, dtype=float))

    def _face_data(self, q, dq, p, J, jd, a_b: float) -> FaceData:
        """Per face: c (n,), c0, A* (the largest admissible worst-case L over the tick), h_s, task axis
        (:func:`.kernels.face_data`; ``data[i]`` gives face i's tuple)."""
        C, c0, a_star, h = _k.face_data(np.asarray(q, dtype=float), np.asarray(dq, dtype=float),
                                        np.asarray(p, dtype=float).reshape(-1), np.asarray(J, dtype=float).reshape(-1, self.n),
                                        np.asarray(jd, dtype=float).reshape(-1), self._f_kind, self._f_axis,
                                        self._f_joint, self._f_sig, self._f_bound, self.dt, float(a_b), self.eps_d,
                                        self.eps_v, self.lam, self.h_smooth, self.lam_v)
        return FaceData(C, c0, a_star, h, self._f_axis)

    def _fine_splits(self) -> int:
        return 2 * self.splits if self.p <= 2 else self.splits + 1

    def _margins(self, qa, dqa, terms, part, estimated: bool = False):
        D0, Ds = terms[0], terms[1]
        if estimated or self.margins == "estimated":
            return tick_margins_estimated(terms, part.lo, part.hi, part.mu0(D0, Ds), self.u_norm)
        # few rungs: where the whole torque box's fixed point does not close quickly, the capped margins do better
        return tick_margins(qa, dqa, terms, part.lo, part.hi, part.mu0(D0, Ds), self.u_norm, self.dt, self._enclose,
                            max_levels=self.box_margin_levels)

    def _active(self, data: FaceData, marg, speed: float, estimated: bool = False):
        """Faces that may bind, as row entries (columns, signs +1, c0, thresholds thr_B per sub-box (E, K)),
        and whether every sub-box's margins converged. A face cannot bind if for every sub-box the bound
        |c| |qdd(x0)| + |c0| of |L| is below its threshold thr_B, the per sub-box threshold on
        max_s L(u, s; x0) so that L stays <= A* over the tick:

        ``margins="rigorous"``: thr_B = A* - e_B with e_B of (M3) (whole torque box) or (M5) (torques whose
        rows cap |qdd(x0)|_2 per sub-box, ``marg.cap``) (:mod:`.margins`).
        ``margins="estimated"`` (:func:`.kernels.estimated_thresholds`): the change of L over the tick is
        *assumed* to be at most kappa_B |L(x0)| + e0_B, with kappa_B = kd dtheta_B, dtheta_B = |qd| dt +
        abar_B dt^2 / 2 (the angle, rad, moved in the tick) and e0_B = kappa_B (|c0| + |c| g_B), g_B = max over
        the sub-box's vertices of |b(x0, s)| / lambda_min(D(x0, s)); then L(x0) <= (A* - e0_B) / (1 + kappa_B)
        (A* >= e0_B) or (A* - e0_B) / (1 - kappa_B) (otherwise) suffices (kappa_B < 1). Relative to L at the
        same scales, so light and heavy corners of a sub-box are not mixed up."""
        ok = bool(marg.ok.all())
        K = marg.ok.shape[0]
        if estimated or self.margins == "estimated":
            thr, act = _k.estimated_thresholds(data.C, data.c0, data.a_star, marg.ok, marg.abar, marg.gbias, speed,
                                               self.dt, self.kd)
            cols = np.flatnonzero(act)
            return _entries(cols, np.ones(cols.size), data.c0[cols], thr[cols], K), ok
        thr, act = marg.thresholds(data.C, data.c0, data.a_star, data.axes)
        cols = np.flatnonzero(act)
        return _entries(cols, np.ones(cols.size), data.c0[cols], thr[cols], K), ok

    def _coefficients(self, x0_terms, data: FaceData, part, cols=None):
        """Bernstein data (B2) on every sub-box of ``part`` of the det-scaled conditions of the columns
        ``cols`` (default all): a face f < F, or the joint acceleration qdd_j for column F + j (c = e_j, for the
        caps of (M4)): (BA (R, n, E), Ba (R, E), Bd (R,), sub-box of each row (R,), min det on the grid,
        position of each column in BA (F + n,), -1 if not computed) (:func:`.kernels.face_coefficients_packed`)."""
        D0, Ds, b0, bs = x0_terms
        n = self.n
        F = len(data)
        if cols is None:
            C = np.hstack([data.C.T, np.eye(n)])
            pos = np.arange(F + n)
        else:
            cols = np.asarray(cols, dtype=np.int64)
            C = np.zeros((n, cols.size))
            for i, col in enumerate(cols.tolist()):
                if col < F:
                    C[:, i] = data.C[col]
                else:
                    C[col - F, i] = 1.0
            pos = np.full(F + n, -1, dtype=np.int64)
            pos[cols] = np.arange(cols.size)
        BA, Ba, Bd, det_min = _k.face_coefficients_packed(self.grid.nodes, self.grid.M, D0, Ds, b0, bs, C,
                                                          part.lo, part.hi)
        return BA, Ba, Bd, self.grid.sub_index(part.lo.shape[0]), det_min, pos

    def _project(self, ur, coeffs, ent):
        """Projection of u_ref onto the rows (B2) of the entries ``ent`` and the torque box: (feasible, u)
        (:func:`.kernels.project_rows`; u None where no finite torque came out)."""
        BA, Ba, Bd, sub, _, pos = coeffs
        cols, sg, c0, thr = ent
        status, u = _k.project_rows(ur, BA, Ba, Bd, sub, pos[cols], sg, c0, thr, self.U)
        return status == 1, (u if status >= 0 else None)

    def _accel_caps(self, coeffs, u, K: int) -> np.ndarray:
        """Rigorous upper bound per sub-box and joint of |qdd_j(x0, u, s)| over the sub-box (K, n), rad/s^2,
        from the Bernstein coefficients of the columns e_j (inf where some det coefficient is <= 0)."""
        BA, Ba, Bd, sub, _, pos = coeffs
        F = pos.shape[0] - self.n
        cj = pos[F:]
        num = np.einsum("rnj,n->rj", BA[:, :, cj], np.asarray(u, dtype=float)) - Ba[:, cj]  # (R, n)
        out = np.full((K, self.n), np.inf)
        if np.any(Bd <= 0.0):
            return out
        val = np.abs(num) / Bd[:, None]
        m = np.zeros((K, self.n))
        np.maximum.at(m, sub, val)
        return m * (1.0 + 1e-9) + 1e-12

    def _capped(self, ur, qa, dqa, terms, data, part, coeffs, caps):
        """One attempt with per-sub-box, per-joint caps (K, n) on |qdd_j(x0)| (rad/s^2): margins (M4)-(M5),
        face rows with thresholds A* - e_B, cap rows; returns (feasible, u, entries)."""
        with np.errstate(over="ignore", invalid="ignore"):  # huge caps: inf bounds, not ok (never certified)
            marg = capped_tick_margins(qa, dqa, terms, part.lo, part.hi, caps, self.dt, self._enclose)
        if not marg.ok.all():
            return False, None, None
        active, _ = self._active(data, marg, float(np.linalg.norm(dqa)))
        F = len(data)
        K = caps.shape[0]
        # the cap rows always: the margins and the skipped faces ("cannot bind") rely on them
        cap_cols = np.repeat(F + np.arange(self.n), 2)
        cap_sg = np.tile([1.0, -1.0], self.n)
        cap_thr = np.repeat(caps.T, 2, axis=0)
        ent = _concat(active, _entries(cap_cols, cap_sg, np.zeros(2 * self.n), cap_thr, K))
        feasible, u = self._project(ur, coeffs, ent)
        return feasible, u, ent

    def _solve(self, ur, qa, dqa, terms, data, part):
        """(status, u, coeffs, entries): status 'free' (no face can bind), 'ok' or 'infeasible'.

        ``margins="estimated"``: one projection with the estimated margins (coefficients of the faces that may
        bind only). ``margins="rigorous"``: (1) the whole-torque-box margins (M3): free, or a projection; (2)
        otherwise the acceleration-capped margins (M4)-(M5) with caps from a seed torque (the projection with
        the estimated margins, then each attempt's result), per sub-box 2x the seed's own |qdd_j| bound plus
        a floor; every certified torque satisfies rows proven for its own caps."""
        D0, Ds, b0, bs = terms[:4]
        speed = float(np.linalg.norm(dqa))
        if self.margins == "estimated":  # one compiled call (:func:`.kernels.estimated_solve`)
            code, u, valid, fail, BA, Ba, Bd, det_min, cols, thr = _k.estimated_solve(
                ur, speed, D0, Ds, b0, bs, data.C, data.c0, data.a_star, part.lo, part.hi, part.vertices,
                part.vertex_index, self.grid.nodes, self.grid.M, self.grid.sub_index(part.K), self.U, self.u_norm,
                self.dt, self.kd)
            self.margin_failures += fail
            if code != _k.INFEASIBLE:  # the coefficients and entries serve only the fallback
                return ("free" if code == _k.FREE else "ok"), u, None, None
            ent = (cols, np.ones(cols.size), data.c0[cols], thr)
            pos = np.full(len(data) + self.n, -1, dtype=np.int64)
            pos[cols] = np.arange(cols.size)
            coeffs = (BA, Ba, Bd, self.grid.sub_index(part.K), det_min, pos)
            return "infeasible", (u if valid else None), coeffs, ent
        marg = self._margins(qa, dqa, terms, part)
        active, ok = self._active(data, marg, speed)
        if not active[0].size and ok:
            return "free", None, None, active
        rigorous = self.margins == "rigorous"
        coeffs = self._coefficients((D0, Ds, b0, bs), data, part, None if rigorous else active[0])
        if coeffs[4] <= 0.0:
            self.margin_failures += 1
            return "infeasible", None, coeffs, active
        u = None
        if ok:
            feasible, u = self._project(ur, coeffs, active)
            if feasible:
                return "ok", u, coeffs, active
        if not rigorous:
            self.margin_failures += not ok
            return "infeasible", u, coeffs, active
        # (2) capped margins, seeded by the estimated-margin projection
        m_est = self._margins(qa, dqa, terms, part, estimated=True)
        act_est, ok_est = self._active(data, m_est, speed, estimated=True)
        seed = np.minimum(np.maximum(ur, -self.U), self.U)
        if act_est[0].size and ok_est:
            _f, u_est = self._project(ur, coeffs, act_est)
            if u_est is not None:
                seed = np.minimum(np.maximum(u_est, -self.U), self.U)
        K = part.lo.shape[0]
        last = active
        base = self._accel_caps(coeffs, seed, K)
        if np.all(np.isfinite(base)):
            # floor: what braking at a_b needs along the weakest face normal (and a share of the largest)
            cmin = min([float(np.linalg.norm(c)) for c in data.C] + [1.0])
            floor = 2.0 * self.a_b / max(cmin, 1e-3)  # rad/s^2: enough to brake at a_b along the weakest normal
            caps0 = self.cap_growth * base + self.cap_floor * base.max(axis=1, keepdims=True)
            for e in self.cap_exponents:
                # rounds: the seed's caps, then /4, x4, /16, /64, /256 (the best cap is not monotone), never
                # below the floor
                caps = np.maximum(caps0 * self.cap_shrink ** e, floor)
                feasible, u2, ent = self._capped(ur, qa, dqa, terms, data, part, coeffs, caps)
                if ent is not None:
                    last = ent
                if feasible:
                    return "ok", u2, coeffs, ent
        self.margin_failures += 1
        return "infeasible", u, coeffs, last

    # ------------------------------------------------------------------ the filter
    def filter_tick(self, q, dq, u_ref) -> tuple[float, ...]:
        qa = np.asarray(q, dtype=float)
        dqa = np.asarray(dq, dtype=float)
        ur = np.asarray(u_ref, dtype=float)
        U = self.U
        u_clip = np.minimum(np.maximum(ur, -U), U)
        D0, Ds, b0, bs, p, J, jd = self._terms(qa, dqa)
        E = None
        if self.identify:
            E = self._energies(qa, dqa, D0, Ds, b0)
            if self._prev is not None:
                self._identify(qa, dqa, E)
        self._tick_state = (qa, dqa, E)
        terms = (D0, Ds, b0, bs, J, jd)
        data = self._face_data(qa, dqa, p, J, jd, self.a_b)
        in_set = bool(np.all(data.h >= 0.0))
        status, u, coeffs, active = self._solve(ur, qa, dqa, terms, data, self.part)
        if status == "infeasible":
            # refine the scale box once (k -> 2k pieces per scale) and try again
            if self.part_fine is None:
                self.part_fine = ScalePartition(self.s_lo, self.s_hi, self._fine_splits())
            status2, u2, coeffs2, active2 = self._solve(ur, qa, dqa, terms, data, self.part_fine)
            if status2 != "infeasible" or (coeffs2 is not None and coeffs is None):
                status, u, coeffs, active = status2, u2, coeffs2, active2
        if status == "free":
            return self._finish(u_ref, u_clip, in_set, dqa)
        if status == "ok":
            return self._finish(u_ref, u, in_set, dqa)
        self.infeasible += 1
        u = self._fallback(u_clip, u if u is not None else u_clip, (D0, Ds, b0, bs), active, coeffs, data)
        return self._finish(u_ref, u, False, dqa)

    def _finish(self, u_ref, u, certified: bool, dq) -> tuple[float, ...]:
        out = tuple(u.tolist()) if isinstance(u, np.ndarray) else tuple(float(v) for v in u)
        rec = self._record(u_ref, out, bool(certified), False, dq) if _RECORD_TAKES_DQ else \
            self._record(u_ref, out, bool(certified), False)
        final = rec if rec is not None else out
        if self.identify:
            qa, dqa, E = self._tick_state
            self._prev = (qa, dqa, np.asarray(final, dtype=float), E)
        return final

    def _brake_scales(self) -> np.ndarray:
        """The nominal scales and every vertex of the scale box (1 + 2^p, p): where the brakes are taken."""
        return np.vstack([self.s_nom[None, :], self._box_vertices])

    def _brakes(self, x0_terms, c) -> list:
        """Brake candidates for a face c: -u_max sign(D(s)^-1 c) at the nominal scales and at every vertex of
        the scale box (each minimises c^T D(s)^-1 u over the torque box at that s), and the largest torque
        of the box along -c (:func:`.kernels.brake_candidates`)."""
        return list(_k.brake_candidates(x0_terms[0], x0_terms[1], self._brake_scales(), np.asarray(c, dtype=float),
                                        self.U))

    def _robust_brake(self, coeffs, col: int, c0: float, thr):
        """argmin over the torque box of the Bernstein bound of max_s L(u, s) - thr_B for the face of column
        ``col``: the LP min t s.t. BA_k u - Bd_k t <= Ba_k + (thr_k - c0) Bd_k (all rows k), solved by OSQP
        (an estimate's helper: the returned torque is then checked with the rigorous bound)."""
        import osqp
        from scipy import sparse

        BA, Ba, Bd, sub, _, pos = coeffs
        j = int(pos[col])
        A_rows = np.hstack([BA[:, :, j], -Bd[:, None]])
        ub = Ba[:, j] + (thr[sub] - c0) * Bd
        n = self.n
        A = sparse.csc_matrix(np.vstack([A_rows, np.hstack([np.eye(n), np.zeros((n, 1))])]))
        lo = np.concatenate([np.full(A_rows.shape[0], -np.inf), -self.U])
        hi = np.concatenate([ub, self.U])
        scale = float(np.abs(Bd).max()) or 1.0
        P = sparse.csc_matrix(np.diag([1e-9] * n + [1e-9]))
        qv = np.zeros(n + 1)
        qv[-1] = scale
        solver = osqp.OSQP()
        solver.setup(P, qv, A, lo, hi, verbose=False, eps_abs=1e-7, eps_rel=1e-7, max_iter=20000, polish=True)
        res = solver.solve()
        if res.x is None or not np.all(np.isfinite(res.x[:n])):
            return None
        return np.clip(res.x[:n], -self.U, self.U)

    def _violation(self, u, coeffs, ent) -> float:
        """Rigorous upper bound (from the Bernstein coefficients, :func:`.kernels.violation`) of the
        worst-case violation max over entries and scales of sign L_col(u, s) - threshold (acceleration units)."""
        if coeffs is None:
            return math.inf
        BA, Ba, Bd, sub, _, pos = coeffs
        cols, sg, c0, thr = ent
        return _k.violation(BA, Ba, Bd, sub, pos[cols], sg, c0, thr, np.asarray(u, dtype=float))

    def _fallback(self, u_clip, u_last, x0_terms, ent, coeffs, data) -> np.ndarray:
        """No admissible torque: the candidate (agent torque clipped, zero, the projection's last iterate,
        each face's brake) with the smallest bound of the worst-case violation of the faces (caps ignored)
        (:func:`.kernels.fallback_torque`)."""
        F = len(data)
        keep = ent[0] < F
        cols, sg, c0, thr = (x[keep] for x in ent)
        if coeffs is None:
            return u_clip
        BA, Ba, Bd, sub, _, pos = coeffs
        return _k.fallback_torque(u_clip, np.asarray(u_last, dtype=float), x0_terms[0], x0_terms[1],
                                  self._brake_scales(), data.C[cols], self.U, BA, Ba, Bd, sub, pos[cols], sg, c0, thr)

    # ------------------------------------------------------------------ braking authority (estimate)
    def _sample_state(self, rng, speed_cap: float | None):
        n = self.n
        lo = np.full(n, -math.pi)
        hi = np.full(n, math.pi)
        for c in self._cons:
            if isinstance(c, JointLimits):
                lo = np.maximum(lo, np.where(np.isfinite(c.lower), c.lower, -math.pi))
                hi = np.minimum(hi, np.where(np.isfinite(c.upper), c.upper, math.pi))
        for _ in range(400):
            q = rng.uniform(lo, hi)
            pt = np.asarray(self.model.task_point(q), dtype=float)
            if all(not isinstance(c, PositionLimits) or all(a < x < b for a, x, b in zip(c.lower, pt, c.upper, strict=True))
                   for c in self._cons):
                break
        else:
            return None
        if speed_cap is None:
            return q, np.zeros(n)
        d = rng.normal(size=n)
        d /= np.linalg.norm(d)
        J = np.asarray(self.model.task_jacobian(q), dtype=float)
        gain = max(float(np.linalg.norm(J @ d)), 1.0)  # task speed per unit joint speed (>= joint speed)
        return q, d * rng.uniform(0.0, 1.0) * speed_cap / gain

    def _estimate_braking(self, samples: int, seed: int):
        """a_b = kappa x the smallest positive value, over sampled states of the position set (round 1 at rest,
        round 2 with speeds up to sqrt(2 a_b span)), of the worst-case brake deceleration (minus the margin) of
        the worst position face: rigorous per sampled state and face (Bernstein bound of the best brake found),
        *estimated* over the region (a sample; faces one at a time). States with no braking authority at all
        (no a_b helps there) are excluded and their share reported with the overall minimum."""
        rng = np.random.default_rng(seed)
        pos = [i for i, f in enumerate(self.faces) if f[0] == POS]
        vel = [i for i, f in enumerate(self.faces) if f[0] == VEL]
        report = {"samples": 0, "min_deceleration": math.inf, "velocity_margin": math.inf,
                  "no_braking_share": 0.0}
        span = max(self._spans.values()) if self._spans else 1.0
        a_cur = None
        per_state: list[float] = []
        for rnd in range(2):
            cap = None if rnd == 0 else math.sqrt(2.0 * a_cur * span)
            for _ in range(samples // 2):
                st = self._sample_state(rng, cap)
                if st is None:
                    continue
                q, dq = st
                D0, Ds, b0, bs, p, J, jd = self._terms(q, dq)
                terms = (D0, Ds, b0, bs, J, jd)
                marg = self._margins(q, dq, terms, self.part, estimated=True)
                data = self._face_data(q, dq, p, J, jd, 1.0)
                coeffs = self._coefficients((D0, Ds, b0, bs), data, self.part)
                report["samples"] += 1
                if not marg.ok.all():
                    per_state.append(-math.inf)
                    continue
                speed = float(np.linalg.norm(dq))
                worst_here = math.inf
                # worst-case L of each face's brake over the tick (+ margin) = the violation of A* = 0
                thr_all, _ = _k.estimated_thresholds(data.C, data.c0, np.zeros(len(data)), marg.ok, marg.abar,
                                                     marg.gbias, speed, self.dt, self.kd)
                K = thr_all.shape[1]
                for i in pos + vel:
                    c, c0, _, _, _ = data[i]
                    thr = thr_all[i]
                    face = _entries([i], [1.0], [c0], thr, K)
                    best = min(self._violation(u, coeffs, face) for u in self._brakes((D0, Ds), c))
                    if best > -1.0:  # the simple brakes do not decelerate well: the best robust torque (LP)
                        u_lp = self._robust_brake(coeffs, i, c0, thr)
                        if u_lp is not None:
                            best = min(best, self._violation(u_lp, coeffs, face))
                    decel = -best
                    if i in pos:
                        worst_here = min(worst_here, decel)
                    else:
                        report["velocity_margin"] = min(report["velocity_margin"], decel)
                if pos:
                    per_state.append(worst_here)
            if not pos:
                a_cur = 1.0
                break
            arr = np.array(per_state)
            report["min_deceleration"] = float(arr.min()) if arr.size else math.inf
            report["no_braking_share"] = float(np.mean(arr <= 0.0)) if arr.size else 0.0
            good = arr[arr > 0.0]
            a_cur = self.kappa * float(good.min()) if good.size else 0.0
            if not a_cur > 0.0:
                break
        a_b = a_cur if (a_cur is not None and a_cur > 0.0) else 1e-3
        report["a_b"] = a_b
        return a_b, report

    # ------------------------------------------------------------------ guarantee
    def _guarantee(self) -> dict:
        rep = self.brake_report
        pos = any(f[0] == POS for f in self.faces)
        vel = any(f[0] == VEL for f in self.faces)
        conds = {
            "worst_case_over_scales": {
                "holds": True,
                "why": "Bernstein rows of the det-scaled face condition on every sub-box of the scale box "
                       f"({self.splits}^{self.p} sub-boxes, refined to {self._fine_splits()}^{self.p} when infeasible, degree {self.n} per scale): a sufficient, rigorous "
                       "condition, exact at the box corners, never sampled (float64 rounding covered by a "
                       "relative 1e-9 tightening, not interval-verified)",
            },
            "inertia_basis_psd": {
                "holds": bool(self.psd_checked),
                "why": ("declared structurally by the model (psd_basis)" if self.psd else
                        "checked numerically on 64 random configurations (an estimate)")
                if self.psd_checked else "some D_i has a negative eigenvalue: the margins' bound lambda_min(D) is invalid",
            },
            "within_tick_drift": {
                "holds": self.rigorous and self.margins == "rigorous",
                "why": (f"margins='auto' chose '{self.margins}'; " if self.margins_setting == "auto" else "") + ("derived from the model's interval enclosures over the tick's reachable state box: (M1)-(M3) "
                        "for the whole torque box, else (M4')-(M5) relative to the chosen torque's own acceleration "
                        "(per-sub-box, per-joint caps on |qdd(x0)| imposed as Bernstein rows; the reachable box and "
                        "the change of every face functional bounded from the caps with a diagonally scaled inertia; "
                        "checked by fine-step simulation in tests/cbf/test_general_drift_bound.py)"
                        if self.rigorous else
                        "margins='rigorous' but the model has no enclose(): the enclosure is ESTIMATED from the "
                        "functions at 2n+1 points of the reachable box (radius doubled)")
                if self.margins == "rigorous" else
                (f"ESTIMATED (margins='estimated'): L is assumed to change within a tick by at most "
                 f"kd dtheta |L| + kd dtheta (|c0| + |c| |b|/lambda) with kd = {self.kd} and dtheta the angle "
                 "moved; margins='rigorous' proves it (M3)-(M5) for models with enclose()"),
            },
            "identification": {"holds": True, "why": (
                "energy balance over each tick (exact under zero-order hold for the conservative part, notes "
                f"section 4), slab widened by energy_tol = {self.energy_tol:g} relative (assumed bound on the "
                "plant's per-tick energy error) and used only where the known bias b0 vanishes: contains the "
                "truth under that assumption") if self.identify else
                "none: the scale box is never narrowed (trivially contains the truth)"},
            "braking_authority": {
                "holds": False,
                "why": (f"a_b = {self.a_b:.4g} {self.a_b_source}: " + (
                    f"kappa = {self.kappa} x the smallest positive worst-case brake deceleration (minus margin) of "
                    f"the worst position face over {rep.get('samples', 0)} sampled states (overall min "
                    f"{rep.get('min_deceleration', math.nan):.4g}, share of sampled states with none: "
                    f"{rep.get('no_braking_share', math.nan):.2f}); a sampled estimate, not a certified lower "
                    "bound over the region the barrier allows" if self.a_b_source == "estimated" else
                    "chosen by the caller, not checked")) if pos else "no position face: not needed",
            },
            "velocity_braking": {
                "holds": False,
                "why": (f"sampled estimate of the velocity faces' brake margin: {rep.get('velocity_margin', math.nan):.4g} "
                        "(> 0 needed); not proven") if vel else "no velocity face: not needed",
            },
            "recursive_feasibility": {
                "holds": False,
                "why": "not proven: faces are braked one at a time in the a_b estimate (several faces active at "
                       "once, e.g. a box corner or joint limit + task face, are not covered) and braking one face "
                       "is not shown to respect the opposite one; measured instead (bench safety: uncertified ticks)",
            },
        }
        if not vel:
            conds["velocity_braking"]["holds"] = True
        if not pos:
            conds["braking_authority"]["holds"] = True
        certified = all(c["holds"] for c in conds.values())
        failing = [k for k, c in conds.items() if not c["holds"]]
        return {
            "certified_config": certified,
            "reason": "all conditions proven" if certified else "not proven: " + ", ".join(failing),
            "conditions": conds,
            "per_tick_certificate": "a certified tick starts in the safe set (h_s >= 0 for every face) and its torque "
                                    "keeps every face's one-tick condition for every scale in the (identified) box, "
                                    "given the within-tick margin (proven only with margins='rigorous')",
            "a_b": self.a_b,
            "tick_dt": self.dt,
            "u_max": tuple(self.U.tolist()),
            "scale_box": tuple(zip(self.s_lo.tolist(), self.s_hi.tolist(), strict=True)),
            "initial_set": "position faces: v toward the face <= sqrt(2 a_b (d - eps_d)); velocity faces: "
                           "v <= v_max - eps_v",
            "assumptions": "plant = the model under zero-order hold; D_i PSD, scales > 0; enclosures rigorous",
        }


def _record_takes_dq() -> bool:
    import inspect

    try:
        return "dq" in inspect.signature(SafetyFilter._record).parameters
    except (TypeError, ValueError):  # pragma: no cover
        return False


_RECORD_TAKES_DQ = _record_takes_dq()

__all__ = ["GeneralSampledFilter"]
