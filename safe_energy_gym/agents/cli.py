"""``safe-energy-gym train``: options and entry point (``add_arguments``, ``run_cli``).

Examples::

    safe-energy-gym train --env pendulum --safety sampled --out runs/pendulum
    safe-energy-gym train --out runs/pendulum --resume --timesteps 50000
    safe-energy-gym train --env arm --n-envs 8 --vec native --out runs/arm8

The run folder is locked for the whole command (a second ``train`` of it exits with code 2).
"""

from __future__ import annotations

import argparse
import sys

from .config import BACKENDS, CONSTRAINTS, DEVICES, ENV_ALIASES, SAFETY_NAMES, VEC_CHOICES, TrainConfig


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``train`` (defaults ``None`` = the recipe's value, or on ``--resume`` the saved config's)."""
    p.add_argument("--env", default=None, metavar="ENV",
                   help=f"env id or short name: {', '.join(ENV_ALIASES)} (default: pendulum)")
    p.add_argument("--constraint", default=None, metavar="{" + ",".join(CONSTRAINTS) + "}",
                   help="which limit the env declares and the filter enforces (default: position)")
    p.add_argument("--safety", default=None, metavar="{" + ",".join(SAFETY_NAMES) + "}",
                   help="sampled: the default filter, the paper's energy barrier made safe at the actuator's fixed "
                        "tick (model-free: kinematics and a mass range); paper: the paper's continuous-time filter; "
                        "model-based: nominal-mass CBF baseline; none: no filter (energy: old name of sampled)")
    p.add_argument("--backend", default=None, metavar="{" + ",".join(BACKENDS) + "}",
                   help="QP backend of the filter (default: closed-form)")
    p.add_argument("--timesteps", type=int, default=None,
                   help="env steps to train (summed over envs; with --resume: steps to add) (default: the recipe's)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the recipe's)")
    p.add_argument("--vec", default="auto", metavar="{" + ",".join(VEC_CHOICES) + "}",
                   help="how the envs are batched: native (the env's own vector env, gym.make_vec with "
                        "vectorization_mode='vector_entry_point': physics and filter batched over the envs), dummy "
                        "(SB3 DummyVecEnv of scalar envs), auto (native when --n-envs > 1 and the env has one; "
                        "default). Not part of the saved config: a run may be resumed with either")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: 0)")
    p.add_argument("--mass-range", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                   help="kg; each episode draws a mass log-uniformly from it (default: 0.1 10)")
    p.add_argument("--out", required=True, help="run folder: model.zip, config.json, vecnormalize.pkl, "
                                                "train_summary.json, tb/ (TensorBoard), monitor/")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out (its model, statistics and config; the whole folder is checked "
                        "before anything is written). A run folder is trusted code: vecnormalize.pkl is a pickle "
                        "and model.zip is loaded by SB3; resume only folders you made or trust")
    p.add_argument("--device", default=None, metavar="{" + ",".join(DEVICES) + "}", help="torch device (default: cpu)")
    p.add_argument("--checkpoint-every", type=int, default=None,
                   help="env steps between atomic checkpoints into --out (0: only at the end; default 25000)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", "-v", action="count", default=0, help="print SB3's training table")


_FIELDS = {"env": "env_id", "constraint": "constraint", "safety": "safety", "backend": "backend",
           "n_envs": "n_envs", "seed": "seed", "mass_range": "mass_range", "device": "device",
           "checkpoint_every": "checkpoint_every"}


def resolve_config(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of the command line (on ``--resume``: the saved one, with ``--timesteps``)."""
    from ..cli import CLIError
    from .config import canonical_safety, make_config, resolve_env_id
    from .storage import check_out_dir_for_training, load_config

    given = {k: getattr(args, k) for k in _FIELDS if getattr(args, k) is not None}
    if "env" in given:
        given["env"] = resolve_env_id(given["env"])
    if "mass_range" in given:
        given["mass_range"] = tuple(given["mass_range"])
    if args.resume:
        check_out_dir_for_training(args.out, resume=True)
        saved = load_config(args.out, "train --resume")
        for key, value in given.items():
            if key in ("seed", "device", "checkpoint_every"):
                continue
            old = getattr(saved, _FIELDS[key])
            if (canonical_safety(value) != canonical_safety(old)) if key == "safety" else value != old:
                raise CLIError(
                    f"--resume: {args.out} was trained with --{key.replace('_', '-')} {old}, got {value}; "
                    f"drop --{key.replace('_', '-')} to resume, or choose another --out for a new run."
                )
        changes = {_FIELDS[k]: v for k, v in given.items() if k in ("seed", "device", "checkpoint_every")}
        if args.timesteps is not None:
            changes["timesteps"] = args.timesteps
        return saved.replace(**changes) if changes else saved
    env = given.pop("env", "pendulum")
    constraint = given.pop("constraint", "position")
    if constraint not in CONSTRAINTS:
        raise CLIError(f"--constraint: got {constraint!r}; expected one of {', '.join(CONSTRAINTS)}.")
    return make_config(env=env, constraint=constraint, timesteps=args.timesteps, **given)


def run_cli(args: argparse.Namespace) -> int:
    from .storage import check_out_dir_for_training, lock_run_dir
    from .train import train

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    check_out_dir_for_training(args.out, resume=args.resume)
    if args.resume:  # the lock covers reading the saved config too
        with lock_run_dir(args.out, exclusive=True, what="train --resume"):
            config = resolve_config(args)
            s = train(config, args.out, resume=True, progress_bar=not args.no_progress, verbose=args.verbose,
                      log=log, vec=args.vec)
    else:
        config = resolve_config(args)
        s = train(config, args.out, resume=False, progress_bar=not args.no_progress, verbose=args.verbose, log=log,
                  vec=args.vec)
    rate = s["steps_per_s_this_run"]
    ret = s["mean_return_last100"]
    print(f"trained {s['timesteps_this_run']} steps (total {s['timesteps_total']}) in {s['wall_s_this_run']:.1f} s"
          + (f" ({rate:.0f} steps/s)" if rate else "")
          + (f"; mean episode return (last 100): {ret:.1f}" if ret is not None else ""))
    print(f"constraint violations during training (steps with cost > 0, all envs): {s['violations_this_run']} "
          f"this run, {s['violations_total']} in total; filter: {config.safety}")
    print(f"saved model.zip, config.json, vecnormalize.pkl, train_summary.json and TensorBoard logs in {args.out}")
    return 0
