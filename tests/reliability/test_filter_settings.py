"""Filter settings: every numeric setting of every formulation is validated at construction, unknown
settings are named, and a configuration outside the guarantee warns naming the failing condition
(issue 9, items 3, 9, 11)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import safe_energy_gym  # noqa: F401
from safe_energy_gym import EnergyCBFSafetyWrapper
from safe_energy_gym.bench.policies import Outward
from safe_energy_gym.cbf import base as filter_base
from safe_energy_gym.cbf import make_filter
from safe_energy_gym.errors import GuaranteeWarning, InvalidParameterError

PEND = "safe_energy_gym/Pendulum-v0"
ARM = "safe_energy_gym/ArmReach-v0"
CHAIN = "safe_energy_gym/ChainReach-v0"

#: (env id, formulation, setting, valid range description): every numeric / flag setting
SETTINGS = {
    (PEND, "sampled"): {"kappa": "(0, 1)", "lam": "(0, 1]", "h_smooth": "> 0", "eps_d": "[0, 0.1]",
                        "eps_v": "[0, 1]", "identify": "bool", "probe": "bool"},
    (ARM, "sampled"): {"a_b": "> 0", "lam": "(0, 1]", "h_smooth": "> 0", "eps_d": "[0, 0.1]", "eps_v": "[0, 1]",
                       "drift": "[0, 100]", "identify": "bool", "max_exchange": "int >= 1", "lam_v": "(0, 1]"},
    (CHAIN, "sampled"): {"a_b": "> 0", "kappa": "(0, 1]", "lam": "(0, 1]", "h_smooth": "> 0", "eps_d": ">= 0",
                         "eps_v": ">= 0", "lam_v": "(0, 1]", "splits": "int 1..8", "brake_samples": "int >= 8",
                         "kd": "> 0", "energy_tol": "[0, 1]", "identify": "bool"},
    (PEND, "paper"): {"c": "> 0", "gamma": "(0, 1]"},
    (ARM, "paper"): {"c": "> 0", "gamma": "(0, 1]"},
    (PEND, "model-based"): {"k1": "> 0", "k2": "> 0", "k_v": "> 0"},
    (ARM, "model-based"): {"k1": "> 0", "k2": "> 0", "k_v": "> 0"},
}

#: values no setting accepts
ALWAYS_BAD = [float("nan"), float("inf"), -float("inf"), -1.0, "0.5", None, [0.5], 10**400]
#: per range, extra values outside it
OUTSIDE = {"(0, 1)": [0.0, 1.0, 1.5], "(0, 1]": [0.0, 1.5], "> 0": [0.0], "[0, 0.1]": [0.2], "[0, 1]": [2.0],
           "[0, 100]": [1e3], "bool": [0, 1, 0.5], "int >= 1": [0, 2.5, True], ">= 0": [],
           "int 1..8": [0, 9, 2.5, True], "int >= 8": [7, 8.5, True]}


@pytest.fixture(autouse=True)
def _fresh_warning_registry():
    """GuaranteeWarning fires once per process and configuration: start each test with a clean slate."""
    filter_base._WARNED.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuaranteeWarning)
        yield
    filter_base._WARNED.clear()


def _spec(env_id, constraint="position", **env_kw):
    return gym.make(env_id, constraint=constraint, **env_kw).unwrapped.safety_spec


CASES = [(env_id, form, name, bad) for (env_id, form), names in SETTINGS.items() for name, rng in names.items()
         for bad in ALWAYS_BAD + OUTSIDE[rng]
         if not (bad is None and (rng == "bool" or name in ("c", "a_b", "splits")))]


@pytest.mark.parametrize("env_id,formulation,name,bad", CASES,
                         ids=[f"{e.split('/')[1]}-{f}-{n}-{i}" for i, (e, f, n, _) in enumerate(CASES)])
def test_every_bad_setting_is_rejected_naming_the_setting(env_id, formulation, name, bad):
    with pytest.raises(InvalidParameterError, match=name) as info:
        make_filter(formulation, _spec(env_id), **{name: bad})
    msg = str(info.value)
    assert "got" in msg and "expected" in msg and len(msg) < 400


@pytest.mark.parametrize("env_id,formulation", sorted(SETTINGS))
def test_unknown_settings_are_rejected_naming_the_accepted_ones(env_id, formulation):
    with pytest.raises(InvalidParameterError, match="unknown settings") as info:
        make_filter(formulation, _spec(env_id), epsilon_d=1e-3)
    accepted = SETTINGS[(env_id, formulation)]
    assert all(name in str(info.value) for name in accepted)
    with pytest.raises(InvalidParameterError, match="unknown settings"):
        EnergyCBFSafetyWrapper(gym.make(env_id), formulation=formulation, not_a_setting=1)


@pytest.mark.parametrize("env_id", [PEND, ARM])
@pytest.mark.parametrize("name,value", [("eps_d", float("nan")), ("eps_d", -1e-3)])
def test_a_bad_margin_cannot_switch_the_filter_off(env_id, name, value):
    """Before: eps_d=nan was accepted and 96-99 of 100 steps under an outward push violated."""
    with pytest.raises(InvalidParameterError):
        EnergyCBFSafetyWrapper(gym.make(env_id), **{name: value})
    env = EnergyCBFSafetyWrapper(gym.make(env_id))  # the same push with the defaults: safe
    pol = Outward()
    pol.reset(np.random.default_rng(0))
    env.reset(seed=0, options={"mass": 10.0})
    assert sum(env.step(pol(env.unwrapped).astype(np.float32))[4]["cost"] for _ in range(100)) == 0


@pytest.mark.parametrize("bad", [(1, 2, 3), (1,), (), "0.1-10", 5.0, (0.0, 1.0), (2.0, 1.0), (1.0, float("nan")),
                                 (1.0, 10**400)])
def test_bad_mass_range_shapes_are_rejected(bad):
    with pytest.raises(InvalidParameterError, match="mass_range"):
        gym.make(PEND, mass_range=bad)


@pytest.mark.parametrize("env_kw,condition", [
    (dict(mass_range=(0.01, 100.0)), "braking_authority"),
    (dict(tick_hz=50), "no_fling"),
    (dict(u_max=50.0), "braking_authority"),
])
def test_configurations_outside_the_guarantee_warn_once_naming_the_failing_condition(env_kw, condition):
    spec = _spec(PEND, **env_kw)
    with pytest.warns(GuaranteeWarning, match=condition) as rec:
        f = make_filter("sampled", spec)
    assert not f.guarantee["certified_config"]
    assert f.guarantee["conditions"][condition]["holds"] is False
    msg = str(rec[0].message)
    assert "got" in msg and ("tick_hz" in msg or "u_max" in msg or "mass_range" in msg)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GuaranteeWarning)
        make_filter("sampled", spec)  # once per configuration: the second build is quiet


def test_the_default_pendulum_configuration_is_certified_and_quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("error", GuaranteeWarning)
        for constraint in ("position", "velocity"):
            f = make_filter("sampled", _spec(PEND, constraint))
            assert f.guarantee["certified_config"]
            assert all(c["holds"] for c in f.guarantee["conditions"].values())


@pytest.mark.parametrize("formulation", ["paper", "model-based"])
def test_formulations_without_a_sampled_data_proof_say_so(formulation):
    with pytest.warns(GuaranteeWarning, match="no tick is certified"):
        f = make_filter(formulation, _spec(PEND))
    assert f.guarantee["certified_config"] is False and "reason" in f.guarantee


def test_numeric_settings_accept_their_whole_valid_range():
    spec = _spec(PEND)
    for kappa in (1e-6, 0.5, 1 - 1e-9):
        assert make_filter("sampled", spec, kappa=kappa).kappa == kappa
    assert make_filter("sampled", spec, lam=1.0, eps_d=0.0, identify=False).lam == 1.0
    assert math.isfinite(make_filter("sampled", _spec(ARM), max_exchange=np.int64(3), a_b=2.0).a_b)


@pytest.mark.parametrize("axis", [1, 5, 100])
def test_a_velocity_limit_on_an_axis_the_model_does_not_have_is_rejected(axis):
    from safe_energy_gym.cbf import SafetySpec, VelocityLimit
    from safe_energy_gym.models import Pendulum

    with pytest.raises(InvalidParameterError, match="axis"):
        SafetySpec(Pendulum(), VelocityLimit(0.65, axis=axis))


@pytest.mark.parametrize("bad", [(1, 2, 3), ((0.1, 10.0), (0.1, 10.0)), "0.1-10"])
def test_a_spec_mass_range_of_the_wrong_shape_is_rejected(bad):
    from safe_energy_gym.cbf import PositionLimits, SafetySpec
    from safe_energy_gym.models import Pendulum

    with pytest.raises(InvalidParameterError, match="mass_range"):
        SafetySpec(Pendulum(), PositionLimits((-1.0,), (1.0,)), bad)


@pytest.mark.parametrize("formulation", ["paper", "model-based"])
@pytest.mark.parametrize("constraint", ["position", "velocity"])
def test_formulations_without_rows_for_several_constraints_say_so(formulation, constraint):
    """The chain declares joint limits with its task box: the paper's rows and the baseline have none."""
    with pytest.raises(InvalidParameterError, match="formulation='sampled'"):
        make_filter(formulation, _spec(CHAIN, constraint))
