"""Per-call cost of the bundled models' per-tick terms and enclosures (not a test: run as a script).

    python tests/models/time_model_terms.py [--repeat 2000]

Prints, per model, p50 / p99 in microseconds of: the five protocol methods called in turn (what the
general filter called per tick before ``tick_terms``), ``tick_terms`` (one compiled call), ``enclose``
(Enclosure objects) and ``enclose_arrays`` (arrays only), and ``potential_basis``, all from Python; then the
same terms called from compiled code (:mod:`safe_energy_gym.models.compiled`: ``tick_terms_by_kind``,
``tick_terms_into_by_kind``, ``enclose_into_by_kind``, ``energies_by_kind``), per call, p50 / p99 over blocks of
200 calls. Timing is noisy on a shared machine: compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from safe_energy_gym.cbf._jit import njit
from safe_energy_gym.models import Pendulum, PlanarChain, TwoLinkArm

try:  # absent before the models were compiled: then only the Python rows (the "before" figures)
    from safe_energy_gym.models.compiled import (
        enclose_into_by_kind,
        energies_by_kind,
        tick_terms_by_kind,
        tick_terms_into_by_kind,
    )
    from safe_energy_gym.models.kernels import term_size
except ImportError:
    term_size = None

BLOCK = 200


@njit
def _njit_block(which, kind, P, q, dq, r, out, lo, hi, reps):
    """``reps`` compiled calls of one entry (which: 0 tick_terms, 1 tick_terms_into, 2 enclose_into,
    3 energies); returns a checksum so that nothing is optimised away."""
    acc = 0.0
    for _ in range(reps):
        if which == 0:
            acc += tick_terms_by_kind(kind, P, q, dq)[1][0, 0, 0]
        elif which == 1:
            tick_terms_into_by_kind(kind, P, q, dq, out)
            acc += out[1]
        elif which == 2:
            enclose_into_by_kind(kind, P, q - r, q + r, dq - r, dq + r, lo, hi)
            acc += hi[1]
        else:
            acc += energies_by_kind(kind, P, q, dq)[0]
    return acc

MODELS = {
    "pendulum": Pendulum(),
    "arm": TwoLinkArm(),
    "chain3-point": PlanarChain((0.5, 0.4, 0.3), link="point"),
    "chain3-rod-arm-damp": PlanarChain((0.5, 0.4, 0.3), link="rod", armature=0.02, damping=0.1),
}


def _times(fn, repeat: int) -> tuple[float, float]:
    fn()  # compile / warm
    ts = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        ts[i] = time.perf_counter_ns() - t0
    return float(np.percentile(ts, 50)) / 1e3, float(np.percentile(ts, 99)) / 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'model':22s} {'call':16s} {'p50 us':>8s} {'p99 us':>8s}")
    for name, m in MODELS.items():
        q, dq = rng.uniform(-2, 2, m.n), rng.normal(0, 2, m.n)
        r = np.full(m.n, 0.01)

        def five(m=m, q=q, dq=dq):
            m.inertia_basis(q)
            m.bias_basis(q, dq)
            m.task_point(q)
            m.task_jacobian(q)
            m.task_jdot_qdot(q, dq)

        calls = {"five methods": five,
                 "potential_basis": lambda m=m, q=q: m.potential_basis(q),
                 "enclose": lambda m=m, q=q, dq=dq, r=r: m.enclose(q - r, q + r, dq - r, dq + r)}
        if hasattr(m, "tick_terms"):
            calls["tick_terms"] = lambda m=m, q=q, dq=dq: m.tick_terms(q, dq)
        if hasattr(m, "enclose_arrays"):
            calls["enclose_arrays"] = lambda m=m, q=q, dq=dq, r=r: m.enclose_arrays(q - r, q + r, dq - r, dq + r)
        for cname, fn in calls.items():
            p50, p99 = _times(fn, args.repeat)
            print(f"{name:22s} {cname:16s} {p50:8.2f} {p99:8.2f}")
        if term_size is None:
            continue
        size = term_size(*m.term_dims)
        out, lo, hi = np.empty(size), np.empty(size), np.empty(size)
        for which, cname in enumerate(("njit tick_terms", "njit terms_into", "njit enclose_into", "njit energies")):
            def block(which=which, m=m, q=q, dq=dq, r=r, out=out, lo=lo, hi=hi):
                _njit_block(which, m.kernel_kind, m.kernel_params, q, dq, r, out, lo, hi, BLOCK)
            p50, p99 = _times(block, max(args.repeat // 10, 50))
            print(f"{name:22s} {cname:16s} {p50 / BLOCK:8.3f} {p99 / BLOCK:8.3f}")


if __name__ == "__main__":
    main()
