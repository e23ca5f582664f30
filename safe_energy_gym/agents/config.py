"""Typed, frozen training configuration (:class:`TrainConfig`, :class:`PPOParams`) and the choices it accepts.

A config is built by :func:`make_config` from the env, constraint and safety choice, with the per-env
hyperparameters of :data:`~safe_energy_gym.agents.recipes.RECIPES`; it round-trips through JSON
(:meth:`TrainConfig.to_dict`, :meth:`TrainConfig.from_dict`) and is saved as ``config.json`` next to the
model. Units: masses in kg, durations in env steps (one agent step = 1/50 s).
"""

from __future__ import annotations

import dataclasses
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
    if value not in choices:
        raise InvalidParameterError(f"{flag}: got {value!r}; expected one of {', '.join(map(str, choices))}.")
    return value


def resolve_env_id(name: str) -> str:
    """``pendulum``/``arm``/``Pendulum-v0``/full id -> the full env id, else an error listing the choices."""
    if name not in ENV_ALIASES:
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
        for name in ("n_steps", "batch_size", "n_epochs"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise InvalidParameterError(f"ppo.{name}: got {v!r}; expected an integer >= 1.")
        if not (0.0 < self.gamma <= 1.0) or not (0.0 <= self.gae_lambda <= 1.0):
            raise InvalidParameterError(
                f"ppo.gamma / gae_lambda: got {self.gamma!r} / {self.gae_lambda!r}; expected values in (0, 1]."
            )
        if not self.learning_rate > 0:
            raise InvalidParameterError(f"ppo.learning_rate: got {self.learning_rate!r}; expected > 0.")
        _choice(self.activation, ACTIVATIONS, "activation", "ppo.activation")
        object.__setattr__(self, "net_arch", tuple(int(v) for v in self.net_arch))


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
        object.__setattr__(self, "env_id", resolve_env_id(self.env_id))
        _choice(self.constraint, CONSTRAINTS, "constraint", "--constraint")
        _choice(self.safety, SAFETY_CHOICES, "safety", "--safety")
        _choice(self.backend, BACKENDS, "backend", "--backend")
        _choice(self.device, DEVICES, "device", "--device")
        object.__setattr__(self, "mass_range", check_mass_range(self.mass_range))
        for name, lo in (("timesteps", 1), ("n_envs", 1), ("torch_threads", 1), ("checkpoint_every", 0)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < lo:
                raise InvalidParameterError(f"--{name.replace('_', '-')}: got {v!r}; expected an integer >= {lo}.")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise InvalidParameterError(f"--seed: got {self.seed!r}; expected an integer >= 0.")
        if isinstance(self.ppo, dict):
            object.__setattr__(self, "ppo", PPOParams(**self.ppo))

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
    def from_dict(cls, data: dict) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error (a config from another version)."""
        if not isinstance(data, dict):
            raise InvalidParameterError(f"config: got {type(data).__name__}; expected a JSON object.")
        data = dict(data)
        data.pop("format", None)
        data.pop("library_version", None)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidParameterError(f"config: unknown keys {unknown}; expected only {sorted(known)}.")
        ppo = data.get("ppo", {})
        if isinstance(ppo, dict):
            pknown = {f.name for f in dataclasses.fields(PPOParams)}
            bad = sorted(set(ppo) - pknown)
            if bad:
                raise InvalidParameterError(f"config.ppo: unknown keys {bad}; expected only {sorted(pknown)}.")
            data["ppo"] = PPOParams(**ppo)
        if "mass_range" in data:
            data["mass_range"] = tuple(data["mass_range"])
        return cls(**data)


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
