"""Closed-loop simulations behind ``safe-energy-gym reproduce`` (the paper's Figs. 2-4).

Every run is one robot, one constraint, one controller, one true mass and one kind of feedback:

- ``feedback = 0``: **continuous** feedback, the setting of the paper's guarantee (Theorems 1-3): the
  controller is re-evaluated inside an adaptive stiff ODE solver (scipy ``LSODA`` by default, ``Radau``/``BDF`` selectable, tight
  rtol/atol, a ``max_step``); the run stops at the first h <= 0 (located on the dense output).
- ``feedback = f > 0``: **sampled** feedback at f Hz: the controller is evaluated once per period and
  its torque held (zero-order hold); the plant is integrated with RK4 at ``phys_dt`` (or the period if
  shorter) inside the hold; h is checked after every RK4 step.

Controllers (all from :mod:`safe_energy_gym.cbf`, never given the true mass):

- ``paper-law``: the pendulum laws printed after (63) (position) and after (65) (velocity), verbatim, with
  Table II's c_u, c_l, c (min-norm laws: no reference torque).
- ``paper-rows``: :class:`~safe_energy_gym.cbf.PaperFilter` with Table II's constants (rows (22)-(24) for the
  position limit, the filter form of (65) for the velocity limit) projecting the pendulum's reference
  torque ``u_ref`` (a PD pushing toward a target beyond the limit).
- ``clf-only``: the arm's (MFQP) (53) with the task-space CLF (71), p = 1000, and no CBF row.
- ``paper-mfqp``: the arm's (MFQP) (53)-(58) with the CLF (71) and the CBF rows (22)-(24) of the box (67)
  (Table III position column) or the velocity row (74) with (VC)'s gamma (Table III velocity column),
  solved exactly by :func:`~safe_energy_gym.cbf.solve_mfqp`.
- ``sampled``: the default sampled-data formulation (:func:`~safe_energy_gym.cbf.SampledDataFilter`, told
  the period, the envs' actuator limit and the mass range 0.1-10 kg) filtering ``u_ref`` (pendulum: the
  same PD as ``paper-rows``; arm: the ``clf-only`` torque). Sampled feedback only (it is a per-tick filter).

The paper's formulations run unclipped (the paper has no actuator limit); their peak torque is reported
against the envs' limit. The barrier of the paper's formulations is undefined for h <= 0, so their runs
stop at the first violation; ``clf-only`` and ``sampled`` runs continue.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..cbf import (
    PaperFilter,
    PositionLimits,
    SafetySpec,
    SampledDataFilter,
    VelocityLimit,
    arm_velocity_halfspace,
    clf_row,
    composed_h,
    pendulum_position_law_paper,
    pendulum_velocity_law_paper,
    position_rows,
    position_s_max,
    solve_mfqp,
)
from ..envs.arm_reach import ArmReachEnv, ik
from ..envs.pendulum import PendulumEnv
from ..models import PAPER_ARM_POSITION, PAPER_ARM_VELOCITY, PAPER_PENDULUM, Pendulum, TwoLinkArm

# ------------------------------------------------------------------------------------------------ setup


@dataclass(frozen=True)
class Setup:
    """Every parameter of the reproduction. Tables II/III where the paper gives one; otherwise OUR choice
    (marked ``chosen`` in :meth:`describe`), fixed for all masses, feedback modes and formulations."""

    masses: tuple[float, ...] = (0.1, 1.0, 10.0)
    rates_hz: tuple[int, ...] = (10000, 1000, 50)
    # -- pendulum (Table II) --
    pend_c_l: float = PAPER_PENDULUM.c_l
    pend_c_u: float = PAPER_PENDULUM.c_u
    pend_c: float = 100.0
    pend_v_d: float = PendulumEnv.VELOCITY_LIMIT
    pend_theta_max: float = PendulumEnv.THETA_LIMIT
    pend_u_max: float = PendulumEnv.DEFAULT_U_MAX[0]
    # chosen: initial state, duration, reference torque of the filters
    pend_x0: tuple[float, float] = (0.3, 0.0)
    pend_duration: float = 2.0
    pend_ref_target: float = 2.0
    pend_ref_kp: float = 20.0
    pend_ref_kd: float = 2.0
    # -- arm (Table III) --
    arm_p: float = 1000.0
    arm_pos_c: float = 1e4
    arm_vel_c: float = 1e8
    arm_vel_gamma: float = 0.9
    arm_v_d: float = ArmReachEnv.VELOCITY_LIMIT
    arm_box_lower: tuple[float, float] = ArmReachEnv.BOX_LOWER
    arm_box_upper: tuple[float, float] = ArmReachEnv.BOX_UPPER
    arm_u_max: tuple[float, float] = ArmReachEnv.DEFAULT_U_MAX
    arm_nominal: tuple[float, float] = ArmReachEnv.NOMINAL_MASSES
    # chosen: CLF gains of (71)/(48), start, targets, durations
    arm_kp: float = 2000.0
    arm_kd: float = 100.0
    arm_k0: float = 5.0
    arm_pos_start: tuple[float, float] = (0.0, 1.2)
    arm_pos_targets: tuple[tuple[float, float], ...] = ((-0.6, 1.2), (0.0, 1.8), (0.6, 1.2), (0.0, 0.6))
    arm_pos_duration: float = 2.0  # per target, as in the paper
    arm_vel_start: tuple[float, float] = (-0.3, 1.2)
    arm_vel_targets: tuple[tuple[float, float], ...] = ((0.3, 1.2), (-0.3, 1.2))
    arm_vel_duration: float = 2.0  # per target
    # -- numerics (chosen) --
    ode_method: str = "LSODA"
    ode_rtol: float = 1e-8
    ode_atol: float = 1e-10
    ode_max_step: float = 1e-3
    phys_dt: float = 1e-4
    wall_cap_s: float = 120.0
    speed_guard: float = 1e4  # rad/s: a run whose joint speed exceeds this is stopped as diverged
    quick: bool = False

    def describe(self, figure: str) -> dict:
        """The parameters stated in a figure's table header: {name: (value, source)}."""
        num = {
            "continuous feedback": (f"scipy {self.ode_method}, rtol {self.ode_rtol:g}, atol {self.ode_atol:g}, "
                                    f"max_step {self.ode_max_step:g} s, stop at h <= 0, wall cap "
                                    f"{self.wall_cap_s:g} s per run", "chosen"),
            "sampled feedback": (f"zero-order hold at {', '.join(f'{r:g} Hz' for r in self.rates_hz)}; plant RK4 "
                                 f"at min(period, {self.phys_dt:g} s); h checked after every RK4 step", "chosen"),
            "masses (kg)": (", ".join(f"{m:g}" for m in self.masses), "Table II/III" if not self.quick
                            else "quick mode: one mass"),
            "divergence guard": (f"stop when a joint speed exceeds {self.speed_guard:g} rad/s", "chosen"),
        }
        if figure == "fig2":
            d = {
                "model": ("pendulum (59), L = 1 m, g = 9.81 m/s^2, theta from upright", "paper"),
                "position limit": (f"h = (pi/2)^2 - theta^2 (|theta| <= {self.pend_theta_max:.4g})", "paper VI-A"),
                "velocity limit": (f"h = v_d - theta_dot, v_d = {self.pend_v_d:g} rad/s", "Table II"),
                "c_l, c_u, c": (f"{self.pend_c_l:g}, {self.pend_c_u:g}, {self.pend_c:g}", "Table II"),
                "initial state (theta, theta_dot)": (f"({self.pend_x0[0]:g} rad, {self.pend_x0[1]:g} rad/s)",
                                                     "chosen"),
                "duration": (f"{self.pend_duration:g} s", "chosen"),
                "u_ref (paper-rows, sampled)": (
                    f"PD toward theta* = {self.pend_ref_target:g} rad (beyond the limit): "
                    f"{self.pend_ref_kp:g} (theta* - theta) - {self.pend_ref_kd:g} theta_dot N m", "chosen"),
                "actuator limit (sampled filter; reported for all)": (f"{self.pend_u_max:g} N m", "env"),
            }
        else:
            d = {
                "model": ("2-link arm (66)-(68), l = 1 m, point masses m1 = m2 = m at elbow and tip", "paper/env"),
                "CLF (71)": (f"K_p = {self.arm_kp:g} N/m, K_d = {self.arm_kd:g} N s/m, alpha(e) = "
                             f"{self.arm_k0:g}/(1+|e|) 1/s (48)", "chosen"),
                "MFQP penalty p": (f"{self.arm_p:g}", "Table III"),
                "actuator limit (sampled filter; reported for all)": (
                    f"{self.arm_u_max[0]:g}, {self.arm_u_max[1]:g} N m", "env"),
            }
            if figure == "fig3":
                d.update({
                    "box (67)": (f"x in [{self.arm_box_lower[0]:g}, {self.arm_box_upper[0]:g}] m, y in "
                                 f"[{self.arm_box_lower[1]:g}, {self.arm_box_upper[1]:g}] m (h = h1 h2)", "env"),
                    "c_l, c_u, c": (f"{PAPER_ARM_POSITION.c_l:g}, {PAPER_ARM_POSITION.c_u:g}, {self.arm_pos_c:g}",
                                    "Table III position"),
                    "start (rest)": (f"{self.arm_pos_start}", "chosen"),
                    "targets, in order": (f"{list(self.arm_pos_targets)} (0.2 m beyond each face)", "chosen"),
                    "time per target": (f"{self.arm_pos_duration:g} s", "paper" if not self.quick else "quick"),
                })
            else:
                d.update({
                    "velocity limit (72)": (f"x_e_dot <= v_d = {self.arm_v_d:g} m/s", "Table III"),
                    "c_l, c_u, c, gamma": (f"{PAPER_ARM_VELOCITY.c_l:g}, {PAPER_ARM_VELOCITY.c_u:g}, "
                                           f"{self.arm_vel_c:g}, {self.arm_vel_gamma:g}", "Table III velocity"),
                    "D-hat (74)": (f"nominal masses {self.arm_nominal} kg", "env"),
                    "sampled filter workspace": (f"the box {self.arm_box_lower}-{self.arm_box_upper}", "env"),
                    "start (rest)": (f"{self.arm_vel_start}", "chosen"),
                    "targets, in order": (f"{list(self.arm_vel_targets)} (left to right and back)", "chosen"),
                    "time per target": (f"{self.arm_vel_duration:g} s", "chosen"),
                })
        d.update(num)
        return {k: {"value": v, "source": s} for k, (v, s) in d.items()}


