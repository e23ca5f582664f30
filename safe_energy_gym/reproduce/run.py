"""``safe-energy-gym reproduce --out DIR``: the paper's Figs. 2-4 and their tables, from this library's code.

What it runs (see :mod:`safe_energy_gym.reproduce.sims` for the controllers and integrators):

- Fig. 2, pendulum (59), Table II (c_l = 0.1, c_u = 90, c = 100, v_d = 0.65 rad/s), masses 0.1, 1, 10 kg:
  the laws printed after (63) and (65); :class:`~safe_energy_gym.cbf.PaperFilter` (rows (22)-(24), (65)) and
  the default :func:`~safe_energy_gym.cbf.SampledDataFilter` on a reference pushing toward the limit.
- Fig. 3, 2-link arm (66)-(68), box (67): (MFQP) with the task-space CLF (71), p = 1000, CLF only vs
  CLF + CBF rows (22)-(24) (Table III position: c_l = 0.1, c_u = 10, c = 1e4), four targets around the
  box, 2 s each; and the sampled-data filter on the CLF-only torque.
- Fig. 4, the arm with x_e_dot <= v_d = 0.5 m/s, row (74) (Table III velocity: c_l = 0.3, c_u = 5,
  c = 1e8, gamma = 0.9), left to right and back.

Each under continuous feedback (an adaptive stiff solver, the setting of the paper's theorems) and under
zero-order-hold feedback at 10 kHz, 1 kHz and 50 Hz. Outputs in DIR: one PNG per panel group, and per
figure a table ``figN_*.json`` / ``.md`` (min h, peak torque, final tracking error, violation; the chosen
parameters in the header), plus ``reproduce.json`` / ``reproduce.md`` with all tables, a summary of where
each formulation holds, and a check of the paper's constants against the mass range.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

from ..cli import CLIError
from .sims import RunSpec, Setup, build_runs, execute, quick_setup

FIGURES = ("fig2", "fig3", "fig4")
TABLE_COLUMNS = [
    "figure", "constraint", "controller", "feedback", "mass_kg", "min_h", "peak_torque_Nm",
    "exceeds_actuator_limit", "final_tracking_error_m", "violation", "t_violation_s", "simulated_s", "duration_s",
    "status", "uncertified_ticks", "filter_config_certified", "wall_s",
]
TITLES = {
    "fig2": "Fig. 2 - pendulum, position limit |theta| <= pi/2 and velocity limit theta_dot <= v_d (Table II)",
    "fig3": "Fig. 3 - 2-link arm, end effector in the box (67), CLF only vs CLF + CBF (Table III, position)",
    "fig4": "Fig. 4 - 2-link arm, x_e_dot <= v_d (72)/(74), left to right and back (Table III, velocity)",
}
TABLE_FILES = {"fig2": "fig2_pendulum", "fig3": "fig3_arm_position", "fig4": "fig4_arm_velocity"}


# ------------------------------------------------------------------------------------------------ CLI


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``reproduce``."""
    p.add_argument("--out", default="paper-out", help="output folder for the PNGs and tables (default: paper-out)")
    p.add_argument("--quick", action="store_true",
                   help="shortened durations and one mass (1 kg): a smoke test, not the paper's figures")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes (default: min(2, CPU count)); 1 runs everything in this process")
    p.add_argument("--only", default=",".join(FIGURES),
                   help="comma-separated subset of fig2,fig3,fig4 (default: all three)")
    p.add_argument("--method", default=None, choices=["Radau", "LSODA", "BDF"],
                   help="stiff solver for the continuous-feedback runs (default: LSODA)")
    p.add_argument("--wall-cap", type=float, default=None,
                   help="wall-clock cap per continuous run in s (default: 120, quick: 20); a capped run is "
                        "reported as such")


