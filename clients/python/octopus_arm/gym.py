"""A Gymnasium environment backed by an octopus-arm server.

Requires the ``gym`` extra (``pip install 'octopus-arm[gym]'``).

Example::

    import gymnasium as gym
    import octopus_arm.gym  # registers the environment ids

    env = gym.make("OctopusArm-v0", scene="food", host="127.0.0.1", port=7350)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    env.close()

Importing this module registers ``OctopusArm-v0`` (any scene, ``food`` by default),
``OctopusArmFood-v0`` and ``OctopusArmTarget-v0``.  The server truncates episodes at
the scene's time limit itself, so no ``TimeLimit`` wrapper is added.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import spaces

from .client import DEFAULT_HOST, DEFAULT_PORT, DEFAULT_TIMEOUT, BoxSpace, Client, EnvSpec

__all__ = ["OctopusArmEnv", "box_from_spec", "register_envs", "ENV_IDS"]

#: The ids registered by :func:`register_envs`, with their default keyword arguments.
ENV_IDS: Dict[str, Dict[str, Any]] = {
    "OctopusArm-v0": {},
    "OctopusArmFood-v0": {"scene": "food"},
    "OctopusArmTarget-v0": {"scene": "target"},
}

# Server seeds derived from ``np_random`` when ``reset(seed=None)``: below 2**53 so that
# every JSON implementation represents them exactly.
_SEED_BOUND = 2**53


def _bounds(values: Sequence[Optional[float]], shape: Tuple[int, ...], fill: float) -> np.ndarray:
    arr = np.array([fill if v is None else float(v) for v in values], dtype=np.float64)
    return arr.reshape(shape)


def connect_for_env(
    client: Optional[Client], host: str, port: int, timeout: Optional[float], close_client: bool
) -> Tuple[Client, bool]:
    """The client an env uses and whether the env owns (and so closes) it.

    Without a ``client`` one is opened to ``host:port`` and greeted with ``hello``; a failed
    greeting closes it again, so a constructor that raises leaks no socket.
    """
    if client is not None:
        return client, close_client
    client = Client(host, port, timeout=timeout)
    try:
        client.hello()
    except BaseException:
        client.close()
        raise
    return client, True


def box_from_spec(space: BoxSpace, finite_bounds: bool = False) -> spaces.Box:
    """Build a float64 :class:`gymnasium.spaces.Box` from a server space description.

    ``null`` (``None``) bounds become ``-inf`` / ``+inf``, or with ``finite_bounds`` the
    largest finite float64 (``±1.797e308``): the set of all finite values, which is what
    the server guarantees for observations.
    """
    shape = tuple(int(n) for n in space["shape"])
    dtype = space.get("dtype", "float64")
    if dtype != "float64":
        raise ValueError(f"unsupported space dtype {dtype!r} (expected 'float64')")
    big = float(np.finfo(np.float64).max) if finite_bounds else np.inf
    low = _bounds(space["low"], shape, -big)
    high = _bounds(space["high"], shape, big)
    return spaces.Box(low=low, high=high, shape=shape, dtype=np.float64)


class OctopusArmEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """The octopus arm as a Gymnasium environment.

    Each instance holds one server connection with one environment on it.

    Args:
        scene: Built-in scene name or inline scene object (``None``: the server default).
        host: Server host (ignored when ``client`` is given).
        port: Server port (ignored when ``client`` is given).
        client: An already connected :class:`~octopus_arm.Client` to use instead of
            opening a connection.  It is closed by :meth:`close` only if
            ``close_client`` is true.
        overrides: Scene constants to override at ``make``.
        clamp_actions: Let the server clamp out-of-range actions instead of rejecting them.
        reset_options: Default options for every reset (merged under the ``options``
            given to :meth:`reset`).
        timeout: Client timeout in seconds (ignored when ``client`` is given).
        close_client: Whether :meth:`close` closes a ``client`` that was passed in.
        finite_bounds: Represent unbounded (``null``) space limits by the largest
            finite float64 instead of infinity.  The observation space is then exactly
            "any finite value" (all the server ever sends), and tools that refuse or warn
            about infinite bounds (e.g. ``gymnasium.utils.env_checker.check_env``) are
            satisfied; note that ``Box.is_bounded()`` then reports true.
        render_mode: Only ``None`` is supported.

    Attributes:
        octopus_spec: The spec returned by the server's ``make``.
        client: The underlying client.
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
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
        render_mode: Optional[str] = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (only None)")
        self.render_mode = None
        client, self._owns_client = connect_for_env(client, host, port, timeout, close_client)
        self.client = client
        try:
            self.octopus_spec: EnvSpec = client.make(
                scene, overrides=overrides, clamp_actions=clamp_actions
            )
        except BaseException:
            if self._owns_client:
                client.close()
            raise
        self.reset_options: Dict[str, Any] = dict(reset_options or {})
        self.observation_space = box_from_spec(self.octopus_spec["observation_space"], finite_bounds)
        self.action_space = box_from_spec(self.octopus_spec["action_space"], finite_bounds)
        self.observation_names: List[str] = list(
            self.octopus_spec["observation_space"].get("names", [])
        )
        self.action_names: List[str] = list(self.octopus_spec["action_space"].get("names", []))
        self._closed = False

    def reset(
        self,
        *,
        seed: Optional[int] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Start an episode.

        With ``seed`` the server episode uses exactly that seed.  Without it a seed is
        drawn from :attr:`np_random`, so ``reset(seed=s)`` followed by ``reset()`` is
        reproducible.  ``options`` are merged over the constructor's ``reset_options``.
        """
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, _SEED_BOUND))
        merged = dict(self.reset_options)
        if options:
            merged.update(options)
        obs, info = self.client.reset(seed=seed, options=merged or None)
        return np.array(obs, dtype=np.float64), info

    def step(
        self, action: Any
    ) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        """Apply ``action`` (one value in [0, 1] per actuator) for one control step."""
        obs, reward, terminated, truncated, info = self.client.step(action)
        return (
            np.array(obs, dtype=np.float64),
            float(reward),
            bool(terminated),
            bool(truncated),
            info,
        )

    def get_state(self) -> Any:
        """The server's complete environment state (see :meth:`Client.get_state`)."""
        return self.client.get_state()

    def set_state(self, state: Any) -> None:
        """Restore a state from :meth:`get_state`."""
        self.client.set_state(state)

    def close(self) -> None:
        """Close the connection (if this environment opened it). Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self._owns_client:
            self.client.close()


def register_envs() -> None:
    """Register the ids of :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="octopus_arm.gym:OctopusArmEnv",
            kwargs=dict(kwargs),
            nondeterministic=False,
        )


register_envs()