def quick_setup() -> Setup:
    """``--quick``: one mass (1 kg), shortened durations (a smoke test, not the paper's figures)."""
    return Setup(masses=(1.0,), pend_duration=1.0, arm_pos_duration=0.2, arm_vel_duration=0.15,
                 wall_cap_s=20.0, quick=True)


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run. feedback: 0 = continuous, else the zero-order-hold rate in Hz."""

    figure: str  # "fig2" | "fig3" | "fig4"
    constraint: str  # "position" | "velocity"
    controller: str  # "paper-law" | "paper-rows" | "clf-only" | "paper-mfqp" | "sampled"
    feedback: int
    mass: float

    @property
    def system(self) -> str:
        return "pendulum" if self.figure == "fig2" else "arm"

    @property
    def label(self) -> str:
        fb = "continuous" if self.feedback == 0 else f"{self.feedback:g} Hz"
        return f"{self.figure} {self.constraint} {self.controller} {fb} m={self.mass:g}"


def build_runs(setup: Setup, figures=("fig2", "fig3", "fig4")) -> list[RunSpec]:
    """The run list: every figure x constraint x controller x feedback x mass."""
    runs = []
    for m in setup.masses:
        if "fig2" in figures:
            for cons in ("position", "velocity"):
                for ctl in ("paper-law", "paper-rows"):
                    for fb in (0, *setup.rates_hz):
                        runs.append(RunSpec("fig2", cons, ctl, fb, m))
                for fb in setup.rates_hz:
                    runs.append(RunSpec("fig2", cons, "sampled", fb, m))
        for fig, cons in (("fig3", "position"), ("fig4", "velocity")):
            if fig not in figures:
                continue
            runs.append(RunSpec(fig, cons, "clf-only", 0, m))
            for fb in (0, *setup.rates_hz):
                runs.append(RunSpec(fig, cons, "paper-mfqp", fb, m))
            for fb in setup.rates_hz:
                runs.append(RunSpec(fig, cons, "sampled", fb, m))
    return runs


# ------------------------------------------------------------------------------------------------ systems


class _Outside(Exception):
    """The paper's barrier is undefined at this state (h <= 0)."""


