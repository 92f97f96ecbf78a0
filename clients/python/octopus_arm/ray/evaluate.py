"""Sharded competition evaluation on Ray: one suite, many agents, scenes split over workers.

Each shard is a Ray task: on its worker it writes the shard's suite file
(:func:`~octopus_arm.evaluation.shard_suite_text`), starts a real evaluation server
(``octopus serve --evaluate SHARD --results LOG``, loopback only), lets the agent play it and
returns the results log the server wrote, crash-safe as always.  The driver keeps every shard's
log (``RESULTS.shards/``) and appends each agent's merged run to ``RESULTS``
(:func:`~octopus_arm.evaluation.merge_logs`): ``octopus evaluate-summary RESULTS`` then prints
what a single server that played the whole suite would print.

A worker that dies (node lost, process killed) or a server that cannot start or dies is an
infrastructure failure: Ray runs the shard again from its start on a fresh server (at most
``max_retries`` times), with a fresh log, so no episode is counted twice.  An agent that fails
is the agent's result, as on one machine: its connection closes, the server records the rest
of the shard as not played, and the merged run is ``incomplete``.
"""

from __future__ import annotations

import re
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import ray
import ray.exceptions

from ..client import Client
from ..errors import ClientConnectionError, ClientTimeoutError, ProtocolError
from ..evaluation import AgentCommand, append_log, tomllib, load_suite, merge_logs, plan_shards, read_log, shard_suite_text
from ..server import ServerStartError, spawn_server

__all__ = ["evaluate_sharded", "run_shard", "ShardedEvaluation"]

#: Errors of the machinery, not of the agent: the shard is run again.
_INFRASTRUCTURE = (ServerStartError, ClientConnectionError, ClientTimeoutError, ProtocolError)


def run_shard(
    suite_text: str,
    agent: Any,
    agent_name: str,
    server_args: Sequence[str] = (),
    binary: Optional[str] = None,
    startup_timeout: float = 60.0,
    client_timeout: float = 60.0,
) -> Dict[str, Any]:
    """Play one shard suite with one agent on a server of its own; the results log's text.

    ``agent``: an :class:`~octopus_arm.evaluation.AgentCommand`, or a factory returning a
    policy (``act(observation, step)``, optional ``start(spec, observation)``).

    Returns ``{"log": text, "agent_error": message or None, "agent_output": text}``.  Raises
    the server's or the connection's error when the machinery failed (then the shard has no
    result and is run again).
    """
    from ..evaluation import play_suite

    with tempfile.TemporaryDirectory(prefix="octopus-shard-") as tmp:
        suite_path = Path(tmp) / "suite.toml"
        suite_path.write_text(suite_text)
        log_path = Path(tmp) / "results.jsonl"
        server = spawn_server("--log-level", "warn", "--evaluate", str(suite_path), "--results",
                              str(log_path), *server_args, binary=binary, startup_timeout=startup_timeout,
                              die_with_parent=True)
        agent_error: Optional[str] = None
        output = ""
        try:
            if isinstance(agent, AgentCommand):
                secret_env = tomllib.loads(suite_text).get("secret_env")
                try:
                    done = agent.run(server.host, server.port, hide=[secret_env] if secret_env else [],
                                     agent=agent_name)
                    output = done.stdout + done.stderr
                    if done.returncode != 0:
                        agent_error = f"agent exited with code {done.returncode}"
                except subprocess.TimeoutExpired as exc:  # killed; the rest is not played
                    agent_error = f"agent did not finish within {exc.timeout} s"
                if not server.running():
                    raise ServerStartError(f"the evaluation server exited ({server.proc.returncode}) "
                                           f"while the agent played: {server.log()[-500:]}")
            else:
                policy = agent()
                client = Client(server.host, server.port, timeout=client_timeout)
                try:
                    play_suite(client, policy, agent=agent_name)
                except _INFRASTRUCTURE:
                    if not server.running():
                        raise
                    agent_error = "the connection failed while the server kept running"
                except Exception as exc:  # the agent's own failure is its result
                    agent_error = f"{type(exc).__name__}: {exc}"
                finally:
                    client.close()
        finally:
            # A graceful stop: the server ends any run in progress (recording the rest as not
            # played) and the log is complete when it has exited.
            code = server.stop()
            log_text = log_path.read_text() if log_path.exists() else ""
            server_log = server.log()
            server.close()
        return {"log": log_text, "agent_error": agent_error, "agent_output": output,
                "server_exit": code, "server_log": server_log}


@dataclass
class ShardedEvaluation:
    """What :func:`evaluate_sharded` did.

    Attributes:
        results: The merged log the runs were appended to.
        shards: The scene labels of each shard.
        runs: Per agent, its merged run's records (episode lines and summary line).
        shard_logs: Per agent, the path of each shard's log.
        agent_errors: Per agent, the shards' agent errors (``None`` where it played through).
        wall_s: Seconds from the first shard submitted to the last result.
    """

    results: Path
    shards: List[List[str]]
    runs: Dict[str, List[Dict[str, Any]]] = field(default_factory=dict)
    shard_logs: Dict[str, List[Path]] = field(default_factory=dict)
    agent_errors: Dict[str, List[Optional[str]]] = field(default_factory=dict)
    wall_s: float = 0.0

    def summary(self, agent: str) -> Dict[str, Any]:
        """The merged summary line of ``agent``'s run (``KeyError`` if the run has none)."""
        lines = [r for r in self.runs[agent] if r["kind"] == "summary"]
        if not lines:
            raise KeyError(f"the run of {agent!r} has no summary line (a shard did not finish)")
        return lines[0]


