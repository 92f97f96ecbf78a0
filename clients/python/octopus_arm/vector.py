"""A Gymnasium vector environment: N octopus arms on one server connection.

Requires the ``gym`` extra (``pip install 'octopus-arm[gym]'``).

The server holds the N environments as one batch (protocol section 4.10) and
steps them in parallel, so each :meth:`OctopusArmVectorEnv.step` is one round
trip whatever N is.  Autoreset is Gymnasium's ``NEXT_STEP`` mode, done by the
server: the step after an episode ends resets that environment (its action is
ignored, its reward is 0).

Example::

    from octopus_arm.vector import OctopusArmVectorEnv

    envs = OctopusArmVectorEnv(8, scene="food", host="127.0.0.1", port=7350)
    obs, infos = envs.reset(seed=0)          # env i gets seed 0 + i
    obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    envs.close()
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .client import DEFAULT_HOST, DEFAULT_PORT, DEFAULT_TIMEOUT, Client, EnvSpec
from .gym import _SEED_BOUND, box_from_spec, connect_for_env

__all__ = ["OctopusArmVectorEnv"]


class OctopusArmVectorEnv(VectorEnv):
    """``num_envs`` octopus arms of one scene, stepped together by the server.

    Args:
        num_envs: How many environments (at most the server's ``max_batch``).
        scene: Built-in scene name or inline scene object (``None``: the server default).
        host: Server host (ignored when ``client`` is given).
        port: Server port (ignored when ``client`` is given).
        client: An already connected :class:`~octopus_arm.Client` to use; it is
            closed by :meth:`close` only if ``close_client`` is true.
        overrides: Scene constants to override, for every environment.
        clamp_actions: Let the server clamp out-of-range actions.
        reset_options: Default options for every reset (merged under ``options``).
        timeout: Client timeout in seconds (ignored when ``client`` is given).
        close_client: Whether :meth:`close` closes a ``client`` that was passed in.
        finite_bounds: As for :class:`~octopus_arm.gym.OctopusArmEnv`.

    Attributes:
        octopus_spec: The spec of each environment, from the server's ``make``.
        client: The underlying client.

    ``infos`` follow Gymnasium's vector convention: a dict of arrays with a
    boolean mask ``_key`` per key.  Step infos hold ``elapsed_steps``, ``eaten``,
    ``targets_hit``, ``reason`` and, for environments reset by that step,
    ``autoreset`` (``seed`` and ``episode`` of the new episode).
    """

    metadata: Dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        scene: Union[str, Mapping[str, Any], None] = "food",
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        client: Optional[Client] = None,
        overrides: Optional[Mapping[str, float]] = None,
        clamp_actions: bool = False,
        reset_options: Optional[Mapping[str, Any]] = None,
        timeout: Optional[float] = DEFAULT_TIMEOUT,
        close_client: bool = False,
        finite_bounds: bool = False,
    ) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.render_mode = None
        client, self._owns_client = connect_for_env(client, host, port, timeout, close_client)
        self.client = client
        try:
            self.octopus_spec: EnvSpec = client.make(
                scene,
                overrides=overrides,
                clamp_actions=clamp_actions,
                count=self.num_envs,
                autoreset="next_step",
            )
        except BaseException:
            if self._owns_client:
                client.close()
            raise
        self.reset_options: Dict[str, Any] = dict(reset_options or {})
        self.single_observation_space = box_from_spec(
            self.octopus_spec["observation_space"], finite_bounds
        )
        self.single_action_space = box_from_spec(self.octopus_spec["action_space"], finite_bounds)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = False
        self.closed = False

    def reset(
        self,
        *,
        seed: Union[int, Sequence[Optional[int]], None] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Reset every environment.

        ``seed``: an integer ``s`` gives environment ``i`` the seed ``s + i`` (as
        Gymnasium's ``SyncVectorEnv``); a list gives one seed (or ``None``: keep
        its seed, next episode) per environment.  Without a seed the first reset
        draws a base seed from :attr:`np_random` and later ones start each
        environment's next episode.  ``options`` apply to every environment.
        """
        if isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seed)}")
            server_seed: Any = [None if s is None else int(s) for s in seed]
        else:
            super().reset(seed=seed)
            if seed is None and not self._seeded:
                seed = int(self.np_random.integers(0, _SEED_BOUND - self.num_envs))
            server_seed = seed
        self._seeded = True
        merged = dict(self.reset_options)
        if options:
            merged.update(options)
        observations, infos = self.client.reset_batch(server_seed, merged or None)
        return self._observations(observations), self._infos(infos)

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """Step all environments, environment ``i`` with ``actions[i]`` (one round trip)."""
        observations, rewards, terminated, truncated, infos = self.client.step_batch(
            np.asarray(actions, dtype=np.float64)
        )
        return (
            self._observations(observations),
            np.array(rewards, dtype=np.float64),
            np.array(terminated, dtype=np.bool_),
            np.array(truncated, dtype=np.bool_),
            self._infos(infos),
        )

    def _observations(self, observations: List[List[float]]) -> np.ndarray:
        obs = np.array(observations, dtype=np.float64)
        if obs.shape != self.observation_space.shape:
            raise ValueError(
                f"server sent observations of shape {obs.shape}, expected "
                f"{self.observation_space.shape}"
            )
        return obs

    def _infos(self, infos: List[Dict[str, Any]]) -> Dict[str, Any]:
        vector_infos: Dict[str, Any] = {}
        for i, info in enumerate(infos):
            # `None` entries (no reset this step, no end reason) mean "absent",
            # which the vector convention expresses with the `_key` mask.
            present = {k: v for k, v in info.items() if v is not None}
            vector_infos = self._add_info(vector_infos, present, i)
        return vector_infos

    def close_extras(self, **kwargs: Any) -> None:
        """Close the connection (if this environment opened it)."""
        if self._owns_client:
            self.client.close()
