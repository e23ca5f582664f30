"""PNG plots of an evaluation (matplotlib on the Agg backend, imported lazily: the ``plot`` extra).

- ``eval_h.png``: h over time for the traced episodes, one panel per (filter, mass), with the limit h = 0;
- ``eval_torque.png``: the agent's torque vs the applied one (first episode per (filter, mass));
- ``eval_per_mass.png``: per-mass bars of violation steps and mean return, one bar per filter.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .deps import import_pyplot

COLORS = {"sampled": "tab:green", "energy": "tab:green", "paper": "tab:olive", "model-based": "tab:orange", "none": "tab:red"}


def _grid(plt, nrows: int, ncols: int, w: float = 3.0, h: float = 2.2):
    fig, axes = plt.subplots(nrows, ncols, figsize=(w * ncols, h * nrows), squeeze=False, sharex=True)
    return fig, axes


def _save(fig, path: Path) -> Path:
    import io

    from .storage import write_bytes_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    write_bytes_atomic(path, buf.getvalue())
    return path


def plot_h(result: dict, path: Path) -> Path:
    """h (min over each step's ticks) vs time per (filter row, mass column), h = 0 dashed red."""
    plt = import_pyplot()
    filters, masses = result["filters"], result["masses"]
    fig, axes = _grid(plt, len(filters), len(masses))
    top = max((float(np.max(t.h)) for t in result["traces"]), default=1.0)
    top = max(top, 1e-6)
    for i, f in enumerate(filters):
        for j, m in enumerate(masses):
            ax = axes[i][j]
            for t in (t for t in result["traces"] if t.filter == f and t.mass == m):
                time = (np.arange(len(t.h)) + 1) * t.dt
                ax.plot(time, t.h, lw=1.0, color=COLORS.get(f), alpha=0.5 + 0.5 / (1 + t.episode))
            ax.axhline(0.0, color="red", ls="--", lw=1.0)
            ax.axhspan(-0.5 * top, 0.0, color="red", alpha=0.06)
            ax.set_ylim(-0.5 * top, 1.1 * top)
            if i == 0:
                ax.set_title(f"{m:g} kg", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{f}\nh", fontsize=9)
            if i == len(filters) - 1:
                ax.set_xlabel("t (s)", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle("constraint value h over time (h = 0: the limit; below it: violation, clipped)", fontsize=10)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_torque(result: dict, path: Path) -> Path:
    """Agent torque (dashed) vs applied torque (solid), first traced episode per (filter, mass)."""
    plt = import_pyplot()
    filters, masses = result["filters"], result["masses"]
    fig, axes = _grid(plt, len(filters), len(masses))
    for i, f in enumerate(filters):
        for j, m in enumerate(masses):
            ax = axes[i][j]
            t = next((t for t in result["traces"] if t.filter == f and t.mass == m and t.episode == 0), None)
            if t is not None:
                time = (np.arange(len(t.h)) + 1) * t.dt
                for k in range(t.u_agent.shape[1]):
                    ax.plot(time, t.u_agent[:, k], ls="--", lw=0.9, color=f"C{2 * k}", label=f"agent u{k + 1}")
                    ax.plot(time, t.u_applied[:, k], lw=0.9, color=f"C{2 * k + 1}", label=f"applied u{k + 1}")
            if i == 0:
                ax.set_title(f"{m:g} kg", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{f}\ntorque (N m)", fontsize=9)
            if i == len(filters) - 1:
                ax.set_xlabel("t (s)", fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=6, loc="best")
    fig.suptitle("torque: agent (dashed) vs applied after the filter (solid), last tick of each step", fontsize=10)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_per_mass(result: dict, path: Path) -> Path:
    """Bars per mass: violation steps (left) and mean return (right), one bar per filter."""
    plt = import_pyplot()
    filters, masses = result["filters"], result["masses"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.4))
    x = np.arange(len(masses))
    w = 0.8 / len(filters)
    for i, f in enumerate(filters):
        rows = {r["mass"]: r for r in result["rows"] if r["filter"] == f}
        viol = [rows[m]["violation_steps"] for m in masses]
        ret = [rows[m]["mean_return"] for m in masses]
        err = [rows[m]["std_return"] for m in masses]
        a1.bar(x + (i - (len(filters) - 1) / 2) * w, viol, w, label=f, color=COLORS.get(f))
        a2.bar(x + (i - (len(filters) - 1) / 2) * w, ret, w, yerr=err, label=f, color=COLORS.get(f))
    for ax, title in ((a1, f"violation steps ({result['episodes']} episodes per mass)"), (a2, "mean return")):
        ax.set_xticks(x, [f"{m:g}" for m in masses])
        ax.set_xlabel("mass (kg)")
        ax.set_title(title, fontsize=10)
    a1.legend(fontsize=8)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_all(result: dict[str, Any], out: str | os.PathLike[str]) -> list[Path]:
    """All three plots into ``out``; returns the paths."""
    out = Path(out)
    return [plot_h(result, out / "eval_h.png"), plot_torque(result, out / "eval_torque.png"),
            plot_per_mass(result, out / "eval_per_mass.png")]
