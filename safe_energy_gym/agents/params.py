"""The pieces a training config is made of, with no dependency on the rest of ``agents``: the env names
(:data:`ENV_ALIASES`, :func:`resolve_env_id`), the value checks shared by the configs, and the PPO
hyperparameters (:class:`PPOParams`).

:mod:`~safe_energy_gym.agents.recipes` and :mod:`~safe_energy_gym.agents.config` both import this module;
it imports neither (so the two do not import each other in a circle: ``config -> recipes -> params``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
