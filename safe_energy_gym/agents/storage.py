"""The run folder: what ``train`` writes into ``--out`` and ``evaluate`` reads back, each file atomically.

Files: ``model.zip`` (SB3 PPO), ``config.json`` (the full :class:`TrainConfig`), ``vecnormalize.pkl``
(VecNormalize statistics), ``train_summary.json`` (step count, violations during training, timing),
``tb/`` (TensorBoard) and ``monitor/`` (one SB3 Monitor CSV per env, with the cost per episode).
Every file is written to a temporary file in the same folder, then ``os.replace``-d over the old one, so
a crash never leaves a half-written file.

Reliability: :func:`lock_run_dir` takes an exclusive lock on the folder itself (``flock`` on the
directory: no lock file, so nothing stale is left by a killed process; the kernel drops the lock when the
holder exits) for the whole ``train`` command, and for ``evaluate`` while it reads the run (shared) and
writes into its ``--out`` (exclusive); a second process gets a :class:`RunDirBusyError`.
:func:`load_run` reads and checks a whole run folder (config fully typed, ``model.zip`` a complete SB3
archive matching the config's env, ``vecnormalize.pkl`` a VecNormalize of the right shape, the summary's
counters) before anything is written. A run folder is trusted code: ``vecnormalize.pkl`` is a pickle and
``model.zip`` is loaded by SB3 (which unpickles parts of it); load only folders you made or trust.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

from .. import __version__
from ..errors import SafeEnergyGymError
from .config import TrainConfig

#: a folder or file name: ``str`` or ``pathlib.Path``.
PathLike = Union[str, "os.PathLike[str]"]

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no flock; folders are not locked there
    fcntl = None  # type: ignore[assignment]

MODEL = "model.zip"
CONFIG = "config.json"
VECNORMALIZE = "vecnormalize.pkl"
SUMMARY = "train_summary.json"
TB_DIR = "tb"
MONITOR_DIR = "monitor"
CONFIG_FORMAT = 1


class RunDirError(SafeEnergyGymError):
    """A run folder that cannot be used as asked (a file, not empty, no model); the message names the fix."""


class RunDirBusyError(RunDirError):
    """Another process holds the run folder's lock (it is training, or evaluating into it)."""


#: Files the library writes atomically into a run folder (their temporaries are ``.NAME.*.tmp``).
RUN_FILES = (MODEL, CONFIG, VECNORMALIZE, SUMMARY)
#: Members SB3 writes into ``model.zip`` that loading it for training needs.
MODEL_MEMBERS = ("data", "policy.pth", "policy.optimizer.pth")
_WRITE_PROBE = ".write-test."


