"""Competition evaluation from Python: play a suite, split a suite into shards, merge their logs.

An evaluation server (``octopus serve --evaluate SUITE --results LOG``, docs/EVALUATION.md)
plays a whole suite with every agent that connects.  To spread one suite over many machines
(:func:`octopus_arm.ray.evaluate_sharded` does it on Ray) this module splits the suite's
scenes into *shard suites* and merges the shards' results logs back into one:

* Episode ``e`` of scene label ``s`` in suite ``n`` is seeded from ``(secret, n, s, e)`` only,
  never from the scene's position, so a shard suite with the same name, secret and labels and
  a subset of the scenes plays exactly those scenes' episodes of the full suite (same seeds,
  same ``seed_hash`` in the log).
* The server always plays a scene's episodes from 0, so a shard holds whole scenes: a suite
  splits into at most as many shards as it has scenes (see docs/SCALING.md).
* :func:`merge_logs` turns the shards' runs of one agent into one run: the episode lines in the
  order a single server writes them (scene by scene in suite order, episodes in order) with
  their suite ``scene_index``, and one summary line scored as the server scores.  Then
  ``octopus evaluate-summary`` of the merged log prints the table a single-machine run of the
  suite would print, and ``octopus evaluate-seeds SUITE --check`` verifies it.

Agents are given as a factory returning a *policy*: an object with ``act(observation, step)``
(the action for the observation, ``step`` actions into the episode) and optionally
``start(spec, observation)`` called at each episode's start, as in
``clients/python/examples/agent.py``; or as an :class:`AgentCommand`, a program of any language
that connects to the server itself.  A policy runs in the process that holds the suite's
secret, so only agents you trust may be policies; a competition's entries are programs (run
without the secret's environment variable, and best as another user or in a container:
docs/SCALING.md).

Requires ``tomli_w`` (the ``ray`` extra) to write shard suites, and ``tomllib`` (Python 3.11)
or ``tomli`` to read suites.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Union

from .client import Client
from .errors import OctopusError

if sys.version_info >= (3, 11):  # pragma: no cover - version switch
    import tomllib
else:  # pragma: no cover - version switch
    import tomli as tomllib

__all__ = [
    "AgentCommand",
    "Suite",
    "SuiteScene",
    "load_suite",
    "plan_shards",
    "shard_suite_text",
    "read_log",
    "merge_logs",
    "score_episodes",
    "play_suite",
]

#: Actions per episode assumed for a scene whose time limit the suite does not cap (the
#: built-in scenes' limits are of this order); only used to balance shards.
DEFAULT_STEPS_ESTIMATE = 1000


@dataclass
class SuiteScene:
    """One ``[[scenes]]`` entry of a suite."""

    index: int
    label: str
    episodes: int
    max_steps: Optional[int]
    entry: Dict[str, Any]

    @property
    def cost(self) -> int:
        """Actions of the scene's episodes if each runs to its time limit (an estimate)."""
        return self.episodes * (self.max_steps or DEFAULT_STEPS_ESTIMATE)


@dataclass
class Suite:
    """A suite file as read (not validated: the server validates it when it loads a shard)."""

    path: Path
    data: Dict[str, Any]
    scenes: List[SuiteScene] = field(default_factory=list)

    @property
    def name(self) -> str:
        return str(self.data["name"])

    @property
    def labels(self) -> List[str]:
        return [s.label for s in self.scenes]


def load_suite(path: Union[str, Path]) -> Suite:
    """Read a suite file (TOML, docs/EVALUATION.md)."""
    path = Path(path)
    data = tomllib.loads(path.read_text())
    if "name" not in data or not isinstance(data.get("scenes"), list):
        raise ValueError(f"{path}: a suite needs a name and [[scenes]]")
    default_episodes = int(data.get("episodes", 0))
    default_steps = data.get("max_steps")
    scenes = []
    for i, entry in enumerate(data["scenes"]):
        label = str(entry.get("label") or entry["scene"])
        steps = entry.get("max_steps", default_steps)
        scenes.append(SuiteScene(i, label, int(entry.get("episodes", default_episodes)),
                                 None if steps is None else int(steps), dict(entry)))
    return Suite(path, data, scenes)


def plan_shards(suite: Suite, num_shards: int) -> List[List[int]]:
    """Split the suite's scenes into at most ``num_shards`` groups of about equal cost (longest
    first, each to the least loaded group); each group lists scene indices in suite order."""
    if num_shards < 1:
        raise ValueError(f"num_shards must be at least 1, got {num_shards}")
    k = min(num_shards, len(suite.scenes))
    groups: List[List[int]] = [[] for _ in range(k)]
    load = [0] * k
    for scene in sorted(suite.scenes, key=lambda s: (-s.cost, s.index)):
        g = min(range(k), key=lambda j: (load[j], j))
        groups[g].append(scene.index)
        load[g] += scene.cost
    return [sorted(g) for g in groups if g]


