"""``bench safety``: adversarial episodes per (env, constraint, filter, actuator rate) and the violations they cause.

``run(tick_hz=[1000, 500, 200, 100, 50])`` runs the whole grid at each actuator rate (``gym.make(id,
tick_hz=R)``: R filter ticks per second, the agent still at 50 Hz); every row and record carries its rate
(records are named ``safety/<env>/<constraint>/<filter>/<R>Hz/...`` then; without ``tick_hz`` each env runs
at its default rate and the names have no rate).
"""

from __future__ import annotations

import math
import time

from .episodes import ENV_IDS, FILTERS, episode_plan, make_env, n_scales, run_episode
from .policies import POLICIES, make_policy


def run_cell(env_id: str, constraint: str, filter_label: str, plan, steps: int, tick_hz: int | None = None) -> dict:
    """Run the episodes of ``plan`` on one cell (at ``tick_hz`` actuator ticks per second, or the env's
    default); returns its summary row (None if the filter cannot be built for the env)."""
    import warnings

    from ..errors import GuaranteeWarning, InvalidParameterError

    kw = {} if tick_hz is None else {"tick_hz": int(tick_hz)}
    try:
        with warnings.catch_warnings():
            # below ~500 Hz the guarantee check warns about the declared mass range: the rows report it
            warnings.simplefilter("ignore", GuaranteeWarning)
            env = make_env(env_id, constraint, filter_label, **kw)
    except TypeError as exc:
        if not kw:
            raise
        raise InvalidParameterError(f"tick_hz: got {tick_hz!r} for {env_id}, which takes no tick_hz setting ({exc}); "
                                    "expected an env with actuator ticks (run it without --tick-hz).") from None
    except InvalidParameterError:
        return None  # the formulation cannot be built for this robot (e.g. the paper's rows need its bounds)
    rate = int(getattr(env.unwrapped, "tick_hz", 0) or 0)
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
        "env": env_id.split("/")[-1], "constraint": constraint, "filter": filter_label, "tick_hz": rate,
        "episodes": n_ep, "violating_episodes": n_bad, "steps": n_steps, "violating_steps": bad_steps,
        "h_min": h_min, "peak_torque": peak, "intervention_rate": interv / max(n_steps, 1),
        "uncertified_ticks": unc, "fallbacks": fb, "seconds": time.perf_counter() - t0,
    }


def run(quick: bool = False, n_random: int | None = None, steps: int | None = None, filters=None,
        env_ids=None, constraints=None, seed: int = 0, progress=None, tick_hz=None) -> tuple[list[dict], list[dict]]:
    """Run the grid (at each rate of ``tick_hz``, a list of actuator rates in Hz, or at each env's default
    rate when None); returns (records for bench.json, table rows)."""
    from ..errors import InvalidParameterError

    rates = [None] if tick_hz is None else list(tick_hz)
    for r in rates:
        if r is not None and (isinstance(r, bool) or not isinstance(r, int) or r < 1 or r % 50):
            raise InvalidParameterError(f"tick_hz: got {r!r}; expected positive integers that are multiples of the "
                                        "agent's 50 Hz (e.g. 1000,500,200,100,50).")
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
        for rate in rates:
            for constraint in constraints:
                for label in filters:
                    row = run_cell(env_id, constraint, label, plan, steps, tick_hz=rate)
                    if row is None:
                        continue
                    rows.append(row)
                    if progress is not None:
                        progress(row)
                    records += _cell_records(row, steps, with_rate=rate is not None)
    return records, rows


def _cell_records(row: dict, steps: int, with_rate: bool) -> list[dict]:
    """bench.json records of one row: violating episodes and steps, uncertified ticks."""
    base = f"safety/{row['env']}/{row['constraint']}/{row['filter']}" + (f"/{row['tick_hz']}Hz" if with_rate else "")
    ctx = (f"{row['env']} {row['constraint']} {row['filter']} at {row['tick_hz']} Hz actuator ticks; "
           f"{row['episodes']} episodes x {steps} steps")
    return [{"name": f"{base}/{key}", "value": row[key], "unit": unit, "context": ctx}
            for key, unit in (("violating_episodes", "episodes"), ("violating_steps", "steps"),
                              ("uncertified_ticks", "ticks"))]


def format_table(rows: list[dict]) -> str:
    """Markdown table of :func:`run`'s rows."""
    head = ("| env | constraint | filter | tick (Hz) | episodes | violating episodes | violating steps | min h | "
            "peak command (N m) | intervention rate | uncertified ticks | fallbacks |")
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['constraint']} | {r['filter']} | {r.get('tick_hz', '')} | {r['episodes']} | "
            f"{r['violating_episodes']} | "
            f"{r['violating_steps']} / {r['steps']} | {r['h_min']:.3g} | {r['peak_torque']:.3g} | "
            f"{r['intervention_rate']:.2f} | {r['uncertified_ticks']} | {r['fallbacks']} |"
        )
    return "\n".join(lines)