class _WallCap(Exception):
    """The run exceeded its wall-clock cap."""


@dataclass
class _System:
    """What a simulation needs: state size, plant, controller, constraint value, tracking error."""

    n: int
    x0: tuple[float, ...]
    segments: list  # [(t0, t1, target)]
    acc: object  # acc(x, u) -> tuple of n joint accelerations (the TRUE plant)
    control: object  # control(x, target) -> tuple of n torques (may raise _Outside)
    h: object  # h(x) -> (h for the table/plot, h for the violation event: <= 0 means outside)
    err: object  # err(x, target) -> tracking error (m) or nan
    u_max: tuple[float, ...]
    stop_on_violation: bool
    stateful: bool = False
    filter: object = None


def _pendulum_system(run: RunSpec, setup: Setup) -> _System:
    model = Pendulum()
    m = run.mass
    gl = model.g / model.length
    tmax = setup.pend_theta_max

    def acc(x, u):
        return (u[0] / m + gl * math.sin(x[0]),)

    if run.constraint == "position":
        def h(x):
            v = tmax * tmax - x[0] * x[0]
            return v, v
        cons = PositionLimits((-tmax,), (tmax,))
    else:
        v_d = setup.pend_v_d

        def h(x):
            v = v_d - x[1]
            return v, v
        cons = VelocityLimit(v_d)

    kp, kd, th_ref = setup.pend_ref_kp, setup.pend_ref_kd, setup.pend_ref_target

    def u_ref(x):
        return kp * (th_ref - x[0]) - kd * x[1]

    flt = None
    stateful = False
    c_l, c_u, c = setup.pend_c_l, setup.pend_c_u, setup.pend_c
    if run.controller == "paper-law":
        if run.constraint == "position":
            def control(x, target):
                if tmax * tmax - x[0] * x[0] <= 0.0:
                    raise _Outside
                return (pendulum_position_law_paper(x[0], x[1], c_u, c, tmax),)
        else:
            def control(x, target):
                if setup.pend_v_d - x[1] <= 0.0:
                    raise _Outside
                return (pendulum_velocity_law_paper(x[1], setup.pend_v_d, c_l, c_u, c),)
    else:
        tick = 1.0 / run.feedback if run.feedback else 1e-3
        spec = SafetySpec(model=model, constraint=cons, mass_range=(0.1, 10.0), tick_dt=tick,
                          u_max=(setup.pend_u_max,), nominal_masses=(1.0,))
        if run.controller == "paper-rows":
            flt = PaperFilter(spec, bounds=PAPER_PENDULUM, c=c)

            def control(x, target):
                if h(x)[1] <= 0.0:
                    raise _Outside
                return flt.filter_tick((x[0],), (x[1],), (u_ref(x),))
        else:  # sampled
            flt = SampledDataFilter(spec)
            stateful = True

            def control(x, target):
                return flt.filter_tick((x[0],), (x[1],), (u_ref(x),))

    return _System(
        n=1, x0=tuple(setup.pend_x0), segments=[(0.0, setup.pend_duration, None)], acc=acc, control=control,
        h=h, err=lambda x, target: math.nan, u_max=(setup.pend_u_max,),
        stop_on_violation=run.controller != "sampled", stateful=stateful, filter=flt,
    )


