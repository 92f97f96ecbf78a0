#!/usr/bin/env python3
"""Environment steps per second of the Python ``OctopusArmVectorEnv`` (one connection, one batch).

Starts ``target/release/octopus serve --port 0 --sim-threads T`` (or ``$OCTOPUS_BIN``, or
``--bin``; through :func:`octopus_arm.spawn_server`) for each ``--threads`` value and measures,
for each ``--counts`` N and ``--encoding``, Gymnasium's own
``gymnasium.utils.performance.benchmark_vector_step`` (random actions from the action space,
autoreset steps not counted) on the food scene. Prints a Markdown table. This includes the
Python side (JSON encoding and decoding, numpy conversions); ``cargo run --release -p
octopus-server --example bench_batch`` measures the server alone.

    .venv/bin/python scripts/bench_batch.py --threads 1,2 --counts 1,8,64 --seconds 5
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import List

from gymnasium.utils.performance import benchmark_vector_step

from octopus_arm import spawn_server
from octopus_arm.vector import OctopusArmVectorEnv

REPO = Path(__file__).resolve().parent.parent


def ints(text: str) -> List[int]:
    return [int(x) for x in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_bin = os.environ.get("OCTOPUS_BIN", str(REPO / "target" / "release" / "octopus"))
    ap.add_argument("--bin", type=Path, default=Path(default_bin))
    ap.add_argument("--threads", type=ints, default=[1, 2])
    ap.add_argument("--counts", type=ints, default=[1, 8, 64])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--scene", default="food")
    ap.add_argument("--encoding", default="auto", help="json, f64, f32 or auto (f64 when offered)")
    args = ap.parse_args()

    rates = {}
    for threads in args.threads:
        with spawn_server("--log-level", "warn", "--sim-threads", str(threads), binary=args.bin) as srv:
            for n in args.counts:
                envs = OctopusArmVectorEnv(n, args.scene, srv.host, srv.port, timeout=120, encoding=args.encoding)
                try:
                    rate = benchmark_vector_step(envs, target_duration=args.seconds, seed=0)
                finally:
                    envs.close()
                rates[threads, n] = rate
                print(f"threads {threads}, N {n}: {rate:.0f} env-steps/s", file=sys.stderr)
    heads = " | ".join(f"{t} thread{'s' if t > 1 else ''}" for t in args.threads)
    print(f"| N | {heads} |" + (" ratio |" if len(args.threads) > 1 else ""))
    print("|---|" + "---|" * len(args.threads) + ("---|" if len(args.threads) > 1 else ""))
    for n in args.counts:
        cells = " | ".join(f"{rates[t, n]:.0f}" for t in args.threads)
        ratio = f" {rates[args.threads[-1], n] / rates[args.threads[0], n]:.2f} |" if len(args.threads) > 1 else ""
        print(f"| {n} | {cells} |{ratio}")


if __name__ == "__main__":
    main()
