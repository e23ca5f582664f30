"""Figures of ``safe-energy-gym reproduce`` (matplotlib, Agg backend, small PNGs).

Each figure is a grid: one row per (controller, feedback), the paper's quantities as columns (Fig. 2:
torque and h for the position limit, then for the velocity limit; Figs. 3, 4: tracking error, torque, h),
one line per mass. A run that ended early (h <= 0 under a paper formulation, divergence, a wall-clock cap)
ends with an ``x``. Torques are drawn as max_i |u_i| on a log axis with the actuator limit dotted; h on a
symmetric-log axis with the boundary h = 0 dashed red. The layout is fixed (no tight bbox), so the PNG is
exactly ``figure_size(...) * DPI`` pixels.
"""

from __future__ import annotations

import math

#: figure resolution of every PNG (the tests compare the PNG header to figsize * DPI)
DPI = 80
MASS_COLORS = {0.1: "tab:blue", 1.0: "tab:orange", 10.0: "tab:green"}
CONTROLLER_NAMES = {
    "paper-law": "paper law (63)/(65)",
    "paper-rows": "PaperFilter (22)-(24)/(65)",
    "sampled": "SampledDataFilter",
    "clf-only": "CLF only (71)",
    "paper-mfqp": "CLF+CBF (MFQP)",
}
TORQUE_FLOOR = 1e-2  # N m: zero torques are drawn at this value on the log axis


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _color(m: float) -> str:
    return MASS_COLORS.get(float(m), "tab:gray")


def _fb(feedback: int) -> str:
    return "continuous" if feedback == 0 else f"ZOH {feedback:g} Hz"


def _ended_early(res: dict) -> bool:
    m = res["metrics"]
    return m["simulated_s"] < m["duration_s"] - 1e-9 or m["status"] != "ok"


def _num(v) -> float:
    return float(v) if (v is not None and math.isfinite(v)) else float("nan")


def _plot_h(ax, res, label=None):
    tr = res["trace"]
    c = _color(res["run"]["mass"])
    h = [_num(v) for v in tr["h"]]
    ax.plot(tr["t"], h, color=c, lw=1.0, label=label)
    if _ended_early(res) and tr["t"]:
        ax.plot(tr["t"][-1], h[-1], "x", color=c, ms=7, mew=2)


def _plot_u(ax, res, label=None):
    tr = res["trace"]
    c = _color(res["run"]["mass"])
    u = [max(_num(v), TORQUE_FLOOR) for v in tr["u_inf"]]
    ax.plot(tr["t_u"], u, color=c, lw=1.0, label=label)
    if _ended_early(res) and tr["t_u"]:
        ax.plot(tr["t_u"][-1], u[-1], "x", color=c, ms=7, mew=2)


def _plot_err(ax, res, label=None):
    tr = res["trace"]
    ax.plot(tr["t"], [_num(v) for v in tr["err"]], color=_color(res["run"]["mass"]), lw=1.0, label=label)


def _sci(v, _pos=None) -> str:
    if v == 0:
        return "0"
    e = int(round(math.log10(abs(v))))
    if abs(v - math.copysign(10.0**e, v)) > 1e-9 * abs(v):
        return f"{v:.0e}"
    return ("-" if v < 0 else "") + (f"1e{e}" if abs(e) > 2 else f"{10.0**e:g}")


def _style_u(ax, u_max):
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    ax.set_yscale("log")
    ax.axhline(u_max, color="k", ls=":", lw=0.8)
    ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=5))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(_sci))


def _style_h(ax, linthresh):
    from matplotlib.ticker import FuncFormatter, NullLocator, SymmetricalLogLocator

    ax.set_yscale("symlog", linthresh=linthresh)
    ax.axhline(0.0, color="r", ls="--", lw=0.8)
    lo, hi = ax.get_ylim()
    span = max(1, int(math.log10(max(abs(lo), abs(hi), linthresh) / linthresh)))
    ax.yaxis.set_major_locator(SymmetricalLogLocator(base=10.0 ** max(1, math.ceil(span / 3)), linthresh=linthresh,
                                                     subs=[1.0]))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(_sci))


def _rows_of(results, figure, constraint, controller, feedback):
    out = [r for r in results if r["run"]["figure"] == figure and r["run"]["constraint"] == constraint
           and r["run"]["controller"] == controller and r["run"]["feedback"] == feedback]
    return sorted(out, key=lambda r: r["run"]["mass"])