def shard_suite_text(suite: Suite, scene_indices: Sequence[int]) -> str:
    """The TOML of a suite with the same name, secret and settings as ``suite`` and only the
    scenes of ``scene_indices``, each with its label written out (so its seeds are the full
    suite's).  A relative ``secret_file`` becomes absolute: the file must be at that path
    where the shard runs (a shared file system), or use ``secret_env``."""
    import tomli_w

    data = {k: v for k, v in suite.data.items() if k != "scenes"}
    if "secret_file" in data:
        secret_file = Path(str(data["secret_file"]))
        if not secret_file.is_absolute():
            secret_file = (suite.path.parent / secret_file).resolve()
        data["secret_file"] = str(secret_file)
    scenes = []
    for i in scene_indices:
        scene = suite.scenes[i]
        entry = dict(scene.entry)
        entry["label"] = scene.label
        scenes.append(entry)
    data["scenes"] = scenes
    return tomli_w.dumps(data)


def read_log(text: str) -> List[Dict[str, Any]]:
    """The records of a results log, skipping a line a crash tore (as the server's readers do)."""
    out = []
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(record, dict) and record.get("kind") in ("episode", "summary"):
            out.append(record)
    return out


def score_episodes(episodes: Sequence[Mapping[str, Any]], order: Sequence[str]) -> Dict[str, Any]:
    """``{"scenes": [...], "total": ...}`` as the server scores a run: per scene label (in
    ``order``, then any other in order of appearance) ``episodes``, ``aborted``, ``mean``
    score, population ``std`` and ``mean_return``; the total is the sum of the scene means.
    Sums run in log order, one addition at a time, as the server's do, so the numbers are
    the server's to the last bit."""
    labels = list(order)
    for e in episodes:
        if e["scene"] not in labels:
            labels.append(e["scene"])
    scenes = []
    for label in labels:
        of = [e for e in episodes if e["scene"] == label]
        if not of:
            continue
        n = float(len(of))
        mean = _sum(e["score"] for e in of) / n
        var = _sum((e["score"] - mean) * (e["score"] - mean) for e in of) / n
        scenes.append({
            "scene": label,
            "episodes": len(of),
            "aborted": sum(1 for e in of if e["aborted"]),
            "mean": mean,
            "std": math.sqrt(var),
            "mean_return": _sum(e["return"] for e in of) / n,
        })
    return {"scenes": scenes, "total": _sum(s["mean"] for s in scenes)}


def _sum(values: Iterable[float]) -> float:
    # Not sum(): since Python 3.12 it compensates rounding, which the server's sums do not.
    total = 0.0
    for v in values:
        total += v
    return total


def merge_logs(suite: Suite, shard_logs: Sequence[str], agent: Optional[str] = None) -> List[Dict[str, Any]]:
    """One agent's shard runs (one results log text per shard) merged into one run.

    Each shard log must hold one run of ``agent`` (or of its only agent when ``agent`` is
    ``None``), or none when the agent never connected to that shard's server (then the merged
    run lacks those scenes and is not ``complete``; with no run at all the merge is empty).  The merged run's episode lines keep every field, take the suite's
    ``scene_index`` and gain ``shard`` (the shard's position in ``shard_logs``) and
    ``shard_run`` (the shard's own run id); its ``run`` is the first shard's run id followed
    by ``/shards-N``.  Its summary line is ``complete`` when every shard's was, scored by
    :func:`score_episodes`, with ``wall_ms`` the longest shard's (shards run side by side) and
    ``shard_wall_ms`` each shard's.

    Raises:
        ValueError: A shard log without a run of the agent, with several, or with a scene the
            suite does not have, or two shards with the same scene.
    """
    index = {s.label: s.index for s in suite.scenes}
    episodes: List[Dict[str, Any]] = []
    summaries: List[Optional[Dict[str, Any]]] = []
    runs: List[str] = []
    agents = set()
    seen_scenes: Dict[str, int] = {}
    missing = 0
    for k, text in enumerate(shard_logs):
        records = [r for r in read_log(text) if agent is None or r.get("agent") == agent]
        shard_runs = sorted({r["run"] for r in records})
        if not shard_runs:  # the agent never connected: its scenes have no lines at all
            missing += 1
            continue
        if len(shard_runs) != 1:
            raise ValueError(f"shard {k}: expected one run of agent {agent!r}, found {len(shard_runs)}")
        runs.append(shard_runs[0])
        agents.update(r["agent"] for r in records)
        summary = None
        for r in records:
            if r["kind"] == "summary":
                summary = r
                continue
            label = r["scene"]
            if label not in index:
                raise ValueError(f"shard {k}: scene {label!r} is not in suite {suite.name!r}")
            if seen_scenes.setdefault(label, k) != k:
                raise ValueError(f"scene {label!r} is in shards {seen_scenes[label]} and {k}")
            e = dict(r)
            e["shard"] = k
            e["shard_run"] = r["run"]
            e["scene_index"] = index[label]
            episodes.append(e)
        summaries.append(summary)
    if len(agents) > 1:
        raise ValueError(f"the shard logs hold several agents ({sorted(agents)}): name one")
    if not runs:
        return []
    run = f"{runs[0]}/shards-{len(shard_logs)}"
    # A stable sort: within a scene, the order the shard's server wrote (episode order).
    episodes.sort(key=lambda e: (e["scene_index"], e["episode"]))
    for e in episodes:
        e["run"] = run
    score = score_episodes(episodes, suite.labels)
    complete = not missing and all(s is not None and s.get("complete") for s in summaries)
    walls = [float(s["wall_ms"]) if s else None for s in summaries]
    finished = [float(s["finished_at"]) for s in summaries if s] or [e["finished_at"] for e in episodes]
    summary_line: Dict[str, Any] = {
        "kind": "summary",
        "suite": suite.name,
        "agent": next(iter(agents)) if agents else agent,
        "run": run,
        "complete": complete,
        "scenes": score["scenes"],
        "total": score["total"],
        "wall_ms": max((w for w in walls if w is not None), default=0.0),
        "finished_at": max(finished, default=0.0),
        "shard_wall_ms": walls,
    }
    # Each agent's run, as one server writes it: its episodes, then its summary; a merge of
    # shards that did not all finish has no summary line, as a run cut short by a crash.
    lines = list(episodes)
    if all(s is not None for s in summaries):
        lines.append(summary_line)
    return lines


