#!/usr/bin/env python3
"""Steps per second of the Python client on one connection.

Starts ``target/release/octopus serve --port 0`` (or ``$OCTOPUS_BIN``, or ``--bin``) unless
``--port`` is given, makes the default scene (or ``--scene``), and steps it for ``--steps``
actions (resetting whenever an episode ends), then prints steps/s.

    .venv/bin/python scripts/bench_client.py                 # start a server, 20000 steps
    .venv/bin/python scripts/bench_client.py --port 7350     # use a running server
    .venv/bin/python scripts/bench_client.py --profile       # cProfile of the client loop
    .venv/bin/python scripts/bench_client.py --baseline      # also a bare-socket loop, for comparison
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shlex
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import List, Optional, Tuple

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "clients" / "python"))

from octopus_arm import Client  # noqa: E402


def start_server(binary: Path, scene: Optional[str]) -> Tuple[subprocess.Popen, str, int]:
    if not binary.is_file():
        sys.exit(
            f"bench_client: no server binary at {binary}; build it with "
            "`cargo build --release -p octopus-cli` or pass --bin/--port"
        )
    args = [str(binary), "serve", "--port", "0", "--log-level", "warn"]
    if scene:
        args += ["--scene", scene]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    assert proc.stdout is not None
    line = proc.stdout.readline().decode()
    m = re.search(r"listening on (\S+):(\d+)", line)
    if not m:
        proc.kill()
        sys.exit(f"bench_client: unexpected first line from the server: {line!r}")
    return proc, m.group(1).strip("[]"), int(m.group(2))


def plan(n_act: int, count: int, seed: int) -> List[List[float]]:
    rng = random.Random(seed)
    return [[rng.random() for _ in range(n_act)] for _ in range(count)]


def bench_client(host: str, port: int, scene: Optional[str], steps: int, warmup: int, seed: int) -> Tuple[float, dict]:
    with Client(host, port, timeout=60) as c:
        c.hello()
        spec = c.make(scene)
        n_act = spec["action_space"]["shape"][0]
        actions = plan(n_act, 256, seed)
        c.reset(seed=seed)
        step = c.step
        reset = c.reset
        for i in range(warmup):
            if any(step(actions[i & 255])[2:4]):
                reset()
        t0 = time.perf_counter()
        for i in range(steps):
            _, _, terminated, truncated, _ = step(actions[i & 255])
            if terminated or truncated:
                reset()
        elapsed = time.perf_counter() - t0
    return steps / elapsed, spec


def bench_baseline(host: str, port: int, scene: Optional[str], steps: int, seed: int) -> float:
    """A minimal hand-written loop on a bare socket: the floor for any Python client."""
    sock = socket.create_connection((host, port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    f = sock.makefile("rb")
    make = {"type": "make", "data": {"scene": scene} if scene else {}}
    sock.sendall(json.dumps(make).encode() + b"\n")
    n_act = json.loads(f.readline())["data"]["spec"]["action_space"]["shape"][0]
    sock.sendall(b'{"type":"reset","data":{"seed":%d}}\n' % seed)
    f.readline()
    lines = [
        ('{"type":"step","data":{"action":' + json.dumps(a, separators=(",", ":")) + "}}\n").encode()
        for a in plan(n_act, 256, seed)
    ]
    t0 = time.perf_counter()
    for i in range(steps):
        sock.sendall(lines[i & 255])
        d = json.loads(f.readline())["data"]
        if d["terminated"] or d["truncated"]:
            sock.sendall(b'{"type":"reset"}\n')
            f.readline()
    elapsed = time.perf_counter() - t0
    sock.sendall(b'{"type":"close"}\n')
    f.readline()
    sock.close()
    return steps / elapsed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, help="use a running server instead of starting one")
    ap.add_argument("--bin", type=Path, default=Path(os.environ.get("OCTOPUS_BIN", REPO / "target/release/octopus")))
    ap.add_argument("--scene", help="scene to make (default: the server's default scene)")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="runs; the best is reported")
    ap.add_argument("--baseline", action="store_true", help="also time a bare-socket loop")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of one client run")
    ap.add_argument("--min", type=float, default=0.0, help="exit 1 if steps/s is below this")
    args = ap.parse_args()

    proc = None
    host, port = args.host, args.port
    if port is None:
        proc, host, port = start_server(args.bin, args.scene)
    try:
        if args.profile:
            import cProfile
            import pstats

            prof = cProfile.Profile()
            prof.enable()
            bench_client(host, port, args.scene, args.steps, 0, args.seed)
            prof.disable()
            pstats.Stats(prof).sort_stats("tottime").print_stats(15)
        runs = [bench_client(host, port, args.scene, args.steps, args.warmup, args.seed) for _ in range(args.repeat)]
        best = max(r[0] for r in runs)
        spec = runs[0][1]
        print(f"command: {shlex.join([sys.executable, *sys.argv])}")
        print(f"server: {host}:{port} ({'started by the bench' if proc else 'external'}), scene {spec['scene']!r}, "
              f"{spec['action_space']['shape'][0]} actions, {spec['observation_space']['shape'][0]} observations")
        print(f"runs: {', '.join(f'{r[0]:.0f}' for r in runs)} steps/s ({args.steps} steps each)")
        print(f"client: {best:.0f} steps/s ({1e6 / best:.1f} us/step, best of {args.repeat})")
        if args.baseline:
            base = max(bench_baseline(host, port, args.scene, args.steps, args.seed) for _ in range(args.repeat))
            print(f"bare-socket baseline: {base:.0f} steps/s ({1e6 / base:.1f} us/step)")
        if best < args.min:
            print(f"below the required {args.min:.0f} steps/s", file=sys.stderr)
            return 1
        return 0
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()


if __name__ == "__main__":
    sys.exit(main())
