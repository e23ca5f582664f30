"""Typed, frozen training configuration (:class:`TrainConfig`, :class:`PPOParams`) and the choices it accepts.

A config is built by :func:`make_config` from the env, constraint and safety choice, with the per-env
hyperparameters of :data:`~safe_energy_gym.agents.recipes.RECIPES`; it round-trips through JSON
(:meth:`TrainConfig.to_dict`, :meth:`TrainConfig.from_dict`) and is saved as ``config.json`` next to the
model. Units: masses in kg, durations in env steps (one agent step = 1/50 s).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from .._validate import check_mass_range
from ..envs.registration import ARM_ID, PENDULUM_ID
from ..errors import InvalidParameterError

#: Accepted ``--env`` values -> env id.
ENV_ALIASES: dict[str, str] = {
    PENDULUM_ID: PENDULUM_ID,
    ARM_ID: ARM_ID,
    "Pendulum-v0": PENDULUM_ID,
    "ArmReach-v0": ARM_ID,
    "pendulum": PENDULUM_ID,
    "arm": ARM_ID,
}
CONSTRAINTS = ("position", "velocity")
#: ``--safety``: energy = the default sampled-data energy filter, paper = the paper's continuous-time
#: model-free filter, model-based = the nominal-mass baseline, none = no filter.
SAFETY_CHOICES = ("energy", "paper", "model-based", "none")
#: safety choice -> the wrapper's ``formulation`` (None: no wrapper).
FORMULATION_OF = {"energy": "sampled", "paper": "paper", "model-based": "model-based", "none": None}
BACKENDS = ("closed-form", "osqp")
DEVICES = ("cpu", "cuda", "auto")
ACTIVATIONS = ("tanh", "relu")


def _choice(value, choices, name: str, flag: str):
    if not isinstance(value, str) or value not in choices:
        raise InvalidParameterError(f"{flag}: got {value!r}; expected one of {', '.join(map(str, choices))}.")
    return value


def _integer(value, flag: str, lo: int) -> int:
    """``value`` if it is an int (not a bool) >= ``lo``, else :class:`InvalidParameterError`."""
    if not isinstance(value, int) or isinstance(value, bool) or value < lo:
        raise InvalidParameterError(f"{flag}: got {value!r}; expected an integer >= {lo}.")
    return value


def _real(value, flag: str, lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False,
          hi_open: bool = False) -> float:
    """``value`` as float if it is a finite real number (int or float, not a bool) in the given interval."""
    interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise InvalidParameterError(f"{flag}: got {value!r}; expected a finite number in {interval}.")
    try:
        v = float(value)
    except OverflowError:  # an int too large for a float
        v = math.inf
    if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise InvalidParameterError(f"{flag}: got {value!r}; expected a finite number in {interval}.")
    return v


def _boolean(value, flag: str) -> bool:
    if not isinstance(value, bool):
        raise InvalidParameterError(f"{flag}: got {value!r}; expected true or false.")
    return value


def resolve_env_id(name: str) -> str:
    """``pendulum``/``arm``/``Pendulum-v0``/full id -> the full env id, else an error listing the choices."""
    if not isinstance(name, str) or name not in ENV_ALIASES:
        raise InvalidParameterError(
            f"--env: got {name!r}; expected one of {PENDULUM_ID}, {ARM_ID} (or pendulum, arm)."
        )
    return ENV_ALIASES[name]


def short_name(env_id: str) -> str:
    """``safe_energy_gym/Pendulum-v0`` -> ``Pendulum-v0``."""
    return env_id.split("/")[-1]


@dataclass(frozen=True)
class PPOParams:
    """Hyperparameters of SB3 PPO (names as in ``stable_baselines3.PPO``); ``n_steps`` is per env."""

    learning_rate: float = 3e-4
    n_steps: int = 512
    batch_size: int = 256
    n_epochs: int = 10
    gamma: float = 0.98
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    log_std_init: float = 0.0
    use_sde: bool = False
    sde_sample_freq: int = -1

    def __post_init__(self) -> None:
        """Check every field's type and range (a config.json may have been edited or damaged)."""
        set_ = object.__setattr__
        set_(self, "learning_rate", _real(self.learning_rate, "ppo.learning_rate", 0.0, lo_open=True))
        _integer(self.n_steps, "ppo.n_steps", 1)
        _integer(self.batch_size, "ppo.batch_size", 2)  # SB3 normalizes advantages over a batch: needs >= 2
        _integer(self.n_epochs, "ppo.n_epochs", 1)
        set_(self, "gamma", _real(self.gamma, "ppo.gamma", 0.0, 1.0, lo_open=True))
        set_(self, "gae_lambda", _real(self.gae_lambda, "ppo.gae_lambda", 0.0, 1.0))
        set_(self, "clip_range", _real(self.clip_range, "ppo.clip_range", 0.0, lo_open=True))
        set_(self, "ent_coef", _real(self.ent_coef, "ppo.ent_coef", 0.0))
        set_(self, "vf_coef", _real(self.vf_coef, "ppo.vf_coef", 0.0))
        set_(self, "max_grad_norm", _real(self.max_grad_norm, "ppo.max_grad_norm", 0.0, lo_open=True))
        arch = self.net_arch
        if (not isinstance(arch, (list, tuple)) or not arch
                or any(not isinstance(v, int) or isinstance(v, bool) or v < 1 for v in arch)):
            raise InvalidParameterError(
                f"ppo.net_arch: got {arch!r}; expected a non-empty list of layer widths (integers >= 1), e.g. [64, 64]."
            )
        set_(self, "net_arch", tuple(arch))
        _choice(self.activation, ACTIVATIONS, "activation", "ppo.activation")
        set_(self, "log_std_init", _real(self.log_std_init, "ppo.log_std_init", -20.0, 20.0))
        _boolean(self.use_sde, "ppo.use_sde")
        _integer(self.sde_sample_freq, "ppo.sde_sample_freq", -1)


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (saved as ``config.json``).

    env_id, constraint (``position``/``velocity``), safety (see :data:`SAFETY_CHOICES`), backend
    (``closed-form``/``osqp``), mass_range (kg, each episode draws a mass log-uniformly from it),
    timesteps (env steps per ``train`` call, summed over envs), n_envs, seed, device, torch_threads,
    normalize_obs / normalize_reward / clip_obs (VecNormalize), checkpoint_every (env steps between
    atomic checkpoints; 0: only at the end), ppo (:class:`PPOParams`).
    """

    env_id: str = PENDULUM_ID
    constraint: str = "position"
    safety: str = "energy"
    backend: str = "closed-form"
    mass_range: tuple[float, float] = (0.1, 10.0)
    timesteps: int = 100_000
    n_envs: int = 4
    seed: int = 0
    device: str = "cpu"
    torch_threads: int = 1
    normalize_obs: bool = True
    normalize_reward: bool = True
    clip_obs: float = 10.0
    checkpoint_every: int = 25_000
    ppo: PPOParams = field(default_factory=PPOParams)

    def __post_init__(self) -> None:
        """Check every field's type and range (a config.json may have been edited or damaged)."""
        if not isinstance(self.env_id, str) or self.env_id not in ENV_ALIASES:
            raise InvalidParameterError(f"env_id: got {self.env_id!r}; expected one of {PENDULUM_ID}, {ARM_ID} "
                                        "(or pendulum, arm).")
        object.__setattr__(self, "env_id", resolve_env_id(self.env_id))
        _choice(self.constraint, CONSTRAINTS, "constraint", "--constraint")
        _choice(self.safety, SAFETY_CHOICES, "safety", "--safety")
        _choice(self.backend, BACKENDS, "backend", "--backend")
        _choice(self.device, DEVICES, "device", "--device")
        mr = self.mass_range
        if (not isinstance(mr, (list, tuple)) or len(mr) != 2
                or any(not isinstance(v, (int, float)) or isinstance(v, bool) for v in mr)):
            raise InvalidParameterError(
                f"mass_range: got {mr!r}; expected a pair (m_min, m_max) of numbers in kg, e.g. (0.1, 10.0)."
            )
        object.__setattr__(self, "mass_range", check_mass_range(mr))
        for name, lo in (("timesteps", 1), ("n_envs", 1), ("torch_threads", 1), ("checkpoint_every", 0),
                         ("seed", 0)):
            _integer(getattr(self, name), f"--{name.replace('_', '-')}", lo)
        _boolean(self.normalize_obs, "normalize_obs")
        _boolean(self.normalize_reward, "normalize_reward")
        object.__setattr__(self, "clip_obs", _real(self.clip_obs, "clip_obs", 0.0, lo_open=True))
        if isinstance(self.ppo, dict):
            object.__setattr__(self, "ppo", PPOParams(**_known_keys(self.ppo, PPOParams, "config.ppo")))
        if not isinstance(self.ppo, PPOParams):
            raise InvalidParameterError(
                f"ppo: got {self.ppo!r}; expected the PPO hyperparameters (a JSON object with the keys "
                f"{', '.join(f.name for f in dataclasses.fields(PPOParams))})."
            )
        if self.ppo.n_steps * self.n_envs < 2:
            raise InvalidParameterError(
                f"ppo.n_steps x n_envs: got {self.ppo.n_steps} x {self.n_envs}; expected a rollout of >= 2 steps."
            )

    @property
    def formulation(self) -> str | None:
        """The wrapper's formulation for :attr:`safety` (None: unfiltered)."""
        return FORMULATION_OF[self.safety]

    def replace(self, **changes) -> TrainConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-ready dict (tuples become lists)."""
        d = dataclasses.asdict(self)
        d["mass_range"] = list(self.mass_range)
        d["ppo"]["net_arch"] = list(self.ppo.net_arch)
        return d

    @classmethod
    def from_dict(cls, data: dict, complete: bool = False) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error (a config from another version).

        ``complete=True`` (how a run folder's ``config.json`` is read): every field must be present,
        also in ``ppo``; otherwise missing fields take their defaults. Every value is type- and range-checked.
        """
        if not isinstance(data, dict):
            raise InvalidParameterError(f"config: got {type(data).__name__}; expected a JSON object.")
        data = dict(data)
        data.pop("format", None)
        data.pop("library_version", None)
        data = _known_keys(data, cls, "config", complete)
        ppo = data.get("ppo", {})
        if isinstance(ppo, dict):
            data["ppo"] = PPOParams(**_known_keys(ppo, PPOParams, "config.ppo", complete))
        if isinstance(data.get("mass_range"), list):
            data["mass_range"] = tuple(data["mass_range"])
        return cls(**data)


