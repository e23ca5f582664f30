"""The sweep's YAML config: parse, validate and expand it into one :class:`TrialSpec` per grid point.

Nothing here imports ray (a bad config fails before Ray starts). A config::

    name: pendulum-filters          # optional, shown in sweep.md
    grid:                           # every combination of these lists is one trial (or a list of
                                    # such mappings: the union of their grids)
      env: [pendulum]
      constraint: [position, velocity]
      safety: [sampled, none]       # the filter during training
      mass_range: [[0.1, 10.0]]     # a list of [min, max] pairs (kg)
      seed: [0, 1, 2]
      ppo.learning_rate: [1.0e-3]   # PPO settings as ppo.<field>
      evaluate.episodes: [5]        # evaluate's settings as evaluate.<key>
    train:                          # the same for every trial (TrainConfig fields; ppo as a mapping)
      timesteps: 20000
      n_envs: 2
      ppo: {n_steps: 256}
    evaluate:                       # arguments of safe_energy_gym.agents.evaluate.evaluate
      masses: [0.1, 1, 10]
      episodes: 3
      filters: [sampled, model-based, none]
      plots: true                   # the evaluate command's PNGs in each run folder
    resources:
      cpus_per_trial: 1             # Ray CPUs reserved per trial (PPO runs on one torch thread)
      gpus_per_trial: 0             # e.g. 0.5 with device: cuda
    max_concurrent: 2               # optional; --max-concurrent overrides it

Keys not in ``grid`` or ``train`` take the per-env recipe's value (as ``safe-energy-gym train`` does).
A trial's id is readable (its grid values) plus a hash of everything it depends on, so the same trial
in a later, extended config has the same id and ``--resume`` does not redo it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SafeEnergyGymError

SWEEP_HINT = 'pip install "safe-energy-gym[sweep]"'
TOP_KEYS = ("name", "grid", "train", "evaluate", "resources", "max_concurrent")
#: TrainConfig fields a sweep may set (in grid or train); PPO fields as ``ppo.<name>``.
TRAIN_KEYS = ("env", "constraint", "safety", "backend", "mass_range", "seed", "timesteps", "n_envs", "device",
              "torch_threads", "normalize_obs", "normalize_reward", "clip_obs", "checkpoint_every")
EVAL_KEYS = ("masses", "episodes", "filters", "seed", "deterministic", "plots", "backend")
RESOURCE_KEYS = ("cpus_per_trial", "gpus_per_trial")
DEFAULT_EVALUATE = {"masses": [0.1, 0.3, 1.0, 3.0, 10.0], "episodes": 5, "filters": ["energy", "model-based", "none"],
                    "seed": 10_000, "deterministic": True, "plots": True, "backend": None}


class SweepConfigError(SafeEnergyGymError):
    """A sweep config that cannot be used (syntax, unknown key, bad value); one line naming the fix."""


@dataclass(frozen=True)
class TrialSpec:
    """One trial: ``id`` (folder name), ``params`` (its grid values, in grid order), ``train`` (the full
    :class:`~safe_energy_gym.agents.TrainConfig` as a dict), ``evaluate`` (evaluate's arguments and ``plots``)."""

    id: str
    params: dict
    train: dict
    evaluate: dict

    def to_dict(self) -> dict:
        return {"id": self.id, "params": dict(self.params), "train": self.train, "evaluate": self.evaluate}


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: its name, grid keys, trials (grid order), CPUs per trial and max concurrency."""

    name: str
    grid_keys: tuple[str, ...]
    trials: tuple[TrialSpec, ...]
    cpus_per_trial: float = 1.0
    gpus_per_trial: float = 0.0
    max_concurrent: int | None = None
    source: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "grid_keys": list(self.grid_keys), "cpus_per_trial": self.cpus_per_trial,
                "gpus_per_trial": self.gpus_per_trial, "max_concurrent": self.max_concurrent, "source": self.source,
                "trials": [t.id for t in self.trials]}


def _yaml_loader():
    """PyYAML's SafeLoader that also reads ``1e-3`` as a float (YAML 1.1 wants ``1.0e-3``)."""
    try:
        import yaml
    except ImportError as exc:
        raise SweepConfigError(f"reading a sweep config needs PyYAML: {SWEEP_HINT}") from exc

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+][0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
        list("-+0123456789."),
    )
    return yaml, Loader


