"""``safe-energy-gym demo``: the main job in one command, ``train`` with the filter, then ``evaluate``.

    safe-energy-gym demo --out runs/demo

is ``safe-energy-gym train --env pendulum --safety sampled --out runs/demo`` followed by
``safe-energy-gym evaluate runs/demo`` (masses 0.1, 0.3, 1, 3, 10 kg, 5 episodes each, with the sampled
filter, the model-based baseline and no filter: the table on stdout, ``eval.json``, ``eval.md`` and the
plots in the folder). Every option, check, lock and error is the one of ``train`` and ``evaluate``.
"""

from __future__ import annotations

import argparse

from .config import BACKENDS, CONSTRAINTS, ENV_ALIASES, SAFETY_NAMES
from .evaluate import DEFAULT_EPISODES, DEFAULT_MASSES


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``demo``: the run folder and the knobs of a shorter or different run."""
    p.add_argument("--out", default="runs/demo", help="run folder (default: runs/demo); must not hold a run yet")
    p.add_argument("--env", default="pendulum", metavar="ENV",
                   help=f"env id or short name: {', '.join(ENV_ALIASES)} (default: pendulum)")
    p.add_argument("--constraint", default="position", metavar="{" + ",".join(CONSTRAINTS) + "}",
                   help="which limit the filter enforces (default: position)")
    p.add_argument("--safety", default="sampled", metavar="{" + ",".join(SAFETY_NAMES) + "}",
                   help="the filter during training (default: sampled)")
    p.add_argument("--backend", default=None, metavar="{" + ",".join(BACKENDS) + "}",
                   help="QP backend of the filters (default: closed-form)")
    p.add_argument("--timesteps", type=int, default=None, help="env steps to train (default: the recipe's, 100000)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the recipe's)")
    p.add_argument("--seed", type=int, default=None, help="training seed (default: 0)")
    p.add_argument("--masses", type=float, nargs="+", default=list(DEFAULT_MASSES), metavar="KG",
                   help=f"evaluation masses (default: {' '.join(f'{m:g}' for m in DEFAULT_MASSES)})")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                   help=f"evaluation episodes per mass (default: {DEFAULT_EPISODES})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def _sub_args(module_add_arguments, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    module_add_arguments(parser)
    return parser.parse_args(argv)


def run_cli(args: argparse.Namespace) -> int:
    from . import cli as train_cli
    from . import evaluate_cli

    train_argv = ["--out", args.out, "--env", args.env, "--constraint", args.constraint, "--safety", args.safety]
    for flag, value in (("--backend", args.backend), ("--timesteps", args.timesteps), ("--n-envs", args.n_envs),
                        ("--seed", args.seed)):
        if value is not None:
            train_argv += [flag, str(value)]
    if args.no_progress:
        train_argv.append("--no-progress")
    rc = train_cli.run_cli(_sub_args(train_cli.add_arguments, train_argv))
    if rc:
        return rc
    eval_argv = [args.out, "--masses", *map(str, args.masses), "--episodes", str(args.episodes)]
    if args.backend is not None:
        eval_argv += ["--backend", args.backend]
    if args.no_plots:
        eval_argv.append("--no-plots")
    return evaluate_cli.run_cli(_sub_args(evaluate_cli.add_arguments, eval_argv))
