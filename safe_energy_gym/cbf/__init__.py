"""Control barrier functions, CLFs, QP solvers and safety filters (pure math: numpy, math, osqp only).

Formulations (``make_filter``): "sampled" (the default: sampled-data energy barriers, safe under
zero-order-hold ticks with bounded torque), "paper" (:class:`PaperFilter`, the paper's model-free rows, continuous-time
guarantee) and "model-based" (:class:`ModelBasedFilter`, nominal-mass HOCBF baseline).
"""

from __future__ import annotations

import inspect

from ..errors import InvalidParameterError
from .base import FilterStats, SafetyFilter
from .baseline import ModelBasedFilter
from .clf import (
    MFQPSolution,
    clf_alpha,
    clf_row,
    mfqp_case_a,
    mfqp_case_c,
    mfqp_matrices,
    pd_clf_value,
    solve_mfqp,
)
from .constraints import JointLimits, JointVelocityLimits, PositionLimits, VelocityLimit
from .osqp_backend import OSQPProjector
from .paper_filter import PAPER_C, PaperFilter, default_bounds
from .position import (
    PositionRows,
    alpha3,
    composed_h,
    compute_position_rows,
    filter_position,
    position_barrier,
    position_barrier_dot,
    position_min_norm_law,
    position_rows,
    position_rows_batch,
    position_s_max,
    project_position,
    project_position_batch,
)
from .qp import QPSolution, max_row_violation, project_halfspace, solve_qp
from .sampled import GeneralSampledFilter, SampledDataFilter, sampled_filter_class
from .spec import SafetySpec
from .velocity import (
    arm_velocity_halfspace,
    compute_arm_velocity_halfspace,
    pendulum_position_law_paper,
    pendulum_velocity_barrier_paper,
    pendulum_velocity_law_paper,
    pendulum_velocity_torque_max,
    schur_complement,
    task_inertia,
    vc_min_norm_law,
    velocity_barrier,
    velocity_barrier_dot,
    velocity_barrier_dot_reduced,
    velocity_rows,
    velocity_s_max,
)

# ---- formulation registry ("sampled" first: the default formulation) -------------------------------
FORMULATIONS: dict[str, type[SafetyFilter]] = {
    "sampled": SampledDataFilter,
    "paper": PaperFilter,
    "model-based": ModelBasedFilter,
}


def make_filter(formulation: str, spec: SafetySpec, backend: str = "closed-form", **kw) -> SafetyFilter:
    """Build the filter registered under ``formulation`` (see :data:`FORMULATIONS`) for ``spec``.

    Extra keyword arguments go to the filter's constructor (e.g. ``bounds=``, ``c=``, ``gamma=``).
    """
    cls = check_settings(formulation, spec, kw)
    return cls(spec, backend=backend, **kw)


def check_settings(formulation: str, spec: SafetySpec, kw: dict) -> type:
    """The class registered under ``formulation``, after checking ``spec`` and that every name in ``kw`` is
    a setting of the filter it builds for ``spec`` (InvalidParameterError naming the accepted ones). Shared
    by :func:`make_filter` and :func:`~safe_energy_gym.cbf.batch.make_batch_filter`."""
    try:
        cls = FORMULATIONS[formulation]
    except (KeyError, TypeError):
        raise InvalidParameterError(
            f"formulation: got {formulation!r}; expected one of {sorted(FORMULATIONS)}."
        ) from None
    if not isinstance(spec, SafetySpec):
        raise InvalidParameterError(f"spec: got {type(spec).__name__}; expected a SafetySpec.")
    target = sampled_filter_class(spec) if cls is SampledDataFilter else cls
    accepted = [p for p in inspect.signature(target.__init__).parameters if p not in ("self", "spec", "backend")]
    unknown = sorted(set(kw) - set(accepted))
    if unknown:
        raise InvalidParameterError(
            f"{target.__name__} (formulation {formulation!r}): got unknown settings {unknown}; expected any of "
            f"{accepted}. Check the spelling, or pick the formulation that has them."
        )
    return cls


__all__ = [
    "FORMULATIONS",
    "PAPER_C",
    "FilterStats",
    "GeneralSampledFilter",
    "JointLimits",
    "JointVelocityLimits",
    "MFQPSolution",
    "ModelBasedFilter",
    "OSQPProjector",
    "PaperFilter",
    "PositionLimits",
    "PositionRows",
    "QPSolution",
    "SafetyFilter",
    "SafetySpec",
    "SampledDataFilter",
    "VelocityLimit",
    "alpha3",
    "arm_velocity_halfspace",
    "clf_alpha",
    "clf_row",
    "composed_h",
    "compute_arm_velocity_halfspace",
    "compute_position_rows",
    "default_bounds",
    "filter_position",
    "make_filter",
    "max_row_violation",
    "mfqp_case_a",
    "mfqp_case_c",
    "mfqp_matrices",
    "pd_clf_value",
    "pendulum_position_law_paper",
    "pendulum_velocity_barrier_paper",
    "pendulum_velocity_law_paper",
    "pendulum_velocity_torque_max",
    "position_barrier",
    "position_barrier_dot",
    "position_min_norm_law",
    "position_rows",
    "position_rows_batch",
    "position_s_max",
    "project_halfspace",
    "project_position",
    "project_position_batch",
    "schur_complement",
    "solve_mfqp",
    "solve_qp",
    "task_inertia",
    "vc_min_norm_law",
    "velocity_barrier",
    "velocity_barrier_dot",
    "velocity_barrier_dot_reduced",
    "velocity_rows",
    "velocity_s_max",
]
