"""A Stable-Baselines3 ``VecEnv`` of N octopus arms spread over M Ray actors.

Requires the ``ray`` and ``sb3`` extras. The same-step autoreset SB3 expects is the Ray vector
env's ``same_step`` mode (each actor's server resets an ended environment in the step that
ended it), so one step is one round trip to every actor at once, as with
:class:`~octopus_arm.ray.OctopusArmRayVectorEnv` itself::

    import ray
    from stable_baselines3 import PPO
    from octopus_arm.ray.sb3 import OctopusArmRayVecEnv

    ray.init()                                         # or ray.init(address="auto")
    env = OctopusArmRayVecEnv(64, "reach", num_actors=8)
    model = PPO("MlpPolicy", env, seed=0).learn(1_000_000)

It gives what :class:`~octopus_arm.sb3.OctopusArmVecEnv` (one server) gives for the same
seeds, step for step: the same observations, rewards, dones and infos
(``terminal_observation``, ``TimeLimit.truncated``, the ended episode's ``elapsed_steps``,
``eaten``, ``targets_hit``, ``reason``, and ``autoreset`` with the new episode's ``seed`` and
``episode_index``), whatever M is. An actor that fails is replaced as the Ray vector env
documents; its environments' episodes end that step (``done``, ``TimeLimit.truncated``) with
the message in ``info["failure"]``.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Union

import numpy as np

from ..sb3 import VectorEnvVecEnv
from .vector import OctopusArmRayVectorEnv

__all__ = ["OctopusArmRayVecEnv"]

# Per-environment step infos that SB3 users get from either VecEnv.
_STEP_KEYS = ("elapsed_steps", "eaten", "targets_hit", "reason", "failure")


def _entry(infos: Mapping[str, Any], key: str, i: int) -> Any:
    """``infos[key][i]`` where Gymnasium's mask ``_key`` says environment ``i`` has it, else
    ``None``."""
    mask = infos.get(f"_{key}")
    if key not in infos or (mask is not None and not mask[i]):
        return None
    value = infos[key][i]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


class OctopusArmRayVecEnv(VectorEnvVecEnv):
    """``num_envs`` arms of one scene over ``num_actors`` Ray actors, as an SB3 ``VecEnv``.

    Takes the arguments of :class:`~octopus_arm.ray.OctopusArmRayVectorEnv` (``num_actors``,
    ``actor_options``, ``server_args``, ``binary``, timeouts, ``max_restarts``, ``compartments``,
    ``overrides``, ``clamp_actions``, ``reset_options``, ``encoding``, ``token``,
    ``max_episode_steps``, ...); the autoreset mode is always same-step, and observation bounds
    default to finite (``finite_bounds=True``), as for
    :class:`~octopus_arm.sb3.OctopusArmVecEnv`.

    Attributes:
        vector_env: The Ray vector env doing the work (its ``failures`` and ``actor_info``
            say where the actors run and what failed).
        octopus_spec: The spec of each environment.
    """

    def __init__(
        self,
        num_envs: int,
        scene: Union[str, Mapping[str, Any], None] = "food",
        *,
        finite_bounds: bool = True,
        **kwargs: Any,
    ) -> None:
        if "autoreset_mode" in kwargs:
            raise TypeError("OctopusArmRayVecEnv always uses same-step autoreset (SB3's convention)")
        vector_env = OctopusArmRayVectorEnv(
            num_envs, scene, finite_bounds=finite_bounds, autoreset_mode="same_step", **kwargs
        )
        super().__init__(vector_env)

    def step_wait(self):  # type: ignore[no-untyped-def]
        actions = self._take_actions()
        obs, rewards, terminated, truncated, infos = self.vector_env.step(actions)
        dones = np.logical_or(terminated, truncated)
        final = infos.get("final_info", {})
        out: List[Dict[str, Any]] = []
        for i in range(self.num_envs):
            # An ended episode's step infos are in `final_info`; the top level already
            # describes the episode that replaced it.
            source = final if dones[i] else infos
            entry: Dict[str, Any] = {key: _entry(source, key, i) for key in _STEP_KEYS}
            if entry["failure"] is None:
                del entry["failure"]
            entry["eaten"] = entry["eaten"] or []
            entry["targets_hit"] = entry["targets_hit"] or []
            if dones[i]:
                entry["terminal_observation"] = np.asarray(infos["final_obs"][i], dtype=np.float64)
                entry["TimeLimit.truncated"] = bool(truncated[i]) and not bool(terminated[i])
                entry["autoreset"] = {
                    "seed": _entry(infos, "seed", i),
                    "episode_index": _entry(infos, "episode_index", i),
                }
            out.append(entry)
        return np.asarray(obs, dtype=np.float64), np.asarray(rewards, dtype=np.float32), dones, out

    @property
    def failures(self) -> List[Dict[str, Any]]:
        """One dict per actor failure (see :class:`~octopus_arm.ray.OctopusArmRayVectorEnv`)."""
        return self.vector_env.failures