def read_yaml(path) -> dict:
    """The mapping in the YAML file ``path``, or :class:`SweepConfigError` (one line)."""
    path = Path(path)
    yaml, Loader = _yaml_loader()
    try:
        text = path.read_text()
    except FileNotFoundError as exc:
        raise SweepConfigError(f"{path}: no such file; pass a sweep config (YAML), e.g. examples/sweep_pendulum.yaml.") from exc
    except OSError as exc:
        raise SweepConfigError(f"{path}: cannot read it ({exc.strerror}); pass a readable YAML file.") from exc
    try:
        data = yaml.load(text, Loader=Loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SweepConfigError(f"{path}: invalid YAML{where}: {problem}; fix the syntax.") from exc
    if not isinstance(data, dict):
        raise SweepConfigError(f"{path}: got a YAML {type(data).__name__}; expected a mapping with a 'grid' key "
                               "(see examples/sweep_pendulum.yaml).")
    return data


def _one_line(msg: str) -> str:
    return " ".join(str(msg).split())


def _list(value, where: str) -> list:
    if isinstance(value, list):
        if not value:
            raise SweepConfigError(f"{where}: got an empty list; expected one or more values.")
        return value
    if isinstance(value, dict):
        raise SweepConfigError(f"{where}: got a mapping; expected a list of values.")
    return [value]


def _flatten_train(section: dict, where: str) -> dict:
    """``{"ppo": {"n_steps": 8}, "seed": 1}`` -> ``{"ppo.n_steps": 8, "seed": 1}``, keys checked."""
    from ..agents.config import PPOParams

    ppo_fields = [f.name for f in dataclasses.fields(PPOParams)]
    out = {}
    for key, value in section.items():
        if key == "ppo" and where.endswith("train"):
            if not isinstance(value, dict):
                raise SweepConfigError(f"{where}.ppo: got {value!r}; expected a mapping of PPO settings.")
            for k, v in value.items():
                out[f"ppo.{k}"] = v
            continue
        out[str(key)] = value
    for key in out:
        if key.startswith("evaluate.") and where.startswith("grid"):
            if key[9:] not in EVAL_KEYS:
                raise SweepConfigError(f"{where}: unknown key {key!r}; expected evaluate.<one of {', '.join(EVAL_KEYS)}>.")
        elif key.startswith("ppo."):
            if key[4:] not in ppo_fields:
                raise SweepConfigError(f"{where}: unknown PPO setting {key!r}; expected ppo.<one of {', '.join(ppo_fields)}>.")
        elif key not in TRAIN_KEYS:
            raise SweepConfigError(f"{where}: unknown key {key!r}; expected one of {', '.join(TRAIN_KEYS)} "
                                   "or ppo.<setting>.")
    return out


def _mass_ranges(values, where: str) -> list:
    if len(values) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise SweepConfigError(f"{where}.mass_range: got {values}; expected a list of [min, max] pairs (kg), "
                               f"e.g. [[{values[0]}, {values[1]}]].")
    out = []
    for v in values:
        if not (isinstance(v, list) and len(v) == 2):
            raise SweepConfigError(f"{where}.mass_range: got {v!r}; expected [min, max] in kg, e.g. [0.1, 10.0].")
        out.append(tuple(v))
    return out


def _check_evaluate(section: dict) -> dict:
    from ..agents.config import BACKENDS, SAFETY_CHOICES, SAFETY_NAMES, canonical_safety

    bad = sorted(set(section) - set(EVAL_KEYS))
    if bad:
        raise SweepConfigError(f"evaluate: unknown keys {bad}; expected only {', '.join(EVAL_KEYS)}.")
    ev = {**DEFAULT_EVALUATE, **section}
    raw = _list(ev["masses"], "evaluate.masses")
    try:
        masses = [float(m) for m in raw]
    except (TypeError, ValueError) as exc:
        raise SweepConfigError(f"evaluate.masses: got {ev['masses']!r}; expected finite masses > 0 (kg).") from exc
    if any(isinstance(m, bool) for m in raw) or any(not (math.isfinite(m) and m > 0) for m in masses):
        raise SweepConfigError(f"evaluate.masses: got {ev['masses']!r}; expected finite masses > 0 (kg).")
    filters = [str(f) for f in _list(ev["filters"], "evaluate.filters")]
    if any(f not in SAFETY_CHOICES for f in filters):
        raise SweepConfigError(f"evaluate.filters: got {filters}; expected one or more of {', '.join(SAFETY_NAMES)}.")
    filters = [canonical_safety(f) for f in filters]
    if len(set(filters)) < len(filters):
        raise SweepConfigError(f"evaluate.filters: got {ev['filters']}; expected each filter once.")
    for key in ("episodes", "seed"):
        v = ev[key]
        if not isinstance(v, int) or isinstance(v, bool) or v < (1 if key == "episodes" else 0):
            raise SweepConfigError(f"evaluate.{key}: got {v!r}; expected an integer >= {1 if key == 'episodes' else 0}.")
    for key in ("deterministic", "plots"):
        if not isinstance(ev[key], bool):
            raise SweepConfigError(f"evaluate.{key}: got {ev[key]!r}; expected true or false.")
    if ev["backend"] is not None and ev["backend"] not in BACKENDS:
        raise SweepConfigError(f"evaluate.backend: got {ev['backend']!r}; expected one of {', '.join(BACKENDS)} "
                               "(or leave it out: the run's).")
    return {"masses": masses, "episodes": ev["episodes"], "filters": filters, "seed": ev["seed"],
            "deterministic": ev["deterministic"], "plots": ev["plots"], "backend": ev["backend"]}


def _slug_part(key: str, value) -> str:
    name = key.split(".")[-1]
    if key == "env":
        s = str(value).split("/")[-1]
    elif key == "mass_range":
        s = f"m{value[0]:g}-{value[1]:g}"
    elif key == "seed":
        s = f"s{value}"
    elif isinstance(value, (bool, int, float)) or key.startswith("ppo.") or key in (
            "timesteps", "n_envs", "torch_threads", "clip_obs", "checkpoint_every", "normalize_obs",
            "normalize_reward"):
        s = f"{name}{value if not isinstance(value, float) else f'{value:g}'}"
    else:
        s = str(value)
    return re.sub(r"[^A-Za-z0-9._-]+", "_", s)


def build_train_config(values: dict):
    """A :class:`~safe_energy_gym.agents.TrainConfig` from flat sweep keys (``ppo.<name>`` for PPO settings)."""
    from ..agents.config import make_config

    plain = {k: v for k, v in values.items() if not k.startswith("ppo.")}
    ppo = {k[4:]: v for k, v in values.items() if k.startswith("ppo.")}
    if "ppo.net_arch" in values and not isinstance(values["ppo.net_arch"], (list, tuple)):
        raise SweepConfigError(f"ppo.net_arch: got {values['ppo.net_arch']!r}; expected a list of layer widths.")
    if "mass_range" in plain:
        plain["mass_range"] = tuple(plain["mass_range"])
    kwargs = {k: plain.pop(k) for k in ("env", "constraint", "safety", "backend", "timesteps", "n_envs", "seed",
                                        "device", "mass_range") if k in plain}
    cfg = make_config(**kwargs, **plain)
    if ppo:
        cfg = cfg.replace(ppo=dataclasses.replace(cfg.ppo, **ppo))
    return cfg


def parse_config(data: dict, where: str = "config") -> SweepConfig:
    """Validate the YAML mapping and expand its grid; every trial's TrainConfig is built (and so checked)."""
    from ..errors import SafeEnergyGymError as _Base

    bad = sorted(set(map(str, data)) - set(TOP_KEYS))
    if bad:
        raise SweepConfigError(f"{where}: unknown keys {bad}; expected only {', '.join(TOP_KEYS)}.")
    name = str(data.get("name") or "sweep")
    grid_raw = data.get("grid")
    subgrids = grid_raw if isinstance(grid_raw, list) else [grid_raw]
    if not subgrids or any(not isinstance(g, dict) or not g for g in subgrids):
        raise SweepConfigError(f"{where}: got grid = {grid_raw!r}; expected a mapping of keys to lists, "
                               "e.g. grid: {safety: [energy, none], seed: [0, 1]} (or a list of such mappings).")
    train_raw = data.get("train") or {}
    if not isinstance(train_raw, dict):
        raise SweepConfigError(f"train: got {train_raw!r}; expected a mapping of TrainConfig fields.")
    fixed = _flatten_train(train_raw, "train")
    grids = []
    for i, g in enumerate(subgrids):
        at = "grid" if len(subgrids) == 1 else f"grid[{i}]"
        grid = {k: _list(v, f"{at}.{k}") for k, v in _flatten_train(g, at).items()}
        both = sorted(set(grid) & set(fixed))
        if both:
            raise SweepConfigError(f"keys {both} are both in {at} and train; keep each in one of them.")
        if "mass_range" in grid:
            grid["mass_range"] = _mass_ranges(grid["mass_range"], at)
        if "safety" in grid:  # the current names (energy -> sampled): the same trial has one id
            from ..agents.config import canonical_safety

            grid["safety"] = [canonical_safety(v) if isinstance(v, str) else v for v in grid["safety"]]
        grids.append(grid)
    if "mass_range" in fixed:
        if not (isinstance(fixed["mass_range"], list) and len(fixed["mass_range"]) == 2):
            raise SweepConfigError(f"train.mass_range: got {fixed['mass_range']!r}; expected [min, max] in kg.")
        fixed["mass_range"] = tuple(fixed["mass_range"])
    ev_raw = data.get("evaluate") or {}
    if not isinstance(ev_raw, dict):
        raise SweepConfigError(f"evaluate: got {ev_raw!r}; expected a mapping (masses, episodes, filters, ...).")
    evaluate_all = _check_evaluate(ev_raw)
    res = data.get("resources") or {}
    if not isinstance(res, dict) or set(res) - set(RESOURCE_KEYS):
        raise SweepConfigError(f"resources: got {res!r}; expected a mapping with {', '.join(RESOURCE_KEYS)}.")
    cpus = res.get("cpus_per_trial", 1)
    if isinstance(cpus, bool) or not isinstance(cpus, (int, float)) or not cpus > 0:
        raise SweepConfigError(f"resources.cpus_per_trial: got {cpus!r}; expected a number > 0.")
    gpus = res.get("gpus_per_trial", 0)
    if isinstance(gpus, bool) or not isinstance(gpus, (int, float)) or not gpus >= 0:
        raise SweepConfigError(f"resources.gpus_per_trial: got {gpus!r}; expected a number >= 0 (with device: cuda).")
    max_conc = data.get("max_concurrent")
    if max_conc is not None and (not isinstance(max_conc, int) or isinstance(max_conc, bool) or max_conc < 1):
        raise SweepConfigError(f"max_concurrent: got {max_conc!r}; expected an integer >= 1.")

    keys = list(dict.fromkeys(k for grid in grids for k in grid))
    trials, seen = [], {}
    for grid in grids:
        for combo in itertools.product(*grid.values()):
            params = dict(zip(grid, combo))
            ev_over = {k[9:]: v for k, v in params.items() if k.startswith("evaluate.")}
            evaluate = _check_evaluate({**ev_raw, **ev_over}) if ev_over else evaluate_all
            try:
                cfg = build_train_config({**fixed, **{k: v for k, v in params.items() if not k.startswith("evaluate.")}})
            except SweepConfigError:
                raise
            except (_Base, TypeError) as exc:
                shown = ", ".join(f"{k}={_show(v)}" for k, v in params.items())
                raise SweepConfigError(f"trial {{{shown}}}: {_one_line(exc)}") from exc
            tdict = cfg.to_dict()
            digest = hashlib.sha1(json.dumps({"train": tdict, "evaluate": evaluate},
                                             sort_keys=True).encode()).hexdigest()[:8]
            tid = "-".join([_slug_part(k, v) for k, v in params.items()] + [digest])
            if tid in seen:
                raise SweepConfigError(f"grid: two grid points give the same trial ({tid}); remove the duplicate.")
            seen[tid] = True
            trials.append(TrialSpec(id=tid, params={k: _jsonable(v) for k, v in params.items()}, train=tdict,
                                    evaluate=evaluate))
    _check_buildable(trials)
    shown_grids = [{k: [_jsonable(v) for v in vs] for k, vs in grid.items()} for grid in grids]
    source = {"name": name, "grid": shown_grids if isinstance(grid_raw, list) else shown_grids[0],
              "train": {k: _jsonable(v) for k, v in fixed.items()}, "evaluate": evaluate_all,
              "resources": {"cpus_per_trial": cpus, "gpus_per_trial": gpus}, "max_concurrent": max_conc}
    return SweepConfig(name=name, grid_keys=tuple(keys), trials=tuple(trials), cpus_per_trial=float(cpus),
                       gpus_per_trial=float(gpus), max_concurrent=max_conc, source=source)


def _check_buildable(trials) -> None:
    """Build one env per distinct (env, constraint, safety, backend, mass range): unsupported ones fail now."""
    from ..agents.config import TrainConfig
    from ..agents.envs import check_buildable

    done = set()
    for t in trials:
        key = (t.train["env_id"], t.train["constraint"], t.train["safety"], t.train["backend"],
               tuple(t.train["mass_range"]))
        if key in done:
            continue
        done.add(key)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # e.g. the arm filter's GuaranteeWarning: the trial shows it
                check_buildable(TrainConfig.from_dict(t.train))
        except SafeEnergyGymError as exc:
            raise SweepConfigError(f"trial {t.id}: {_one_line(exc)}") from exc


def _jsonable(v):
    return list(v) if isinstance(v, tuple) else v


def _show(v) -> str:
    return json.dumps(_jsonable(v))


def load_config(path) -> SweepConfig:
    """Read, validate and expand the sweep config in the YAML file ``path``."""
    return parse_config(read_yaml(path), where=str(path))
