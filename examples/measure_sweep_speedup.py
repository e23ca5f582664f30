"""Measure what 2 concurrent trials on Ray buy on this machine: the same 4 trials run

1. one after another in one Python process, without Ray (``run_trial`` in a loop: the plain baseline);
2. through Ray Tune one at a time (``--max-concurrent 1``) and 2 at a time (``--max-concurrent 2``), on one Ray
   instance started once (its start-up time reported separately);
3. end to end as the command ``safe-energy-gym sweep CONFIG --out DIR --max-concurrent 2`` (Ray start-up,
   imports and shutdown included).

    python examples/measure_sweep_speedup.py --out sweep-speedup     # about 6 min on 2 idle cores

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


BUSY = "import time\nt = time.perf_counter()\nx = 0\nfor i in range(20_000_000):\n    x += i\nprint(time.perf_counter() - t)"


def parallel_capacity() -> float:
    """Throughput of 2 CPU-bound processes at once over 1 alone (2.0 on 2 idle cores, 1.0 when others take one)."""
    def run(n: int) -> float:
        procs = [subprocess.Popen([sys.executable, "-c", BUSY], stdout=subprocess.PIPE, text=True) for _ in range(n)]
        return max(float(p.communicate()[0]) for p in procs)

    return 2 * run(1) / run(2)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="sweep-speedup")
    ap.add_argument("--timesteps", type=int, default=16384, help="PPO steps per trial (default 16384)")
    ap.add_argument("--repeat", type=int, default=2, help="repetitions of the three in-process runs (default 2)")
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
           "load_before": os.getloadavg(), "parallel_capacity_before": parallel_capacity()}

    import ray

    info = start_ray()  # one Ray instance for the Tune runs, started once
    res["ray_startup_s"] = info["startup_s"]
    times: dict[str, list[float]] = {"plain": [], "tune_1": [], "tune_2": []}

    def run_plain(r: int) -> None:  # 1. plain, one after another, no Ray (Ray sits idle meanwhile)
        t0 = time.perf_counter()
        for t in config.trials:
            rec = run_trial(t.to_dict(), out / f"plain_r{r}" / t.id)
            assert rec["status"] == "ok", rec["error"]
        times["plain"].append(time.perf_counter() - t0)

    def run_tune(k: int, r: int) -> None:  # 2. through Ray Tune, k at a time
        t0 = time.perf_counter()
        s = run_sweep(config, out / f"tune_{k}_r{r}", max_concurrent=k, plots=False, log=lambda m: None)
        times[f"tune_{k}"].append(time.perf_counter() - t0)
        assert s["counts"]["ok"] == 4, s["counts"]

    try:
        for r in range(args.repeat):  # alternate the order: the machine's load drifts
            steps = [(run_plain, ()), (run_tune, (1,)), (run_tune, (2,))]
            for fn, a in (steps if r % 2 == 0 else steps[::-1]):
                fn(*a, r)
    finally:
        ray.shutdown()
    res["times"] = times
    res["plain_sequential_s"] = sum(times["plain"]) / len(times["plain"])
    for k in (1, 2):
        res[f"tune_max_concurrent_{k}_s"] = sum(times[f"tune_{k}"]) / len(times[f"tune_{k}"])

    t0 = time.perf_counter()  # 3. the command, end to end
    p = subprocess.run([sys.executable, "-m", "safe_energy_gym.cli", "sweep", str(cfg_path), "--out",
                        str(out / "cli_2"), "--max-concurrent", "2", "--no-plots"], capture_output=True, text=True)
    res["cli_max_concurrent_2_s"] = time.perf_counter() - t0
    assert p.returncode == 0, p.stderr[-2000:]
    cli = json.loads((out / "cli_2" / "sweep.json").read_text())
    res["cli_ray_startup_s"] = cli["ray"]["startup_s"]
    res["cli_trials_s"] = cli["trials_wall_s"]
    res["load_after"] = os.getloadavg()
    res["parallel_capacity_after"] = parallel_capacity()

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
    each = {"4 trials one after another, no Ray (one process)": times["plain"],
            "Ray Tune, --max-concurrent 1 (Ray already started)": times["tune_1"],
            "Ray Tune, --max-concurrent 2 (Ray already started)": times["tune_2"],
            "`safe-energy-gym sweep --max-concurrent 2`, end to end": [res["cli_max_concurrent_2_s"]]}
    md = ["| run | wall time (s), mean | each run (s) | / no-Ray sequential |", "|---|---|---|---|"]
    md += [f"| {name} | {t:.1f} | {', '.join(f'{x:.1f}' for x in each[name])} | {r:.2f} |" for name, t, r in rows]
    md += ["", f"Ray start-up (ray.init, local, {res['cpus']} CPUs): {res['ray_startup_s']:.1f} s here, "
               f"{res['cli_ray_startup_s']:.1f} s inside the command; 2 concurrent / 1 concurrent on Ray: "
               f"{res['tune_max_concurrent_2_s'] / res['tune_max_concurrent_1_s']:.2f}. Load average before / after: "
               f"{res['load_before'][0]:.2f} / {res['load_after'][0]:.2f}; the machine's parallel capacity (2 busy "
               f"processes' throughput / 1's; 2.0 on 2 idle cores) before / after: {res['parallel_capacity_before']:.2f}"
               f" / {res['parallel_capacity_after']:.2f}. {args.timesteps} PPO steps per trial."]
    (out / "speedup.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "speedup.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