def run_cli(args: argparse.Namespace) -> int:
    figures = tuple(f.strip() for f in str(args.only).split(",") if f.strip())
    bad = [f for f in figures if f not in FIGURES]
    if bad or not figures:
        raise CLIError(f"--only: got {args.only!r}; expected a comma-separated subset of {','.join(FIGURES)}, "
                       f"e.g. --only fig2,fig3.")
    if args.jobs is not None and args.jobs < 1:
        raise CLIError(f"--jobs: got {args.jobs}; expected a positive number of worker processes, e.g. --jobs 2.")
    if args.wall_cap is not None and not (args.wall_cap > 0):
        raise CLIError(f"--wall-cap: got {args.wall_cap}; expected a positive number of seconds, e.g. --wall-cap 60.")
    try:
        _check_plotting()
    except ImportError as exc:
        raise CLIError(f"reproduce needs matplotlib and scipy ({exc}); install them with "
                       f"pip install \"safe-energy-gym[plot]\".") from None
    setup = quick_setup() if args.quick else Setup()
    overrides = {}
    if args.method:
        overrides["ode_method"] = args.method
    if args.wall_cap:
        overrides["wall_cap_s"] = float(args.wall_cap)
    if overrides:
        from dataclasses import replace

        setup = replace(setup, **overrides)
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        raise CLIError(f"--out: cannot create {args.out!r} ({exc.strerror}); pass a writable folder.") from None
    summary = reproduce(args.out, setup=setup, figures=figures, jobs=args.jobs)
    for fig in figures:
        rows = summary["tables"][fig]["rows"]
        nv = sum(1 for r in rows if r["violation"])
        print(f"{fig}: {len(rows)} runs, {nv} with a violation -> {TABLE_FILES[fig]}.md")
    print(f"wrote {len(summary['figures'])} PNGs and the tables to {args.out} in {summary['wall_s']:.0f} s")
    return 0


def _check_plotting() -> None:
    import matplotlib  # noqa: F401
    import scipy.integrate  # noqa: F401


# ------------------------------------------------------------------------------------------------ running


def _cost(run: RunSpec) -> float:
    """Rough relative cost, to start the slow runs first."""
    base = {"fig2": 1.0, "fig3": 8.0, "fig4": 4.0}[run.figure]
    if run.feedback == 0:
        return base * 3.0
    if run.controller == "sampled":
        return base * (2.0 + run.feedback / 2000.0)
    return base * (1.0 + run.feedback / 10000.0)


def _progress(total: int):
    try:
        from tqdm.auto import tqdm

        return tqdm(total=total, desc="reproduce", unit="run", file=sys.stderr, dynamic_ncols=True)
    except ImportError:  # pragma: no cover - tqdm is optional
        class _Bar:
            def __init__(self, total):
                self.n, self.total = 0, total

            def update(self, k=1):
                self.n += k

            def set_postfix_str(self, s):
                pass

            def close(self):
                pass

        return _Bar(total)


def _pool(jobs: int):
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=jobs)


def run_all(runs, setup: Setup, jobs: int | None = None, pool=None) -> list[dict]:
    """Execute every run (in ``jobs`` worker processes, or ``pool``), with a progress bar; results in run order."""
    jobs = min(2, os.cpu_count() or 1) if jobs is None else int(jobs)
    order = sorted(range(len(runs)), key=lambda i: -_cost(runs[i]))
    results: list[dict | None] = [None] * len(runs)
    bar = _progress(len(runs))
    try:
        if pool is None and jobs <= 1:
            for i in order:
                results[i] = execute(runs[i], setup)
                bar.set_postfix_str(runs[i].label)
                bar.update(1)
        else:
            from concurrent.futures import as_completed

            own = pool is None
            pool = pool or _pool(jobs)
            try:
                futs = {pool.submit(execute, runs[i], setup): i for i in order}
                for fut in as_completed(futs):
                    i = futs[fut]
                    results[i] = fut.result()
                    bar.set_postfix_str(runs[i].label)
                    bar.update(1)
            finally:
                if own:
                    pool.shutdown()
    finally:
        bar.close()
    return results  # type: ignore[return-value]


