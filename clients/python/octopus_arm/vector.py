"""A Gymnasium vector environment: N octopus arms on one server connection.

Requires the ``gym`` extra (``pip install 'octopus-arm[gym]'``).

The server holds the N environments as one batch (protocol section 4.10) and
steps them in parallel, so each :meth:`OctopusArmVectorEnv.step` is one round
trip whatever N is.  Autoreset is done by the server, in Gymnasium's
``NEXT_STEP`` mode (the default: the step after an episode ends resets that
environment, its action is ignored and its reward is 0) or ``SAME_STEP`` mode
(the ending step resets it; ``infos["final_obs"]`` and ``infos["final_info"]``
hold what the ending step produced).  Observations travel in the compact
encoding when the server offers it (bit-identical, decoded with one
``frombuffer``).

Example::

    from octopus_arm.vector import OctopusArmVectorEnv

    envs = OctopusArmVectorEnv(8, scene="food")     # or gym.make_vec("OctopusArmFood-v0", 8)
    obs, infos = envs.reset(seed=0)                  # env i gets seed 0 + i
    obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    envs.close()

Works with gymnasium 1.0 (which has no ``AutoresetMode``: there the mode is given as a string
and ``metadata["autoreset_mode"]`` is absent) and later.
"""

from __future__ import annotations

import enum
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from .client import CLOSING_CODES, DEFAULT_TIMEOUT, Client, EnvSpec
from .errors import ClientConnectionError, ClientTimeoutError, OctopusError
from .gym import _SEED_BOUND, box_from_spec, connect_for_env, keepalive_interval, scene_argument

try:  # gymnasium >= 1.1
    from gymnasium.vector import AutoresetMode
except ImportError:  # gymnasium 1.0: NEXT_STEP was the only mode, and had no name
    AutoresetMode = None  # type: ignore[assignment,misc]

__all__ = ["OctopusArmVectorEnv", "AutoresetMode"]

_SERVER_MODES = {"next_step": "next_step", "same_step": "same_step", "disabled": "disabled"}


def _mode_name(mode: Any) -> str:
    """``"next_step"`` for ``AutoresetMode.NEXT_STEP``, ``"next_step"``, ``"NEXT_STEP"``..."""
    name = mode.name if isinstance(mode, enum.Enum) else mode
    name = str(name).lower()
    if name not in _SERVER_MODES:
        raise ValueError(f"autoreset_mode must be next_step, same_step or disabled, got {mode!r}")
    return name


