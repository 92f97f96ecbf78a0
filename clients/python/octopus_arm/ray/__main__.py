"""``python -m octopus_arm.ray evaluate``: a sharded evaluation from the command line.

    python -m octopus_arm.ray evaluate protocol/suites/example.toml --results results.jsonl \\
        --agent 'curl=python3 clients/python/examples/agent.py --host {host} --port {port} --evaluate --policy curl' \\
        --shards 3 --address auto --forward-secret OCTOPUS_SUITE_SECRET
    octopus evaluate-summary results.jsonl

Each ``--agent NAME=COMMAND`` is a program run on the workers with ``{host}`` and ``{port}``
replaced by its shard server's address and ``{agent}`` by NAME (see docs/SCALING.md).  Prints each agent's merged
table, as ``octopus evaluate-summary`` would.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from typing import List, Optional

from ..evaluation import AgentCommand


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m octopus_arm.ray", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    ev = sub.add_parser("evaluate", help="play a suite with every agent, sharded over Ray")
    ev.add_argument("suite", help="the suite file (docs/EVALUATION.md)")
    ev.add_argument("--results", required=True, help="the merged results log (appended to)")
    ev.add_argument("--agent", action="append", required=True, metavar="NAME=COMMAND",
                    help="an agent program; {host} and {port} are replaced (repeatable)")
    ev.add_argument("--shards", type=int, default=None, help="shards per agent (default: cluster CPUs)")
    ev.add_argument("--address", default=None, help="Ray address (default: start or find one as ray.init does)")
    ev.add_argument("--binary", default=None, help="the octopus binary on the workers")
    ev.add_argument("--timeout", type=float, default=3600.0, help="seconds for the whole evaluation")
    ev.add_argument("--agent-timeout", type=float, default=None, help="seconds for one agent program per shard")
    ev.add_argument("--forward-secret", action="append", default=[], metavar="VAR",
                    help="pass this environment variable of the driver to the shard tasks")
    args = p.parse_args(argv)

    import ray

    from .evaluate import evaluate_sharded

    agents = {}
    for spec in args.agent:
        name, sep, command = spec.partition("=")
        if not sep or not name or not command.strip():
            p.error(f"--agent must be NAME=COMMAND, got {spec!r}")
        agents[name] = AgentCommand(shlex.split(command), timeout=args.agent_timeout)
    secrets = {}
    for var in args.forward_secret:
        if var not in os.environ:
            p.error(f"--forward-secret {var}: not set in this environment")
        secrets[var] = os.environ[var]
    if not ray.is_initialized():
        ray.init(address=args.address)
    report = evaluate_sharded(args.suite, agents, args.results, num_shards=args.shards,
                              binary=args.binary, timeout=args.timeout, secret_env=secrets or None)
    print(f"{len(report.shards)} shard(s): " + " | ".join(", ".join(s) for s in report.shards))
    for name, run in report.runs.items():
        summary = [r for r in run if r["kind"] == "summary"]
        errors = [e for e in report.agent_errors[name] if e]
        status = "complete" if summary and summary[0]["complete"] else "incomplete"
        print(f"\nagent {name} ({status}){'; ' + '; '.join(errors) if errors else ''}")
        if summary:
            print(f"{'scene':<20} {'episodes':>8} {'aborted':>8} {'mean score':>12} {'std':>10} {'mean return':>12}")
            for s in summary[0]["scenes"]:
                print(f"{s['scene']:<20} {s['episodes']:>8} {s['aborted']:>8} {s['mean']:>12.4f} "
                      f"{s['std']:>10.4f} {s['mean_return']:>12.4f}")
            print(f"{'total':<20} {'':>8} {'':>8} {summary[0]['total']:>12.4f}")
    print(f"\n{report.wall_s:.1f} s; merged log {report.results}, shard logs in {report.results}.shards/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