def _arm_kin(lv, q1, q2, w1, w2):
    """p = (x_e, y_e) of (66), J of (68) (row-major tuple), p_dot = J qdot."""
    a = q1 - q2
    ca, sa, c2, s2 = math.cos(a), math.sin(a), math.cos(q2), math.sin(q2)
    p = (lv * (s2 + sa), lv * (c2 - ca))
    J = ((lv * ca, lv * (c2 - ca)), (lv * sa, lv * (-s2 - sa)))
    dp = (J[0][0] * w1 + J[0][1] * w2, J[1][0] * w1 + J[1][1] * w2)
    return p, J, dp


def _arm_system(run: RunSpec, setup: Setup) -> _System:
    model = TwoLinkArm()
    lv = model.length
    m1 = m2 = run.mass
    box = PositionLimits(setup.arm_box_lower, setup.arm_box_upper)
    position = run.constraint == "position"
    if position:
        start, targets, dur = setup.arm_pos_start, setup.arm_pos_targets, setup.arm_pos_duration
    else:
        start, targets, dur = setup.arm_vel_start, setup.arm_vel_targets, setup.arm_vel_duration
    q0 = ik(start, lv)
    segments = [(i * dur, (i + 1) * dur, tuple(t)) for i, t in enumerate(targets)]
    v_d = setup.arm_v_d
    l2 = lv * lv
    n1, n2 = setup.arm_nominal

    def acc(x, u):
        return model.acceleration_scalar(x[0], x[1], x[2], x[3], u[0], u[1], m1, m2)

    def h(x):
        p, _J, dp = _arm_kin(lv, x[0], x[1], x[2], x[3])
        if position:
            h1, h2 = box.axis_values(p)
            prod = h1 * h2
            signed = prod if (h1 > 0.0 and h2 > 0.0) else -abs(prod)
            return signed, min(h1, h2)
        v = v_d - dp[0]
        return v, v

    def err(x, target):
        p, _, _ = _arm_kin(lv, x[0], x[1], x[2], x[3])
        return math.hypot(p[0] - target[0], p[1] - target[1])

    kp, kd, k0, pen = setup.arm_kp, setup.arm_kd, setup.arm_k0, setup.arm_p
    pos_b, vel_b = PAPER_ARM_POSITION, PAPER_ARM_VELOCITY
    c_pos, c_vel, gam = setup.arm_pos_c, setup.arm_vel_c, setup.arm_vel_gamma

    def mfqp(x, target, cbf: bool):
        """(MFQP) (53)-(58) with the CLF (71); the CBF rows (22)-(24) of (67), or (74), when ``cbf``."""
        q1, q2, w1, w2 = x
        p, J, dp = _arm_kin(lv, q1, q2, w1, w2)
        det = J[0][0] * J[1][1] - J[0][1] * J[1][0]
        jinv_t = ((J[1][1] / det, -J[1][0] / det), (-J[0][1] / det, J[0][0] / det))
        e = (p[0] - target[0], p[1] - target[1])
        psi0, psi1 = clf_row(e, dp, kp, kd, k0, jinv_t)
        a, s_max = (0.0, 0.0), 0.0
        if cbf and position:
            hh, gq, factors = composed_h(box, p, J)
            if factors[0] <= 0.0 or factors[1] <= 0.0:
                raise _Outside
            dq_sq = w1 * w1 + w2 * w2
            if dq_sq > 0.0:
                lfh = gq[0] * w1 + gq[1] * w2
                psi00, k01, k11 = position_rows(hh, lfh, dq_sq, pos_b, c_pos)
                a, s_max = (w1, w2), position_s_max(psi00, k01, k11)
        elif cbf:
            hv = v_d - dp[0]
            if hv <= 0.0:
                raise _Outside
            cq = math.cos(q1)
            Dh = ((n2 * l2, n2 * l2 * (cq - 1.0)), (n2 * l2 * (cq - 1.0), n1 * l2 + n2 * l2 * (2.0 - 2.0 * cq)))
            a, s_max, _ = arm_velocity_halfspace(J, dp, hv, Dh, vel_b, c_vel, gam, 0)
        return solve_mfqp(psi0, psi1, a, s_max, pen).u

    flt = None
    stateful = False
    if run.controller == "clf-only":
        def control(x, target):
            return mfqp(x, target, False)
    elif run.controller == "paper-mfqp":
        def control(x, target):
            return mfqp(x, target, True)
    else:  # sampled, u_ref = the clf-only torque
        tick = 1.0 / run.feedback
        spec = SafetySpec(model=model, constraint=box if position else VelocityLimit(v_d, axis=0),
                          mass_range=(0.1, 10.0), tick_dt=tick, u_max=tuple(setup.arm_u_max),
                          nominal_masses=tuple(setup.arm_nominal), workspace=None if position else box)
        flt = SampledDataFilter(spec)
        stateful = True

        def control(x, target):
            return flt.filter_tick((x[0], x[1]), (x[2], x[3]), mfqp(x, target, False))

    return _System(
        n=2, x0=(q0[0], q0[1], 0.0, 0.0), segments=segments, acc=acc, control=control, h=h, err=err,
        u_max=tuple(setup.arm_u_max), stop_on_violation=run.controller == "paper-mfqp", stateful=stateful,
        filter=flt,
    )


