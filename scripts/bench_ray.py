#!/usr/bin/env python3
"""Env-steps per second of the Ray vector env with 1 and 2 actors next to the local vector env,
all in one run, on a local Ray instance this script starts.

Cells (each for every ``--counts`` N, food scene, compact encoding, fixed random actions):

* ``local T``: :class:`~octopus_arm.vector.OctopusArmVectorEnv` on one ``octopus serve
  --sim-threads T`` started here (no Ray on the path);
* ``ray M``: :class:`~octopus_arm.ray.OctopusArmRayVectorEnv` over M actors (1 CPU each), each
  actor's server with ``--sim-threads 1``.

All cells exist for the whole run and only one steps at a time, so the machine's cores are the
measured cell's; Ray is given a logical CPU for every actor of every cell.

Every cell is measured ``--rounds`` times, interleaved (round 1 of every cell, then round 2,
...), so that a change of the machine's load hits every cell alike; each reports its best and
median round, env-steps/s = N x steps/s.  Prints the CPU model and the load average before and
after.

    OCTOPUS_BIN=$PWD/target/release/octopus .venv/bin/python scripts/bench_ray.py
    .venv/bin/python scripts/bench_ray.py --counts 8,64 --rounds 5 --seconds 2
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from typing import Any, Dict, List

import numpy as np

from octopus_arm import spawn_server
from octopus_arm.vector import OctopusArmVectorEnv

from bench_machine import cpu_model, loadavg  # scripts/bench_machine.py, beside this script


def rate(env: Any, n: int, seconds: float, actions: np.ndarray) -> float:
    """Env-steps/s of ``env.step`` for about ``seconds`` (autoreset on, every step counted)."""
    steps = 0
    start = time.perf_counter()
    while True:
        env.step(actions)
        steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return n * steps / elapsed


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="food")
    p.add_argument("--counts", default="8,64", help="environments per vector env, comma-separated")
    p.add_argument("--actors", default="1,2", help="Ray actor counts, comma-separated")
    p.add_argument("--threads", default="1,2", help="--sim-threads of the local server, comma-separated")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--bin", default=None, help="the octopus binary (default: $OCTOPUS_BIN, ...)")
    args = p.parse_args()

    import ray

    from octopus_arm.ray import OctopusArmRayVectorEnv

    counts = [int(x) for x in args.counts.split(",")]
    actor_counts = [int(x) for x in args.actors.split(",")]
    threads = [int(x) for x in args.threads.split(",")]
    print(f"CPU: {cpu_model()}; load average at start: {loadavg()}", flush=True)
    # Every cell's actors live for the whole run (one cell steps at a time), so Ray is told
    # of enough logical CPUs for all of them; each actor still reserves one.
    logical = sum(m for n in counts for m in actor_counts if m <= n)
    ray.init(num_cpus=logical, include_dashboard=False, address="local",
             log_to_driver=False, _node_ip_address="127.0.0.1")
    servers = {t: spawn_server("--log-level", "warn", "--sim-threads", str(t), binary=args.bin) for t in threads}
    cells: Dict[str, Any] = {}
    sizes: Dict[str, int] = {}
    try:
        for n in counts:
            for t, srv in servers.items():
                cells[f"local T={t}, N={n}"] = OctopusArmVectorEnv(n, args.scene, srv.host, srv.port)
                sizes[f"local T={t}, N={n}"] = n
            for m in actor_counts:
                if m > n:
                    continue
                cells[f"ray M={m}, N={n}"] = OctopusArmRayVectorEnv(
                    n, args.scene, num_actors=m, binary=args.bin, server_args=("--sim-threads", "1")
                )
                sizes[f"ray M={m}, N={n}"] = n
        rng = np.random.default_rng(0)
        actions = {}
        for name, env in cells.items():
            env.reset(seed=0)
            actions[name] = rng.random(env.action_space.shape)
            env.step(actions[name])  # warm: first replies, Ray's first task on each actor
        results: Dict[str, List[float]] = {name: [] for name in cells}
        for r in range(args.rounds):
            for name, env in cells.items():
                results[name].append(rate(env, sizes[name], args.seconds, actions[name]))
            print(f"round {r + 1}/{args.rounds} done, load average {loadavg()}", flush=True)
    finally:
        for env in cells.values():
            env.close()
        for srv in servers.values():
            srv.close()
        ray.shutdown()
    print(f"\n{args.rounds} interleaved rounds of {args.seconds} s per cell, scene {args.scene}; "
          f"load average at the end: {loadavg()}")
    print(f"{'cell':<22} {'env-steps/s best':>17} {'median':>10}")
    for name, rates in results.items():
        print(f"{name:<22} {max(rates):>17.0f} {statistics.median(rates):>10.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
