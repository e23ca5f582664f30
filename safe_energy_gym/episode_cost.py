"""Episode cost where the RL tools look: :class:`EpisodeCostWrapper` and :data:`EPISODE_INFO_KEYS`.

Safe-RL papers report the *episode cost* (the summed per-step ``info["cost"]``); SB3's ``Monitor``,
rl-zoo3's monitor logs, ``make_vec_env(monitor_kwargs=...)`` and ``RecordEpisodeStatistics`` users read
the info of an episode's final step. The wrapper keeps three running totals of the episode and puts
them into **every** step's info, so the final step's info always holds the episode's totals, whichever
wrapper (e.g. an outer ``TimeLimit``) ends the episode:

- ``info["episode_cost"]`` (float): summed ``info["cost"]`` = steps with a violation (cost is 0 or 1);
- ``info["episode_violation_ticks"]`` (int): actuator ticks that ended with h <= 0;
- ``info["episode_interventions"]`` (int): steps in which the safety filter changed the torque.

It must sit *inside* the wrapper that reads the keys (``Monitor(EpisodeCostWrapper(env),
info_keywords=EPISODE_INFO_KEYS)``). The filtered ids ``safe_energy_gym/SafePendulum-v0`` and
``safe_energy_gym/SafeArmReach-v0`` have it built in, so ``make_vec_env("safe_energy_gym/SafePendulum-v0",
monitor_kwargs={"info_keywords": EPISODE_INFO_KEYS})`` records the episode cost in ``monitor.csv``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

#: The keys :class:`EpisodeCostWrapper` adds to the info (the episode's totals so far; on the final step,
#: the episode's totals), in the order of ``Monitor(info_keywords=EPISODE_INFO_KEYS)``'s columns.
EPISODE_INFO_KEYS: tuple[str, str, str] = ("episode_cost", "episode_violation_ticks", "episode_interventions")


class EpisodeCostWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Tally the episode's cost, violating ticks and filter interventions into ``info`` (see the module doc).

    Reads ``info["cost"]``, ``info["violation_ticks"]`` (from the safe_energy_gym envs) and
    ``info["safety"]["intervened"]`` (from :class:`~safe_energy_gym.wrappers.EnergyCBFSafetyWrapper`);
    missing keys count as 0. The totals start again at every ``reset``.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self.episode_cost = 0.0
        self.episode_violation_ticks = 0
        self.episode_interventions = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode_cost = 0.0
        self.episode_violation_ticks = 0
        self.episode_interventions = 0
        return obs, self._add(info)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.episode_cost += float(info.get("cost", 0.0))
        self.episode_violation_ticks += int(info.get("violation_ticks", 0))
        safety = info.get("safety")
        if isinstance(safety, dict) and safety.get("intervened"):
            self.episode_interventions += 1
        return obs, reward, terminated, truncated, self._add(info)

    def _add(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["episode_cost"] = self.episode_cost
        info["episode_violation_ticks"] = self.episode_violation_ticks
        info["episode_interventions"] = self.episode_interventions
        return info

    def __repr__(self) -> str:
        return f"<EpisodeCostWrapper{self.env}>"