def _plot_tasks(results, setup: Setup, figures, out: str) -> list[tuple]:
    """(png name, function name, args) for every figure; each gets only the results it draws."""
    tasks = []
    if "fig2" in figures:
        fbs = (0, *setup.rates_hz)
        for ctl in ("paper-law", "paper-rows", "sampled"):
            rows = setup.rates_hz if ctl == "sampled" else fbs
            name = f"fig2_pendulum_{ctl.replace('-', '_')}.png"
            sub = [r for r in results if r["run"]["figure"] == "fig2" and r["run"]["controller"] == ctl]
            tasks.append((name, "plot_fig2", (sub, ctl, rows, os.path.join(out, name), setup.pend_u_max)))
    for fig, cons in (("fig3", "position"), ("fig4", "velocity")):
        if fig not in figures:
            continue
        u_max = max(setup.arm_u_max)
        sub = [r for r in results if r["run"]["figure"] == fig]
        short = TITLES[fig].split(" - ")[0]
        name = f"{TABLE_FILES[fig]}_continuous.png"
        tasks.append((name, "plot_arm", (sub, fig, cons, [("clf-only", 0), ("paper-mfqp", 0)],
                                         os.path.join(out, name), u_max,
                                         f"{short}, {cons} limit, continuous feedback (the paper's setting): top "
                                         f"CLF only, bottom CLF + CBF. Dotted: actuator limit; x: run ended")))
        name = f"{TABLE_FILES[fig]}_sampled.png"
        rows = [("paper-mfqp", r) for r in setup.rates_hz] + [("sampled", r) for r in setup.rates_hz]
        tasks.append((name, "plot_arm", (sub, fig, cons, rows, os.path.join(out, name), u_max,
                                         f"{short}, {cons} limit, sampled feedback (zero-order hold): the paper's "
                                         f"(MFQP) vs the default SampledDataFilter on the CLF-only torque")))
    return tasks


def _plot(func: str, args) -> tuple[int, int]:
    from . import plots as paper_plots

    return getattr(paper_plots, func)(*args)


def reproduce(out: str, setup: Setup | None = None, figures=FIGURES, jobs: int | None = None) -> dict:
    """Run the figures' simulations and write PNGs and tables to ``out``. Returns the summary dict."""
    setup = setup or Setup()
    jobs = min(2, os.cpu_count() or 1) if jobs is None else int(jobs)
    t0 = time.perf_counter()
    runs = build_runs(setup, figures)
    pool = _pool(jobs) if jobs > 1 else None
    try:
        results = run_all(runs, setup, jobs, pool=pool)
        tasks = _plot_tasks(results, setup, figures, out)
        if pool is None:
            sizes = [_plot(f, a) for _, f, a in tasks]
        else:
            sizes = list(pool.map(_plot, [f for _, f, _ in tasks], [a for _, _, a in tasks]))
    finally:
        if pool is not None:
            pool.shutdown()
    pngs = {name: size for (name, _, _), size in zip(tasks, sizes)}
    wall = time.perf_counter() - t0
    tables = {}
    for fig in figures:
        tables[fig] = make_table(fig, results, setup)
        write_table(tables[fig], os.path.join(out, TABLE_FILES[fig]))
    systems = {"pendulum"} if "fig2" in figures else set()
    if {"fig3", "fig4"} & set(figures):
        systems.add("arm")
    checks = [c for c in constants_check(setup) if c["system"] in systems]
    summary = {
        "command": "safe-energy-gym reproduce" + (" --quick" if setup.quick else ""),
        "quick": setup.quick,
        "wall_s": wall,
        "jobs": jobs,
        "figures": {k: {"width": v[0], "height": v[1]} for k, v in pngs.items()},
        "constants_check": checks,
        "tables": tables,
    }
    with open(os.path.join(out, "reproduce.json"), "w") as fh:
        json.dump(_jsonable(summary), fh, indent=1)
    with open(os.path.join(out, "reproduce.md"), "w") as fh:
        fh.write(format_report(summary, setup))
    return summary