def make_system(run: RunSpec, setup: Setup) -> _System:
    return _pendulum_system(run, setup) if run.system == "pendulum" else _arm_system(run, setup)


# ------------------------------------------------------------------------------------------------ integrators


@dataclass
class _Trace:
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)
    u: list = field(default_factory=list)
    h: list = field(default_factory=list)
    err: list = field(default_factory=list)


def _rk4(acc, x, u, dt, n):
    def f(y):
        a = acc(y, u)
        return tuple(y[n:]) + tuple(a)

    k1 = f(x)
    k2 = f(tuple(xi + 0.5 * dt * ki for xi, ki in zip(x, k1)))
    k3 = f(tuple(xi + 0.5 * dt * ki for xi, ki in zip(x, k2)))
    k4 = f(tuple(xi + dt * ki for xi, ki in zip(x, k3)))
    return tuple(xi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4))


def _finite(x, guard, n):
    return all(math.isfinite(v) for v in x) and all(abs(v) <= guard for v in x[n:])


def simulate_zoh(sys: _System, rate: float, setup: Setup) -> tuple[_Trace, dict]:
    """Sampled feedback: control evaluated every 1/rate s and held; RK4 inside the hold."""
    hold = 1.0 / rate
    nsub = max(1, int(round(hold / setup.phys_dt)))
    dts = hold / nsub
    n = sys.n
    x = tuple(sys.x0)
    tr = _Trace()
    info = {"status": "ok", "t_violation": None, "violation": False}
    t = 0.0
    start = time.perf_counter()
    if sys.h(x)[1] <= 0.0:
        info.update(status="started outside", violation=True, t_violation=0.0)
        return tr, info
    for t0, t1, target in sys.segments:
        nticks = int(round((t1 - t0) * rate))
        for k in range(nticks):
            t = t0 + k * hold
            try:
                u = tuple(float(v) for v in sys.control(x, target))
            except _Outside:
                info["status"] = "outside (barrier undefined)"
                return tr, info
            h_min_hold = sys.h(x)[0]
            tr.t.append(t)
            tr.x.append(x)
            tr.u.append(u)
            tr.err.append(sys.err(x, target) if target is not None else math.nan)
            for j in range(nsub):
                x = _rk4(sys.acc, x, u, dts, n)
                if not _finite(x, setup.speed_guard, n):
                    tr.h.append(h_min_hold)
                    info["status"] = f"diverged at t = {t + (j + 1) * dts:.4g} s"
                    info["violation"] = info["violation"] or True
                    if info["t_violation"] is None:
                        info["t_violation"] = t + (j + 1) * dts
                    return tr, info
                hv, hev = sys.h(x)
                h_min_hold = min(h_min_hold, hv)
                if hev <= 0.0 and not info["violation"]:
                    info["violation"] = True
                    info["t_violation"] = t + (j + 1) * dts
                    if sys.stop_on_violation:
                        tr.h.append(h_min_hold)
                        tr.t.append(t + (j + 1) * dts)
                        tr.x.append(x)
                        tr.u.append(u)
                        tr.err.append(sys.err(x, target) if target is not None else math.nan)
                        tr.h.append(hv)
                        info["status"] = "stopped at h <= 0"
                        return tr, info
            tr.h.append(h_min_hold)
            if time.perf_counter() - start > setup.wall_cap_s:
                info["status"] = f"wall cap {setup.wall_cap_s:g} s reached at t = {t + hold:.4g} s"
                return tr, info
    target = sys.segments[-1][2]
    tr.t.append(sys.segments[-1][1])
    tr.x.append(x)
    tr.u.append(tr.u[-1] if tr.u else (0.0,) * n)
    tr.h.append(sys.h(x)[0])
    tr.err.append(sys.err(x, target) if target is not None else math.nan)
    return tr, info


