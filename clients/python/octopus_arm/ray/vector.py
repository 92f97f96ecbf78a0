"""A Gymnasium ``VectorEnv`` of N octopus arms spread over M Ray actors.

Each actor (:class:`~octopus_arm.ray.actor.EnvWorker`) runs an ``octopus serve`` on its node
and holds one batched session of its share of the environments; a step sends every actor its
rows of the action array at once and waits for all of them, so M actors on M cores step in
parallel.  Observations, rewards and infos come back as numpy arrays in exactly the layout of
the single-server :class:`~octopus_arm.vector.OctopusArmVectorEnv`.

Example::

    import ray
    from octopus_arm.ray import OctopusArmRayVectorEnv

    ray.init()                                        # or ray.init(address="auto") on a cluster
    envs = OctopusArmRayVectorEnv(64, "food", num_actors=8)
    obs, infos = envs.reset(seed=0)                   # env i gets seed 0 + i, whatever M is
    obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    envs.close()

Seeds: environment ``i`` plays the episodes the single-server vector env's environment ``i``
plays (``reset(seed=s)`` gives it ``s + i``, later resets and autoresets its seed's next
episodes), so the same (seed, N) gives the same trajectories whatever M is.

Failures: an actor that dies, whose server dies, or that does not answer within
``step_timeout`` is killed and replaced by a new one (at most ``max_restarts`` times in a row
for one actor, then :class:`RayEnvError`).  Its environments' episodes are lost: the failing
step reports them ``truncated`` with reward 0 and the message in ``infos["failure"]`` (mask
``infos["_failure"]``), and their next episodes are the ones they would have played next
(see :meth:`~octopus_arm.ray.actor.EnvWorker.restore`).  In ``NEXT_STEP`` mode the failing
step's observation is the last one the environment had, and the next step starts the new
episode (reward 0, ``autoreset`` info), as after any truncation; in ``SAME_STEP`` mode the
failing step already returns the new episode's first observation, with the last one in
``final_obs`` and the message in ``final_info["failure"]`` too.  An environment whose episode
had just ended when its actor failed reports that end a second time.  No call waits longer
than its timeout.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import ray
import ray.exceptions
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from ..client import ALWAYS_CLOSING_CODES, CLOSING_CODES, DEFAULT_TIMEOUT
from ..errors import OctopusArmError, OctopusError
from ..gym import _SEED_BOUND, box_from_spec
from ..vector import AutoresetMode, _mode_name
from .actor import EnvWorker
from .infos import concat_infos

__all__ = ["OctopusArmRayVectorEnv", "RayEnvError", "split_envs"]

_EnvActor = ray.remote(EnvWorker)


class RayEnvError(OctopusArmError, RuntimeError):
    """An actor could not be started or replaced (its last error is the ``__cause__``)."""


def split_envs(num_envs: int, num_actors: int) -> List[Tuple[int, int]]:
    """Contiguous ``[start, stop)`` ranges of environments, one per actor, sizes differing by
    at most one (the first ``num_envs % num_actors`` actors take one more)."""
    if num_actors < 1 or num_actors > num_envs:
        raise ValueError(f"num_actors must be from 1 to num_envs ({num_envs}), got {num_actors}")
    base, extra = divmod(num_envs, num_actors)
    out, start = [], 0
    for k in range(num_actors):
        stop = start + base + (1 if k < extra else 0)
        out.append((start, stop))
        start = stop
    return out


@dataclass
class _Slot:
    """One actor and the environments it holds."""

    index: int
    start: int
    stop: int
    actor: Any = None
    where: Dict[str, Any] = field(default_factory=dict)
    restarts: int = 0
    failures_in_a_row: int = 0

    @property
    def size(self) -> int:
        return self.stop - self.start


def _brief(exc: BaseException) -> str:
    """``Type: message`` of an error, of the original one inside a Ray task error, on one line
    (the last line of the message: Ray puts the traceback first)."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        exc = cause
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return f"{type(exc).__name__}: {lines[-1] if lines else ''}".strip()