def append_log(path: Union[str, Path], records: Sequence[Mapping[str, Any]]) -> None:
    """Append records to a results log the way the server writes one: each line with one
    ``write`` on a file opened for appending, then ``fsync``ed."""
    fd = os.open(str(path), os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        for record in records:
            os.write(fd, (json.dumps(record, separators=(",", ":")) + "\n").encode())
            os.fsync(fd)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------- playing a suite


@dataclass
class AgentCommand:
    """An agent that is a program: ``argv`` with ``{host}`` and ``{port}`` replaced by the
    evaluation server's address (and ``{agent}`` by the agent's name), run until it exits (at
    most ``timeout`` seconds; then it is killed and the rest of its shard is not played).

    Example: ``AgentCommand(["python3", "agent.py", "--port", "{port}", "--evaluate",
    "--agent", "my-bot"])``.  The program must be on the worker that runs the shard.
    """

    argv: Sequence[str]
    timeout: Optional[float] = None
    env: Optional[Mapping[str, str]] = None

    def run(self, host: str, port: int, hide: Sequence[str] = (), agent: str = "") -> subprocess.CompletedProcess:
        """Run the program against ``host:port``; the environment variables named in ``hide``
        (the suite's ``secret_env``) are removed from its environment."""
        argv = [a.replace("{host}", host).replace("{port}", str(port)).replace("{agent}", agent)
                for a in self.argv]
        env = {k: v for k, v in os.environ.items() if k not in hide}
        env.update(self.env or {})
        return subprocess.run(argv, capture_output=True, text=True, timeout=self.timeout, env=env)


def play_suite(client: Client, policy: Any, agent: Optional[str] = None, token: Optional[str] = None) -> Dict[str, Any]:
    """Play the whole suite of the evaluation server ``client`` is connected to with
    ``policy`` (see the module docs); returns the server's score (``evaluation.done``).

    Observations are given to the policy as numpy float64 arrays.  An action the server
    refuses ends the run with the :class:`OctopusError` (the server then records the rest as
    not played, as for any agent that leaves).
    """
    import numpy as np

    ev = client.hello(agent=agent, token=token)["evaluation"]
    started = ev["started"]
    while True:
        obs = np.asarray(started["observation"], dtype=np.float64)
        if hasattr(policy, "start"):
            policy.start(started["spec"], obs)
        step = 0
        while True:
            action = np.asarray(policy.act(obs, step), dtype=np.float64).tolist()
            try:
                data = client.request("step", {"action": action})
            except OctopusError as e:
                if e.code != "think_time_exceeded":
                    raise
                data = client.request("observe")  # the server aborted the episode, moved on
            step += 1
            obs = np.asarray(data["observation"], dtype=np.float64)
            ev = data["evaluation"]
            if "done" in ev:
                return ev["done"]
            if "started" in ev:
                started = ev["started"]
                break


PolicyFactory = Callable[[], Any]