class OctopusArmVectorEnv(VectorEnv):
    """``num_envs`` octopus arms of one scene, stepped together by the server.

    Args:
        num_envs: How many environments (at most the server's ``max_batch``).
        scene: Built-in scene name, inline scene object or a name of
            :mod:`octopus_arm.scenes` (``None``: the server default).
        host: Server host (with ``port``; neither: ``$OCTOPUS_SERVER`` or a local server).
        port: Server port.
        client: An already connected :class:`~octopus_arm.Client` to use; it is
            closed by :meth:`close` only if ``close_client`` is true.
        compartments: The generated ``arm-N`` scene with N compartments.
        overrides: Scene constants to override, for every environment.
        schedule: A named integration schedule instead of the scene's own integrator,
            e.g. ``"symplectic_euler_75"`` (protocol 4.2: as accurate as the default on the
            legacy scenes with 75 force evaluations per action instead of 100).
        clamp_actions: Let the server clamp out-of-range actions.
        reset_options: Default options for every reset (merged under ``options``).
        timeout: Client timeout in seconds (ignored when ``client`` is given).
        close_client: Whether :meth:`close` closes a ``client`` that was passed in.
        finite_bounds: As for :class:`~octopus_arm.gym.OctopusArmEnv`.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default), ``SAME_STEP`` or
            ``DISABLED`` (or their lower-case names).
        encoding: Wire encoding, as for :class:`~octopus_arm.gym.OctopusArmEnv`.
        keepalive: As for :class:`~octopus_arm.gym.OctopusArmEnv`.
        token: The server's access token, if it has one.
        max_episode_steps: Accepted for ``gym.make_vec``; must not exceed the scene's
            time limit.
        render_mode: ``None`` or ``"rgb_array"`` (:meth:`render` draws every arm).

    Attributes:
        octopus_spec: The spec of each environment, from the server's ``make``.
        client: The underlying client.

    ``infos`` follow Gymnasium's vector convention: a dict of arrays with a
    boolean mask ``_key`` per key.  Step infos hold ``elapsed_steps``, ``eaten``,
    ``targets_hit``, ``reason`` and, for environments reset by that step,
    ``autoreset`` (``seed`` and ``episode_index`` of the new episode).  Reset infos
    hold ``seed`` and ``episode_index``.

    Seeding: ``reset(seed=s)`` gives environment ``i`` the seed ``s + i``; later
    resets and autoresets start each environment's next episode of its seed, which
    is exactly what a ``SyncVectorEnv`` of :class:`~octopus_arm.gym.OctopusArmEnv`
    does, so both produce the same episodes (also on randomised scenes).
    ``reset(options={"reset_mask": mask})`` resets only the chosen environments.
    """

    metadata: Dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}
    if AutoresetMode is not None:
        metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP

    def __init__(
        self,
        num_envs: int,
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
        autoreset_mode: Any = "next_step",
        encoding: Optional[str] = "auto",
        keepalive: Union[str, float, None] = "auto",
        token: Optional[str] = None,
        max_episode_steps: Optional[int] = None,
        render_mode: Optional[str] = None,
    ) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} is not supported (None or 'rgb_array')")
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self._mode = _mode_name(autoreset_mode)
        self.metadata = dict(type(self).metadata)
        if AutoresetMode is not None and self._mode != "disabled":
            self.metadata["autoreset_mode"] = AutoresetMode[self._mode.upper()]
        self._args: Dict[str, Any] = dict(
            num_envs=self.num_envs,
            scene=scene,
            compartments=compartments,
            overrides=dict(overrides) if overrides else None,
            schedule=schedule,
            clamp_actions=clamp_actions,
            reset_options=dict(reset_options) if reset_options else None,
            timeout=timeout,
            finite_bounds=finite_bounds,
            autoreset_mode=self._mode,
            encoding=encoding,
            keepalive=keepalive,
            token=token,
            max_episode_steps=max_episode_steps,
            render_mode=render_mode,
        )
        self._scene = scene_argument(scene, compartments)
        client, self._owns_client = connect_for_env(client, host, port, timeout, close_client, token)
        self.client = client
        self._args.update(host=client.host, port=client.port)
        try:
            self.octopus_spec: EnvSpec = self._make()
            time_limit = int(self.octopus_spec.get("time_limit") or 0)
            if max_episode_steps is not None and time_limit and int(max_episode_steps) > time_limit:
                raise ValueError(
                    f"max_episode_steps {max_episode_steps} exceeds the scene's time limit "
                    f"{time_limit}, where the server truncates"
                )
        except BaseException:
            if self._owns_client:
                client.close()
            raise
        client.keep_alive(keepalive_interval(client, keepalive))
        self.reset_options: Dict[str, Any] = dict(reset_options or {})
        self.single_observation_space = box_from_spec(
            self.octopus_spec["observation_space"], finite_bounds
        )
        self.single_action_space = box_from_spec(self.octopus_spec["action_space"], finite_bounds)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = False
        self._renderer: Any = None
        self._last_obs: Optional[np.ndarray] = None
        self.closed = False

    def _make(self) -> EnvSpec:
        a = self._args
        return self.client.make(
            self._scene,
            overrides=a["overrides"],
            schedule=a["schedule"],
            clamp_actions=a["clamp_actions"],
            count=self.num_envs,
            autoreset=self._mode,
            encoding=a["encoding"],
        )

    def reconnect(self) -> None:
        """Open a new connection and batch (same settings); episodes in progress are lost."""
        self.client.connect()
        self.client.hello(token=self._args["token"])
        self._make()
        self.client.keep_alive(keepalive_interval(self.client, self._args["keepalive"]))

    def reset(
        self,
        *,
        seed: Union[int, Sequence[Optional[int]], None] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Reset every environment (or those of ``options["reset_mask"]``).

        ``seed``: an integer ``s`` gives environment ``i`` the seed ``s + i`` (as
        Gymnasium's ``SyncVectorEnv``); a list gives one seed (or ``None``: keep
        its seed, next episode) per environment.  Without a seed the first reset
        draws a base seed from :attr:`np_random` and later ones start each
        environment's next episode.  ``options`` apply to every environment;
        ``options["reset_mask"]`` (a boolean array of ``num_envs``) resets only the
        chosen environments (the others keep their episodes; their infos are
        absent, as in ``SyncVectorEnv``).
        """
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(
                    f"options['reset_mask'] must be a boolean array of shape ({self.num_envs},), "
                    f"got {mask.dtype} {mask.shape}"
                )
        if isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seed)}")
            server_seed: Any = [None if s is None else int(s) for s in seed]
            if mask is not None:
                server_seed = [s if m else None for s, m in zip(server_seed, mask)]
        else:
            super().reset(seed=seed)
            if seed is None and not self._seeded:
                seed = int(self.np_random.integers(0, _SEED_BOUND - self.num_envs))
            server_seed = seed
        merged = dict(self.reset_options)
        merged.update(options)
        args = (server_seed, merged or None, None if mask is None else mask.tolist())
        try:
            if not self.client.connected:
                self.reconnect()
            observations, infos = self.client.reset_batch(*args)
        except (ClientConnectionError, ClientTimeoutError):
            self.reconnect()
            observations, infos = self.client.reset_batch(*args)
        except OctopusError as exc:
            if exc.code not in CLOSING_CODES or self.client.connected:
                raise
            self.reconnect()
            observations, infos = self.client.reset_batch(*args)
        self._seeded = True
        obs = self._observations(observations)
        self._last_obs = obs
        return obs, self._reset_infos(infos)

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """Step all environments, environment ``i`` with ``actions[i]`` (one round trip)."""
        if not self.client.connected:
            raise ClientConnectionError(
                "the connection to the server is closed (episodes in progress are lost): "
                "call reset() to reconnect"
            )
        observations, rewards, terminated, truncated, infos = self.client.step_batch(
            np.asarray(actions, dtype=np.float64)
        )
        obs = self._observations(observations)
        self._last_obs = obs
        return (
            obs,
            np.array(rewards, dtype=np.float64),
            np.array(terminated, dtype=np.bool_),
            np.array(truncated, dtype=np.bool_),
            self._step_infos(infos, terminated, truncated),
        )

    def _observations(self, observations: Any) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float64)
        if obs.shape != self.observation_space.shape:
            raise ValueError(
                f"server sent observations of shape {obs.shape}, expected "
                f"{self.observation_space.shape}"
            )
        return obs

    def _reset_infos(self, infos: List[Optional[Dict[str, Any]]]) -> Dict[str, Any]:
        n = self.num_envs
        present = np.array([i is not None for i in infos], dtype=np.bool_)
        seeds = np.array([i["seed"] if i else 0 for i in infos], dtype=np.uint64)
        episodes = np.array([i["episode"] if i else 0 for i in infos], dtype=np.int64)
        if n and present.all():
            mask = np.ones(n, dtype=np.bool_)
            return {"seed": seeds, "_seed": mask, "episode_index": episodes, "_episode_index": mask.copy()}
        return {"seed": seeds, "_seed": present, "episode_index": episodes, "_episode_index": present.copy()}

    def _step_infos(
        self, infos: List[Dict[str, Any]], terminated: Sequence[bool], truncated: Sequence[bool]
    ) -> Dict[str, Any]:
        """Gymnasium's dict of arrays, built column by column (a per-environment
        ``_add_info`` costs more than the whole round trip at N = 64)."""
        n = self.num_envs
        ones = np.ones(n, dtype=np.bool_)
        out: Dict[str, Any] = {}
        elapsed = np.fromiter((i["elapsed_steps"] for i in infos), dtype=np.int64, count=n)
        reasons = [i.get("reason") for i in infos]
        eaten = [i.get("eaten") for i in infos]
        hit = [i.get("targets_hit") for i in infos]
        autoresets = [i.get("autoreset") for i in infos]
        ended = [j for j in range(n) if autoresets[j] is not None]
        if self._mode == "same_step" and ended:
            # SAME_STEP: the ending step's info goes into final_info (and its observation
            # into final_obs); the reset's info is the environment's info this step.
            final = np.zeros(n, dtype=np.bool_)
            final[ended] = True
            final_obs = np.full(n, None, dtype=object)
            for j in ended:
                final_obs[j] = np.asarray(self.client.final_observation(infos[j]), dtype=np.float64)
            out["final_obs"], out["_final_obs"] = final_obs, final
            out["final_info"] = _columns(final, elapsed, reasons, eaten, hit, n)
            out["_final_info"] = final.copy()
            stepped = ~final
            out.update(_columns(stepped, elapsed, reasons, eaten, hit, n))
            seeds = np.zeros(n, dtype=np.uint64)
            episodes = np.zeros(n, dtype=np.int64)
            for j in ended:
                seeds[j] = autoresets[j]["seed"]
                episodes[j] = autoresets[j]["episode"]
            out["seed"], out["_seed"] = seeds, final.copy()
            out["episode_index"], out["_episode_index"] = episodes, final.copy()
            return out
        out.update(_columns(ones, elapsed, reasons, eaten, hit, n))
        if ended:
            # Gymnasium nests dict-valued infos: one array (and mask) per field.
            mask = np.zeros(n, dtype=np.bool_)
            mask[ended] = True
            seeds = np.zeros(n, dtype=np.uint64)
            episodes = np.zeros(n, dtype=np.int64)
            for j in ended:
                seeds[j] = autoresets[j]["seed"]
                episodes[j] = autoresets[j]["episode"]
            out["autoreset"] = {
                "seed": seeds,
                "_seed": mask.copy(),
                "episode_index": episodes,
                "_episode_index": mask.copy(),
            }
            out["_autoreset"] = mask
        return out

    def render(self) -> Optional[Any]:
        """One RGB frame per environment (a tuple), drawn from the last observations."""
        if self.render_mode is None:
            return None
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer.for_env(self)
        obs = self._last_obs
        if obs is None:
            obs = self._observations(self.client.observe_batch())
        return tuple(self._renderer.draw(o, None, {}) for o in obs)

    def close_extras(self, **kwargs: Any) -> None:
        """Close the connection (if this environment opened it)."""
        if self._owns_client:
            self.client.close()

    def __getstate__(self) -> Dict[str, Any]:
        """The address and settings; a copy opens its own batch."""
        return dict(self._args)

    def __setstate__(self, state: Dict[str, Any]) -> None:
        state = dict(state)
        host, port, num_envs = state.pop("host"), state.pop("port"), state.pop("num_envs")
        self.__init__(num_envs, host=host, port=port, **state)  # type: ignore[misc]


def _columns(
    mask: np.ndarray,
    elapsed: np.ndarray,
    reasons: List[Any],
    eaten: List[Any],
    hit: List[Any],
    n: int,
) -> Dict[str, Any]:
    """The step-info columns for the environments of ``mask`` (Gymnasium's layout: a
    value array and a ``_key`` mask per key; ``reason`` only where one was given)."""
    out: Dict[str, Any] = {"elapsed_steps": np.where(mask, elapsed, 0), "_elapsed_steps": mask.copy()}
    reason = np.full(n, None, dtype=object)
    has_reason = np.zeros(n, dtype=np.bool_)
    eaten_col = np.full(n, None, dtype=object)
    hit_col = np.full(n, None, dtype=object)
    for j in np.flatnonzero(mask):
        eaten_col[j] = eaten[j]
        hit_col[j] = hit[j]
        if reasons[j] is not None:
            reason[j] = reasons[j]
            has_reason[j] = True
    out["eaten"], out["_eaten"] = eaten_col, mask.copy()
    out["targets_hit"], out["_targets_hit"] = hit_col, mask.copy()
    if has_reason.any():
        out["reason"], out["_reason"] = reason, has_reason
    return out