# ------------------------------------------------------------------------------------------------ tables


def _jsonable(x):
    if hasattr(x, "item") and not isinstance(x, (list, tuple, dict, str)):  # numpy scalar
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def make_table(fig: str, results, setup: Setup) -> dict:
    """The table of one figure: {"figure", "title", "parameters", "columns", "rows"}."""
    rows = []
    for res in results:
        if res["run"]["figure"] != fig:
            continue
        m = res["metrics"]
        rows.append({k: m.get(k) for k in TABLE_COLUMNS})
    return {"figure": fig, "title": TITLES[fig], "parameters": setup.describe(fig), "columns": TABLE_COLUMNS,
            "rows": rows}


def _fmt(v, col: str = "") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "**yes**" if (v and col == "violation") else ("yes" if v else "no")
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan"
        if col == "mass_kg":
            return f"{v:g}"
        return f"{v:.3g}"
    return str(v)


MD_COLUMNS = [
    ("constraint", "constraint"), ("controller", "controller"), ("feedback", "feedback"), ("mass_kg", "m (kg)"),
    ("min_h", "min h"), ("peak_torque_Nm", "peak torque (N m)"), ("exceeds_actuator_limit", "> actuator limit"),
    ("final_tracking_error_m", "final error (m)"), ("violation", "violation"), ("t_violation_s", "t viol (s)"),
    ("simulated_s", "simulated (s)"), ("uncertified_ticks", "uncertified ticks"), ("status", "status"),
]


COLUMN_NOTES = (
    "Columns: *min h* = minimum of h over the run (arm box: h1 h2 of (67), negative outside); *peak torque* = "
    "max_i |u_i| over the applied torques (the paper's formulations are not clipped; the actuator limit is the "
    "envs'); *final error* = |p - target| at the end (arm); *violation* = h <= 0 at an accepted solver step "
    "(continuous) or RK4 step (ZOH), or divergence (joint speed > guard); *t viol* = first such time; the paper's "
    "formulations stop there (their barrier is undefined for h <= 0), the others continue; *uncertified ticks* = "
    "the filter's own count (SampledDataFilter: no torque it could prove admissible; PaperFilter: |u| > u_max "
    "or outside the set)."
)


def format_table_md(table: dict) -> str:
    lines = [f"### {table['title']}", "", "Parameters (source in brackets; *chosen* = the paper is silent):", ""]
    for k, v in table["parameters"].items():
        src = v["source"]
        src = f"*{src}*" if src == "chosen" else src
        lines.append(f"- {k}: {v['value']} [{src}]")
    lines += ["", COLUMN_NOTES, "", "| " + " | ".join(h for _, h in MD_COLUMNS) + " |",
              "|" + "---|" * len(MD_COLUMNS)]
    for r in table["rows"]:
        lines.append("| " + " | ".join(_fmt(r.get(k), k) for k, _ in MD_COLUMNS) + " |")
    lines.append("")
    return "\n".join(lines)


def write_table(table: dict, stem: str) -> None:
    with open(stem + ".json", "w") as fh:
        json.dump(_jsonable(table), fh, indent=1)
    with open(stem + ".md", "w") as fh:
        fh.write(format_table_md(table))