def figure_size(n_rows: int, n_cols: int) -> tuple[float, float]:
    """figsize (in) of a grid; the PNG is exactly figsize * DPI pixels (no tight bbox)."""
    return (0.6 + 3.0 * n_cols, 1.0 + 1.9 * n_rows)


def _grid(n_rows: int, n_cols: int):
    plt = _plt()
    w, h = figure_size(n_rows, n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(w, h), dpi=DPI, squeeze=False, sharex=True)
    fig.subplots_adjust(left=0.6 / w + 0.02, right=0.99, bottom=0.45 / h, top=1.0 - 0.75 / h, hspace=0.42,
                        wspace=0.3)
    return plt, fig, axes, (int(round(w * DPI)), int(round(h * DPI)))


def _finish(plt, fig, axes, title: str, path: str):
    for ax in axes[-1]:
        ax.set_xlabel("t (s)", fontsize=8)
    for ax in axes.flat:
        ax.tick_params(labelsize=7)
    h_in = fig.get_size_inches()[1]
    handles, labels = axes[0][0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper right", bbox_to_anchor=(0.99, 1.0 - 0.26 / h_in), fontsize=7,
                   ncol=len(handles), frameon=False)
    fig.suptitle(title, fontsize=9, x=0.01, y=1.0 - 0.06 / h_in, ha="left", va="top")
    _save(fig, path)
    plt.close(fig)


def _save(fig, path: str) -> None:
    """Save as PNG with a 64-colour palette (3-4x smaller, same pixels size); plain PNG without Pillow."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png")
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        with open(path, "wb") as fh:
            fh.write(buf.getvalue())
        return
    buf.seek(0)
    img = Image.open(buf).convert("RGB")
    img.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(path, optimize=True)


def plot_fig2(results, controller: str, feedbacks, path: str, u_max: float) -> tuple[int, int]:
    """Fig. 2 for one pendulum controller: rows = feedback, columns = (position torque, position h,
    velocity torque, velocity h). Returns the PNG size (width, height) in px."""
    rows = list(feedbacks)
    plt, fig, axes, px = _grid(len(rows), 4)
    for i, fb in enumerate(rows):
        for j, cons in enumerate(("position", "velocity")):
            au, ah = axes[i][2 * j], axes[i][2 * j + 1]
            for res in _rows_of(results, "fig2", cons, controller, fb):
                lab = f"m = {res['run']['mass']:g} kg"
                _plot_u(au, res, lab)
                _plot_h(ah, res, lab)
            _style_u(au, u_max)
            _style_h(ah, 1e-2)
            au.set_title(f"{cons} limit: |T| (N m)", fontsize=8)
            ah.set_title(f"{cons} limit: h", fontsize=8)
        axes[i][0].set_ylabel(_fb(fb), fontsize=8)
    _finish(plt, fig, axes, f"Fig. 2, pendulum (Table II): {CONTROLLER_NAMES[controller]}. Dotted: actuator "
            f"limit {u_max:g} N m (not imposed on the paper's laws); x: run ended", path)
    return px


def plot_arm(results, figure: str, constraint: str, rows, path: str, u_max: float, title: str) -> tuple[int, int]:
    """Figs. 3/4: rows = (controller, feedback) pairs, columns = (tracking error, torque, h)."""
    plt, fig, axes, px = _grid(len(rows), 3)
    hname = "h = h1 h2 (67), signed" if constraint == "position" else "h = v_d - x_e_dot (72)"
    for i, (ctl, fb) in enumerate(rows):
        ae, au, ah = axes[i]
        for res in _rows_of(results, figure, constraint, ctl, fb):
            lab = f"m = {res['run']['mass']:g} kg"
            _plot_err(ae, res, lab)
            _plot_u(au, res, lab)
            _plot_h(ah, res, lab)
        ae.set_ylim(bottom=0.0)
        _style_u(au, u_max)
        _style_h(ah, 1e-4 if constraint == "position" else 1e-2)
        ae.set_title("tracking error |e| (m)", fontsize=8)
        au.set_title("max_i |u_i| (N m)", fontsize=8)
        ah.set_title(hname, fontsize=8)
        ae.set_ylabel(f"{CONTROLLER_NAMES[ctl]}\n{_fb(fb)}", fontsize=8)
    _finish(plt, fig, axes, title, path)
    return px


__all__ = ["DPI", "figure_size", "plot_fig2", "plot_arm"]
