"""The ``safe-energy-gym`` console script: ``train | evaluate | demo | reproduce | bench | sweep``.

Each sub-command's options live next to its code (``agents/cli.py``, ``agents/evaluate_cli.py``,
``agents/demo_cli.py``, ``reproduce/``, ``sweep/cli.py``; ``bench``'s are here); this module only dispatches. Errors print one line naming the fix and exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Any

from .errors import SafeEnergyGymError

#: sub-command -> (module with add_arguments(parser) and run_cli(args) -> int, help)
COMMANDS = {
    "train": ("safe_energy_gym.agents.cli", "train PPO (stable-baselines3) with the safety filter"),
    "evaluate": ("safe_energy_gym.agents.evaluate_cli", "evaluate a saved agent over a grid of masses"),
    "demo": ("safe_energy_gym.agents.demo_cli",
             "the main job: train PPO with the filter, then evaluate it (filter, baseline, none) over the masses"),
    "reproduce": ("safe_energy_gym.reproduce", "regenerate the paper's Figs. 2-4 and their tables"),
    "bench": ("safe_energy_gym.cli", "benchmarks: filter | env | train | safety | all"),
    "sweep": ("safe_energy_gym.sweep.cli", "a grid of train + evaluate runs on Ray Tune (local by default)"),
}


class CLIError(SafeEnergyGymError):
    """A command-line error: the message names the fix."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``bench``."""
    p.add_argument("which", nargs="?", default="all", choices=["filter", "env", "train", "safety", "all"],
                   help="which benchmark to run (default: all)")
    p.add_argument("--out", default="bench-out", help="output folder for bench.json and bench.md (default: bench-out)")
    p.add_argument("--quick", action="store_true", help="short runs (a smoke test, not figures to publish)")
    g = p.add_argument_group("safety benchmark")
    g.add_argument("--n-random", type=int, default=None,
                   help="random log-uniform masses per cell besides the grid 0.1, 0.3, 1, 3, 10 kg (default 20)")
    g.add_argument("--steps", type=int, default=None, help="agent steps per episode (default 100)")
    g.add_argument("--envs", default=None,
                   help="comma-separated env ids (default: the bundled ones), or 'mujoco' for the MuJoCo ids (extra [mujoco])")
    g.add_argument("--tick-hz", default=None,
                   help="comma-separated actuator rates in Hz to run the safety grid at, e.g. 1000,500,200,100,50 "
                        "(default: the env's own, 1000)")
    v = p.add_argument_group("env, train and filter benchmarks")
    v.add_argument("--n-envs", default=None,
                   help="comma-separated env counts, e.g. 1,8,64,256 (env: native vector env vs DummyVecEnv; "
                        "train: PPO n_envs; filter: batched filter sizes)")
    g.add_argument("--constraints", default=None, help="comma-separated: position,velocity (default: both)")
    g.add_argument("--filters", default=None,
                   help="comma-separated subset of: " + ", ".join(_filter_labels()))


def _filter_labels() -> list[str]:
    from .bench.episodes import FILTERS

    return list(FILTERS)


def _int_list(text: str | None, flag: str) -> list[int] | None:
    """'1,8,64' -> [1, 8, 64]; None stays None; anything else is a CLIError naming the flag."""
    if text is None:
        return None
    try:
        vals = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        vals = []
    if not vals or any(v < 1 for v in vals):
        raise CLIError(f"{flag}: got {text!r}; expected comma-separated positive integers, e.g. 1,8,64.")
    return vals


def run_cli(args: argparse.Namespace) -> int:
    from .bench import run_bench
    from .bench.safety import format_table

    def progress(row: dict[str, Any]) -> None:
        print(format_table([row]).splitlines()[-1], flush=True)

    filters = None
    if args.filters:
        filters = [f.strip() for f in args.filters.split(",") if f.strip()]
        unknown = [f for f in filters if f not in _filter_labels()]
        if unknown:
            raise CLIError(f"--filters: got {unknown}; expected a comma-separated subset of {_filter_labels()}.")
    for name in ("n_random", "steps"):
        v = getattr(args, name)
        if v is not None and v < (0 if name == "n_random" else 1):
            raise CLIError(f"--{name.replace('_', '-')}: got {v}; expected a {'non-negative' if name == 'n_random' else 'positive'} integer.")
    env_ids = constraints = None
    if args.envs:
        from .bench.episodes import ENV_IDS, MUJOCO_ENV_IDS

        env_ids = []
        for e in (e.strip() for e in args.envs.split(",")):
            if e == "mujoco":
                env_ids += list(MUJOCO_ENV_IDS)
            elif e:
                env_ids.append(e)
        known = list(ENV_IDS) + list(MUJOCO_ENV_IDS)
        if any(e not in known for e in env_ids):
            raise CLIError(f"--envs: got {env_ids}; expected a comma-separated subset of {known}, or 'mujoco'.")
    tick_hz = _int_list(args.tick_hz, "--tick-hz")
    n_envs = _int_list(args.n_envs, "--n-envs")
    if args.constraints:
        constraints = [c.strip() for c in args.constraints.split(",") if c.strip()]
        if any(c not in ("position", "velocity") for c in constraints):
            raise CLIError(f"--constraints: got {constraints}; expected position and/or velocity.")
    safety = {"n_random": args.n_random, "steps": args.steps, "filters": filters, "env_ids": env_ids,
              "constraints": constraints, "tick_hz": tick_hz}
    vec = {"n_envs": n_envs}
    records = run_bench(args.which, args.out, quick=args.quick, progress=progress, safety=safety, env=vec,
                        filter=vec, train=vec)
    for r in records:
        if not r["name"].startswith("safety/"):
            print(f"{r['name']:<60} {r['value']:>12.4g} {r['unit']}")
    print(f"wrote {args.out}/bench.json and {args.out}/bench.md")
    return 0


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; only the chosen sub-command's module is imported (fast ``--help``, lazy deps)."""
    parser = argparse.ArgumentParser(
        prog="safe-energy-gym",
        description="Energy-based CBF safety filters for RL on robots with unknown masses.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"safe-energy-gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="{" + ",".join(COMMANDS) + "}")
    argv = sys.argv[1:] if argv is None else list(argv)
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            mod = importlib.import_module(module)
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run_cli)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``safe-energy-gym ARGV``; return the exit code (2 on a usage or configuration error)."""
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except SafeEnergyGymError as exc:
        print(f"safe-energy-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
