"""The run folder: what ``train`` writes into ``--out`` and ``evaluate`` reads back, each file atomically.

Files: ``model.zip`` (SB3 PPO), ``config.json`` (the full :class:`TrainConfig`), ``vecnormalize.pkl``
(VecNormalize statistics), ``train_summary.json`` (step count, violations during training, timing),
``tb/`` (TensorBoard) and ``monitor/`` (one SB3 Monitor CSV per env, with the cost per episode).
Every file is written to a temporary file in the same folder, then ``os.replace``-d over the old one, so
a crash never leaves a half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from .. import __version__
from ..errors import SafeEnergyGymError
from .config import TrainConfig

MODEL = "model.zip"
CONFIG = "config.json"
VECNORMALIZE = "vecnormalize.pkl"
SUMMARY = "train_summary.json"
TB_DIR = "tb"
MONITOR_DIR = "monitor"
CONFIG_FORMAT = 1


class RunDirError(SafeEnergyGymError):
    """A run folder that cannot be used as asked (a file, not empty, no model); the message names the fix."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_json_atomic(path: Path, obj) -> None:
    write_bytes_atomic(path, (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode())


def write_text_atomic(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


def check_out_dir_for_training(out: Path, resume: bool) -> Path:
    """Validate ``--out`` before anything is written; returns it as a Path (not yet created)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunDirError(f"--out: {out} is an existing file; expected a folder. Choose another --out.")
    if resume:
        if not (out / MODEL).is_file() or not (out / CONFIG).is_file():
            raise RunDirError(
                f"--resume: {out} holds no {MODEL} and {CONFIG} of a previous run; pass the --out folder of a "
                "`safe-energy-gym train` run, or drop --resume to start a new run."
            )
    elif out.is_dir() and any(out.iterdir()):
        if (out / MODEL).is_file():
            raise RunDirError(
                f"--out: {out} already exists and is not empty; pass --resume to continue the run in it, "
                "or choose another --out."
            )
        raise RunDirError(
            f"--out: {out} already exists, is not empty and holds no {MODEL} to resume (a run stopped before "
            "its first checkpoint?); choose another --out, or empty that folder."
        )
    return out


def check_run_dir(run_dir: Path, what: str = "evaluate") -> Path:
    """A folder written by ``train`` (with ``model.zip`` and ``config.json``), else :class:`RunDirError`."""
    run_dir = Path(run_dir)
    fix = "pass the --out folder of a `safe-energy-gym train` run (e.g. safe-energy-gym train --out runs/pendulum)"
    if not run_dir.exists():
        raise RunDirError(f"{what}: {run_dir} does not exist; {fix}.")
    if not run_dir.is_dir():
        raise RunDirError(f"{what}: {run_dir} is a file; {fix}.")
    for name in (MODEL, CONFIG):
        if not (run_dir / name).is_file():
            raise RunDirError(f"{what}: {run_dir} holds no {name}; {fix}.")
    return run_dir


def config_to_json(config: TrainConfig) -> dict:
    return {"format": CONFIG_FORMAT, "library_version": __version__, **config.to_dict()}


def save_config(run_dir: Path, config: TrainConfig) -> None:
    write_json_atomic(Path(run_dir) / CONFIG, config_to_json(config))


def load_config(run_dir: Path) -> TrainConfig:
    path = Path(run_dir) / CONFIG
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RunDirError(f"{path}: cannot read it ({exc}); expected the config.json written by train.") from exc
    return TrainConfig.from_dict(data)


def load_summary(run_dir: Path) -> dict:
    path = Path(run_dir) / SUMMARY
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def save_vecnormalize(run_dir: Path, vec_normalize) -> None:
    """Pickle the VecNormalize statistics (SB3 drops the wrapped envs from the pickle)."""
    import pickle

    write_bytes_atomic(Path(run_dir) / VECNORMALIZE, pickle.dumps(vec_normalize))


def load_vecnormalize(run_dir: Path):
    """The saved VecNormalize (without envs) or None if the run did not normalize."""
    import pickle

    path = Path(run_dir) / VECNORMALIZE
    if not path.is_file():
        return None
    with open(path, "rb") as fh:
        return pickle.load(fh)


def save_model(run_dir: Path, model) -> None:
    import io

    buf = io.BytesIO()
    model.save(buf)
    write_bytes_atomic(Path(run_dir) / MODEL, buf.getvalue())
