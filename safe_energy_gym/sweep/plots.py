"""PNG plots of a sweep (matplotlib on Agg, the ``plot`` extra), from the rows of ``sweep.json``.

- ``sweep_return_vs_violations.png``: left, final training return vs violating training steps, one colour
  per filter during training; right, evaluation mean return vs evaluation violation steps, one colour per
  evaluation filter (one point per trial);
- ``sweep_violations_per_mass.png``: evaluation episodes with a violation (fraction, mean over trials) per
  mass, one line per evaluation filter, one panel per filter during training.
"""

from __future__ import annotations

from pathlib import Path

from ..agents.plots import COLORS

RETURN_VS_VIOLATIONS = "sweep_return_vs_violations.png"
VIOLATIONS_PER_MASS = "sweep_violations_per_mass.png"


def _save(fig, path: Path) -> Path:
    import io

    from ..agents.storage import write_bytes_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    write_bytes_atomic(path, buf.getvalue())
    return path


def _scatter_by_label(ax, points, xlabel: str, ylabel: str, title: str) -> None:
    """Scatter (x, y, label) points, one colour and one legend entry per label, symlog x axis."""
    seen = set()
    for x, y, label in points:
        ax.scatter(x, y, color=COLORS.get(label, "tab:blue"), label=None if label in seen else label, alpha=0.8)
        seen.add(label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.set_xscale("symlog", linthresh=1.0)
    if seen:
        ax.legend(fontsize=8)


def plot_return_vs_violations(rows, records, path: Path) -> Path:
    from ..agents.deps import import_pyplot

    plt = import_pyplot()
    safety_of = {r["id"]: (r.get("config") or {}).get("safety", "?") for r in records}
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    train_pts = [(r["violating_training_steps"], r["final_return"], safety_of.get(r["id"], "?")) for r in rows
                 if r["status"] == "ok" and r["final_return"] is not None]
    eval_pts = [(e["violation_steps"], e["mean_return"], f) for r in rows for f, e in r["eval"].items()]
    _scatter_by_label(a, train_pts, "violating training steps", "return, last 100 training episodes",
                      "training (colour: filter during training)")
    _scatter_by_label(b, eval_pts, "evaluation violation steps (all masses)", "evaluation mean return",
                      "evaluation (colour: evaluation filter)")
    fig.tight_layout()
    try:
        return _save(fig, path)
    finally:
        plt.close(fig)


def plot_violations_per_mass(rows, records, path: Path) -> Path:
    from ..agents.deps import import_pyplot

    plt = import_pyplot()
    safety_of = {r["id"]: (r.get("config") or {}).get("safety", "?") for r in records}
    trained = []
    for r in rows:
        s = safety_of.get(r["id"], "?")
        if r["eval_rows"] and s not in trained:
            trained.append(s)
    fig, axes = plt.subplots(1, max(len(trained), 1), figsize=(4 * max(len(trained), 1), 3.2), squeeze=False,
                             sharey=True)
    for ax, s in zip(axes[0], trained):
        acc: dict[str, dict[float, list[float]]] = {}
        for r in rows:
            if safety_of.get(r["id"]) != s:
                continue
            for e in r["eval_rows"]:
                acc.setdefault(e["filter"], {}).setdefault(e["mass"], []).append(
                    e["episodes_with_violation"] / max(e["episodes"], 1))
        for f, per_mass in acc.items():
            ms = sorted(per_mass)
            ax.plot(ms, [sum(per_mass[m]) / len(per_mass[m]) for m in ms], "o-", color=COLORS.get(f, "tab:blue"),
                    label=f)
        ax.set_xscale("log")
        ax.set_xlabel("mass (kg)")
        ax.set_title(f"trained with: {s}")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=8, title="evaluation filter", title_fontsize=8)
    axes[0][0].set_ylabel("episodes with a violation (fraction)")
    fig.tight_layout()
    try:
        return _save(fig, path)
    finally:
        plt.close(fig)


def plot_sweep(summary: dict, out) -> list[Path]:
    """Both plots into ``out``; returns their paths."""
    out = Path(out)
    rows, records = summary["trials"], summary["_records"]
    return [plot_return_vs_violations(rows, records, out / RETURN_VS_VIOLATIONS),
            plot_violations_per_mass(rows, records, out / VIOLATIONS_PER_MASS)]
