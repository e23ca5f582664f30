"""The robot-model protocol: what a safety filter may know about a robot (DESIGN.md section 2).

Dynamics with unknown inertial scales ``s`` (e.g. link masses, kg) in a box, affine in ``s``:

    D(q, s) qdd + b(q, qd, s) = u,   D = D0(q) + sum_i s_i D_i(q),   b = b0(q, qd) + sum_i s_i b_i(q, qd)

(the paper's (1) with the inertia split by scale; the paper's Property 1, D SPD and D_dot - 2C skew,
holds for every s in the box). Required (:class:`RobotModel`):

- ``n`` (joints), ``n_params`` (p, the number of unknown scales);
- ``inertia_basis(q) -> (D0, [D_1, ..., D_p])``, each (n, n), kg m^2 per unit scale; D0 the known part
  (armature, rotor inertia, bodies of known inertia). Each D_i must be positive semi-definite (the
  inertia of a physical body per unit scale) and D(q, s) positive definite for s in the box;
- ``bias_basis(q, dq) -> (b0, [b_1, ..., b_p])``, each (n,), N m per unit scale: Coriolis/centrifugal
  and gravity per scale; b0 the known part (viscous damping, known bodies);
- ``task_point(q)`` (k,), ``task_jacobian(q)`` (k, n), ``task_jdot_qdot(q, dq)`` (k,): the constrained
  task point p = phi(q), its Jacobian J = dp/dq and J_dot qdot (m, m/rad, m/s^2).

Optional:

- ``enclose(q_lo, q_hi, dq_lo, dq_hi) -> Enclosure`` (:class:`EnclosableModel`): rigorous interval
  enclosures of every function above over the state box (each (lo, hi) pair of numpy arrays of the
  function's shape). The sampled-data filter derives its within-tick drift margin from it; a model
  without it gets a margin *estimated* from finite differences and ``certified_config = False``.
  :mod:`.interval` helps write one;
- ``potential_basis(q) -> (V0, [V_1, ..., V_p])`` (J per unit scale) for energy-based identification;
- ``psd_basis`` (bool): True if the model proves D_i >= 0 structurally (e.g. D_i = J_i^T J_i);
- ``tick_terms(q, dq) -> (D0 (n, n), Ds (p, n, n), b0 (n,), bs (p, n), p (k,), J (k, n), jd (k,))``, all
  float64 arrays: the values of ``inertia_basis``, ``bias_basis``, ``task_point``, ``task_jacobian`` and
  ``task_jdot_qdot`` at (q, dq) in one call (the per-tick fast path; Ds and bs stack the per-scale terms).
  A filter uses it where present, the five methods otherwise; :func:`check_model` checks that the two agree.

The bundled ``Pendulum``, ``TwoLinkArm`` and ``PlanarChain`` implement all of it from compiled kernels
(:mod:`.kernels`, one copy of the math), and add ``energy_basis(q, dq) -> (e0, es (p,))`` (kinetic plus
potential energy per unit scale, J), ``enclose_arrays(q_lo, q_hi, dq_lo, dq_hi)`` (the enclosure as 14
arrays: each term of ``tick_terms`` as lo, hi), ``enclose_batch`` (B boxes at once), ``tick_terms_into`` /
``enclose_into`` (into a caller's flat buffers, layout :func:`.kernels.term_offsets`), ``term_dims`` and, for
compiled callers, ``kernel_kind`` / ``kernel_params`` for the entries of :mod:`.compiled`. A user's class is
used exactly as given: the filter calls its methods and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

Pair = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Enclosure:
    """Interval enclosures (lo, hi) over a state box: ``D0`` (n, n), ``D`` list of p (n, n), ``b0`` (n,),
    ``b`` list of p (n,), ``p`` (k,), ``J`` (k, n), ``jd`` (k,) (J_dot qdot)."""

    D0: Pair
    D: list[Pair]
    b0: Pair
    b: list[Pair]
    p: Pair
    J: Pair
    jd: Pair


@runtime_checkable
class RobotModel(Protocol):
    """The required part of the protocol (see the module docstring)."""

    n: int
    n_params: int

    def inertia_basis(self, q) -> tuple[np.ndarray, list[np.ndarray]]: ...

    def bias_basis(self, q, dq) -> tuple[np.ndarray, list[np.ndarray]]: ...

    def task_point(self, q) -> np.ndarray: ...

    def task_jacobian(self, q) -> np.ndarray: ...

    def task_jdot_qdot(self, q, dq) -> np.ndarray: ...


@runtime_checkable
class EnclosableModel(RobotModel, Protocol):
    """A :class:`RobotModel` with rigorous enclosures over a state box (needed for a proven margin)."""

    def enclose(self, q_lo, q_hi, dq_lo, dq_hi) -> Enclosure: ...


REQUIRED = ("n", "n_params", "inertia_basis", "bias_basis", "task_point", "task_jacobian", "task_jdot_qdot")


def check_model(model) -> tuple[int, int, int]:
    """Check that ``model`` implements :class:`RobotModel` with consistent shapes at q = 0, and, where it
    has the optional ``tick_terms(q, dq)``, that it returns the seven terms (D0 (n, n), Ds (p, n, n), b0 (n,),
    bs (p, n), p (k,), J (k, n), jd (k,)) with the five methods' values at q = 0 and at one other state.

    Returns (n, p, k): joints, scales, task-point dimension. Raises InvalidParameterError naming what is
    missing, mis-shaped or inconsistent and what was expected.
    """
    from ..errors import InvalidParameterError

    missing = [name for name in REQUIRED if not hasattr(model, name)]
    if missing:
        raise InvalidParameterError(
            f"model: got {type(model).__name__} without {missing}; expected the robot-model protocol "
            "(safe_energy_gym.models.protocol.RobotModel: n, n_params, inertia_basis(q) -> (D0, [D_i]), "
            "bias_basis(q, dq) -> (b0, [b_i]), task_point, task_jacobian, task_jdot_qdot). Add them."
        )
    n, p = int(model.n), int(model.n_params)
    if n < 1 or p < 1:
        raise InvalidParameterError(f"model: got n={model.n!r}, n_params={model.n_params!r}; expected both >= 1.")
    q, dq = np.zeros(n), np.zeros(n)
    try:
        D0, Ds = model.inertia_basis(q)
        b0, bs = model.bias_basis(q, dq)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"model {type(model).__name__}: inertia_basis / bias_basis must return (known part, [one per scale]); "
            f"unpacking failed ({exc}). Return (D0, [D_1, ..., D_p]) and (b0, [b_1, ..., b_p])."
        ) from exc
    shapes = [np.shape(D0)] + [np.shape(D) for D in Ds]
    if len(Ds) != p or any(s != (n, n) for s in shapes):
        raise InvalidParameterError(
            f"model {type(model).__name__}.inertia_basis: got D0 of shape {np.shape(D0)} and {len(Ds)} matrices "
            f"of shapes {shapes[1:]}; expected D0 and n_params={p} matrices, each ({n}, {n})."
        )
    bshapes = [np.shape(b0)] + [np.shape(b) for b in bs]
    if len(bs) != p or any(s != (n,) for s in bshapes):
        raise InvalidParameterError(
            f"model {type(model).__name__}.bias_basis: got b0 of shape {np.shape(b0)} and {len(bs)} vectors "
            f"of shapes {bshapes[1:]}; expected b0 and n_params={p} vectors, each ({n},)."
        )
    pt = np.asarray(model.task_point(q), dtype=float)
    J = np.asarray(model.task_jacobian(q), dtype=float)
    jd = np.asarray(model.task_jdot_qdot(q, dq), dtype=float)
    k = pt.shape[0] if pt.ndim == 1 else -1
    if k < 1 or J.shape != (k, n) or jd.shape != (k,):
        raise InvalidParameterError(
            f"model {type(model).__name__}: got task_point {pt.shape}, task_jacobian {J.shape}, task_jdot_qdot "
            f"{jd.shape}; expected (k,), (k, {n}), (k,) for a task point of k >= 1 coordinates."
        )
    if callable(getattr(model, "tick_terms", None)):
        _check_tick_terms(model, n, p, k)
    return n, p, k


_TICK_TERMS = ("D0", "Ds", "b0", "bs", "p", "J", "jd")


def _check_tick_terms(model, n: int, p: int, k: int) -> None:
    """``model.tick_terms`` against the five protocol methods at q = dq = 0 and at q = 0.3, dq = -0.7 (rad, rad/s)."""
    from ..errors import InvalidParameterError

    name = type(model).__name__
    shapes = ((n, n), (p, n, n), (n,), (p, n), (k,), (k, n), (k,))
    for q, dq in ((np.zeros(n), np.zeros(n)), (np.full(n, 0.3), np.full(n, -0.7))):
        got = tuple(model.tick_terms(q, dq))
        got_shapes = [np.shape(t) for t in got]
        if len(got) != 7 or any(a != b for a, b in zip(got_shapes, shapes, strict=False)):
            raise InvalidParameterError(
                f"model {name}.tick_terms: got {len(got)} terms of shapes {got_shapes}; expected (D0, Ds, b0, bs, p, "
                f"J, jd) of shapes {list(shapes)}. Return those seven arrays, or remove tick_terms."
            )
        D0, Ds = model.inertia_basis(q)
        b0, bs = model.bias_basis(q, dq)
        want = (D0, Ds, b0, bs, model.task_point(q), model.task_jacobian(q), model.task_jdot_qdot(q, dq))
        for term, a, b in zip(_TICK_TERMS, got, want, strict=True):
            a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
            if not np.allclose(a, b, rtol=1e-9, atol=1e-9 * (1.0 + float(np.abs(b).max(initial=0.0)))):
                raise InvalidParameterError(
                    f"model {name}.tick_terms: its {term} at q={q.tolist()}, dq={dq.tolist()} differs from the protocol "
                    f"methods' (max |difference| {float(np.abs(a - b).max()):.3g}); expected the same values. "
                    "Make tick_terms return what inertia_basis, bias_basis and task_* return."
                )


def inertia(model, q, s) -> np.ndarray:
    """D(q, s) = D0 + sum_i s_i D_i, shape (n, n)."""
    D0, Ds = model.inertia_basis(q)
    out = np.array(D0, dtype=float)
    for si, Di in zip(s, Ds, strict=True):
        out = out + si * np.asarray(Di, dtype=float)
    return out


def bias(model, q, dq, s) -> np.ndarray:
    """b(q, dq, s) = b0 + sum_i s_i b_i, shape (n,)."""
    b0, bs = model.bias_basis(q, dq)
    out = np.array(b0, dtype=float)
    for si, bi in zip(s, bs, strict=True):
        out = out + si * np.asarray(bi, dtype=float)
    return out


def forward_dynamics(model, q, dq, u, s) -> np.ndarray:
    """qdd = D(q, s)^-1 (u - b(q, dq, s)), rad/s^2, shape (n,)."""
    return np.linalg.solve(inertia(model, q, s), np.asarray(u, dtype=float) - bias(model, q, dq, s))


__all__ = [
    "Enclosure",
    "EnclosableModel",
    "RobotModel",
    "bias",
    "check_model",
    "forward_dynamics",
    "inertia",
]
