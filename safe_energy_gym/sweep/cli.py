"""``safe-energy-gym sweep CONFIG.yaml --out DIR``: options and entry point (``add_arguments``, ``run_cli``).

Examples::

    safe-energy-gym sweep examples/sweep_pendulum.yaml --out sweeps/pendulum
    safe-energy-gym sweep examples/sweep_pendulum.yaml --out sweeps/pendulum --resume
    safe-energy-gym sweep examples/sweep_pendulum.yaml --out /shared/sweeps/p --address auto

Exit codes: 0 every trial finished; 1 some trials failed (reported, the others finished); 2 a usage
error (bad config, --out, missing Ray); 130 interrupted (continue with --resume).
"""

from __future__ import annotations

import argparse
import sys
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", metavar="CONFIG.yaml",
                   help="the sweep: a grid over env, constraint, safety, backend, mass_range, seed and ppo.<setting> "
                        "(see examples/sweep_pendulum.yaml)")
    p.add_argument("--out", required=True, help="output folder: trials/<id>/run (one run folder per trial), "
                                                "sweep.json, sweep.md, sweep_*.png")
    p.add_argument("--address", default=None,
                   help="join a running Ray cluster: auto, or ray://HOST:10001 (default: start a local Ray "
                        "instance on this machine's cores); on a cluster --out must be on a shared filesystem")
    p.add_argument("--max-concurrent", type=int, default=None, metavar="K",
                   help="run at most K trials at once (default: the config's max_concurrent, else as many as "
                        "the CPUs allow, one CPU per trial)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: finished trials are kept, the others (unfinished, failed, "
                        "new in CONFIG) are run")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def run_cli(args: argparse.Namespace) -> int:
    from ..cli import CLIError
    from .config import load_config
    from .runner import check_out_dir, run_sweep

    if args.max_concurrent is not None and args.max_concurrent < 1:
        raise CLIError(f"--max-concurrent: got {args.max_concurrent}; expected an integer >= 1.")
    config = load_config(args.config)
    check_out_dir(args.out, args.resume)
    t0 = time.perf_counter()
    summary = run_sweep(config, args.out, address=args.address, max_concurrent=args.max_concurrent,
                        resume=args.resume, plots=not args.no_plots)
    c = summary["counts"]
    ray = summary["ray"]
    print(f"sweep {config.name}: {c['ok']} of {len(summary['trials'])} trials finished "
          f"({summary['skipped']} from an earlier run), {c['error']} failed, {c['pending']} not run; "
          f"{time.perf_counter() - t0:.1f} s in all"
          + (f", Ray start-up {ray['startup_s']:.1f} s, trials {summary['trials_wall_s']:.1f} s"
             if ray.get("startup_s") is not None and summary.get("trials_wall_s") is not None else ""))
    for r in summary["trials"]:
        if r["status"] == "error":
            print(f"failed: {r['id']}: {r['error']}", file=sys.stderr)
    print("wrote " + ", ".join(str(p) for p in summary["_written"]))
    if c["pending"]:
        print(f"interrupted: {c['pending']} trials not run; continue with --resume", file=sys.stderr)
        return 130
    return 1 if c["error"] else 0