def summarize(tables: dict) -> list[dict]:
    """Per (figure, constraint, controller, feedback): the masses with a violation and the peak torque."""
    groups: dict = {}
    for fig, tab in tables.items():
        for r in tab["rows"]:
            key = (fig, r["constraint"], r["controller"], r["feedback"])
            g = groups.setdefault(key, {"masses": [], "violated": [], "peak": 0.0, "early": []})
            g["masses"].append(r["mass_kg"])
            if r["violation"]:
                g["violated"].append(r["mass_kg"])
            if r["peak_torque_Nm"] is not None and math.isfinite(r["peak_torque_Nm"]):
                g["peak"] = max(g["peak"], r["peak_torque_Nm"])
            if r["status"] != "ok" and not r["status"].startswith("stopped"):
                g["early"].append(f"{r['mass_kg']:g} kg: {r['status']}")
    out = []
    for (fig, cons, ctl, fb), g in groups.items():
        out.append({"figure": fig, "constraint": cons, "controller": ctl, "feedback": fb,
                    "holds": not g["violated"], "violated_masses": g["violated"], "masses": g["masses"],
                    "max_peak_torque_Nm": g["peak"], "notes": g["early"]})
    return out


# ------------------------------------------------------------------------------------------------ constants


def constants_check(setup: Setup) -> list[dict]:
    """The paper's constants against what the masses need (Property 1 via (21), Property 2 (a), (e)).

    Pendulum: E/theta_dot^2 = m/2, |G| <= m g/L, D_s = m. Arm (m1 = m2 = m, over a 21 x 21 grid of the
    box, elbow branch of ``ik``): E/|qdot|^2 in [lambda_min(D)/2, lambda_max(D)/2], max |G|, and the Schur
    complement D_s of D_e (70) eliminating y_e_ddot (for (73)/(74)).
    """
    import numpy as np

    from ..envs.arm_reach import ik
    from ..models import PAPER_ARM_POSITION, PAPER_ARM_VELOCITY, PAPER_PENDULUM, TwoLinkArm

    out = []
    g = 9.81
    for m in setup.masses:
        b = PAPER_PENDULUM
        out.append({"system": "pendulum", "constants": "Table II", "mass_kg": m,
                    "quantity": "E/theta_dot^2 = m/2 (needs c_l <= it <= c_u, (21))", "value": m / 2,
                    "c_l": b.c_l, "c_u": b.c_u, "ok": b.c_l <= m / 2 <= b.c_u})
        out.append({"system": "pendulum", "constants": "Table II", "mass_kg": m,
                    "quantity": "max |G| = m g/L (needs <= c_u, (21)/(63))", "value": m * g,
                    "c_l": b.c_l, "c_u": b.c_u, "ok": m * g <= b.c_u})
        out.append({"system": "pendulum", "constants": "Table II", "mass_kg": m,
                    "quantity": "D_s = m (needs c_l <= it, law after (65))", "value": m,
                    "c_l": b.c_l, "c_u": b.c_u, "ok": b.c_l <= m <= b.c_u})
    arm = TwoLinkArm()
    xs = np.linspace(setup.arm_box_lower[0], setup.arm_box_upper[0], 21)
    ys = np.linspace(setup.arm_box_lower[1], setup.arm_box_upper[1], 21)
    qs = [ik((x, y)) for x in xs for y in ys]
    for m in setup.masses:
        ms = (m, m)
        lam_lo, lam_hi, g_hi, ds_lo, ds_hi = math.inf, 0.0, 0.0, math.inf, 0.0
        for q in qs:
            D = arm.inertia(q, ms)
            ev = np.linalg.eigvalsh(D)
            lam_lo, lam_hi = min(lam_lo, float(ev[0]) / 2), max(lam_hi, float(ev[1]) / 2)
            g_hi = max(g_hi, float(np.linalg.norm(arm.gravity(q, ms))))
            J = arm.jacobian(q)
            Ji = np.linalg.inv(J)
            De = Ji.T @ D @ Ji
            ds = float(De[0, 0] - De[0, 1] ** 2 / De[1, 1])
            ds_lo, ds_hi = min(ds_lo, ds), max(ds_hi, ds)
        for b, label in ((PAPER_ARM_POSITION, "Table III position"), (PAPER_ARM_VELOCITY, "Table III velocity")):
            out.append({"system": "arm", "constants": label, "mass_kg": m,
                        "quantity": "E/|qdot|^2 range over the box (needs within [c_l, c_u], (21))",
                        "value": [lam_lo, lam_hi], "c_l": b.c_l, "c_u": b.c_u,
                        "ok": b.c_l <= lam_lo and lam_hi <= b.c_u})
            out.append({"system": "arm", "constants": label, "mass_kg": m,
                        "quantity": "max |G| over the box (needs <= c_u, (21) / Property 2 (e))", "value": g_hi,
                        "c_l": b.c_l, "c_u": b.c_u, "ok": g_hi <= b.c_u})
            if label.endswith("velocity"):
                out.append({"system": "arm", "constants": label, "mass_kg": m,
                            "quantity": "Schur complement D_s of D_e (73) over the box (needs within [c_l, c_u], "
                                        "Property 2 (a))", "value": [ds_lo, ds_hi], "c_l": b.c_l, "c_u": b.c_u,
                            "ok": b.c_l <= ds_lo and ds_hi <= b.c_u})
    return out


