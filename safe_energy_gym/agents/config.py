"""Typed, frozen training configuration (:class:`TrainConfig`, :class:`PPOParams`) and the choices it accepts.

A config is built by :func:`make_config` from the env, constraint and safety choice, with the per-env
hyperparameters of :data:`~safe_energy_gym.agents.recipes.RECIPES`; it round-trips through JSON
(:meth:`TrainConfig.to_dict`, :meth:`TrainConfig.from_dict`) and is saved as ``config.json`` next to the
model. Units: masses in kg, durations in env steps (one agent step = 1/50 s).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from .._validate import check_mass_range
from ..envs.registration import ARM_ID, PENDULUM_ID
from ..errors import InvalidParameterError
from .params import (
    ACTIVATIONS,
    ENV_ALIASES,
    PPOParams,
    _boolean,
    _choice,
    _integer,
    _real,
    resolve_env_id,
    short_name,
)
from .recipes import get_recipe

__all__ = [
    "ACTIVATIONS", "BACKENDS", "CONSTRAINTS", "DEVICES", "ENV_ALIASES", "FORMULATION_OF", "SAFETY_ALIASES",
    "SAFETY_CHOICES", "SAFETY_NAMES", "VEC_CHOICES", "PPOParams", "TrainConfig", "canonical_safety", "make_config",
    "resolve_env_id", "short_name",
]

CONSTRAINTS = ("position", "velocity")
#: ``--safety`` names (the wrapper's ``formulation`` names, plus none): sampled = the default filter, the
#: paper's energy barrier made safe at the actuator's fixed tick (sampled-data); paper = the paper's
#: continuous-time model-free filter; model-based = the nominal-mass CBF baseline; none = no filter.
SAFETY_NAMES = ("sampled", "paper", "model-based", "none")
#: Old names still accepted (silently; kept as written, e.g. in a sweep's labels) and mapped to the current
#: one's formulation: ``energy`` was the CLI's name of ``sampled``.
SAFETY_ALIASES: dict[str, str] = {"energy": "sampled"}
#: Every accepted ``--safety`` / ``--filters`` value: the names and their aliases.
SAFETY_CHOICES = SAFETY_NAMES + tuple(SAFETY_ALIASES)
#: safety choice -> the wrapper's ``formulation`` (None: no wrapper).
FORMULATION_OF: dict[str, str | None] = {"sampled": "sampled", "energy": "sampled", "paper": "paper",
                                         "model-based": "model-based", "none": None}
BACKENDS = ("closed-form", "osqp")
DEVICES = ("cpu", "cuda", "auto")
#: ``train --vec`` choices (how the ``n_envs`` envs are batched; not part of :class:`TrainConfig`, so a run may be
#: resumed with another): auto (native when n_envs > 1 and the id has a vector entry point, else dummy), native
#: (``gym.make_vec(..., vectorization_mode="vector_entry_point")`` through
#: :class:`~safe_energy_gym.agents.vec_env.GymnasiumVecEnv`), dummy (SB3 DummyVecEnv of scalar envs).
VEC_CHOICES = ("auto", "native", "dummy")

def canonical_safety(name: str) -> str:
    """The current name of a ``--safety`` value (``energy`` -> ``sampled``; the others unchanged)."""
    return SAFETY_ALIASES.get(name, name)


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
    safety: str = "sampled"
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
        if not isinstance(self.safety, str) or self.safety not in SAFETY_CHOICES:
            raise InvalidParameterError(f"--safety: got {self.safety!r}; expected one of {', '.join(SAFETY_NAMES)}.")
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

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists)."""
        d = dataclasses.asdict(self)
        d["mass_range"] = list(self.mass_range)
        d["ppo"]["net_arch"] = list(self.ppo.net_arch)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], complete: bool = False) -> TrainConfig:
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
    safety: str = "sampled",
    backend: str = "closed-form",
    timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int = 0,
    device: str = "cpu",
    mass_range: tuple[float, float] = (0.1, 10.0),
    **overrides: Any,
) -> TrainConfig:
    """A :class:`TrainConfig` for ``env`` with its recipe's hyperparameters; ``None`` -> the recipe's value."""
    env_id = resolve_env_id(env)
    _choice(constraint, CONSTRAINTS, "constraint", "--constraint")
    recipe = get_recipe(env_id, constraint)
    return TrainConfig(
        env_id=env_id,
        constraint=constraint,
        safety=safety,
        backend=backend,
        mass_range=tuple(mass_range),  # type: ignore[arg-type]  # checked in __post_init__
        timesteps=recipe.timesteps if timesteps is None else timesteps,
        n_envs=recipe.n_envs if n_envs is None else n_envs,
        seed=seed,
        device=device,
        ppo=recipe.ppo,
        **overrides,
    )
