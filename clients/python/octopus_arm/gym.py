"""A Gymnasium environment backed by an octopus-arm server.

Requires the ``gym`` extra (``pip install 'octopus-arm[gym]'``).

Example::

    import gymnasium as gym
    import octopus_arm.gym  # registers the environment ids

    env = gym.make("OctopusArmFood-v0")                 # a local server is started for you
    env = gym.make("OctopusArmFood-v0", port=7350)      # ... or use a running one
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    env.close()

    envs = gym.make_vec("OctopusArmTarget-v0", 8)       # one batched session, see octopus_arm.vector

Importing this module registers the ids of :data:`ENV_IDS`: ``OctopusArm-v0`` (any scene,
``food`` by default), ``OctopusArmFood-v0``, ``OctopusArmTarget-v0``, their ``Legacy`` twins,
``OctopusArmArm-v0`` (the generated ``arm-N`` family, ``compartments=N``) with
``OctopusArmArm{N}-v0`` for a few N, and ``OctopusArmReach-v0`` (the learning demo of
:mod:`octopus_arm.scenes`).  Each has ``max_episode_steps`` (the server truncates at the
scene's time limit itself, so the ``TimeLimit`` wrapper Gymnasium adds never fires first) and a
``vector_entry_point`` for ``gym.make_vec``.

Without ``host`` and ``port`` an environment uses ``$OCTOPUS_SERVER`` or a local server
(:func:`octopus_arm.server.local_server`).  Environments pickle (their address and settings)
and reconnect: the copy opens its own session, and :meth:`OctopusArmEnv.reset` reconnects a
session the server has closed (e.g. after its idle timeout).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import spaces

from . import scenes as _scenes
from .client import (
    CLOSING_CODES,
    DEFAULT_TIMEOUT,
    BoxSpace,
    Client,
    EnvSpec,
)
from .errors import ClientConnectionError, ClientTimeoutError, OctopusError
from .server import resolve_address

__all__ = ["OctopusArmEnv", "box_from_spec", "register_envs", "ENV_IDS", "reset_info"]

#: Compartment counts of the registered ``OctopusArmArm{N}-v0`` ids.
ARM_SIZES = (2, 5, 10, 20, 50, 100)

#: The ids registered by :func:`register_envs`: default keyword arguments and the episode
#: length (the scene's time limit).
ENV_IDS: Dict[str, Dict[str, Any]] = {
    "OctopusArm-v0": {"kwargs": {}, "max_episode_steps": None},
    "OctopusArmFood-v0": {"kwargs": {"scene": "food"}, "max_episode_steps": 1000},
    "OctopusArmTarget-v0": {"kwargs": {"scene": "target"}, "max_episode_steps": 1000},
    "OctopusArmLegacyFood-v0": {"kwargs": {"scene": "legacy-food"}, "max_episode_steps": 1000},
    "OctopusArmLegacyTarget-v0": {"kwargs": {"scene": "legacy-target"}, "max_episode_steps": 1000},
    "OctopusArmArm-v0": {"kwargs": {"compartments": 10}, "max_episode_steps": 1000},
    **{
        f"OctopusArmArm{n}-v0": {"kwargs": {"compartments": n}, "max_episode_steps": 1000}
        for n in ARM_SIZES
    },
    "OctopusArmReach-v0": {
        "kwargs": {"scene": "reach"},
        "max_episode_steps": _scenes.REACH_TIME_LIMIT,
    },
}

# Server seeds derived from ``np_random`` when ``reset(seed=None)``: below 2**53 so that
# every JSON implementation represents them exactly.
_SEED_BOUND = 2**53

# Keys that Gymnasium's wrappers own in ``info`` (RecordEpisodeStatistics writes
# ``episode``); the server's reset info names its episode counter ``episode`` too, so the
# environments report it as ``episode_index``.
_RENAMED = {"episode": "episode_index"}


def reset_info(info: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """A server reset info (``{seed, episode}``) with Gymnasium-safe keys
    (``{seed, episode_index}``); ``None`` stays ``None``."""
    if info is None:
        return None  # type: ignore[return-value]
    return {_RENAMED.get(k, k): v for k, v in info.items()}


def _bounds(values: Sequence[Optional[float]], shape: Tuple[int, ...], fill: float) -> np.ndarray:
    arr = np.array([fill if v is None else float(v) for v in values], dtype=np.float64)
    return arr.reshape(shape)


def connect_for_env(
    client: Optional[Client],
    host: Optional[str],
    port: Optional[int],
    timeout: Optional[float],
    close_client: bool,
    token: Optional[str] = None,
) -> Tuple[Client, bool]:
    """The client an env uses and whether the env owns (and so closes) it.

    Without a ``client`` one is opened to ``host:port`` (see
    :func:`octopus_arm.server.resolve_address`) and greeted with ``hello``; a failed
    greeting closes it again, so a constructor that raises leaks no socket.
    """
    if client is not None:
        return client, close_client
    host, port = resolve_address(host, port)
    client = Client(host, port, timeout=timeout)
    try:
        client.hello(token=token)
    except BaseException:
        client.close()
        raise
    return client, True


def keepalive_interval(client: Client, keepalive: Union[str, float, None]) -> Optional[float]:
    """Seconds between keep-alive pings for ``keepalive`` (``"auto"``: a third of the
    server's idle timeout, none if it has none)."""
    if keepalive != "auto":
        return float(keepalive) if keepalive else None
    limits = (client.server_info or {}).get("limits") or {}
    idle = limits.get("idle_timeout_s") or 0
    return idle / 3.0 if idle > 0 else None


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


def scene_argument(scene: Any, compartments: Optional[int]) -> Any:
    """The ``make`` scene for an environment's ``scene``/``compartments`` arguments:
    ``compartments=N`` means ``arm-N``; the names of :mod:`octopus_arm.scenes` become
    their inline scene objects."""
    if compartments is not None:
        if scene not in (None, "food") and scene != f"arm-{int(compartments)}":
            raise ValueError(f"give either scene ({scene!r}) or compartments ({compartments}), not both")
        return f"arm-{int(compartments)}"
    return _scenes.resolve(scene)


class OctopusArmEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """The octopus arm as a Gymnasium environment.

    Each instance holds one server connection with one environment on it.

    Args:
        scene: Built-in scene name, inline scene object, or a name of
            :mod:`octopus_arm.scenes` (``"reach"``); ``None``: the server default.
        host: Server host (with ``port``; neither: ``$OCTOPUS_SERVER`` or a local server).
        port: Server port.
        client: An already connected :class:`~octopus_arm.Client` to use instead of
            opening a connection.  It is closed by :meth:`close` only if
            ``close_client`` is true.
        compartments: Make the generated ``arm-N`` scene with N compartments.
        overrides: Scene constants to override at ``make``.
        schedule: A named integration schedule instead of the scene's own integrator,
            e.g. ``"symplectic_euler_75"`` (protocol 4.2: as accurate as the default on the
            legacy scenes with 75 force evaluations per action instead of 100).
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
        render_mode: ``None``, ``"rgb_array"`` (frames drawn by :mod:`octopus_arm.render`
            from the observation) or ``"human"`` (the same frames in a matplotlib window).
        encoding: The wire encoding (:meth:`Client.make`); ``"auto"`` uses the compact
            ``f64`` one when the server offers it.  Observations are bit-identical.
        keepalive: Seconds between keep-alive pings on an idle connection, ``"auto"``
            (a third of the server's idle timeout) or ``None``; keeps a notebook's
            session open while it waits (:meth:`Client.keep_alive`).
        token: The server's access token, if it has one.
        max_episode_steps: Accepted for ``gym.make``'s sake; it must not exceed the
            scene's time limit (the server truncates there).

    Attributes:
        octopus_spec: The spec returned by the server's ``make``.
        client: The underlying client.

    ``reset`` infos are ``{"seed", "episode_index"}`` (the server's ``episode`` counter,
    renamed so that it does not collide with ``RecordEpisodeStatistics``' ``episode``).
    """

    # NOTE: "human" is not listed, so that gym.make(render_mode="human") wraps the
    # rgb_array frames in Gymnasium's own HumanRendering (pygame); constructed directly,
    # the env shows them with matplotlib instead.
    metadata: Dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scene: Union[str, Mapping[str, Any], None] = "food",
        host: Optional[str] = None,
        port: Optional[int] = None,
        *,
        client: Optional[Client] = None,
        compartments: Optional[int] = None,
        overrides: Optional[Mapping[str, float]] = None,
        schedule: Optional[str] = None,
        clamp_actions: bool = False,
        reset_options: Optional[Mapping[str, Any]] = None,
        timeout: Optional[float] = DEFAULT_TIMEOUT,
        close_client: bool = False,
        finite_bounds: bool = False,
        render_mode: Optional[str] = None,
        encoding: Optional[str] = "auto",
        keepalive: Union[str, float, None] = "auto",
        token: Optional[str] = None,
        max_episode_steps: Optional[int] = None,
    ) -> None:
        if render_mode not in (None, "rgb_array", "human"):
            raise ValueError(
                f"render_mode {render_mode!r} is not supported (None, 'rgb_array' or 'human')"
            )
        self.render_mode = render_mode
        self._args: Dict[str, Any] = dict(
            scene=scene,
            compartments=compartments,
            overrides=dict(overrides) if overrides else None,
            schedule=schedule,
            clamp_actions=clamp_actions,
            reset_options=dict(reset_options) if reset_options else None,
            timeout=timeout,
            finite_bounds=finite_bounds,
            render_mode=render_mode,
            encoding=encoding,
            keepalive=keepalive,
            token=token,
            max_episode_steps=max_episode_steps,
        )
        self._scene = scene_argument(scene, compartments)
        client, self._owns_client = connect_for_env(client, host, port, timeout, close_client, token)
        self.client = client
        self._args.update(host=client.host, port=client.port)
        try:
            self.octopus_spec: EnvSpec = self._make()
        except BaseException:
            if self._owns_client:
                client.close()
            raise
        time_limit = int(self.octopus_spec.get("time_limit") or 0)
        if max_episode_steps is not None and time_limit and int(max_episode_steps) > time_limit:
            if self._owns_client:
                client.close()
            raise ValueError(
                f"max_episode_steps {max_episode_steps} exceeds the scene's time limit {time_limit}, "
                "where the server truncates: use a scene with a longer time_limit"
            )
        self._time_limit = time_limit or None
        self.client.keep_alive(keepalive_interval(client, keepalive))
        self.reset_options: Dict[str, Any] = dict(reset_options or {})
        self.observation_space = box_from_spec(self.octopus_spec["observation_space"], finite_bounds)
        self.action_space = box_from_spec(self.octopus_spec["action_space"], finite_bounds)
        self.observation_names: List[str] = list(
            self.octopus_spec["observation_space"].get("names", [])
        )
        self.action_names: List[str] = list(self.octopus_spec["action_space"].get("names", []))
        self._seeded = False
        self._closed = False
        self._renderer: Any = None
        self._last_obs: Optional[np.ndarray] = None
        self._last_action: Optional[np.ndarray] = None
        self._frame_info: Dict[str, Any] = {}

    # ------------------------------------------------------------------ session

    def _make(self) -> EnvSpec:
        a = self._args
        return self.client.make(
            self._scene,
            overrides=a["overrides"],
            schedule=a["schedule"],
            clamp_actions=a["clamp_actions"],
            encoding=a["encoding"],
        )

    def reconnect(self) -> None:
        """Open a new connection and session (same scene and settings); the episode in
        progress, if any, is lost."""
        self.client.connect()
        self.client.hello(token=self._args["token"])
        self._make()
        self.client.keep_alive(keepalive_interval(self.client, self._args["keepalive"]))

    @property
    def spec(self) -> Optional[gymnasium.envs.registration.EnvSpec]:  # type: ignore[override]
        """The registration spec; ``max_episode_steps`` is the scene's time limit when the
        id did not fix one (``OctopusArm-v0`` makes any scene), so wrappers such as
        ``TimeAwareObservation`` work."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value: Optional[gymnasium.envs.registration.EnvSpec]) -> None:
        if value is not None and value.max_episode_steps is None and getattr(self, "_time_limit", None):
            value = dataclasses.replace(value, max_episode_steps=self._time_limit)
        self.__dict__["_spec"] = value

    # ------------------------------------------------------------------ Gymnasium API

    def reset(
        self,
        *,
        seed: Optional[int] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Start an episode.

        With ``seed`` the server episode uses exactly that seed.  The first reset without
        one draws a seed from :attr:`np_random`; later ones start the next episode of the
        seed in force (the server's own sequence, which is also what
        :class:`~octopus_arm.vector.OctopusArmVectorEnv` does on autoreset, so a
        ``SyncVectorEnv`` of these and the batched vector env agree episode by episode).
        ``options`` are merged over the constructor's ``reset_options``.  A session the
        server has closed (idle timeout, restart) is reopened first.
        """
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(0, _SEED_BOUND))
        merged = dict(self.reset_options)
        if options:
            merged.update(options)
        try:
            if not self.client.connected:
                self.reconnect()
            obs, info = self.client.reset(seed=seed, options=merged or None)
        except (ClientConnectionError, ClientTimeoutError):
            self.reconnect()
            obs, info = self.client.reset(seed=seed, options=merged or None)
        except OctopusError as exc:
            if exc.code not in CLOSING_CODES or self.client.connected:
                raise
            self.reconnect()  # the server timed the session out; start a new one
            obs, info = self.client.reset(seed=seed, options=merged or None)
        self._seeded = True
        obs = np.asarray(obs, dtype=np.float64)
        self._last_obs, self._last_action = obs, None
        self._frame_info = {"step": 0, "return": 0.0, "reward": None}
        if self.render_mode == "human":
            self.render()
        return obs, reset_info(info)

    def step(
        self, action: Any
    ) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        """Apply ``action`` (one value in [0, 1] per actuator) for one control step.

        A NaN or infinite value is refused naming its index (``bad_action`` from the
        server, or ``ValueError`` in a JSON session).
        """
        if not self.client.connected:
            raise ClientConnectionError(
                "the connection to the server is closed (the episode in progress is lost): "
                "call reset() to reconnect"
            )
        obs, reward, terminated, truncated, info = self.client.step(action)
        obs = np.asarray(obs, dtype=np.float64)
        if self.render_mode is not None:
            self._last_obs, self._last_action = obs, np.asarray(action, dtype=np.float64)
            fi = self._frame_info
            fi["step"] = fi.get("step", 0) + 1
            fi["return"] = fi.get("return", 0.0) + float(reward)
            fi["reward"] = float(reward)
            if self.render_mode == "human":
                self.render()
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self) -> Optional[np.ndarray]:
        """An RGB frame (``rgb_array``), or draw it in a window (``human``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array'")
            return None
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer.for_env(self)
        obs = self._last_obs
        if obs is None:
            obs = np.asarray(self.client.observe(), dtype=np.float64)
        frame = self._renderer.draw(obs, self._last_action, self._frame_info)
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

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
        if self._renderer is not None:
            self._renderer.close()
        if self._owns_client:
            self.client.close()

    # ------------------------------------------------------------------ pickling

    def __getstate__(self) -> Dict[str, Any]:
        """What a copy needs to open its own session: the address and the settings
        (not the connection, the episode or the random state)."""
        return dict(self._args)

    def __setstate__(self, state: Dict[str, Any]) -> None:
        state = dict(state)
        host, port = state.pop("host"), state.pop("port")
        self.__init__(host=host, port=port, **state)  # type: ignore[misc]


def register_envs() -> None:
    """Register the ids of :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, entry in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="octopus_arm.gym:OctopusArmEnv",
            vector_entry_point="octopus_arm.vector:OctopusArmVectorEnv",
            kwargs=dict(entry["kwargs"]),
            max_episode_steps=entry["max_episode_steps"],
            nondeterministic=False,
        )


register_envs()