# ------------------------------------------------------------------------------------------------ report


def _v(x) -> str:
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(f"{v:.3g}" for v in x) + "]"
    return f"{x:.3g}"


PAPER_CONTROLLERS = ("paper-law", "paper-rows", "paper-mfqp")


def findings(summary: dict) -> list[str]:
    """Data-driven sentences: where the paper's formulations and the default one hold."""
    rows = [r for t in summary["tables"].values() for r in t["rows"]]

    def group(pred):
        g = [r for r in rows if pred(r)]
        nv = [r for r in g if r["violation"]]
        peaks = [r["peak_torque_Nm"] for r in g if r["peak_torque_Nm"] is not None]
        over = [r for r in g if r["exceeds_actuator_limit"]]
        return g, nv, (max(peaks) if peaks else float("nan")), over

    def where(rs):
        by: dict = {}
        for r in rs:
            by.setdefault(f"{r['figure']} {r['constraint']} {r['controller']}", []).append(f"{r['mass_kg']:g}")
        return ", ".join(f"{k} ({'/'.join(v)} kg)" for k, v in by.items())

    out = []
    g, nv, peak, over = group(lambda r: r["controller"] in PAPER_CONTROLLERS and r["feedback"] == "continuous")
    if g:
        s = (f"Continuous feedback (the setting of Theorems 1-3), the paper's formulations: h stayed > 0 in "
             f"{len(g) - len(nv)} of {len(g)} runs")
        s += f"; violated in: {where(nv)}." if nv else "."
        per_fig = []
        for fig in summary["tables"]:
            _, _, p_fig, _ = group(lambda r, fig=fig: r["figure"] == fig and r["controller"] in PAPER_CONTROLLERS
                                   and r["feedback"] == "continuous")
            if math.isfinite(p_fig):
                per_fig.append(f"{fig} {p_fig:.2g} N m")
        s += (f" The torque they command is not bounded: peak {peak:.2g} N m ({'; '.join(per_fig)}), above the "
              f"envs' actuator limit in {len(over)} of {len(g)} runs.")
        out.append(s)
    g, nv, _, _ = group(lambda r: r["controller"] == "clf-only")
    if g:
        out.append(f"CLF only (top of Figs. 3, 4): the constraint was violated in {len(nv)} of {len(g)} runs, so the "
                   f"CBF rows are what keeps the arm safe in continuous time.")
    fbs = sorted({float(r["feedback"].split()[1]) for r in rows if r["feedback"].startswith("ZOH")}, reverse=True)
    for hz in fbs:
        fb = f"ZOH {hz:g} Hz"
        g, nv, peak, _ = group(lambda r, fb=fb: r["controller"] in PAPER_CONTROLLERS and r["feedback"] == fb)
        gs, nvs, peaks, overs = group(lambda r, fb=fb: r["controller"] == "sampled" and r["feedback"] == fb)
        s = f"Sampled feedback at {hz:g} Hz: the paper's formulations violated in {len(nv)} of {len(g)} runs"
        s += f" ({where(nv)}; peak torque {peak:.2g} N m)" if nv else ""
        s += f"; the default SampledDataFilter in {len(nvs)} of {len(gs)}"
        if nvs:
            unc = [r for r in nvs if (r.get("uncertified_ticks") or 0) > 0]
            s += (f" ({where(nvs)}; the filter reported uncertified ticks in {len(unc)} of these: it knows it "
                  f"cannot certify them)")
        s += f", peak torque {peaks:.3g} N m (limit respected: {'yes' if not overs else 'no'})."
        figs = sorted({r["figure"] for r in gs if r.get("filter_config_certified") is False})
        if figs:
            s += (f" The filter itself declares its guarantee's conditions unmet (`guarantee['certified_config']` "
                  f"False) at this rate for {', '.join(figs)}.")
        out.append(s)
    bad = [c for c in summary.get("constants_check", []) if not c["ok"]]
    if bad:
        items = "; ".join(f"{c['system']} {c['constants']} at {c['mass_kg']:g} kg: {c['quantity'].split(' (')[0]} = "
                          f"{_v(c['value'])} vs c_l = {c['c_l']:g}, c_u = {c['c_u']:g}" for c in bad)
        out.append(f"The paper's constants do not cover the masses simulated ({len(bad)} checks fail): {items}. "
                   f"So the continuous-time runs above that held did so without the premise of Theorems 1-3 "
                   f"(the bounds (21) / Property 2 are sufficient, not necessary, for these trajectories).")
    return out


