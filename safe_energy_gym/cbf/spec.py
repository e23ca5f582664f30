"""What a safety filter is told about a robot: kinematics, constraint, inertia range, timing, limits.

Never the true masses (DESIGN.md section 2). Envs declare one as ``env.unwrapped.safety_spec``; for a
foreign robot build it by hand::

    SafetySpec(model, constraint, mass_range, tick_dt, u_max)

with ``model`` implementing the robot-model protocol (:mod:`safe_energy_gym.models.protocol`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import check_positive
from ..errors import InvalidParameterError
from .constraints import CONSTRAINT_TYPES, JointLimits, JointVelocityLimits, PositionLimits, VelocityLimit


def _n_params(model) -> int:
    for name in ("n_params", "n_masses"):
        v = getattr(model, name, None)
        if v is not None:
            return int(v)
    return 1


def _pair(value, name: str):
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        return None
    try:
        lo, hi = float(value[0]), float(value[1])
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise InvalidParameterError(
            f"{name}: got {value!r}; expected finite scales 0 < lo <= hi (kg for link masses), e.g. (0.1, 10.0)."
        )
    return lo, hi


def check_scale_box(mass_range, p: int) -> tuple[tuple[float, float], ...]:
    """One (lo, hi) pair for every scale, or p pairs (one per scale) -> p pairs; else InvalidParameterError."""
    fix = (f"pass one pair for every scale, e.g. (0.1, 10.0), or {p} pairs, one per scale, e.g. "
           f"{tuple((0.1, 10.0) for _ in range(min(p, 3)))}")
    one = None
    try:
        one = _pair(mass_range, "SafetySpec.mass_range")
    except InvalidParameterError:
        if not (hasattr(mass_range, "__len__") and all(hasattr(v, "__len__") for v in mass_range)):
            raise
    if one is not None and not all(hasattr(v, "__len__") for v in mass_range):
        return (one,) * p
    if isinstance(mass_range, (str, bytes)) or not hasattr(mass_range, "__len__"):
        raise InvalidParameterError(f"SafetySpec.mass_range: got {mass_range!r}; expected a (lo, hi) pair: {fix}.")
    pairs = []
    for i, v in enumerate(mass_range):
        pr = _pair(v, f"SafetySpec.mass_range[{i}]") if hasattr(v, "__len__") else None
        if pr is None:
            raise InvalidParameterError(
                f"SafetySpec.mass_range: got {mass_range!r} ({len(mass_range)} entries); expected one (lo, hi) pair "
                f"or {p} pairs (the model has n_params={p} scales): {fix}."
            )
        pairs.append(pr)
    if len(pairs) != p:
        raise InvalidParameterError(
            f"SafetySpec.mass_range: got {len(pairs)} pairs; expected 1 or {p} (the model has n_params={p} "
            f"scales): {fix}."
        )
    return tuple(pairs)


@dataclass(frozen=True)
class SafetySpec:
    """Everything the filter may know.

    model: a robot model implementing the protocol (:mod:`safe_energy_gym.models.protocol`): ``Pendulum``,
      ``TwoLinkArm``, ``PlanarChain`` or your own class; used exactly as given.
    constraint: :class:`PositionLimits` / :class:`VelocityLimit` on ``model.task_point``,
      :class:`JointLimits` / :class:`JointVelocityLimits` on the joints, or a tuple of several.
    mass_range: one (lo, hi) pair for every scale (kg for link masses), or one pair per scale
      (``n_params`` pairs). :attr:`scale_box` gives the per-scale box; ``mass_range`` keeps the hull pair.
    tick_dt: actuator period in s (torque held constant over a tick, zero-order hold).
    u_max: actuator limit per joint in N m (|u_i| <= u_max[i]).
    nominal_masses: rough nominal scales for D-hat of Corollary 2 and the model-based baseline; default:
      the geometric mean of each scale's range.
    workspace: optional :class:`PositionLimits` the robot is meant to stay in even when the constraint
      is a velocity limit (the sampled-data arm filter needs it: outside a well-conditioned workspace
      the end-effector velocity is not controllable by bounded torques).
    """

    model: object
    constraint: object
    mass_range: tuple = (0.1, 10.0)
    tick_dt: float = 1e-3
    u_max: tuple[float, ...] = (200.0,)
    nominal_masses: tuple[float, ...] | None = None
    workspace: PositionLimits | None = None

    def __post_init__(self) -> None:
        from ..models.protocol import REQUIRED, check_model

        model = self.model
        k = None
        if all(hasattr(model, a) for a in REQUIRED):
            n, p, k = check_model(model)
        else:
            n, p = int(getattr(model, "n", 0)), _n_params(model)
        box = check_scale_box(self.mass_range, p)
        object.__setattr__(self, "_scale_box", box)
        object.__setattr__(self, "mass_range", (min(b[0] for b in box), max(b[1] for b in box)))
        check_positive(self.tick_dt, "SafetySpec.tick_dt")
        try:
            u_max = tuple(float(v) for v in self.u_max)
        except (TypeError, ValueError):
            u_max = ()
        if len(u_max) != n or any(not math.isfinite(v) or v <= 0 for v in u_max):
            raise InvalidParameterError(
                f"SafetySpec.u_max: got {self.u_max!r}; expected {n} finite positive torques (N m), one per joint."
            )
        object.__setattr__(self, "u_max", u_max)
        if self.nominal_masses is None:
            nm = tuple(math.sqrt(lo * hi) for lo, hi in box)
        else:
            nm = tuple(check_positive(v, "SafetySpec.nominal_masses") for v in self.nominal_masses)
            if len(nm) != p:
                raise InvalidParameterError(
                    f"SafetySpec.nominal_masses: got {self.nominal_masses!r}; expected one mass per scale ({p}), "
                    "or leave it out (default: the geometric mean of each range)."
                )
        object.__setattr__(self, "nominal_masses", nm)
        cons = self.constraint if isinstance(self.constraint, tuple) else (self.constraint,)
        if not cons:
            raise InvalidParameterError("SafetySpec.constraint: got an empty tuple; expected at least one constraint.")
        for c in cons:
            if not isinstance(c, CONSTRAINT_TYPES):
                raise InvalidParameterError(
                    f"SafetySpec.constraint: got {type(c).__name__}; expected PositionLimits, VelocityLimit, "
                    "JointLimits, JointVelocityLimits or a tuple of them."
                )
            self._check_dims(c, n, k)
        if self.workspace is not None:
            self._check_dims(self.workspace, n, k)

    @staticmethod
    def _check_dims(c, n: int, k: int | None) -> None:
        if isinstance(c, PositionLimits) and k is not None and c.dim != k:
            raise InvalidParameterError(
                f"SafetySpec.constraint: got PositionLimits with {c.dim} axes; expected {k} (the model's task point "
                f"has {k} coordinates). Pass {k} lower and {k} upper bounds."
            )
        if isinstance(c, VelocityLimit) and k is not None and int(c.axis) >= k:
            raise InvalidParameterError(
                f"SafetySpec.constraint: got VelocityLimit(axis={c.axis}); expected an axis in 0..{k - 1} (the model's "
                f"task point has {k} coordinates). Pick one of those axes."
            )
        if isinstance(c, JointLimits) and c.dim != n:
            raise InvalidParameterError(
                f"SafetySpec.constraint: got JointLimits for {c.dim} joints; expected {n} (the model's n). Pass one "
                "(lower, upper) per joint (+-inf for an unlimited joint)."
            )
        if isinstance(c, JointVelocityLimits) and len(c.v_max) not in (1, n):
            raise InvalidParameterError(
                f"SafetySpec.constraint: got JointVelocityLimits with {len(c.v_max)} limits; expected 1 or {n}."
            )

    @property
    def n(self) -> int:
        return int(self.model.n)

    @property
    def n_params(self) -> int:
        return len(self._scale_box)

    @property
    def scale_box(self) -> tuple[tuple[float, float], ...]:
        """Per-scale (lo, hi) box, one pair per model scale (``model.n_params``)."""
        return self._scale_box

    @property
    def constraints(self) -> tuple:
        """The constraints as a tuple (a single constraint becomes a 1-tuple)."""
        return self.constraint if isinstance(self.constraint, tuple) else (self.constraint,)


__all__ = ["SafetySpec", "check_scale_box"]