def _user_error(exc: BaseException) -> Optional[BaseException]:
    """The caller's own mistake inside an actor's error (re-raised, never retried), else ``None``."""
    cause = getattr(exc, "cause", None) if isinstance(exc, ray.exceptions.RayTaskError) else exc
    if isinstance(cause, OctopusError):
        if cause.code in CLOSING_CODES or cause.code in ALWAYS_CLOSING_CODES:
            return None
        return cause
    if isinstance(cause, (ValueError, TypeError)):
        return cause
    return None


class OctopusArmRayVectorEnv(VectorEnv):
    """``num_envs`` octopus arms of one scene over ``num_actors`` Ray actors.

    Args:
        num_envs: Environments in all.
        scene: As for :class:`~octopus_arm.vector.OctopusArmVectorEnv`.
        num_actors: Actors to spread them over (contiguous, near-equal shares, see
            :func:`split_envs`).  ``None``: one per CPU the cluster has free for
            ``actor_options["num_cpus"]``, at most ``num_envs``.
        actor_options: Ray options of each actor (``num_cpus``, ``resources``,
            ``scheduling_strategy``, ...); default ``{"num_cpus": 1}``: an actor is one
            process stepping its batch, and its server's simulation threads (``--sim-threads``
            in ``server_args``) should match what it reserves.
        server_args: Extra ``octopus serve`` flags for every actor's server.
        binary: The server binary on the workers (default: found there as
            :func:`~octopus_arm.server.find_server_binary` does).
        step_timeout: Seconds a step or reset may take before the actors that have not
            answered are treated as failed.
        startup_timeout: Seconds for an actor to start (be scheduled, import, start its server).
        max_restarts: Replacements of one actor in a row (without a good step between) before
            :class:`RayEnvError` is raised.
        autoreset_mode, compartments, overrides, schedule, clamp_actions, reset_options,
        timeout, finite_bounds, encoding, keepalive, token, max_episode_steps: As for
            :class:`~octopus_arm.vector.OctopusArmVectorEnv` (``timeout`` is the actor's
            client timeout; ``token`` is needed only if ``server_args`` set one).

    Attributes:
        octopus_spec: The spec of each environment.
        failures: One dict per actor failure: ``time``, ``actor``, ``envs``, ``node``,
            ``error``.
        actor_info: Per actor, where it runs (``node``, ``pid``, ``server_pid``, ...).
    """

    metadata: Dict[str, Any] = {"render_modes": []}
    if AutoresetMode is not None:
        metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP

    def __init__(
        self,
        num_envs: int,
        scene: Union[str, Mapping[str, Any], None] = "food",
        *,
        num_actors: Optional[int] = None,
        actor_options: Optional[Mapping[str, Any]] = None,
        server_args: Sequence[str] = (),
        binary: Optional[str] = None,
        step_timeout: float = 120.0,
        startup_timeout: float = 300.0,
        max_restarts: int = 3,
        autoreset_mode: Any = "next_step",
        compartments: Optional[int] = None,
        overrides: Optional[Mapping[str, float]] = None,
        schedule: Optional[str] = None,
        clamp_actions: bool = False,
        reset_options: Optional[Mapping[str, Any]] = None,
        timeout: Optional[float] = DEFAULT_TIMEOUT,
        finite_bounds: bool = False,
        encoding: Optional[str] = "auto",
        keepalive: Union[str, float, None] = "auto",
        token: Optional[str] = None,
        max_episode_steps: Optional[int] = None,
    ) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self._mode = _mode_name(autoreset_mode)
        self.metadata = dict(type(self).metadata)
        if AutoresetMode is not None and self._mode != "disabled":
            self.metadata["autoreset_mode"] = AutoresetMode[self._mode.upper()]
        self.render_mode = None
        self._actor_options = dict(actor_options or {"num_cpus": 1})
        if num_actors is None:
            num_actors = self._default_actors()
        self._env_kwargs: Dict[str, Any] = dict(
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
        )
        self._server_args = tuple(server_args)
        self._binary = binary
        self.step_timeout = float(step_timeout)
        self.startup_timeout = float(startup_timeout)
        self.max_restarts = int(max_restarts)
        self._clamp = bool(clamp_actions)
        self.failures: List[Dict[str, Any]] = []
        self._slots = [_Slot(k, a, b) for k, (a, b) in enumerate(split_envs(self.num_envs, int(num_actors)))]
        self.closed = False
        # What the driver knows of each environment's episode, to restore it on a new actor.
        self._seeds: List[Optional[int]] = [None] * self.num_envs
        self._episodes = np.zeros(self.num_envs, dtype=np.int64)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._pending = np.zeros(self.num_envs, dtype=np.bool_)
        self._seeded = False
        try:
            self._start_all()
        except BaseException:
            self.close()
            raise
        spec = self._slots[0].where["spec"]
        for slot in self._slots[1:]:
            if slot.where["spec"] != spec:
                self.close()
                raise RayEnvError(f"actor {slot.index} made a different spec than actor 0: "
                                  "are the workers' server binaries the same version?")
        self.octopus_spec = spec
        self.single_observation_space = box_from_spec(spec["observation_space"], finite_bounds)
        self.single_action_space = box_from_spec(spec["action_space"], finite_bounds)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        # Bounds checked here so that a bad action fails before any actor steps (one server
        # refuses a bad batch as a whole; M servers could not).
        self._act_low = np.array([-np.inf if v is None else v for v in spec["action_space"]["low"]])
        self._act_high = np.array([np.inf if v is None else v for v in spec["action_space"]["high"]])
        self._last_obs = np.zeros(self.observation_space.shape, dtype=np.float64)

    # ------------------------------------------------------------------ actors

    def _default_actors(self) -> int:
        if not ray.is_initialized():
            ray.init()
        cpus = float(ray.available_resources().get("CPU", 1.0))
        per = float(self._actor_options.get("num_cpus", 1) or 1)
        return max(1, min(self.num_envs, int(cpus // per)))

    @property
    def num_actors(self) -> int:
        """How many actors hold the environments."""
        return len(self._slots)

    @property
    def actors(self) -> List[Any]:
        """The actor handles, in environment order (a killed one is replaced on the next call)."""
        return [s.actor for s in self._slots]

    @property
    def actor_info(self) -> List[Dict[str, Any]]:
        return [{k: v for k, v in s.where.items() if k != "spec"} for s in self._slots]

    @property
    def restarts(self) -> List[int]:
        """Replacements so far, per actor."""
        return [s.restarts for s in self._slots]

    def _spawn(self, slot: _Slot) -> Any:
        return _EnvActor.options(**self._actor_options).remote(
            slot.size, self._env_kwargs, self._server_args, self._binary, self.startup_timeout
        )

    def _start_all(self) -> None:
        for slot in self._slots:
            slot.actor = self._spawn(slot)
        calls = [(slot, slot.actor.describe.remote()) for slot in self._slots]
        for (slot, _), result in zip(calls, self._gather(calls, self.startup_timeout)):
            if isinstance(result, BaseException):
                # At start a failure is most likely the setup (binary, flags, scene): say so
                # at once rather than retry.
                raise RayEnvError(f"actor {slot.index} did not start: {_brief(result)}") from result
            else:
                slot.where = result

    def _kill(self, slot: _Slot) -> None:
        if slot.actor is not None:
            try:
                ray.kill(slot.actor, no_restart=True)
            except Exception:  # already gone
                pass
            slot.actor = None

    def _replace(self, slot: _Slot, error: BaseException) -> str:
        """Kill the slot's actor, start another with its environments where they were;
        returns the failure message."""
        node = slot.where.get("node", "?")
        message = (f"actor {slot.index} (envs {slot.start}..{slot.stop - 1}, node {node}) failed: "
                   f"{_brief(error)}")
        self.failures.append({"time": time.time(), "actor": slot.index,
                              "envs": (slot.start, slot.stop), "node": node, "error": message})
        self._kill(slot)
        seeds = self._seeds[slot.start:slot.stop]
        episodes = self._episodes[slot.start:slot.stop].tolist()
        last: BaseException = error
        while True:
            slot.failures_in_a_row += 1
            if slot.failures_in_a_row > self.max_restarts:
                raise RayEnvError(
                    f"actor {slot.index} failed {slot.failures_in_a_row} times in a row; last: {message}"
                ) from last
            slot.actor = self._spawn(slot)
            try:
                slot.where = ray.get(slot.actor.describe.remote(), timeout=self.startup_timeout)
                ray.get(slot.actor.restore.remote(seeds, episodes), timeout=self.step_timeout)
            except Exception as exc:
                if _user_error(exc) is not None:
                    raise _user_error(exc) from None  # type: ignore[misc]
                last = exc
                message = f"{message}; then its replacement failed: {_brief(exc)}"
                self._kill(slot)
                continue
            slot.restarts += 1
            return message

    def _gather(self, calls: Sequence[Tuple[_Slot, Any]], timeout: float) -> List[Any]:
        """Each call's result, or the exception it ended with (a timeout included); waits at
        most ``timeout`` seconds for all of them together."""
        refs = [ref for _, ref in calls]
        deadline = time.monotonic() + timeout
        try:  # the common case, in one call (a wait and a get per actor cost more)
            return list(ray.get(refs, timeout=timeout))
        except Exception:
            pass
        left = max(0.0, deadline - time.monotonic())
        ready, _ = ray.wait(refs, num_returns=len(refs), timeout=left)
        done = set(ready)
        out: List[Any] = []
        for ref in refs:
            if ref not in done:
                out.append(ray.exceptions.GetTimeoutError(f"no answer within {timeout} s"))
                continue
            try:
                out.append(ray.get(ref))
            except Exception as exc:
                user = _user_error(exc)
                if user is not None:
                    raise user from None
                out.append(exc)
        return out

    # ------------------------------------------------------------------ the VectorEnv API

    def reset(
        self,
        *,
        seed: Union[int, Sequence[Optional[int]], None] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """As :meth:`OctopusArmVectorEnv.reset <octopus_arm.vector.OctopusArmVectorEnv.reset>`:
        an integer seed ``s`` gives environment ``i`` the seed ``s + i``; a list one seed per
        environment; ``options["reset_mask"]`` resets only the chosen environments."""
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
            seeds: List[Optional[int]] = [None if s is None else int(s) for s in seed]
        else:
            super().reset(seed=seed)
            if seed is None and not self._seeded:
                seed = int(self.np_random.integers(0, _SEED_BOUND - self.num_envs))
            seeds = [None] * self.num_envs if seed is None else [int(seed) + i for i in range(self.num_envs)]
        chosen = np.ones(self.num_envs, dtype=np.bool_) if mask is None else mask
        seeds = [s if c else None for s, c in zip(seeds, chosen)]

        def call(slot: _Slot) -> Any:
            a, b = slot.start, slot.stop
            opts = dict(options)
            if mask is not None:
                opts["reset_mask"] = mask[a:b]
            return slot.actor.reset.remote(seeds[a:b], opts or None)

        results = self._run(call, retry=True)
        obs = np.concatenate([r[0] for r in results])
        infos = concat_infos([r[1] for r in results], [s.size for s in self._slots])
        self._seeded = True
        present = infos["_seed"]
        for i in np.flatnonzero(present):
            self._seeds[i] = int(infos["seed"][i])
            self._episodes[i] = int(infos["episode_index"][i])
        self._elapsed[present] = 0
        self._pending[chosen] = False
        self._last_obs = obs
        return obs, infos

    def _run(self, call: Any, retry: bool) -> List[Any]:
        """``call(slot)`` on every actor at once; failed actors are replaced and, with
        ``retry``, called again (their environments were restored first)."""
        results = self._gather([(s, call(s)) for s in self._slots], self.step_timeout)
        for k, slot in enumerate(self._slots):
            while isinstance(results[k], BaseException) and retry:
                self._replace(slot, results[k])
                results[k] = self._gather([(slot, call(slot))], self.step_timeout)[0]
            if not isinstance(results[k], BaseException):
                slot.failures_in_a_row = 0
        return results

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """Step all environments, environment ``i`` with ``actions[i]`` (every actor at once)."""
        if not self._seeded:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
        self._check_actions(actions)

        def call(slot: _Slot) -> Any:
            a, b = slot.start, slot.stop
            if self._pending[a:b].any():
                return slot.actor.step_resetting.remote(actions[a:b], self._pending[a:b])
            return slot.actor.step.remote(actions[a:b])

        calls = [(s, call(s)) for s in self._slots]
        results = self._gather(calls, self.step_timeout)
        parts = []
        for slot, result in zip(self._slots, results):
            a, b = slot.start, slot.stop
            if isinstance(result, BaseException):
                message = self._replace(slot, result)
                result = self._failed_step(slot, message)
            else:
                slot.failures_in_a_row = 0
                self._pending[a:b] = False
            parts.append(result)
        obs = np.concatenate([p[0] for p in parts])
        rewards = np.concatenate([p[1] for p in parts])
        terminated = np.concatenate([p[2] for p in parts])
        truncated = np.concatenate([p[3] for p in parts])
        infos = concat_infos([p[4] for p in parts], [s.size for s in self._slots])
        self._track(infos)
        self._last_obs = obs
        return obs, rewards, terminated, truncated, infos

    def _check_actions(self, actions: np.ndarray) -> None:
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        bad = ~np.isfinite(actions)
        if not self._clamp:
            bad |= (actions < self._act_low) | (actions > self._act_high)
        if bad.any():
            i, j = (int(x) for x in np.argwhere(bad)[0])
            raise ValueError(
                f"bad action for environment {i}: element {j} is {actions[i, j]!r} "
                f"(must be finite{'' if self._clamp else ', from the action space low to high'});"
                " no environment was stepped"
            )

    def _failed_step(self, slot: _Slot, message: str) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """The step result of a replaced actor's environments (see the module docs)."""
        a, b = slot.start, slot.stop
        n = b - a
        ones, zeros = np.ones(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
        last = self._last_obs[a:b].copy()
        failure = np.full(n, message, dtype=object)
        empty = np.empty(n, dtype=object)
        for j in range(n):
            empty[j] = []
        ended = {
            "elapsed_steps": self._elapsed[a:b].copy(), "_elapsed_steps": ones.copy(),
            "eaten": empty.copy(), "_eaten": ones.copy(),
            "targets_hit": empty.copy(), "_targets_hit": ones.copy(),
            "failure": failure, "_failure": ones.copy(),
        }
        rewards = np.zeros(n, dtype=np.float64)
        truncated = ones.copy()
        if self._mode == "same_step":
            while True:
                got = self._gather([(slot, slot.actor.start_next_episodes.remote())], self.step_timeout)[0]
                if not isinstance(got, BaseException):
                    break
                self._replace(slot, got)
            obs, reset_infos = got
            final_obs = np.empty(n, dtype=object)
            for j in range(n):
                final_obs[j] = last[j]
            infos = {
                "final_obs": final_obs, "_final_obs": ones.copy(),
                "final_info": ended, "_final_info": ones.copy(),
                "elapsed_steps": np.zeros(n, dtype=np.int64), "_elapsed_steps": zeros.copy(),
                "eaten": np.full(n, None, dtype=object), "_eaten": zeros.copy(),
                "targets_hit": np.full(n, None, dtype=object), "_targets_hit": zeros.copy(),
                "seed": reset_infos["seed"], "_seed": ones.copy(),
                "episode_index": reset_infos["episode_index"], "_episode_index": ones.copy(),
                "failure": failure.copy(), "_failure": ones.copy(),
            }
            return obs, rewards, zeros.copy(), truncated, infos
        if self._mode == "next_step":
            self._pending[a:b] = True
        return last, rewards, zeros.copy(), truncated, ended

    def _track(self, infos: Dict[str, Any]) -> None:
        """Each environment's seed, episode and elapsed steps, from a step's infos."""
        started: Optional[Dict[str, Any]] = None
        if self._mode == "same_step" and "_seed" in infos:
            started = infos
        elif "autoreset" in infos:
            started = infos["autoreset"]
        if started is not None:
            for i in np.flatnonzero(started["_seed"]):
                self._seeds[i] = int(started["seed"][i])
                self._episodes[i] = int(started["episode_index"][i])
        self._elapsed = np.where(infos["_elapsed_steps"], infos["elapsed_steps"], 0).astype(np.int64)

    def close_extras(self, **kwargs: Any) -> None:
        """Stop every actor's server and the actors."""
        slots = getattr(self, "_slots", [])
        calls = [(s, s.actor.close.remote()) for s in slots if s.actor is not None]
        if calls:
            try:
                ray.wait([r for _, r in calls], num_returns=len(calls), timeout=30)
            except Exception:
                pass
        for slot in slots:
            self._kill(slot)
