"""Run a sweep on Ray Tune: :func:`run_sweep` (the only module of the library that imports ray).

The output folder::

    DIR/sweep_state.json         the expanded trials (written before any trial starts)
    DIR/trials/<id>/run/         the trial's run folder (what `safe-energy-gym train` + `evaluate` write)
    DIR/trials/<id>/trial.json   the trial's record, written last: the trial is finished when it says "ok"
    DIR/ray/tune-<time>/         Ray Tune's experiment folder (its logs, one per invocation)
    DIR/sweep.json, sweep.md, sweep_*.png

Ray: an already initialized Ray (``ray.init`` called by the caller, e.g. a test) is used as is; else
``address`` joins a cluster (``auto`` or ``ray://host:10001``); else a local instance with this
machine's cores is started and shut down at the end. On a cluster DIR must be a path every node sees
(a shared filesystem): each trial writes its run folder there. ``resume=True`` runs only the trials
without an "ok" record; an unfinished or failed trial's old folder is set aside (``run.prev-K``).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time
from datetime import datetime
from pathlib import Path

from ..agents.storage import write_json_atomic
from ..errors import SafeEnergyGymError
from .config import SWEEP_HINT, SweepConfig
from .trial import RECORD, RUN_DIR, error_line, read_record, write_record

STATE = "sweep_state.json"
TRIALS_DIR = "trials"
RAY_DIR = "ray"


class SweepOutDirError(SafeEnergyGymError):
    """``--out`` cannot hold this sweep (a file, someone else's folder, no sweep to resume)."""


class SweepDependencyError(SafeEnergyGymError, ImportError):
    """Ray Tune is not installed; the message names the ``pip install`` that fixes it."""


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def import_tune():
    """``(ray, ray.tune)``, or :class:`SweepDependencyError` naming ``pip install "safe-energy-gym[sweep]"``."""
    try:
        import ray
        from ray import tune
    except ImportError as exc:
        raise SweepDependencyError(f"sweeps need Ray Tune ({exc.name or exc} is missing): {SWEEP_HINT}") from exc
    return ray, tune


def check_out_dir(out, resume: bool) -> Path:
    """Validate ``--out`` for a new sweep (absent or empty) or a resumed one (holds ``sweep_state.json``)."""
    out = Path(out).absolute()
    if out.exists() and not out.is_dir():
        raise SweepOutDirError(f"--out: {out} is an existing file; expected a folder. Choose another --out.")
    if resume:
        if not (out / STATE).is_file():
            raise SweepOutDirError(f"--resume: {out} holds no {STATE} of an earlier sweep; drop --resume to start "
                                   "a new sweep, or pass the --out folder of the sweep to continue.")
    elif out.is_dir() and any(out.iterdir()):
        if (out / STATE).is_file():
            raise SweepOutDirError(f"--out: {out} already holds a sweep; pass --resume to continue it (finished "
                                   "trials are not redone), or choose another --out.")
        raise SweepOutDirError(f"--out: {out} already exists and is not empty; choose another --out, or empty it.")
    return out


def trial_dir(out: Path, trial_id: str) -> Path:
    return Path(out) / TRIALS_DIR / trial_id


class _NoTuneRestoreHint(logging.Filter):
    """Drop Tune's "Resume experiment with: Tuner.restore(...)" hint: a sweep continues with ``--resume``."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "Tuner.restore(" not in record.getMessage()


def _trial_name(trial) -> str:
    return trial.config["trial"]["id"]


def start_ray(address: str | None = None, num_cpus: int | None = None) -> dict:
    """Use the initialized Ray, join ``address`` or start a local instance; return what was done and its time."""
    ray, _ = import_tune()
    if ray.is_initialized():
        return {"mode": "existing", "address": address, "startup_s": 0.0, "started_here": False,
                "num_cpus": ray.cluster_resources().get("CPU")}
    t0 = time.perf_counter()
    if address:
        try:
            ray.init(address=address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise SweepOutDirError(f"--address {address}: cannot join a Ray cluster there ({error_line(exc)}); "
                                   "start one with `ray start --head`, or drop --address for a local instance.") from exc
        mode = "joined"
    else:
        # Ray starts its workers at nice 15, so on a shared machine a sweep's trials would yield to every other
        # job; run them at the priority `safe-energy-gym train` runs at (RAY_worker_niceness=15 restores Ray's)
        os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False, log_to_driver=False)
        mode = "local"
    return {"mode": mode, "address": address, "startup_s": time.perf_counter() - t0, "started_here": True,
            "num_cpus": ray.cluster_resources().get("CPU")}


def _progress_callback(tune, total: int, offset: int, log):
    class Progress(tune.Callback):
        """One line per finished or failed trial."""

        def __init__(self):
            self.done = offset

        def _record(self, trial):
            rj = (trial.last_result or {}).get("record_json")
            return json.loads(rj) if rj else None

        def on_trial_complete(self, iteration, trials, trial, **info):
            self.done += 1
            rec = self._record(trial) or {}
            tr = rec.get("train") or {}
            totals = (rec.get("evaluate") or {}).get("totals") or {}
            ev = ", ".join(f"{f} {t['episodes_with_violation']}/{t['episodes']}" for f, t in totals.items())
            ret = tr.get("mean_return_last100")
            log(f"[{self.done}/{total}] {trial.config['trial']['id']}: done in {rec.get('wall_s') or 0:.1f} s; "
                f"return {'-' if ret is None else f'{ret:.1f}'}, violating training steps "
                f"{tr.get('violations_total')}; evaluation episodes with a violation: {ev or '-'}")

        def on_trial_error(self, iteration, trials, trial, **info):
            self.done += 1
            rec = self._record(trial) or {}
            err = rec.get("error") or f"the trial's process failed (Ray Tune's log: {getattr(trial, 'path', '?')})"
            log(f"[{self.done}/{total}] {trial.config['trial']['id']}: FAILED: {err}")

    return Progress()


def _record_from_result(result, spec: dict, path: Path) -> dict | None:
    """The trial's record: from its folder, else from what it reported to Tune, else from Tune's error."""
    rec = read_record(path)
    metrics = getattr(result, "metrics", None) or {}
    if rec is None and metrics.get("record_json"):
        rec = json.loads(metrics["record_json"])
        write_record(path, rec)
    if rec is None and getattr(result, "error", None) is not None:
        rec = {"format": 1, "id": spec["id"], "params": spec["params"], "status": "error",
               "error": error_line(result.error), "traceback": str(result.error), "run_dir": str(path / RUN_DIR),
               "wall_s": None, "train": None, "evaluate": None, "config": spec["train"]}
        write_record(path, rec)
    return rec


def run_sweep(config: SweepConfig, out, address: str | None = None, max_concurrent: int | None = None,
              resume: bool = False, log=_log, plots: bool = True) -> dict:
    """Run the trials of ``config`` (only the unfinished ones with ``resume``) on Ray Tune; write the results.

    Returns the summary (see :func:`~safe_energy_gym.sweep.results.build_summary`) with ``interrupted``.
    """
    out = check_out_dir(out, resume)
    max_concurrent = max_concurrent or config.max_concurrent
    if max_concurrent is not None and max_concurrent < 1:
        raise SweepOutDirError(f"--max-concurrent: got {max_concurrent}; expected an integer >= 1.")
    ray, tune = import_tune()
    out.mkdir(parents=True, exist_ok=True)
    from ..agents.storage import lock_run_dir

    with lock_run_dir(out, exclusive=True, what="sweep"):  # one sweep at a time in a folder
        return _run_locked(config, out, address, max_concurrent, log, plots, ray, tune)


def _run_locked(config, out: Path, address, max_concurrent, log, plots: bool, ray, tune) -> dict:
    from .results import build_summary, write_summary

    (out / TRIALS_DIR).mkdir(exist_ok=True)
    write_json_atomic(out / STATE, {"format": 1, **config.to_dict(),
                                    "specs": [t.to_dict() for t in config.trials]})
    records: dict[str, dict | None] = {}
    pending = []
    for t in config.trials:
        rec = read_record(trial_dir(out, t.id))
        if rec is not None and rec.get("status") == "ok":
            records[t.id] = {**rec, "skipped": True}
        else:
            records[t.id] = None
            pending.append(t)
    skipped = len(config.trials) - len(pending)
    if skipped:
        log(f"resuming {out}: {skipped} of {len(config.trials)} trials already finished (not redone), "
            f"{len(pending)} to run")
    ray_info = {"mode": None, "address": address, "startup_s": None, "started_here": False, "num_cpus": None}
    interrupted = False
    t_trials = None
    if pending:
        ray_info = start_ray(address)
        log(f"Ray {ray_info['mode']} ({ray_info['num_cpus']:g} CPUs), start-up {ray_info['startup_s']:.1f} s; "
            f"running {len(pending)} trials, {config.cpus_per_trial:g} CPU each, at most "
            f"{max_concurrent or 'as many as fit'} at once -> {out}")
        try:
            specs = [{**t.to_dict(), "dir": str(trial_dir(out, t.id))} for t in pending]
            from .trial import tune_trainable

            resources = {"cpu": config.cpus_per_trial}
            if config.gpus_per_trial:
                resources["gpu"] = config.gpus_per_trial
            trainable = tune.with_resources(tune_trainable, resources)
            tuner = tune.Tuner(
                trainable,
                param_space={"trial": tune.grid_search(specs)},
                tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent, trial_name_creator=_trial_name,
                                            trial_dirname_creator=_trial_name, reuse_actors=True),
                run_config=tune.RunConfig(
                    name="tune-" + datetime.now().strftime("%Y%m%d-%H%M%S-%f"), storage_path=str(out / RAY_DIR),
                    failure_config=tune.FailureConfig(max_failures=0, fail_fast=False), verbose=0,
                    callbacks=[_progress_callback(tune, len(config.trials), skipped, log)]),
            )
            os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # the legacy reporter: verbose=0 is silent
            hint_filter = _NoTuneRestoreHint()
            logging.getLogger("ray.tune.tune").addFilter(hint_filter)
            handler = signal.getsignal(signal.SIGINT)
            t0 = time.perf_counter()
            try:
                grid = tuner.fit()
            except KeyboardInterrupt:
                grid = None
                interrupted = True
            finally:
                t_trials = time.perf_counter() - t0
                logging.getLogger("ray.tune.tune").removeFilter(hint_filter)
                if signal.getsignal(signal.SIGINT) is not handler:
                    signal.signal(signal.SIGINT, handler)
            by_id = {}
            if grid is not None:
                for i in range(len(grid)):
                    res = grid[i]
                    by_id[res.config["trial"]["id"]] = res
            for t in pending:
                records[t.id] = _record_from_result(by_id.get(t.id), t.to_dict(), trial_dir(out, t.id))
        finally:
            if ray_info["started_here"]:
                ray.shutdown()
    final = []
    for t in config.trials:
        rec = records[t.id]
        if rec is None:
            rec = {"id": t.id, "params": t.params, "status": "pending", "error": None, "wall_s": None,
                   "train": None, "evaluate": None, "config": t.train, "run_dir": str(trial_dir(out, t.id) / RUN_DIR)}
        final.append(rec)
    n_pending = sum(r["status"] == "pending" for r in final)
    interrupted = interrupted or n_pending > 0
    summary = build_summary(config, final, {
        "ray": ray_info, "trials_wall_s": t_trials, "max_concurrent": max_concurrent, "skipped": skipped,
        "interrupted": interrupted, "out": str(out)})
    written = write_summary(summary, out)
    if plots and any(r["status"] == "ok" for r in final):
        from ..agents.deps import MissingDependencyError

        try:
            from .plots import plot_sweep

            written += plot_sweep(summary, out)
        except MissingDependencyError as exc:
            log(f"plots skipped: {exc}")
    summary["_written"] = written
    return summary


__all__ = ["RECORD", "STATE", "SweepDependencyError", "SweepOutDirError", "check_out_dir", "run_sweep",
           "start_ray"]
