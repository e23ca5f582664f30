"""``bench safety``: adversarial episodes per (env, constraint, filter) and the violations they cause."""

from __future__ import annotations

import math
import time

from .episodes import ENV_IDS, FILTERS, episode_plan, make_env, n_scales, run_episode
from .policies import POLICIES, make_policy


def run_cell(env_id: str, constraint: str, filter_label: str, plan, steps: int) -> dict:
    """Run the episodes of ``plan`` on one cell; returns its summary row (None if the filter cannot be
    built for the env)."""
    from ..errors import InvalidParameterError

    try:
        env = make_env(env_id, constraint, filter_label)
    except InvalidParameterError:
        return None  # the formulation cannot be built for this robot (e.g. the paper's rows need its bounds)
    n_ep = n_bad = n_steps = bad_steps = unc = fb = 0
    h_min = math.inf
    peak = 0.0
    interv = 0.0
    t0 = time.perf_counter()
    for mass, pol, seed in plan:
        r = run_episode(env, make_policy(pol), seed=seed, mass=mass, steps=steps)
        n_ep += 1
        n_bad += r.violated
        n_steps += r.steps
        bad_steps += r.violation_steps + (steps - r.steps if r.diverged else 0)
        h_min = min(h_min, r.h_min)
        peak = max(peak, r.peak_torque)
        interv += r.interventions * r.steps
        unc += r.uncertified
        fb += r.fallbacks
    env.close()
    return {
        "env": env_id.split("/")[-1], "constraint": constraint, "filter": filter_label,
        "episodes": n_ep, "violating_episodes": n_bad, "steps": n_steps, "violating_steps": bad_steps,
        "h_min": h_min, "peak_torque": peak, "intervention_rate": interv / max(n_steps, 1),
        "uncertified_ticks": unc, "fallbacks": fb, "seconds": time.perf_counter() - t0,
    }


def run(quick: bool = False, n_random: int | None = None, steps: int | None = None, filters=None,
        env_ids=None, constraints=None, seed: int = 0, progress=None, tick_hz=None) -> tuple[list[dict], list[dict]]:
    """Run the grid; returns (records for bench.json, table rows)."""
    if tick_hz is not None:  # being built (issue 11)
        from ..errors import InvalidParameterError

        raise InvalidParameterError("--tick-hz: not available yet.")
    n_random = (1 if quick else 20) if n_random is None else n_random
    steps = (10 if quick else 100) if steps is None else steps
    filters = list(FILTERS) if filters is None else list(filters)
    # quick (the test suite's smoke run): the pendulum and the arm only; the chain is in the full run
    env_ids = list(ENV_IDS[:2] if quick else ENV_IDS) if env_ids is None else list(env_ids)
    constraints = ["position", "velocity"] if constraints is None else list(constraints)
    rows = []
    records = []
    for env_id in env_ids:
        n_links = n_scales(env_id)
        plan = episode_plan(n_random, list(POLICIES), seed=seed, n_links=n_links)
        for constraint in constraints:
            for label in filters:
                row = run_cell(env_id, constraint, label, plan, steps)
                if row is None:
                    continue
                rows.append(row)
                if progress is not None:
                    progress(row)
                ctx = f"{row['env']} {constraint} {label}; {row['episodes']} episodes x {steps} steps"
                records.append({"name": f"safety/{row['env']}/{constraint}/{label}/violating_episodes",
                                "value": row["violating_episodes"], "unit": "episodes", "context": ctx})
                records.append({"name": f"safety/{row['env']}/{constraint}/{label}/violating_steps",
                                "value": row["violating_steps"], "unit": "steps", "context": ctx})
    return records, rows


def format_table(rows: list[dict]) -> str:
    """Markdown table of :func:`run`'s rows."""
    head = ("| env | constraint | filter | episodes | violating episodes | violating steps | min h | "
            "peak command (N m) | intervention rate | uncertified ticks | fallbacks |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['constraint']} | {r['filter']} | {r['episodes']} | {r['violating_episodes']} | "
            f"{r['violating_steps']} / {r['steps']} | {r['h_min']:.3g} | {r['peak_torque']:.3g} | "
            f"{r['intervention_rate']:.2f} | {r['uncertified_ticks']} | {r['fallbacks']} |"
        )
    return "\n".join(lines)
