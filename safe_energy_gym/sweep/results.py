"""The sweep's results: ``sweep.json``, ``sweep.md`` (no ray, no matplotlib).

One row per trial (its grid values, status, final training return, violating training steps, training
intervention rate, evaluation episodes with a violation per filter, wall time), the evaluation per
(trial, filter, mass), and an aggregated table over seeds (mean ± std over the trials that differ only
in ``seed``) in the style of the README's PPO table.
"""

from __future__ import annotations

import math
from pathlib import Path

SWEEP_JSON = "sweep.json"
SWEEP_MD = "sweep.md"


def _mean_std(values) -> tuple[float, float] | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return None
    m = sum(vals) / len(vals)
    return m, math.sqrt(sum((v - m) ** 2 for v in vals) / len(vals))


def _num(v, fmt: str = ".1f") -> str:
    return "-" if v is None else f"{v:{fmt}}"


def _md_table(header, rows) -> str:
    esc = [[str(c).replace("|", "\\|") for c in r] for r in [header, *rows]]
    lines = ["| " + " | ".join(esc[0]) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in esc[1:]]
    return "\n".join(lines)


def _param_str(params: dict, skip=()) -> str:
    parts = []
    for k, v in params.items():
        if k in skip:
            continue
        if k == "env":
            v = str(v).split("/")[-1]
        elif k == "mass_range":
            v = f"{v[0]:g}-{v[1]:g} kg"
        parts.append(f"{k}={v}")
    return ", ".join(parts)


def eval_filters(records) -> list[str]:
    """The evaluation filters in the order the records name them."""
    out = []
    for r in records:
        for f in (r.get("evaluate") or {}).get("filters", []):
            if f not in out:
                out.append(f)
    return out


def trial_row(r: dict) -> dict:
    """The flat per-trial row of ``sweep.json`` (``None`` where the trial did not get that far)."""
    tr = r.get("train") or {}
    ev = r.get("evaluate") or {}
    totals = ev.get("totals") or {}
    return {
        "id": r["id"], "params": r.get("params", {}), "seed": (r.get("config") or {}).get("seed"),
        "status": r.get("status"), "error": r.get("error"),
        "final_return": tr.get("mean_return_last100"), "timesteps": tr.get("timesteps_total"),
        "violating_training_steps": tr.get("violations_total"),
        "training_intervention_rate": tr.get("intervention_rate"),
        "eval": {f: {"episodes_with_violation": t["episodes_with_violation"], "episodes": t["episodes"],
                     "violation_steps": t["violation_steps"], "intervention_rate": t["intervention_rate"],
                     "mean_return": t["mean_return"]} for f, t in totals.items()},
        "eval_rows": [{k: row[k] for k in ("filter", "mass", "episodes", "episodes_with_violation", "violation_steps",
                                           "intervention_rate", "mean_return", "std_return", "h_min")}
                      for row in ev.get("rows", [])],
        "wall_s": r.get("wall_s"), "run_dir": r.get("run_dir"), "skipped": bool(r.get("skipped", False)),
    }


