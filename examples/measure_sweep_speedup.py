"""Measure what 2 concurrent trials on Ray buy on this machine: the same 4 trials run

1. one after another in one Python process, without Ray (``run_trial`` in a loop: the plain baseline);
2. through Ray Tune one at a time (``--max-concurrent 1``) and 2 at a time (``--max-concurrent 2``), on one Ray
   instance started once (its start-up time reported separately);
3. end to end as the command ``safe-energy-gym sweep CONFIG --out DIR --max-concurrent 2`` (Ray start-up,
   imports and shutdown included).

    python examples/measure_sweep_speedup.py --out sweep-speedup     # about 4 min on 2 cores

Writes ``speedup.json`` and ``speedup.md`` into --out and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

CONFIG = """\
name: speedup-4-trials
grid:
  seed: [0, 1, 2, 3]
train:
  env: pendulum
  constraint: position
  safety: sampled
  timesteps: {timesteps}
  n_envs: 2
  checkpoint_every: 0
evaluate:
  masses: [0.1, 1, 10]
  episodes: 2
  filters: [sampled, model-based, none]
  plots: false
resources:
  cpus_per_trial: 1
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="sweep-speedup")
    ap.add_argument("--timesteps", type=int, default=16384, help="PPO steps per trial (default 16384)")
    args = ap.parse_args()
    out = Path(args.out).absolute()
    if out.exists() and any(out.iterdir()):
        sys.exit(f"--out: {out} is not empty; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "speedup.yaml"
    cfg_path.write_text(CONFIG.format(timesteps=args.timesteps))

    from safe_energy_gym.sweep import load_config
    from safe_energy_gym.sweep.runner import run_sweep, start_ray
    from safe_energy_gym.sweep.trial import run_trial

    config = load_config(cfg_path)
    res = {"cpus": os.cpu_count(), "timesteps_per_trial": args.timesteps, "trials": len(config.trials),
           "load_before": os.getloadavg()}

    t0 = time.perf_counter()
    for t in config.trials:  # 1. plain, one after another, no Ray
        rec = run_trial(t.to_dict(), out / "plain" / t.id)
        assert rec["status"] == "ok", rec["error"]
    res["plain_sequential_s"] = time.perf_counter() - t0

    import ray

    info = start_ray()  # 2. one Ray instance for both Tune runs
    res["ray_startup_s"] = info["startup_s"]
    try:
        for k in (1, 2):
            t0 = time.perf_counter()
            s = run_sweep(config, out / f"tune_{k}", max_concurrent=k, plots=False, log=lambda m: None)
            res[f"tune_max_concurrent_{k}_s"] = time.perf_counter() - t0
            res[f"tune_max_concurrent_{k}_trials_s"] = s["trials_wall_s"]
            assert s["counts"]["ok"] == 4, s["counts"]
    finally:
        ray.shutdown()

    t0 = time.perf_counter()  # 3. the command, end to end
    p = subprocess.run([sys.executable, "-m", "safe_energy_gym.cli", "sweep", str(cfg_path), "--out",
                        str(out / "cli_2"), "--max-concurrent", "2", "--no-plots"], capture_output=True, text=True)
    res["cli_max_concurrent_2_s"] = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr[-2000:]
    cli = json.loads((out / "cli_2" / "sweep.json").read_text())
    res["cli_ray_startup_s"] = cli["ray"]["startup_s"]
    res["cli_trials_s"] = cli["trials_wall_s"]
    res["load_after"] = os.getloadavg()

    plain = res["plain_sequential_s"]
    rows = [
        ("4 trials one after another, no Ray (one process)", plain, 1.0),
        ("Ray Tune, --max-concurrent 1 (Ray already started)", res["tune_max_concurrent_1_s"],
         res["tune_max_concurrent_1_s"] / plain),
        ("Ray Tune, --max-concurrent 2 (Ray already started)", res["tune_max_concurrent_2_s"],
         res["tune_max_concurrent_2_s"] / plain),
        ("`safe-energy-gym sweep --max-concurrent 2`, end to end", res["cli_max_concurrent_2_s"],
         res["cli_max_concurrent_2_s"] / plain),
    ]
    md = ["| run | wall time (s) | / no-Ray sequential |", "|---|---|---|"]
    md += [f"| {name} | {t:.1f} | {r:.2f} |" for name, t, r in rows]
    md += ["", f"Ray start-up (ray.init, local, {res['cpus']} CPUs): {res['ray_startup_s']:.1f} s here, "
               f"{res['cli_ray_startup_s']:.1f} s inside the command; 2 concurrent / 1 concurrent on Ray: "
               f"{res['tune_max_concurrent_2_s'] / res['tune_max_concurrent_1_s']:.2f}. Load average before / after: "
               f"{res['load_before'][0]:.2f} / {res['load_after'][0]:.2f}. {args.timesteps} PPO steps per trial."]
    (out / "speedup.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "speedup.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
