"""Benchmarks that publish figures (never timed asserts): ``safe-energy-gym bench [filter|env|train|safety|all]``.

Each part returns records ``{"name", "value", "unit", "context"}``; :func:`run_bench` writes them to
``bench.json`` and a readable ``bench.md`` in the output folder, with the machine in every context.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
from pathlib import Path

PARTS = ("filter", "env", "train", "safety")


def _mujoco_safety(env_ids, quick: bool, sopts: dict, progress=None) -> tuple[list[dict], list[dict]]:
    """``bench safety --envs mujoco``: the MuJoCo ids' adversarial episodes
    (:func:`safe_energy_gym.mujoco.bench.safety_records`: corner and random scales, filtered at every
    physics step, and unfiltered), as records and as rows of the safety table. Needs the [mujoco] extra."""
    from ..errors import InvalidParameterError

    try:
        from ..mujoco.bench import safety_records
    except ImportError as exc:  # mujoco missing
        raise InvalidParameterError(
            f"bench safety --envs mujoco: {exc}; install the extra: pip install \"safe-energy-gym[mujoco]\"."
        ) from None
    steps = sopts.get("steps", 15 if quick else 50)
    n_random = sopts.get("n_random", 1 if quick else 2)
    recs, rows = [], []
    for env_id in env_ids:
        got = safety_records(env_id, steps=steps, n_random=n_random)
        recs += [{**r, "context": str(r["context"])} for r in got]
        name = env_id.split("/")[-1]
        for label in ("unfiltered", "filtered"):
            v = {r["name"].rsplit("/", 1)[-1]: r["value"] for r in got if f"/{label}/" in r["name"]}
            row = {"env": name, "constraint": "task box + joint range" if "Reacher" in name else "task box",
                   "filter": "sampled/closed-form (every physics step)" if label == "filtered" else "none",
                   "episodes": int(v["episodes"]), "violating_episodes": int(v["violating_episodes"]),
                   "steps": int(v["ticks"]), "violating_steps": int(v["violation_ticks"]), "h_min": float("nan"),
                   "peak_torque": v["peak_torque"], "intervention_rate": v["intervention_ticks"] / max(v["ticks"], 1),
                   "uncertified_ticks": int(v["uncertified_ticks"]), "fallbacks": 0}
            rows.append(row)
            if progress is not None:
                progress(row)
    return recs, rows


def machine() -> str:
    """CPU, cores, Python and package versions, for the records' context."""
    import gymnasium
    import numpy
    import osqp

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    from .. import __version__

    return (
        f"{cpu}; {os.cpu_count()} cores; Python {platform.python_version()}; safe_energy_gym {__version__}; "
        f"numpy {numpy.__version__}; gymnasium {gymnasium.__version__}; osqp {getattr(osqp, '__version__', '?')}"
    )


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def run_bench(which: str = "all", out: str | os.PathLike = "bench-out", quick: bool = False,
              progress=None, safety: dict | None = None, env: dict | None = None, filter: dict | None = None,
              train: dict | None = None) -> list[dict]:
    """Run one part (or ``all``), write ``bench.json`` and ``bench.md`` into ``out``; return the records.

    ``safety``: options for the safety part (``n_random``, ``steps``, ``filters``, ``env_ids``, ``tick_hz``;
    see :func:`.safety.run`); ``env``, ``filter``, ``train``: options of those parts (``n_envs``: a list of
    env counts; see each part's ``run``). Options that are None are left at the part's default.
    """
    def opts(d: dict | None) -> dict:
        return {k: v for k, v in (d or {}).items() if v is not None}

    from ..errors import InvalidParameterError
    from .episodes import MUJOCO_ENV_IDS

    parts = PARTS if which == "all" else (which,)
    if any(p not in PARTS for p in parts):
        raise InvalidParameterError(f"bench: got {which!r}; expected one of {list(PARTS) + ['all']}.")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"--out: {out} is an existing file; expected a folder (it is created).")
    out.mkdir(parents=True, exist_ok=True)
    ctx = machine()
    records: list[dict] = []
    md: list[str] = [f"# safe_energy_gym benchmarks\n\nMachine: {ctx}\n"]
    for part in parts:
        if part == "filter":
            from .filter import run as run_filter

            recs = run_filter(quick=quick, **opts(filter))
        elif part == "env":
            from .env import run as run_env

            recs = run_env(quick=quick, **opts(env))
        elif part == "train":
            from .train import run as run_train

            recs = run_train(quick=quick, **opts(train))
        else:
            from .safety import format_table
            from .safety import run as run_safety

            sopts = opts(safety)
            mj_ids = [e for e in sopts.get("env_ids", []) if e in MUJOCO_ENV_IDS]
            if mj_ids:
                sopts["env_ids"] = [e for e in sopts["env_ids"] if e not in MUJOCO_ENV_IDS]
            recs, rows = ([], []) if mj_ids and not sopts["env_ids"] else run_safety(quick=quick, progress=progress, **sopts)
            if mj_ids:
                mj_recs, mj_rows = _mujoco_safety(mj_ids, quick, sopts, progress)
                recs += mj_recs
                rows += mj_rows
            md.append("## safety\n\n" + format_table(rows) + "\n")
        for r in recs:
            r["context"] = f"{r.get('context', '')}; {ctx}".lstrip("; ")
        records += recs
        if part != "safety":
            md.append(f"## {part}\n\n| name | value | unit |\n|---|---|---|")
            md += [f"| {r['name']} | {r['value']:.4g} | {r['unit']} |" for r in recs]
            md.append("")
    _write_atomic(out / "bench.json", json.dumps(records, indent=1))
    _write_atomic(out / "bench.md", "\n".join(md) + "\n")
    return records