def _one_line(exc: BaseException, limit: int = 200) -> str:
    """``exc`` as a short single line (its type and message) for an error that must fit on one line."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{type(exc).__name__}: {text}" if type(exc).__name__ not in text else text


# --- the folder lock ---------------------------------------------------------------------------------

#: (st_dev, st_ino) of each folder this process has locked -> [fd, exclusive, depth] (re-entrant locks).
_HELD: dict[tuple[int, int], list] = {}


@contextlib.contextmanager
def lock_run_dir(path: PathLike, exclusive: bool = True, what: str = "train") -> Iterator[Path]:
    """Hold a lock on the existing folder ``path`` for the ``with`` block, else :class:`RunDirBusyError`.

    The lock is ``flock`` on the folder itself (no lock file): exclusive for a writer, shared for a
    reader; it never waits. The kernel releases it when the holder exits, however it exits (also on
    SIGKILL), so a killed process never leaves a stale lock. Re-entrant within a process (a shared
    lock held here is upgraded when an exclusive one is asked for; threads of one process share its locks).
    A no-op where ``fcntl`` is missing (Windows).
    """
    path = Path(path)
    if fcntl is None:  # pragma: no cover
        yield path
        return
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as exc:
        raise RunDirError(f"{what}: cannot open the folder {path} to lock it ({_one_line(exc)}); "
                          "pass an existing folder you can read.") from exc
    st = os.fstat(fd)
    key = (st.st_dev, st.st_ino)
    held = _HELD.get(key)
    if held is not None:
        os.close(fd)
        upgrade = exclusive and not held[1]
        if upgrade:
            _flock(held[0], True, path, what)
            held[1] = True
        held[2] += 1
        try:
            yield path
        finally:
            held[2] -= 1
            if upgrade:
                fcntl.flock(held[0], fcntl.LOCK_SH)
                held[1] = False
        return
    try:
        _flock(fd, exclusive, path, what)
        try:
            now = os.stat(path)
        except OSError:
            now = None
        if now is None or (now.st_dev, now.st_ino) != key:
            raise RunDirBusyError(f"{what}: {path} was removed or replaced by another process while this one "
                                  "opened it; run the command again.")
    except BaseException:
        os.close(fd)
        raise
    _HELD[key] = [fd, exclusive, 1]
    try:
        yield path
    finally:
        del _HELD[key]
        os.close(fd)  # closing the only descriptor of this open file releases the flock


def _flock(fd: int, exclusive: bool, path: Path, what: str) -> None:
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except BlockingIOError as exc:
        raise RunDirBusyError(
            f"{what}: {path} is in use by another process (a `safe-energy-gym train` or `evaluate` of it holds "
            "its lock); wait for that process to finish, or choose another folder."
        ) from exc
    except OSError as exc:  # e.g. a file system without flock
        raise RunDirError(f"{what}: cannot lock {path} ({_one_line(exc)}); use a folder on a local file "
                          "system.") from exc


# --- creating and writing into folders ---------------------------------------------------------------

def check_can_create(path: PathLike, flag: str = "--out") -> None:
    """Fail if ``path`` is a file, or lies under a file (so it can never be created); writes nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RunDirError(f"{flag}: {path} is an existing file; expected a folder. Choose another {flag}.")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunDirError(f"{flag}: {path} lies under {parent}, which is a file, not a folder; "
                                  f"choose another {flag}.")
            return


def make_dirs(path: PathLike, flag: str = "--out") -> Path | None:
    """Create the folder ``path`` (and its parents); return the topmost folder this call created (None: it
    existed, or another process created it first)."""
    path = Path(path)
    check_can_create(path, flag)
    missing = [p for p in (path, *path.parents) if not p.exists()]
    top = None
    try:
        for p in reversed(missing):
            try:
                p.mkdir()
            except FileExistsError:
                if not p.is_dir():
                    raise
                continue
            if top is None:
                top = p
    except OSError as exc:
        raise RunDirError(f"{flag}: cannot create the folder {path} ({_one_line(exc)}); choose another {flag} "
                          "(a folder you can write to).") from exc
    return top


def remove_created_dirs(path: PathLike, top: PathLike | None) -> None:
    """Remove the empty folders from ``path`` up to ``top`` (what :func:`make_dirs` created); never a file.

    Call it while holding ``path``'s exclusive lock, so no other process is using the folder.
    """
    if top is None:
        return
    path, top = Path(path), Path(top)
    for p in (path, *path.parents):
        try:
            p.rmdir()  # only an empty folder
        except OSError:
            return
        if p == top:
            return