def evaluate_sharded(
    suite: Union[str, Path],
    agents: Mapping[str, Any],
    results: Union[str, Path],
    *,
    num_shards: Optional[int] = None,
    task_options: Optional[Mapping[str, Any]] = None,
    server_args: Sequence[str] = (),
    binary: Optional[str] = None,
    timeout: float = 3600.0,
    max_retries: int = 2,
    secret_env: Optional[Mapping[str, str]] = None,
) -> ShardedEvaluation:
    """Evaluate every agent of ``agents`` on ``suite``, the suite's scenes split into shards
    run as Ray tasks; append each agent's merged run to ``results``.

    Args:
        suite: The suite file (docs/EVALUATION.md).
        agents: Agent name (as logged: ``[A-Za-z0-9._-]``, at most 64 characters) to agent:
            an :class:`~octopus_arm.evaluation.AgentCommand` or a policy factory.  Both must
            be usable on the workers (importable code, programs installed there).
        results: The merged log (appended to, never truncated); the shards' own logs go to
            ``RESULTS.shards/AGENT-K.jsonl``.
        num_shards: Shards per agent (at most the number of scenes; default: the cluster's
            CPUs for ``task_options["num_cpus"]``, at most the number of scenes).  Every
            (agent, shard) pair is a task, so agents are evaluated side by side too.
        task_options: Ray options of each shard task (default ``{"num_cpus": 1}``).
        server_args: Extra ``octopus serve`` flags (e.g. ``("--sim-threads", "1")``).
        binary: The server binary on the workers (default: found there).
        timeout: Seconds for the whole evaluation; unfinished shards are then cancelled and
            :class:`TimeoutError` is raised.
        max_retries: Runs of a shard after an infrastructure failure.
        secret_env: Environment variables to set for the shard tasks, e.g.
            ``{"OCTOPUS_SUITE_SECRET": os.environ["OCTOPUS_SUITE_SECRET"]}`` for a suite with
            ``secret_env``.  They travel in the tasks' runtime environment through the
            cluster's control store; without them each worker must have the variable itself
            (docs/SCALING.md).

    Returns:
        A :class:`ShardedEvaluation`.

    Raises:
        TimeoutError: Shards still running at ``timeout`` (cancelled; nothing is merged).
        RuntimeError: Shards that failed after their retries; the agents all of whose shards
            finished are merged and appended first.
    """
    if not agents:
        raise ValueError("no agents to evaluate")
    parsed = load_suite(suite)
    options = dict(task_options or {"num_cpus": 1})
    if num_shards is None:
        if not ray.is_initialized():
            ray.init()
        per = float(options.get("num_cpus", 1) or 1)
        num_shards = max(1, int(float(ray.available_resources().get("CPU", 1.0)) // per))
    groups = plan_shards(parsed, num_shards)
    texts = [shard_suite_text(parsed, g) for g in groups]
    if secret_env:
        runtime_env = dict(options.get("runtime_env") or {})
        runtime_env["env_vars"] = {**runtime_env.get("env_vars", {}), **secret_env}
        options["runtime_env"] = runtime_env
    task = ray.remote(run_shard).options(
        max_retries=max_retries,
        retry_exceptions=list(_INFRASTRUCTURE),
        **options,
    )
    results = Path(results)
    shard_dir = results.with_name(results.name + ".shards")
    shard_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    refs: Dict[Any, Any] = {}
    for name, agent in agents.items():
        for k, text in enumerate(texts):
            refs[task.remote(text, agent, name, tuple(server_args), binary)] = (name, k)
    ready, pending = ray.wait(list(refs), num_returns=len(refs), timeout=timeout)
    if pending:
        for ref in pending:
            ray.cancel(ref, force=True)
        missing = sorted(f"{refs[r][0]}#{refs[r][1]}" for r in pending)
        raise TimeoutError(f"{len(pending)} shard(s) did not finish within {timeout} s: {', '.join(missing)}")
    out = ShardedEvaluation(results, [[parsed.scenes[i].label for i in g] for g in groups])
    by_agent: Dict[str, List[Any]] = {name: [None] * len(texts) for name in agents}
    failed: List[str] = []
    for ref, (name, k) in refs.items():
        try:
            by_agent[name][k] = ray.get(ref)
        except Exception as exc:  # the shard's error once its retries are spent
            failed.append(f"{name}#{k}: {type(exc).__name__}: {str(exc).strip().splitlines()[-1]}")
    out.wall_s = time.monotonic() - started
    for name, shards in by_agent.items():
        paths = []
        for k, shard in enumerate(shards):
            if shard is None:
                continue
            path = shard_dir / f"{re.sub(r'[^A-Za-z0-9._-]', '_', name)}-{k}.jsonl"
            path.write_text(shard["log"])
            paths.append(path)
        out.shard_logs[name] = paths
        if any(shard is None for shard in shards):
            continue  # kept as shard logs, not merged: the agent's run would lack scenes
        out.agent_errors[name] = [s["agent_error"] for s in shards]
        logs = [s["log"] for s in shards]
        logged = {r["agent"] for log in logs for r in read_log(log)}
        merged = merge_logs(parsed, logs, agent=name if name in logged else None)
        if merged:  # an agent that never connected has no run
            append_log(results, merged)
        out.runs[name] = merged
    if failed:
        raise RuntimeError(
            f"{len(failed)} shard(s) failed after their retries (the other agents' runs are in "
            f"{results}, every finished shard's log in {shard_dir}): " + "; ".join(failed)
        )
    return out