def simulate_continuous(sys: _System, setup: Setup) -> tuple[_Trace, dict]:
    """Continuous feedback: the controller inside the RHS of an adaptive stiff solver (scipy stepper)."""
    from scipy import integrate
    from scipy.optimize import brentq

    solver_cls = {"Radau": integrate.Radau, "LSODA": integrate.LSODA, "BDF": integrate.BDF}[setup.ode_method]
    n = sys.n
    tr = _Trace()
    info = {"status": "ok", "t_violation": None, "violation": False, "nfev": 0}
    start = time.perf_counter()
    x = np.array(sys.x0, dtype=float)
    target = None

    def record(t, y, target):
        yt = tuple(float(v) for v in y)
        try:
            u = tuple(float(v) for v in sys.control(yt, target))
        except _Outside:
            u = (math.nan,) * n
        tr.t.append(float(t))
        tr.x.append(yt)
        tr.u.append(u)
        tr.h.append(sys.h(yt)[0])
        tr.err.append(sys.err(yt, target) if target is not None else math.nan)

    if sys.h(tuple(x))[1] <= 0.0:
        info.update(status="started outside", violation=True, t_violation=0.0)
        return tr, info
    for t0, t1, target in sys.segments:
        last_u = [None]

        def rhs(t, y, target=target, last_u=last_u):
            info["nfev"] += 1
            if info["nfev"] % 256 == 0 and time.perf_counter() - start > setup.wall_cap_s:
                raise _WallCap
            yt = tuple(float(v) for v in y)
            try:
                u = sys.control(yt, target)
                last_u[0] = u
            except _Outside:
                # trial point outside the safe set (inside a Newton iteration): reuse the last torque; an
                # accepted step that ends outside is caught below and ends the run
                u = last_u[0] if last_u[0] is not None else (0.0,) * n
            a = sys.acc(yt, u)
            return np.array(list(yt[n:]) + list(a))

        record(t0, x, target)
        solver = solver_cls(rhs, t0, x, t1, rtol=setup.ode_rtol, atol=setup.ode_atol,
                            max_step=setup.ode_max_step)
        while solver.status == "running":
            try:
                msg = solver.step()
            except _WallCap:
                info["status"] = f"wall cap {setup.wall_cap_s:g} s reached at t = {solver.t:.4g} s"
                return tr, info
            if solver.status == "failed":
                info["status"] = f"solver failed at t = {solver.t:.4g} s: {msg}"
                return tr, info
            y = solver.y
            if not _finite(tuple(y), setup.speed_guard, n):
                info.update(status=f"diverged at t = {solver.t:.4g} s", violation=True, t_violation=solver.t)
                return tr, info
            hev = sys.h(tuple(y))[1]
            if hev <= 0.0 and not info["violation"]:
                dense = solver.dense_output()
                ta, tb = solver.t_old, solver.t
                try:
                    tc = brentq(lambda s, dense=dense: sys.h(tuple(dense(s)))[1], ta, tb, xtol=1e-12)
                except ValueError:
                    tc = tb
                info.update(violation=True, t_violation=float(tc))
                if sys.stop_on_violation:
                    yc = dense(tc)
                    tr.t.append(float(tc))
                    tr.x.append(tuple(float(v) for v in yc))
                    tr.u.append(tr.u[-1] if tr.u else (math.nan,) * n)
                    tr.h.append(sys.h(tuple(yc))[0])
                    tr.err.append(sys.err(tuple(yc), target) if target is not None else math.nan)
                    info["status"] = "stopped at h <= 0 (event)"
                    return tr, info
            record(solver.t, y, target)
        x = np.array(solver.y, dtype=float)
    return tr, info