def check_writable(folder: PathLike, flag: str = "--out") -> None:
    """Fail with :class:`RunDirError` unless new files can be created in ``folder`` (and its existing run
    sub-folders and Monitor CSVs appended to); leaves nothing behind."""
    folder = Path(folder)
    dirs = [folder] + [d for d in (folder / TB_DIR, folder / MONITOR_DIR) if d.is_dir()]
    dirs += [d for d in (folder / TB_DIR).glob("*") if d.is_dir()] if (folder / TB_DIR).is_dir() else []
    for d in dirs:
        try:
            fd, tmp = tempfile.mkstemp(dir=d, prefix=_WRITE_PROBE, suffix=".tmp")
            os.close(fd)
            os.unlink(tmp)
        except OSError as exc:
            raise RunDirError(f"{flag}: cannot write into {d} ({_one_line(exc)}); choose a writable {flag}, "
                              "or fix the folder's permissions.") from exc
    for sub in (TB_DIR, MONITOR_DIR):
        if (folder / sub).exists() and not (folder / sub).is_dir():
            raise RunDirError(f"{flag}: {folder / sub} is a file; expected the run's {sub}/ folder. Move it away.")
    if (folder / MONITOR_DIR).is_dir():
        for csv in (folder / MONITOR_DIR).glob("*.monitor.csv"):
            if not os.access(csv, os.W_OK):
                raise RunDirError(f"{flag}: cannot append to {csv} (read-only); fix its permissions.")


