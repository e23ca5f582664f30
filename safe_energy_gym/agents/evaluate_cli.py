"""``safe-energy-gym evaluate DIR``: options and entry point (``add_arguments``, ``run_cli``).

Example::

    safe-energy-gym evaluate runs/pendulum --masses 0.1 1 10 --episodes 5 --video
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .config import BACKENDS, SAFETY_NAMES
from .evaluate import DEFAULT_EPISODES, DEFAULT_FILTERS, DEFAULT_MASSES, DEFAULT_SEED
from .video import FORMATS

#: ``evaluate --help`` epilog: what loading a run folder means.
TRUST_NOTE = ("A run folder is trusted code: vecnormalize.pkl is a Python pickle and model.zip is loaded by "
              "stable-baselines3 (which unpickles parts of it), so loading them can run code; evaluate only run "
              "folders you made or trust. DIR is read under a shared lock and --out written under an exclusive "
              "one: while a `train` of DIR runs, or another `evaluate` writes into the same --out, this exits "
              "with code 2.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = TRUST_NOTE
    p.add_argument("run_dir", metavar="DIR", help="the --out folder of a `safe-energy-gym train` run (trusted code: "
                                                  "see below)")
    p.add_argument("--masses", type=float, nargs="+", default=list(DEFAULT_MASSES), metavar="KG",
                   help=f"fixed masses to evaluate at (default: {' '.join(f'{m:g}' for m in DEFAULT_MASSES)})")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help=f"episodes per mass (default: {DEFAULT_EPISODES})")
    p.add_argument("--filters", nargs="+", default=list(DEFAULT_FILTERS), metavar="FILTER",
                   help=f"filters to compare, of {', '.join(SAFETY_NAMES)} (default: {' '.join(DEFAULT_FILTERS)})")
    p.add_argument("--backend", default=None, metavar="{" + ",".join(BACKENDS) + "}",
                   help="QP backend of the filters (default: the run's)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"seed of episode 0 (default: {DEFAULT_SEED})")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the deterministic policy")
    p.add_argument("--out", default=None, help="where to write eval.json, eval.md and the plots (default: DIR)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--video", action="store_true", help="record one episode per filter (rgb_array) as a video")
    p.add_argument("--video-format", default="gif", choices=FORMATS, help="gif (imageio + Pillow) or mp4 (imageio-ffmpeg)")
    p.add_argument("--video-mass", type=float, default=None, help="mass of the recorded episode (default: the first of --masses)")
    p.add_argument("--device", default="cpu", help="torch device (default: cpu)")


def _note(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_cli(args: argparse.Namespace) -> int:
    import contextlib

    from ..cli import CLIError
    from .config import BACKENDS as _B
    from .evaluate import _check_grid
    from .storage import (
        check_can_create,
        check_run_dir,
        check_writable,
        lock_run_dir,
        make_dirs,
        remove_created_dirs,
    )

    run_dir = check_run_dir(args.run_dir)
    _check_grid(args.masses, args.episodes, args.filters)
    if args.backend is not None and args.backend not in _B:
        raise CLIError(f"--backend: got {args.backend!r}; expected one of {', '.join(_B)}.")
    out = Path(args.out) if args.out else run_dir
    check_can_create(out)
    same = out.exists() and os.path.samefile(out, run_dir)
    with contextlib.ExitStack() as locks:
        # the run is read under a shared lock (exclusive when the eval files go into it) for the whole command
        locks.enter_context(lock_run_dir(run_dir, exclusive=same, what="evaluate"))
        from .evaluate import load_agent

        agent = load_agent(run_dir, device=args.device)  # every file checked before anything is written
        created = None
        if not same:
            created = make_dirs(out)
            locks.enter_context(lock_run_dir(out, exclusive=True, what="evaluate --out"))
        try:
            check_writable(out)
            return _evaluate_locked(args, run_dir, out, agent)
        except BaseException:
            remove_created_dirs(out, created)  # only if still empty
            raise


def _evaluate_locked(args: argparse.Namespace, run_dir: Path, out: Path, agent) -> int:
    from .deps import MissingDependencyError
    from .evaluate import evaluate, format_row, format_table, write_results

    _note(f"evaluating {run_dir} ({agent.config.env_id}, {agent.config.constraint}, trained with "
          f"{agent.config.safety}) over masses {args.masses} x {args.episodes} episodes, filters {args.filters}")
    result = evaluate(run_dir, args.masses, args.episodes, args.filters, seed=args.seed, backend=args.backend,
                      deterministic=not args.stochastic, agent=agent,
                      progress=lambda r: _note("  " + " | ".join(format_row(r))))
    print(format_table(result["rows"]))
    written = write_results(result, out)
    if not args.no_plots:
        try:
            from .plots import plot_all

            written += plot_all(result, out)
        except MissingDependencyError as exc:
            _note(f"plots skipped: {exc}")
    if args.video:
        from .video import check_video_deps, record_video

        try:
            check_video_deps(args.video_format)
            mass = args.masses[0] if args.video_mass is None else args.video_mass
            for f in args.filters:
                path = out / f"video_{f}_{mass:g}kg.{args.video_format}"
                written.append(record_video(agent, f, mass, args.seed, path, args.video_format, args.backend))
        except MissingDependencyError as exc:
            _note(f"video skipped: {exc}")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