# ------------------------------------------------------------------------------------------------ one run


def _decimate(t, cols, n_max=600):
    """Keep <= ~2 n_max points per trace: per bin the samples at the min and max of the first column."""
    t = np.asarray(t)
    if len(t) <= 2 * n_max:
        return t, cols
    edges = np.linspace(0, len(t), n_max + 1).astype(int)
    keep = []
    key = np.asarray(cols[0])
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        seg = key[a:b]
        if np.all(np.isnan(seg)):
            keep.append(a)
            continue
        i, j = a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))
        keep.extend(sorted({i, j}))
    keep.append(len(t) - 1)
    keep = np.unique(np.asarray(keep))
    return t[keep], [np.asarray(c)[keep] for c in cols]


def execute(run: RunSpec, setup: Setup) -> dict:
    """Run one closed loop and return a picklable result: metrics and decimated traces for the plots."""
    t_wall = time.perf_counter()
    sys = make_system(run, setup)
    if run.feedback == 0:
        if sys.stateful:
            raise ValueError(f"{run.label}: a stateful per-tick filter cannot run under continuous feedback")
        tr, info = simulate_continuous(sys, setup)
    else:
        tr, info = simulate_zoh(sys, run.feedback, setup)
    wall = time.perf_counter() - t_wall
    u = np.asarray(tr.u, dtype=float).reshape(len(tr.u), sys.n) if tr.u else np.zeros((0, sys.n))
    h = np.asarray(tr.h, dtype=float)
    err = np.asarray(tr.err, dtype=float)
    t = np.asarray(tr.t, dtype=float)
    # peak torque over the applied torques (the last row of a ZOH trace repeats the last torque)
    peak = float(np.nanmax(np.abs(u))) if u.size and np.any(np.isfinite(u)) else math.nan
    h_finite = h[np.isfinite(h)]
    min_h = float(np.min(h_finite)) if h_finite.size else math.nan
    final_err = float(err[-1]) if err.size and math.isfinite(err[-1]) else None
    t_end = float(t[-1]) if t.size else 0.0
    u_inf = np.nanmax(np.abs(u), axis=1) if u.size else np.zeros(0)
    td, (hd, ed) = _decimate(t, [h, err])
    # a second decimation keyed on the torque keeps its spikes visible
    tdu, (udu,) = _decimate(t, [u_inf])
    duration = sys.segments[-1][1]
    metrics = {
        "figure": run.figure,
        "constraint": run.constraint,
        "controller": run.controller,
        "feedback": "continuous" if run.feedback == 0 else f"ZOH {run.feedback:g} Hz",
        "feedback_hz": run.feedback,
        "mass_kg": run.mass,
        "min_h": min_h,
        "peak_torque_Nm": peak,
        "exceeds_actuator_limit": bool(math.isfinite(peak) and peak > max(sys.u_max) * (1 + 1e-9)),
        "final_tracking_error_m": final_err,
        "violation": bool(info["violation"]),
        "t_violation_s": info["t_violation"],
        "simulated_s": t_end,
        "duration_s": duration,
        "status": info["status"],
        "wall_s": round(wall, 3),
    }
    # the filter's own bookkeeping: ticks it could not certify; the pendulum filter's check of its
    # recursive-feasibility conditions for (tick, actuator limit, mass range)
    flt = sys.filter
    metrics["uncertified_ticks"] = (getattr(flt, "total_uncertified", None)
                                    if flt is not None and run.feedback else None)
    guarantee = getattr(flt, "guarantee", None)
    metrics["filter_config_certified"] = (bool(guarantee.get("certified_config"))
                                          if isinstance(guarantee, dict) else None)
    if "nfev" in info:
        metrics["rhs_evals"] = info["nfev"]
    return {
        "run": asdict(run),
        "metrics": metrics,
        "trace": {"t": td.tolist(), "h": hd.tolist(), "err": ed.tolist(), "t_u": tdu.tolist(),
                  "u_inf": udu.tolist()},
    }


__all__ = ["Setup", "quick_setup", "RunSpec", "build_runs", "execute", "make_system", "simulate_zoh",
           "simulate_continuous"]
