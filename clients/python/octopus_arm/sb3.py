"""A Stable-Baselines3 ``VecEnv`` over one batched server session.

Requires the ``sb3`` extra (``pip install 'octopus-arm[sb3]'``).

SB3 expects *same-step* autoreset: the step that ends an episode returns ``done`` and already
the first observation of the next episode, with the last observation of the ended one in
``info["terminal_observation"]`` (and ``info["TimeLimit.truncated"]`` for a time-limit end).
The server does exactly that for a batch made with ``autoreset: "same_step"`` (protocol
section 4.10), so one round trip steps all N arms, resets included::

    from stable_baselines3 import PPO
    from octopus_arm.sb3 import OctopusArmVecEnv

    env = OctopusArmVecEnv(8, "reach")          # a local server unless host/port are given
    model = PPO("MlpPolicy", env, seed=0).learn(100_000)

``env.seed(s)`` makes the next ``reset`` give environment ``i`` the seed ``s + i``; after that
each environment plays its seed's episodes in order (protocol section 4.3), so a run is
reproducible from the one seed.
"""

from __future__ import annotations

from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Type, Union

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from .client import DEFAULT_TIMEOUT, Client
from .gym import reset_info
from .vector import OctopusArmVectorEnv

__all__ = ["OctopusArmVecEnv", "VectorEnvVecEnv"]


class VectorEnvVecEnv(VecEnv):
    """What an SB3 ``VecEnv`` over one of this package's same-step vector envs does whatever
    steps it: seeding, ``reset``, attributes and methods (shared by the environments), images.

    Subclasses build the vector env, pass it to ``__init__`` and implement :meth:`step_wait`.

    Attributes:
        vector_env: The Gymnasium vector env doing the work.
        octopus_spec: The spec of each environment.
    """

    vector_env: Any
    octopus_spec: Dict[str, Any]

    def __init__(self, vector_env: Any, render_mode: Optional[str] = None) -> None:
        self.vector_env = vector_env
        self.octopus_spec = vector_env.octopus_spec
        self.render_mode = render_mode
        super().__init__(
            vector_env.num_envs,
            vector_env.single_observation_space,
            vector_env.single_action_space,
        )
        self._actions: Optional[np.ndarray] = None
        self._started = False

    # ------------------------------------------------------------------ the VecEnv API

    def reset(self) -> np.ndarray:
        """Reset every environment: with the seeds of :meth:`seed` if given since the
        last reset, else each environment's next episode (the first reset without a seed
        draws a random base seed)."""
        seeds = getattr(self, "_seeds", None) or [None] * self.num_envs
        options = getattr(self, "_options", None) or [{}] * self.num_envs
        merged: Dict[str, Any] = {}
        for o in options:
            merged.update(o or {})
        if any(s is not None for s in seeds):
            obs, infos = self.vector_env.reset(seed=[None if s is None else int(s) for s in seeds], options=merged or None)
        else:
            obs, infos = self.vector_env.reset(options=merged or None)
        self.reset_infos = [
            {"seed": int(infos["seed"][i]), "episode_index": int(infos["episode_index"][i])}
            for i in range(self.num_envs)
        ]
        if hasattr(self, "_reset_seeds"):
            self._reset_seeds()
            self._reset_options()
        self._started = True
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64)

    def _take_actions(self) -> np.ndarray:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions, self._actions = self._actions, None
        return actions

    def close(self) -> None:
        self.vector_env.close()

    def seed(self, seed: Optional[int] = None) -> Sequence[Union[None, int]]:
        """Seeds for the next :meth:`reset`: environment ``i`` gets ``seed + i``."""
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))
        self._seeds = [int(seed) + i for i in range(self.num_envs)]
        return self._seeds

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> List[Any]:
        """The vector env's attribute, once per selected environment (they share it)."""
        value = getattr(self.vector_env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.vector_env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> List[Any]:
        method = getattr(self.vector_env, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: Type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> List[bool]:
        """No environment is wrapped: there are no per-environment Gymnasium objects."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        if self.vector_env.render_mode != "rgb_array":
            return [None] * self.num_envs
        return list(self.vector_env.render())

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


class OctopusArmVecEnv(VectorEnvVecEnv):
    """``num_envs`` arms of one scene as an SB3 ``VecEnv`` (same-step autoreset, on the server).

    Takes the arguments of :class:`~octopus_arm.vector.OctopusArmVectorEnv` (scene, host,
    port, client, compartments, overrides, schedule, clamp_actions, reset_options, timeout,
    finite_bounds, encoding, keepalive, token); the autoreset mode is always same-step.
    Observation bounds default to finite (``finite_bounds=True``: SB3's ``check_env``
    warns about infinite boxes; the server's observations are finite anyway).

    Attributes:
        vector_env: The Gymnasium vector env doing the work (its ``client`` is the
            connection).
        octopus_spec: The spec of each environment.
    """

    def __init__(
        self,
        num_envs: int,
        scene: Union[str, Mapping[str, Any], None] = "food",
        host: Optional[str] = None,
        port: Optional[int] = None,
        *,
        client: Optional[Client] = None,
        finite_bounds: bool = True,
        timeout: Optional[float] = DEFAULT_TIMEOUT,
        render_mode: Optional[str] = None,
        **kwargs: Any,
    ) -> None:
        if "autoreset_mode" in kwargs:
            raise TypeError("OctopusArmVecEnv always uses same-step autoreset (SB3's convention)")
        vector_env = OctopusArmVectorEnv(
            num_envs,
            scene,
            host,
            port,
            client=client,
            finite_bounds=finite_bounds,
            timeout=timeout,
            autoreset_mode="same_step",
            render_mode=render_mode,
            **kwargs,
        )
        super().__init__(vector_env, render_mode)

    @property
    def client(self) -> Client:
        """The server connection."""
        return self.vector_env.client

    # ------------------------------------------------------------------ stepping

    def step_wait(self):  # type: ignore[no-untyped-def]
        actions = self._take_actions()
        client = self.vector_env.client
        obs, rewards, terminated, truncated, infos = client.step_batch(actions)
        obs = np.asarray(obs, dtype=np.float64).reshape(self.num_envs, -1)
        dones = np.logical_or(terminated, truncated)
        out: List[Dict[str, Any]] = []
        for i, info in enumerate(infos):
            entry: Dict[str, Any] = {
                "elapsed_steps": info["elapsed_steps"],
                "eaten": info["eaten"],
                "targets_hit": info["targets_hit"],
                "reason": info.get("reason"),
            }
            if dones[i]:
                entry["terminal_observation"] = np.asarray(client.final_observation(info), dtype=np.float64)
                entry["TimeLimit.truncated"] = bool(truncated[i]) and not bool(terminated[i])
                auto = info.get("autoreset")
                if auto is not None:
                    entry["autoreset"] = reset_info(auto)
            out.append(entry)
        return obs, np.asarray(rewards, dtype=np.float32), dones, out