def aggregate(rows: list[dict], grid_keys) -> list[dict]:
    """Mean ± std over seeds: one group per combination of the grid values other than ``seed`` (ok trials)."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        if row["status"] != "ok":
            continue
        key = tuple((k, repr(row["params"].get(k))) for k in grid_keys if k != "seed")
        groups.setdefault(key, []).append(row)
    out = []
    for members in groups.values():
        params = {k: v for k, v in members[0]["params"].items() if k != "seed"}
        filters = list(members[0]["eval"])
        out.append({
            "params": params, "trials": len(members),
            "seeds": [m["seed"] for m in members],
            "timesteps": [m["timesteps"] for m in members],
            "final_return": _mean_std([m["final_return"] for m in members]),
            "violating_training_steps": _mean_std([m["violating_training_steps"] for m in members]),
            "training_intervention_rate": _mean_std([m["training_intervention_rate"] for m in members]),
            "eval": {f: {"episodes_with_violation": _mean_std([m["eval"][f]["episodes_with_violation"] for m in members]),
                         "episodes": members[0]["eval"][f]["episodes"],
                         "violation_steps": _mean_std([m["eval"][f]["violation_steps"] for m in members]),
                         "mean_return": _mean_std([m["eval"][f]["mean_return"] for m in members])}
                     for f in filters if all(f in m["eval"] for m in members)},
            "wall_s": _mean_std([m["wall_s"] for m in members]),
            "_rows": members,
        })
    return out


def _fmt_ms(ms, fmt=".1f", n: int = 1) -> str:
    if ms is None:
        return "-"
    return f"{ms[0]:{fmt}} ± {ms[1]:{fmt}}" if n > 1 else f"{ms[0]:{fmt}}"


def aggregate_table(groups: list[dict], records) -> str:
    """README-style table: env, constraint | filter during training | other grid values | seeds | steps |
    violating steps in training | return, last 100 episodes | evaluation: episodes with a violation per filter."""
    filters = eval_filters(records)
    n_masses = max((len((r.get("evaluate") or {}).get("masses", [])) for r in records), default=0)
    header = ["env, constraint", "filter during training", "other settings", "seeds", "steps",
              "violating steps in training", "return, last 100 episodes", "training intervention rate",
              f"evaluation ({n_masses} mass{'es' if n_masses != 1 else ''}): episodes with a violation, "
              f"{' / '.join(filters)}",
              "wall time per trial (s)"]
    rows = []
    for g in groups:
        m0 = g["_rows"][0]
        cfg_env = next((r["config"] for r in records if r["id"] == m0["id"]), {})
        env = str(cfg_env.get("env_id", "")).split("/")[-1].replace("-v0", "")
        n = g["trials"]
        evals = []
        for f in filters:
            e = g["eval"].get(f)
            evals.append("-" if e is None else f"{_fmt_ms(e['episodes_with_violation'], '.1f' if n > 1 else '.0f', n)}"
                         f"/{e['episodes']}")
        steps = sorted(set(g["timesteps"]))
        rows.append([f"{env}, {cfg_env.get('constraint', '')}", cfg_env.get("safety", ""),
                     _param_str(g["params"], skip=("env", "constraint", "safety")) or "-",
                     ", ".join(str(s) for s in g["seeds"]), ", ".join(f"{s:,}" for s in steps if s is not None),
                     _fmt_ms(g["violating_training_steps"], ",.1f" if n > 1 else ",.0f", n),
                     _fmt_ms(g["final_return"], ".1f", n), _fmt_ms(g["training_intervention_rate"], ".3f", n),
                     " / ".join(evals), _fmt_ms(g["wall_s"], ".0f", n)])
    return _md_table(header, rows)


def trials_table(rows: list[dict], filters) -> str:
    header = ["trial", "status", "final return", "violating training steps", "training intervention rate",
              *[f"eval {f}: episodes with violation (steps)" for f in filters], "wall time (s)"]
    out = []
    for r in rows:
        status = r["status"] + (" (earlier run)" if r.get("skipped") else "")
        cells = [r["id"], status, _num(r["final_return"]), _num(r["violating_training_steps"], ",d"),
                 _num(r["training_intervention_rate"], ".3f")]
        for f in filters:
            e = r["eval"].get(f)
            cells.append("-" if e is None else f"{e['episodes_with_violation']}/{e['episodes']} ({e['violation_steps']})")
        cells.append(_num(r["wall_s"], ".1f"))
        out.append(cells)
    return _md_table(header, out)


def eval_table(rows: list[dict]) -> str:
    header = ["trial", "filter", "mass (kg)", "mean return", "episodes with violation", "violation steps",
              "intervention rate", "min h"]
    out = []
    for r in rows:
        for e in r["eval_rows"]:
            out.append([r["id"], e["filter"], f"{e['mass']:g}", f"{e['mean_return']:.1f} ± {e['std_return']:.1f}",
                        f"{e['episodes_with_violation']}/{e['episodes']}", str(e["violation_steps"]),
                        f"{e['intervention_rate']:.3f}", f"{e['h_min']:.3g}"])
    return _md_table(header, out)


def build_summary(config, records: list[dict], run_info: dict) -> dict:
    """The content of ``sweep.json``: the config, Ray and timing info, one row per trial, the aggregate."""
    from .. import __version__

    rows = [trial_row(r) for r in records]
    groups = aggregate(rows, config.grid_keys)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "error", "pending")}
    return {
        "format": 1, "library_version": __version__, "name": config.name, "config": config.source,
        **run_info, "counts": counts, "trials": rows,
        "aggregate": [{k: v for k, v in g.items() if k != "_rows"} for g in groups],
        "_groups": groups, "_records": records,
    }


_RAY_MODE = {"local": "a local instance started by the sweep", "joined": "joined the cluster at",
             "existing": "the Ray instance already initialized in this process"}


def format_markdown(summary: dict) -> str:
    records = summary["_records"]
    rows = summary["trials"]
    filters = eval_filters(records)
    c = summary["counts"]
    ray = summary.get("ray") or {}
    lines = [f"# Sweep `{summary['name']}`", ""]
    lines.append(f"{len(rows)} trials: {c['ok']} finished, {c['error']} failed, {c['pending']} not run "
                 f"({summary.get('skipped', 0)} finished in an earlier run, skipped). "
                 f"Ray: {_RAY_MODE.get(ray.get('mode'), 'not started (nothing to run)')}"
                 f"{' ' + ray['address'] if ray.get('address') else ''}, {_num(ray.get('num_cpus'), 'g')} CPUs, "
                 f"start-up {_num(ray.get('startup_s'), '.1f')} s; trials: {_num(summary.get('trials_wall_s'), '.1f')} s "
                 f"wall time, {summary.get('max_concurrent') or 'as many as the CPUs allow'} at once, "
                 f"{summary['config']['resources']['cpus_per_trial']:g} CPU each.")
    lines += ["", "Violating steps: agent steps (1/50 s) with h <= 0 at any actuator tick. Final return: mean "
              "return of the last 100 training episodes. Aggregates: mean ± std over seeds.", ""]
    if summary["_groups"]:
        lines += ["## Aggregated over seeds", "", aggregate_table(summary["_groups"], records), ""]
    lines += ["## Trials", "", trials_table(rows, filters), ""]
    failed = [r for r in rows if r["status"] == "error"]
    if failed:
        lines += ["## Failed trials", ""] + [f"- `{r['id']}`: {r['error']}" for r in failed] + [""]
    if any(r["eval_rows"] for r in rows):
        lines += ["## Evaluation per filter and mass", "", eval_table(rows), ""]
    return "\n".join(lines)


def write_summary(summary: dict, out) -> list[Path]:
    """Write ``sweep.json`` and ``sweep.md`` into ``out`` (atomically)."""
    from ..agents.storage import write_json_atomic, write_text_atomic

    out = Path(out)
    data = {k: v for k, v in summary.items() if not k.startswith("_")}
    paths = [out / SWEEP_JSON, out / SWEEP_MD]
    write_json_atomic(paths[0], data)
    write_text_atomic(paths[1], format_markdown(summary))
    return paths
