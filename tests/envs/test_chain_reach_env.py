"""safe_energy_gym/ChainReach-v0: construction options, the env checkers, info keys, masses per link."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import safe_energy_gym  # noqa: F401  (registers the ids)
from safe_energy_gym.cbf.constraints import JointLimits, JointVelocityLimits, PositionLimits
from safe_energy_gym.errors import InvalidParameterError
from safe_energy_gym.models import PlanarChain

CHAIN = "safe_energy_gym/ChainReach-v0"


@pytest.mark.parametrize("kw", [{}, {"n_links": 2, "link": "point"}, {"n_links": 4, "armature": 0.05, "damping": 0.1},
                                {"lengths": (0.6, 0.5, 0.2), "link": "rod", "constraint": "velocity"}])
def test_chain_env_options_build_the_declared_model_and_constraints(kw):
    env = gym.make(CHAIN, **kw)
    base = env.unwrapped
    n = kw.get("n_links", 3)
    assert isinstance(base.model, PlanarChain) and base.model.n == n
    assert base.model.link == kw.get("link", "rod")
    spec = base.safety_spec
    assert isinstance(spec.constraints[0], JointLimits)
    other = PositionLimits if kw.get("constraint", "position") == "position" else JointVelocityLimits
    assert isinstance(spec.constraints[1], other)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3 * n + 4,) and info["mass"].shape == (n,) and info["h_min"] > 0
    obs, _r, _term, _trunc, info = env.step(env.action_space.sample())
    assert {"cost", "h_min", "mass", "saturated", "u_applied", "violation_ticks", "is_success"} <= set(info)
    assert base.q.shape == (n,) and base.dq.shape == (n,)
    env.close()


def test_chain_env_draws_one_mass_per_link_and_accepts_a_fixed_mass():
    env = gym.make(CHAIN)
    _, info = env.reset(seed=1)
    m = info["mass"]
    assert len(set(m.tolist())) == 3 and np.all((m >= 0.1) & (m <= 10.0))
    _, info = env.reset(seed=1, options={"mass": (0.2, 3.0, 7.0)})
    assert info["mass"].tolist() == [0.2, 3.0, 7.0]
    obs, _ = env.reset(seed=1, options={"mass": 5.0})
    assert not np.any(np.isclose(obs, 5.0))  # the observation never contains the mass


@pytest.mark.parametrize("bad", [{"n_links": 0}, {"n_links": 2, "lengths": (0.5, 0.4, 0.3)}, {"link": "cable"},
                                 {"armature": -1.0}, {"constraint": "box"}])
def test_chain_env_rejects_bad_options_with_a_clear_error(bad):
    with pytest.raises(InvalidParameterError, match="got"):
        gym.make(CHAIN, **bad)


def test_chain_env_passes_gymnasium_and_sb3_checkers_wrapped_and_unwrapped():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from safe_energy_gym import EnergyCBFSafetyWrapper

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(gym.make(CHAIN).unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(CHAIN))
        wrapped = EnergyCBFSafetyWrapper(gym.make(CHAIN))
        check_env(wrapped, skip_render_check=True)
        sb3_check_env(wrapped)


def test_chain_env_renders_rgb_frames():
    env = gym.make(CHAIN, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