def format_report(summary: dict, setup: Setup) -> str:
    """reproduce.md: where each formulation holds, the constants check, then every table."""
    lines = ["# Reproduction of the paper's Figs. 2-4", ""]
    lines.append(f"Generated by `{summary['command']}` in {summary['wall_s']:.0f} s ({summary['jobs']} worker "
                 f"process(es)). Continuous feedback = the controller inside scipy `{setup.ode_method}` (the "
                 f"setting of the paper's Theorems 1-3); ZOH = evaluated once per period and held.")
    if setup.quick:
        lines += ["", "**Quick mode: one mass, shortened durations; not the paper's figures.**"]
    lines += ["", "## Findings (generated from the tables below)", ""]
    lines += [f"- {f}" for f in findings(summary)]
    lines += ["", "## Where each formulation holds", "",
              "| figure | constraint | controller | feedback | holds for all masses | violated at (kg) | "
              "max peak torque (N m) | notes |", "|---|---|---|---|---|---|---|---|"]
    for s in summarize(summary["tables"]):
        lines.append(
            f"| {s['figure']} | {s['constraint']} | {s['controller']} | {s['feedback']} | "
            f"{'yes' if s['holds'] else '**no**'} | {', '.join(f'{m:g}' for m in s['violated_masses']) or '-'} | "
            f"{s['max_peak_torque_Nm']:.3g} | {'; '.join(s['notes']) or '-'} |")
    lines += ["", "## The paper's constants against the masses", "",
              "| system | constants | m (kg) | quantity | value | c_l | c_u | covered |", "|---|---|---|---|---|---|---|---|"]
    for c in summary["constants_check"]:
        lines.append(f"| {c['system']} | {c['constants']} | {c['mass_kg']:g} | {c['quantity']} | {_v(c['value'])} | "
                     f"{c['c_l']:g} | {c['c_u']:g} | {'yes' if c['ok'] else '**no**'} |")
    lines += ["", "## Figures", ""]
    for name in summary["figures"]:
        lines.append(f"![{name}]({name})")
        lines.append("")
    lines += ["## Tables", ""]
    for fig in summary["tables"]:
        lines.append(format_table_md(summary["tables"][fig]))
    return "\n".join(lines)


__all__ = ["add_arguments", "run_cli", "reproduce", "run_all", "make_table", "constants_check", "summarize",
           "TABLE_COLUMNS"]
