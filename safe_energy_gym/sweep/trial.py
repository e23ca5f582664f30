"""One trial of a sweep: today's ``train`` then ``evaluate`` in the trial's own run folder.

:func:`run_trial` is plain Python (no ray): it calls :func:`safe_energy_gym.agents.train.train` and
:func:`safe_energy_gym.agents.evaluate.evaluate` / ``write_results`` (and the evaluate command's plots),
so ``TRIAL_DIR/run`` is an ordinary run folder (``model.zip``, ``config.json``, ``vecnormalize.pkl``,
``train_summary.json``, ``tb/``, ``monitor/``, ``eval.json``, ``eval.md``, ``eval_*.png``), each file
written atomically by the agents' storage functions. Then it writes ``TRIAL_DIR/trial.json`` (the
trial's record, atomically, last): a trial is finished exactly when that file says ``"status": "ok"``.
A failure is caught and recorded (``"status": "error"``, the error in one line and its traceback).

:func:`tune_trainable` is the Ray Tune function trainable around it.
"""

from __future__ import annotations

import json
import os
import socket
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

RECORD = "trial.json"
RUN_DIR = "run"
RECORD_FORMAT = 1


class TrialFailedError(RuntimeError):
    """Raised inside the Ray trial after its failure is recorded, so that Tune marks the trial as errored."""


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def error_line(exc: BaseException) -> str:
    """``Type: first line of the message`` (at most 300 characters)."""
    msg = " ".join(str(exc).split())
    line = f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__
    return line if len(line) <= 300 else line[:297] + "..."


def read_record(trial_dir) -> dict | None:
    """The record in ``trial_dir/trial.json``, or None if absent or unreadable."""
    path = Path(trial_dir) / RECORD
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def write_record(trial_dir, record: dict) -> None:
    from ..agents.storage import write_json_atomic

    Path(trial_dir).mkdir(parents=True, exist_ok=True)
    write_json_atomic(Path(trial_dir) / RECORD, record)


def _set_aside(trial_dir: Path) -> None:
    """Move the run folder and record of an earlier, unfinished attempt to ``run.prev-K`` / ``trial.prev-K.json``."""
    run, rec = trial_dir / RUN_DIR, trial_dir / RECORD
    if not (run.exists() or rec.exists()):
        return
    k = 1
    while (trial_dir / f"{RUN_DIR}.prev-{k}").exists() or (trial_dir / f"trial.prev-{k}.json").exists():
        k += 1
    if run.is_dir():
        from ..agents.storage import lock_run_dir

        # refuses (RunDirBusyError) while another process still trains in it
        with lock_run_dir(run, exclusive=True, what="sweep"):
            os.replace(run, trial_dir / f"{RUN_DIR}.prev-{k}")
    elif run.exists():
        os.replace(run, trial_dir / f"{RUN_DIR}.prev-{k}")
    if rec.exists():
        os.replace(rec, trial_dir / f"trial.prev-{k}.json")


def _train_summary(s: dict) -> dict:
    safety = s.get("safety") or {}
    steps = max(int(safety.get("steps", 0)), 1)
    return {
        "timesteps_total": s.get("timesteps_total"),
        "violations_total": s.get("violations_total"),
        "mean_return_last100": s.get("mean_return_last100"),
        "mean_episode_cost_last100": s.get("mean_episode_cost_last100"),
        "intervention_rate": safety.get("interventions", 0) / steps,
        "h_min": safety.get("h_min"),
        "uncertified_steps": safety.get("uncertified_steps"),
        "fallbacks": safety.get("fallbacks"),
        "episodes": safety.get("episodes"),
        "steps_per_s": s.get("steps_per_s_this_run"),
        "wall_s": s.get("wall_s_this_run"),
    }


def run_trial(spec: dict, trial_dir) -> dict:
    """Train and evaluate the trial ``spec`` (a :meth:`TrialSpec.to_dict`) in ``trial_dir``; return its record.

    An earlier unfinished attempt in ``trial_dir`` is set aside first (the agents refuse a used folder).
    Exceptions are not raised but recorded; the record is written to ``trial_dir/trial.json`` either way.
    """
    from ..agents.config import TrainConfig

    trial_dir = Path(trial_dir)
    trial_dir.mkdir(parents=True, exist_ok=True)
    run_dir = trial_dir / RUN_DIR
    record = {"format": RECORD_FORMAT, "id": spec["id"], "params": spec["params"], "status": "running",
              "error": None, "traceback": None, "run_dir": str(run_dir), "host": socket.gethostname(),
              "pid": os.getpid(), "started": _now(), "finished": None, "wall_s": None, "train": None,
              "evaluate": None, "config": spec["train"]}
    t0 = time.perf_counter()
    try:
        _set_aside(trial_dir)
        from ..agents.evaluate import evaluate, write_results
        from ..agents.train import train

        config = TrainConfig.from_dict(spec["train"])
        t_train = time.perf_counter()
        summary = train(config, run_dir, progress_bar=False)
        record["train"] = _train_summary(summary)
        ev = spec["evaluate"]
        t_eval = time.perf_counter()
        result = evaluate(run_dir, masses=ev["masses"], episodes=ev["episodes"], filters=ev["filters"],
                          seed=ev["seed"], backend=ev.get("backend"), deterministic=ev["deterministic"],
                          trace_episodes=3 if ev.get("plots") else 0)
        write_results(result, run_dir)
        if ev.get("plots"):
            from ..agents.deps import MissingDependencyError

            try:
                from ..agents.plots import plot_all

                plot_all(result, run_dir)
            except MissingDependencyError:
                pass
        record["evaluate"] = {"masses": result["masses"], "episodes": result["episodes"],
                              "filters": result["filters"], "seed": result["seed"], "backend": result["backend"],
                              "rows": result["rows"], "totals": result["totals"]}
        record["train_wall_s"] = t_eval - t_train
        record["eval_wall_s"] = time.perf_counter() - t_eval
        record["status"] = "ok"
    except Exception as exc:
        record["status"] = "error"
        record["error"] = error_line(exc)
        record["traceback"] = traceback.format_exc()
    record["finished"] = _now()
    record["wall_s"] = time.perf_counter() - t0
    write_record(trial_dir, record)
    return record


def tune_trainable(config: dict) -> None:
    """Ray Tune function trainable: ``config["trial"]`` is a spec dict with ``dir`` (the trial folder).

    Reports the record (as JSON, under ``record_json``) to Tune, then raises :class:`TrialFailedError` on a
    failed trial so that Tune marks it errored; the sweep goes on with the other trials.
    """
    from ray import tune

    spec = config["trial"]
    record = run_trial(spec, spec["dir"])
    tune.report({"record_json": json.dumps(record), "ok": record["status"] == "ok", "wall_s": record["wall_s"]})
    if record["status"] != "ok":
        raise TrialFailedError(record["error"])