def _known_keys(data: dict, cls, where: str, complete: bool = False) -> dict:
    """``data`` if its keys are fields of the dataclass ``cls`` (all of them if ``complete``)."""
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(str(k) for k in set(data) - set(known))
    if unknown:
        raise InvalidParameterError(f"{where}: unknown keys {unknown}; expected only {sorted(known)}.")
    missing = [k for k in known if k not in data]
    if complete and missing:
        raise InvalidParameterError(f"{where}: missing keys {missing}; expected all of {known}.")
    return data


def make_config(
    env: str = "pendulum",
    constraint: str = "position",
    safety: str = "energy",
    backend: str = "closed-form",
    timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int = 0,
    device: str = "cpu",
    mass_range=(0.1, 10.0),
    **overrides,
) -> TrainConfig:
    """A :class:`TrainConfig` for ``env`` with its recipe's hyperparameters; ``None`` -> the recipe's value."""
    from .recipes import get_recipe

    env_id = resolve_env_id(env)
    _choice(constraint, CONSTRAINTS, "constraint", "--constraint")
    recipe = get_recipe(env_id, constraint)
    return TrainConfig(
        env_id=env_id,
        constraint=constraint,
        safety=safety,
        backend=backend,
        mass_range=tuple(mass_range),
        timesteps=recipe.timesteps if timesteps is None else timesteps,
        n_envs=recipe.n_envs if n_envs is None else n_envs,
        seed=seed,
        device=device,
        ppo=recipe.ppo,
        **overrides,
    )
