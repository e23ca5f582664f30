"""Evaluate a saved agent over a grid of fixed masses, with each safety filter: :func:`evaluate`.

For every filter (``sampled``, ``paper``, ``model-based``, ``none``; ``energy``, the old name of ``sampled``, is accepted and keeps its label), mass and episode the agent (its saved
model and observation normalization) runs one full episode from ``reset(seed=seed + episode,
options={"mass": m})``, so every filter and mass sees the same targets and initial states. A row per
(filter, mass): mean return, episodes with a violation, violating steps (cost > 0), intervention rate
(steps where the filter changed the torque), min h. :func:`write_results` writes ``eval.json`` and
``eval.md`` (under an exclusive lock on that folder); :mod:`~safe_energy_gym.agents.plots` draws the
traces.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ..errors import InvalidParameterError
from .config import SAFETY_CHOICES, SAFETY_NAMES, TrainConfig
from .envs import make_env
from .storage import (
    VECNORMALIZE,
    RunDirError,
    check_run_dir,
    env_spaces,
    load_config,
    load_model,
    load_vecnormalize,
    lock_run_dir,
    make_dirs,
    write_json_atomic,
    write_text_atomic,
)

DEFAULT_MASSES = (0.1, 0.3, 1.0, 3.0, 10.0)
DEFAULT_FILTERS = ("sampled", "model-based", "none")
DEFAULT_EPISODES = 5
DEFAULT_SEED = 10_000


@dataclass
class EpisodeTrace:
    """One episode's signals per agent step: h_min (constraint value, min over the step's ticks), u_agent and
    u_applied (N m, shape (T, n)), reward; time in s is ``t = (k + 1) * dt``."""

    filter: str
    mass: float
    episode: int
    dt: float
    h: np.ndarray
    u_agent: np.ndarray
    u_applied: np.ndarray
    reward: np.ndarray


@dataclass
class Agent:
    """A loaded run: its config, the SB3 model and the observation normalizer (or None)."""

    config: TrainConfig
    model: Any
    obs_norm: Any = None
    run_dir: Path = field(default_factory=Path)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        if self.obs_norm is not None and self.obs_norm.norm_obs:
            obs = self.obs_norm.normalize_obs(obs).astype(np.float32)
        action, _ = self.model.predict(obs, deterministic=deterministic)
        return np.asarray(action, dtype=np.float32)


def load_agent(run_dir: str | os.PathLike[str], device: str = "cpu") -> Agent:
    """Load ``model.zip``, ``config.json`` and ``vecnormalize.pkl`` from a ``train`` run folder.

    Each file is checked (:class:`~safe_energy_gym.agents.storage.RunDirError` naming the damaged one);
    the folder is read under a shared lock (a ``train`` of it in progress is a ``RunDirBusyError``). A run
    folder is trusted code: ``vecnormalize.pkl`` is a pickle and SB3 unpickles parts of ``model.zip``.
    """
    from .deps import import_sb3

    run_dir = check_run_dir(run_dir)
    with lock_run_dir(run_dir, exclusive=False, what="evaluate"):
        config = load_config(run_dir, "evaluate")
        import_sb3(config.torch_threads)
        _check_device(device)
        spaces = env_spaces(config)
        model = load_model(run_dir, "evaluate", device=device, spaces=spaces)
        obs_norm = load_vecnormalize(run_dir, "evaluate", observation_space=spaces[0])
        if obs_norm is None and config.normalize_obs:
            raise RunDirError(f"evaluate: {run_dir} holds no {VECNORMALIZE}, but the agent was trained on "
                              "normalized observations; restore it from a copy of the run folder.")
    return Agent(config=config, model=model, obs_norm=obs_norm, run_dir=run_dir)


def _check_device(device) -> None:
    import torch

    try:
        torch.device(device)
    except (RuntimeError, TypeError, ValueError) as exc:
        raise InvalidParameterError(f"--device: got {device!r}; expected cpu, cuda, cuda:N or auto.") from exc


def run_episode(agent: Agent, env: gym.Env, mass: float, seed: int, deterministic: bool = True,
                frames: list[Any] | None = None) -> tuple[dict[str, Any], tuple[np.ndarray, ...]]:
    """One episode at ``mass`` (kg); returns (stats dict, per-step arrays). ``frames``: append rgb frames."""
    obs, info = env.reset(seed=seed, options={"mass": mass})
    u_scale = np.asarray(env.unwrapped.u_agent, dtype=np.float64)  # type: ignore[attr-defined]
    if frames is not None:
        frames.append(env.render())
    hs, ua, uap, rs = [], [], [], []
    viol = interventions = 0
    success = False
    done = False
    while not done:
        action = agent.act(obs, deterministic)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        hs.append(info["h_min"])
        rs.append(reward)
        s = info.get("safety")
        if s is not None:
            ua.append(np.asarray(s["u_agent"], dtype=np.float64))
            uap.append(np.asarray(s["u_applied"], dtype=np.float64))
            interventions += bool(s["intervened"])
        else:
            ua.append(np.clip(action.astype(np.float64), -1, 1) * u_scale)
            uap.append(np.asarray(info["u_applied"], dtype=np.float64))
        viol += info["cost"] > 0
        success = bool(info.get("is_success", False))
        if frames is not None:
            frames.append(env.render())
    steps = len(rs)
    stats = {"return": float(np.sum(np.asarray(rs, dtype=np.float64))), "steps": steps, "violation_steps": int(viol),
             "interventions": int(interventions), "h_min": float(np.min(hs)), "success": success}
    return stats, (np.asarray(hs), np.asarray(ua), np.asarray(uap), np.asarray(rs))


def _check_grid(masses, episodes, filters) -> tuple[tuple[float, ...], int, tuple[str, ...]]:
    masses = tuple(float(m) for m in masses)
    if not masses or any(not (math.isfinite(m) and m > 0) for m in masses):
        raise InvalidParameterError(f"--masses: got {list(masses)}; expected one or more finite masses > 0 (kg).")
    if not isinstance(episodes, int) or episodes < 1:
        raise InvalidParameterError(f"--episodes: got {episodes!r}; expected an integer >= 1.")
    filters = tuple(filters)
    bad = [f for f in filters if f not in SAFETY_CHOICES]
    if not filters or bad:
        raise InvalidParameterError(
            f"--filters: got {list(filters)}; expected one or more of {', '.join(SAFETY_NAMES)}."
        )
    return masses, episodes, filters


def evaluate(run_dir: str | os.PathLike[str], masses: Iterable[float] = DEFAULT_MASSES,
             episodes: int = DEFAULT_EPISODES, filters: Iterable[str] = DEFAULT_FILTERS,
             seed: int = DEFAULT_SEED, backend: str | None = None, deterministic: bool = True,
             trace_episodes: int = 3, device: str = "cpu", progress: Callable[[dict[str, Any]], object] | None = None,
             agent: Agent | None = None) -> dict[str, Any]:
    """Run the agent in ``run_dir`` over ``masses`` x ``episodes`` with each of ``filters``.

    Returns ``{"run_dir", "config", "masses", "episodes", "filters", "seed", "rows", "totals", "traces"}``:
    ``rows`` one dict per (filter, mass) (see the module docstring), ``totals`` per filter, ``traces`` the
    :class:`EpisodeTrace` of the first ``trace_episodes`` episodes per (filter, mass) (not JSON).
    ``progress(row)`` is called after each row.
    """
    masses, episodes, filters = _check_grid(masses, episodes, filters)
    agent = agent or load_agent(run_dir, device=device)
    cfg = agent.config
    backend = backend or cfg.backend
    rows, traces = [], []
    for flt in filters:
        env = make_env(cfg.env_id, cfg.constraint, flt, backend, cfg.mass_range, tally=False)
        dt = env.unwrapped.agent_dt  # type: ignore[attr-defined]
        try:
            for m in masses:
                eps = []
                for k in range(episodes):
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # a mass outside mass_range is reported in the row
                        st, (h, ua, uap, r) = run_episode(agent, env, m, seed + k, deterministic)
                    eps.append(st)
                    if k < trace_episodes:
                        traces.append(EpisodeTrace(flt, m, k, dt, h, ua, uap, r))
                rets = np.array([e["return"] for e in eps])
                steps = sum(e["steps"] for e in eps)
                row = {
                    "filter": flt, "mass": m, "episodes": episodes,
                    "mean_return": float(rets.mean()), "std_return": float(rets.std()),
                    "episodes_with_violation": sum(e["violation_steps"] > 0 for e in eps),
                    "violation_steps": sum(e["violation_steps"] for e in eps),
                    "intervention_rate": sum(e["interventions"] for e in eps) / steps,
                    "h_min": min(e["h_min"] for e in eps),
                    "success_rate": sum(e["success"] for e in eps) / episodes,
                    "steps": steps,
                    "in_mass_range": bool(cfg.mass_range[0] <= m <= cfg.mass_range[1]),
                }
                rows.append(row)
                if progress is not None:
                    progress(row)
        finally:
            env.close()
    totals = {}
    for flt in filters:
        rs = [r for r in rows if r["filter"] == flt]
        totals[flt] = {
            "mean_return": float(np.mean([r["mean_return"] for r in rs])),
            "episodes_with_violation": sum(r["episodes_with_violation"] for r in rs),
            "episodes": sum(r["episodes"] for r in rs),
            "violation_steps": sum(r["violation_steps"] for r in rs),
            "intervention_rate": sum(r["intervention_rate"] * r["steps"] for r in rs) / sum(r["steps"] for r in rs),
            "h_min": min(r["h_min"] for r in rs),
        }
    return {"run_dir": str(run_dir), "config": cfg.to_dict(), "masses": list(masses), "episodes": episodes,
            "filters": list(filters), "seed": seed, "backend": backend, "deterministic": deterministic,
            "rows": rows, "totals": totals, "traces": traces}


HEADER = ("filter", "mass (kg)", "mean return", "episodes with violation", "violation steps",
          "intervention rate", "min h")


def format_row(r: dict) -> list[str]:
    mass = f"{r['mass']:g}" + ("" if r.get("in_mass_range", True) else " (outside range)")
    return [r["filter"], mass, f"{r['mean_return']:.1f} ± {r['std_return']:.1f}",
            f"{r['episodes_with_violation']}/{r['episodes']}", str(r["violation_steps"]),
            f"{r['intervention_rate']:.3f}", f"{r['h_min']:.3g}"]


def format_table(rows: Iterable[dict[str, Any]]) -> str:
    """A Markdown table of the rows (what ``evaluate`` prints and writes as ``eval.md``)."""
    cells = [list(HEADER)] + [format_row(r) for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(HEADER))]
    lines = ["| " + " | ".join(c.ljust(w) for c, w in zip(cells[0], widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(row, widths)) + " |" for row in cells[1:]]
    return "\n".join(lines)


def write_results(result: dict[str, Any], out: str | os.PathLike[str]) -> list[Path]:
    """Write ``eval.json`` and ``eval.md`` into ``out``; return their paths."""
    out = Path(out)
    make_dirs(out)
    data = {k: v for k, v in result.items() if k != "traces"}
    cfg = result["config"]
    md = (f"# Evaluation of {result['run_dir']}\n\n"
          f"Env {cfg['env_id']} ({cfg['constraint']} constraint), trained with safety filter `{cfg['safety']}`; "
          f"{result['episodes']} episodes per mass, seeds {result['seed']}..{result['seed'] + result['episodes'] - 1}, "
          f"{'deterministic' if result['deterministic'] else 'stochastic'} actions, backend {result['backend']}. "
          "Violation steps: agent steps (1/50 s) with h <= 0 at any actuator tick; min h: the lowest constraint "
          "value seen (h <= 0 is outside the limit).\n\n" + format_table(result["rows"]) + "\n")
    paths = [out / "eval.json", out / "eval.md"]
    with lock_run_dir(out, exclusive=True, what="evaluate --out"):
        write_json_atomic(paths[0], data)
        write_text_atomic(paths[1], md)
    return paths