def remove_stale_temporaries(folder: PathLike) -> None:
    """Delete the ``.NAME.*.tmp`` files a killed writer left in ``folder`` (call under the exclusive lock)."""
    folder = Path(folder)
    for name in (*RUN_FILES, "eval.json", "eval.md", _WRITE_PROBE.strip(".")):
        for tmp in folder.glob(f".{name}.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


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


def write_json_atomic(path: Path, obj: Any) -> None:
    write_bytes_atomic(path, (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode())


def write_text_atomic(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


def check_out_dir_for_training(out: Path, resume: bool) -> Path:
    """Validate ``--out``'s layout (a folder, empty or a previous run); returns it as a Path.

    Writes nothing. :func:`~safe_energy_gym.agents.train.train` calls it again under the folder's lock.
    """
    out = Path(out)
    check_can_create(out)
    if resume:
        if not (out / MODEL).is_file() or not (out / CONFIG).is_file():
            raise RunDirError(
                f"--resume: {out} holds no {MODEL} and {CONFIG} of a previous run; pass the --out folder of a "
                "`safe-energy-gym train` run, or drop --resume to start a new run."
            )
    elif out.is_dir() and any(out.iterdir()):
        with lock_run_dir(out, exclusive=False, what="train"):  # another train in it: say so, not "not empty"
            pass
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


def check_run_dir(run_dir: PathLike, what: str = "evaluate") -> Path:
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


def _damaged(what: str, path: Path, detail: str, fix: str | None = None) -> RunDirError:
    fix = fix or ("restore it from a copy of the run folder, or start a new run with another --out "
                  "(the folder was left unchanged)" if "train" in what else
                  "restore it from a copy of the run folder, or train a new run")
    detail = " ".join(str(detail).split())  # one line, whatever the detail (numpy reprs wrap)
    return RunDirError(f"{what}: {path} is damaged or not from `safe-energy-gym train` ({detail}); {fix}.")


def _read_json(path: Path, what: str):
    try:
        text = path.read_bytes().decode("utf-8")
        return json.loads(text)
    except OSError as exc:
        raise RunDirError(f"{what}: cannot read {path} ({_one_line(exc)}); fix its permissions.") from exc
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise _damaged(what, path, f"not JSON: {_one_line(exc)}") from exc


def load_config(run_dir: Path, what: str = "train --resume") -> TrainConfig:
    """The run's ``config.json``: every key present and every value type- and range-checked."""
    from ..errors import InvalidParameterError

    path = Path(run_dir) / CONFIG
    data = _read_json(path, what)
    if not isinstance(data, dict):
        raise _damaged(what, path, f"got a JSON {type(data).__name__}, expected an object")
    fmt = data.get("format")
    if fmt != CONFIG_FORMAT or isinstance(fmt, bool):
        raise _damaged(what, path, f"format: got {fmt!r}, expected {CONFIG_FORMAT}")
    if not isinstance(data.get("library_version"), str):
        raise _damaged(what, path, f"library_version: got {data.get('library_version')!r}, expected a string")
    try:
        return TrainConfig.from_dict(data, complete=True)
    except InvalidParameterError as exc:
        raise _damaged(what, path, str(exc).rstrip(".")) from exc
    except (TypeError, ValueError, OverflowError) as exc:  # anything the typed checks did not foresee
        raise _damaged(what, path, _one_line(exc)) from exc


def load_summary(run_dir: Path, what: str | None = None) -> dict:
    """``train_summary.json`` ({} if absent). With ``what``, its counters are checked (a damaged one is a
    :class:`RunDirError`); without, an unreadable one reads as {}."""
    path = Path(run_dir) / SUMMARY
    if not path.is_file():
        return {}
    if what is None:
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError, RecursionError):
            return {}
        return data if isinstance(data, dict) else {}
    data = _read_json(path, what)
    if not isinstance(data, dict):
        raise _damaged(what, path, f"got a JSON {type(data).__name__}, expected an object")
    runs = data.get("runs", 0)
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 0:
        raise _damaged(what, path, f"runs: got {runs!r}, expected an integer >= 0")
    safety = data.get("safety")
    if safety is not None:
        from .callbacks import SafetyTally

        if not isinstance(safety, dict):
            raise _damaged(what, path, f"safety: got {safety!r}, expected an object of counters")
        for key in SafetyTally.TOTAL_KEYS:
            v = safety.get(key, 0)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise _damaged(what, path, f"safety.{key}: got {v!r}, expected an integer >= 0")
        h = safety.get("h_min")
        if h is not None and (not isinstance(h, (int, float)) or isinstance(h, bool) or math.isnan(h)):
            raise _damaged(what, path, f"safety.h_min: got {h!r}, expected a number or null")
    return data


def save_vecnormalize(run_dir: Path, vec_normalize: Any) -> None:
    """Pickle the VecNormalize statistics (SB3 drops the wrapped envs from the pickle)."""
    import pickle

    write_bytes_atomic(Path(run_dir) / VECNORMALIZE, pickle.dumps(vec_normalize))


def load_vecnormalize(run_dir: Path, what: str = "evaluate", observation_space: Any = None) -> Any:
    """The saved VecNormalize (without envs) or None if there is no ``vecnormalize.pkl``.

    The file is a pickle: it runs code when loaded (a run folder is trusted code). A file that does not
    unpickle to a VecNormalize (with finite statistics of ``observation_space``'s shape, if given) is a
    :class:`RunDirError`.
    """
    import pickle

    import numpy as np

    path = Path(run_dir) / VECNORMALIZE
    if not path.is_file():
        return None
    try:
        with open(path, "rb") as fh:
            stats = pickle.load(fh)
    except OSError as exc:
        raise RunDirError(f"{what}: cannot read {path} ({_one_line(exc)}); fix its permissions.") from exc
    except Exception as exc:  # truncated, garbage, or pickled from classes that are not installed here
        raise _damaged(what, path, f"does not unpickle: {_one_line(exc)}") from exc
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(stats, VecNormalize):
        raise _damaged(what, path, f"holds a {type(stats).__name__}, expected SB3's VecNormalize statistics")
    for name in ("obs_rms", "ret_rms"):
        rms = getattr(stats, name, None)
        if not isinstance(rms, RunningMeanStd):
            raise _damaged(what, path, f"{name}: got {type(rms).__name__}, expected RunningMeanStd")
        mean, var = np.asarray(rms.mean), np.asarray(rms.var)
        if (mean.dtype.kind not in "fiu" or var.dtype.kind not in "fiu" or mean.shape != var.shape
                or not np.all(np.isfinite(mean)) or not np.all(np.isfinite(var)) or np.any(var < 0)):
            raise _damaged(what, path, f"{name}: non-finite or mismatched statistics")
    shape = getattr(observation_space, "shape", None)
    obs_mean = np.asarray(getattr(stats.obs_rms, "mean", None))
    if shape is not None and obs_mean.shape != tuple(shape):
        raise _damaged(what, path, f"observation statistics of shape {obs_mean.shape}, "
                                   f"but the config's env observes shape {tuple(shape)}: files of different runs?")
    return stats


def load_model(run_dir: Path, what: str = "evaluate", device: str = "cpu", spaces: tuple[Any, Any] | None = None,
               **kwargs: Any) -> Any:
    """``PPO.load`` of the run's ``model.zip`` after checking it is a complete SB3 archive, else :class:`RunDirError`.

    ``spaces``: (observation space, action space) the model must have (those of the config's env).
    SB3 unpickles parts of the file: a run folder is trusted code.
    """
    import zipfile

    from stable_baselines3 import PPO

    path = Path(run_dir) / MODEL
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            missing = [m for m in MODEL_MEMBERS if m not in names]
            if missing:
                raise _damaged(what, path, f"a zip without SB3's {', '.join(missing)}")
            bad = zf.testzip()
            if bad is not None:
                raise _damaged(what, path, f"member {bad} fails its CRC check")
    except RunDirError:
        raise
    except OSError as exc:
        raise RunDirError(f"{what}: cannot read {path} ({_one_line(exc)}); fix its permissions.") from exc
    except Exception as exc:  # zipfile.BadZipFile (truncated, not a zip), zlib errors, ...
        raise _damaged(what, path, f"not a complete zip: {_one_line(exc)}") from exc
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = PPO.load(path, device=device, **kwargs)
    except Exception as exc:
        raise _damaged(what, path, f"SB3 cannot load it: {_one_line(exc)}") from exc
    for w in caught:  # SB3 only warns when it cannot deserialize a part of "data"
        if "deserialize" in str(w.message):
            raise _damaged(what, path, f"SB3 cannot load it: {_one_line(Exception(w.message))}")
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if spaces is not None:
        obs_space, act_space = spaces
        if model.observation_space != obs_space or model.action_space != act_space:
            raise _damaged(what, path, f"its spaces {model.observation_space} / {model.action_space} are not the "
                                       f"config's env's {obs_space} / {act_space}: files of different runs?")
    return model


def env_spaces(config: TrainConfig) -> tuple[Any, Any]:
    """(observation space, action space) of the env ``config`` describes (built and closed)."""
    from .envs import make_env_from_config

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # only the spaces are used; training or evaluating warns where it matters
        env = make_env_from_config(config)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


@dataclass
class RunFolder:
    """What :func:`load_run` read from a run folder: the saved config, the summary, the VecNormalize."""

    path: Path
    config: TrainConfig
    summary: dict = field(default_factory=dict)
    stats: object = None


def load_run(run_dir: PathLike, what: str = "train --resume", config: TrainConfig | None = None) -> RunFolder:
    """Read and check the whole run folder before anything is written; :class:`RunDirError` names the file.

    ``config`` (default: the saved one) is what the folder will be used with: the model must match its
    env's spaces and, if it normalizes, ``vecnormalize.pkl`` must be there.
    """
    run_dir = check_run_dir(run_dir, what)
    saved = load_config(run_dir, what)
    config = config or saved
    summary = load_summary(run_dir, what)
    from .deps import import_sb3

    import_sb3(config.torch_threads)
    spaces = env_spaces(config)
    load_model(run_dir, what, spaces=spaces)
    stats = load_vecnormalize(run_dir, what, observation_space=spaces[0])
    if stats is None and (config.normalize_obs or config.normalize_reward):
        raise RunDirError(f"{what}: {run_dir} holds no {VECNORMALIZE} (the run's normalization statistics); "
                          "restore it from a copy of the run folder, or start a new run with another --out.")
    return RunFolder(run_dir, saved, summary, stats)


def save_model(run_dir: Path, model: Any) -> None:
    import io

    buf = io.BytesIO()
    model.save(buf)
    write_bytes_atomic(Path(run_dir) / MODEL, buf.getvalue())
