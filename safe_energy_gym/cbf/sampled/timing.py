"""Per-tick cost of :class:`~.general.GeneralSampledFilter`: p50 / p99 of ``filter_tick`` (us) per model and
margins mode, on random states inside the default sets of ArmReach-v0 and ChainReach-v0 (3 rod or point
links, armature 0.01), built from the models directly (no env), with or without the models' compiled
``tick_terms``. ``python -m safe_energy_gym.cbf.sampled.timing
[N]``; timing figures are noisy on a shared machine: compare modes within one run."""

from __future__ import annotations

import sys
import time
import warnings
from typing import Any

import numpy as np

from ...models import PlanarChain, TwoLinkArm
from ..constraints import JointLimits, PositionLimits
from ..spec import SafetySpec
from .general import GeneralSampledFilter


class WithoutTickTerms:
    """A model seen through its protocol functions only (``tick_terms`` hidden): the filter's path for a
    user's plain-Python model."""

    def __init__(self, model) -> None:
        self._model = model

    def __getattr__(self, name: str):
        if name == "tick_terms":
            raise AttributeError(name)
        return getattr(self._model, name)


def default_specs(tick_terms: bool = True) -> dict[str, SafetySpec]:
    """The arm's box (ArmReach-v0 'position') and the 3-link chains' (rod and point links) joint limits +
    tip box (ChainReach-v0); ``tick_terms=False`` hides the models' compiled ``tick_terms``."""
    wrap = (lambda m: m) if tick_terms else WithoutTickTerms
    arm = SafetySpec(wrap(TwoLinkArm()), PositionLimits((-0.4, 0.8), (0.4, 1.6)), (0.1, 10.0), 1e-3, (1e3, 1e3))
    out = {"arm": arm}
    for link in ("rod", "point"):
        out[f"chain3-{link}"] = SafetySpec(
            wrap(PlanarChain((0.5, 0.4, 0.3), link=link, armature=0.01)),
            (JointLimits((0.2, -2.6, -2.6), (2.9, -0.2, -0.2)), PositionLimits((-0.36, 0.3), (0.36, 0.9))),
            (0.1, 10.0), 1e-3, (400.0, 200.0, 80.0))
    return out


def _inside(spec: SafetySpec, rng: np.random.Generator) -> np.ndarray:
    """A configuration (n,) with the task point inside the spec's PositionLimits (rejection sampling)."""
    model: Any = spec.model
    n = model.n
    lo, hi = (np.array([0.3, -1.0]), np.array([2.8, 1.0])) if n == 2 else (np.array([0.3, -2.5, -2.5]), np.array([2.8, -0.3, -0.3]))
    box = next(c for c in spec.constraints if isinstance(c, PositionLimits))
    for _ in range(10000):
        q = rng.uniform(lo, hi)
        p = model.task_point(q)
        if all(a < x < b for a, x, b in zip(box.lower, p, box.upper, strict=True)):
            return q
    raise RuntimeError("no configuration inside the box found")  # pragma: no cover


def measure(n_ticks: int = 150, seed: int = 0, specs: dict | None = None, rigorous: bool = True,
            u_share: float = 0.4) -> list[dict]:
    """One record per (model, margins): p50_us, p99_us (us per filter_tick) and uncertified ticks, for fresh
    states (q inside the set, dq ~ N(0, 0.5) rad/s, resampled until inside the barrier's set, u_ref uniform in
    +-u_share u_max); identification off. ``specs``: name -> SafetySpec (default :func:`default_specs`);
    ``rigorous``: also margins="rigorous". The first tick of each filter (the compile or cache load) is
    timed apart: ``first_us``."""
    out = []
    for name, spec in (default_specs() if specs is None else specs).items():
        for margins in ("estimated", "rigorous") if rigorous else ("estimated",):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                f = GeneralSampledFilter(spec, margins=margins, identify=False)
            rng = np.random.default_rng(seed)
            ts = []
            for _ in range(n_ticks + 1):
                while True:  # a state inside the barrier's set (h_s >= 0 for every face)
                    q = _inside(spec, rng)
                    dq = rng.normal(0.0, 0.5, f.n)
                    m: Any = spec.model
                    data = f._face_data(q, dq, m.task_point(q), m.task_jacobian(q), m.task_jdot_qdot(q, dq), f.a_b)
                    if min(d[3] for d in data) >= 0.0:
                        break
                u = rng.uniform(-u_share, u_share, f.n) * f.U
                t0 = time.perf_counter()
                f.filter_tick(q.tolist(), dq.tolist(), u.tolist())
                ts.append(time.perf_counter() - t0)
            us = np.array(ts[1:]) * 1e6
            out.append({"model": name, "margins": margins, "p50_us": float(np.percentile(us, 50)),
                        "p99_us": float(np.percentile(us, 99)), "first_us": ts[0] * 1e6,
                        "uncertified": int(f.total_uncertified), "infeasible": int(f.infeasible), "ticks": n_ticks})
    return out


def main(argv: list[str] | None = None) -> None:
    """``python -m safe_energy_gym.cbf.sampled.timing [N] [--no-tick-terms] [--u-share X] [--estimated-only]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    tick_terms = "--no-tick-terms" not in args
    rigorous = "--estimated-only" not in args
    u_share = 0.4
    if "--u-share" in args:
        u_share = float(args[args.index("--u-share") + 1])
        del args[args.index("--u-share"):args.index("--u-share") + 2]
    nums = [a for a in args if not a.startswith("--")]
    for r in measure(int(nums[0]) if nums else 150, specs=default_specs(tick_terms), rigorous=rigorous, u_share=u_share):
        sys.stdout.write(f"{r['model']:>12} margins={r['margins']:<9} p50 {r['p50_us']:8.1f} us  p99 {r['p99_us']:8.1f} us"
                         f"  first {r['first_us'] / 1e3:8.1f} ms  uncertified {r['uncertified']}/{r['ticks']}"
                         f"  infeasible {r['infeasible']}\n")


if __name__ == "__main__":  # pragma: no cover
    main()
