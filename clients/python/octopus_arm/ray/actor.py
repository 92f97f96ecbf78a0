"""The Ray actor behind :class:`~octopus_arm.ray.OctopusArmRayVectorEnv`: one ``octopus serve``
on the actor's node and one batched session on it.

The server listens on the node's loopback interface only: the driver never connects to it,
observations and actions travel through Ray, so no server port has to be open between nodes.
A killed actor takes its server with it: recent Ray versions clean up a dead worker's process
group, and the server is started with ``die_with_parent`` (it gets SIGTERM when the actor's
process dies) for the versions and settings that do not (``tests/test_ray.py`` checks both).
"""

from __future__ import annotations

import os
import socket
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..server import spawn_server
from ..vector import OctopusArmVectorEnv

__all__ = ["EnvWorker"]


class EnvWorker:
    """``num_envs`` environments of one scene on a server of this actor's own.

    Args:
        num_envs: Environments of this actor's batch.
        env_kwargs: Keyword arguments of :class:`~octopus_arm.vector.OctopusArmVectorEnv`
            (``scene``, ``autoreset_mode``, ``encoding``, ...; not ``host``/``port``).
        server_args: Extra ``octopus serve`` flags (e.g. ``("--sim-threads", "1")``).
        binary: The server binary (``None``: ``$OCTOPUS_BIN``, the wheel's, or ``PATH``,
            as :func:`~octopus_arm.server.find_server_binary` looks on the actor's node).
        startup_timeout: Seconds for the server to print its address.

    Used as a Ray actor (``ray.remote(EnvWorker)``); plain Python otherwise, which is how
    its methods are unit-tested without Ray.
    """

    def __init__(
        self,
        num_envs: int,
        env_kwargs: Mapping[str, Any],
        server_args: Sequence[str] = (),
        binary: Optional[str] = None,
        startup_timeout: float = 60.0,
    ) -> None:
        # The default --bind is loopback: nothing but this actor reaches the server.
        args = ["--log-level", "warn", *server_args]
        self.server = spawn_server(*args, binary=binary, startup_timeout=startup_timeout, die_with_parent=True)
        try:
            self.env = OctopusArmVectorEnv(
                num_envs, host=self.server.host, port=self.server.port, **dict(env_kwargs)
            )
        except BaseException:
            self.server.close()
            raise

    def describe(self) -> Dict[str, Any]:
        """Where this actor runs and the spec of its environments."""
        return {
            "node": socket.gethostname(),
            "pid": os.getpid(),
            "server_pid": self.server.proc.pid,
            "server_port": self.server.port,
            "spec": self.env.octopus_spec,
            "encoding": self.env.client.encoding,
        }

    def reset(
        self, seeds: Sequence[Optional[int]], options: Optional[Dict[str, Any]]
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """:meth:`OctopusArmVectorEnv.reset` with one seed (or ``None``) per environment;
        ``options`` may hold a ``reset_mask``."""
        return self.env.reset(seed=list(seeds), options=options)

    def step(self, actions: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """:meth:`OctopusArmVectorEnv.step`."""
        return self.env.step(actions)

    def restore(self, seeds: Sequence[Optional[int]], episodes: Sequence[int]) -> None:
        """Put environment ``i`` at the start of episode ``episodes[i]`` of ``seeds[i]``
        (``None``: never reset, leave it as new).

        A new server knows nothing of the seeds a dead one had in force. An episode's
        randomness depends only on its seed and its index (ChaCha8 seeded with the seed, on
        the stream of the episode index), so resetting with the seed and then ``episode``
        more times without one reaches exactly that episode; after it, ``reset()`` and
        autoreset continue with the episodes the dead actor would have played. The resets
        take no options: what they draw does not depend on options, and autoreset (which
        the next episode stands for) takes none either.
        """
        env = self.env
        known = [s is not None for s in seeds]
        if not any(known):
            return
        client = env.client
        client.reset_batch([None if s is None else int(s) for s in seeds], None, known)
        left = np.array([int(e) if k else 0 for e, k in zip(episodes, known)], dtype=np.int64)
        while (left > 0).any():
            mask = left > 0
            client.reset_batch(None, None, mask.tolist())
            left[mask] -= 1
        env._seeded = True
        env._last_obs = None

    def autoreset_step(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """What a ``next_step`` batch returns for environments whose episode ended: each
        starts its next episode (no options, reward 0, not done, ``autoreset`` info), in the
        exact layout of :meth:`OctopusArmVectorEnv.step`."""
        env = self.env
        observations, infos = env.client.reset_batch(None, None, None)
        n = env.num_envs
        step_infos: List[Dict[str, Any]] = [
            {"elapsed_steps": 0, "eaten": [], "targets_hit": [], "autoreset": info} for info in infos
        ]
        done = [False] * n
        obs = env._observations(observations)
        env._last_obs = obs
        return (
            obs,
            np.zeros(n, dtype=np.float64),
            np.zeros(n, dtype=np.bool_),
            np.zeros(n, dtype=np.bool_),
            env._step_infos(step_infos, done, done),  # type: ignore[arg-type]
        )

    def step_resetting(
        self, actions: np.ndarray, pending: Sequence[bool]
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """A ``next_step`` step in which the environments of ``pending`` (whose episode a
        failure ended on the previous step) start their next episode instead of stepping,
        exactly as the server's autoreset would have done for them; the others step."""
        pending = np.asarray(pending, dtype=np.bool_)
        if pending.all():
            return self.autoreset_step()
        env = self.env
        client = env.client
        observations, rewards, terminated, truncated, infos = client.step_batch(
            np.asarray(actions, dtype=np.float64)
        )
        # The pending environments were stepped too (a batch steps all), in the episode the
        # restore put them at; that step is discarded and the reset below starts their next.
        obs = np.array(env._observations(observations), dtype=np.float64)
        reset_obs, reset_infos = client.reset_batch(None, None, pending.tolist())
        reset_obs = env._observations(reset_obs)
        rewards = np.array(rewards, dtype=np.float64)
        terminated = np.array(terminated, dtype=np.bool_)
        truncated = np.array(truncated, dtype=np.bool_)
        infos = list(infos)
        for j in np.flatnonzero(pending):
            obs[j] = reset_obs[j]
            rewards[j] = 0.0
            terminated[j] = truncated[j] = False
            infos[j] = {"elapsed_steps": 0, "eaten": [], "targets_hit": [], "autoreset": reset_infos[j]}
        env._last_obs = obs
        return obs, rewards, terminated, truncated, env._step_infos(infos, terminated, truncated)

    def start_next_episodes(self) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Start every environment's next episode (no options): the observations and the
        reset infos (``seed``, ``episode_index``)."""
        env = self.env
        observations, infos = env.client.reset_batch(None, None, None)
        obs = env._observations(observations)
        env._last_obs = obs
        return obs, env._reset_infos(infos)

    def close(self) -> None:
        """Close the session and stop the server."""
        try:
            self.env.close()
        finally:
            self.server.close()
