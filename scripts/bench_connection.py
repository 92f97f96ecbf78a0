#!/usr/bin/env python3
"""Steps per second on one connection, JSON arrays, for server binaries and clients side by side:
the before/after figure of BENCHMARKS.md "One connection".

Each ``--case NAME=BINARY,PYTHON[,SERVER ARGS...]`` is a server binary and the Python whose
installed ``octopus_arm`` drives it (a virtual environment with another checkout's client
installed compares with an older client too). Every round runs every case and mode once, in a
fresh process of that Python with its own server (``BINARY serve --port P`` plus the extra
arguments), so a change in the machine's load hits every case alike; each cell reports its best
and median round, and its best as a ratio to the first case's.

Modes (all on the ``food`` scene unless ``--scene``; fixed random actions; a reset whenever an
episode ends, resets not counted):

* ``single``: ``Client.step`` with JSON arrays, one request at a time, the way an agent steps.
* ``single-stdlib``: the same with the standard library's ``json`` forced (no orjson).
* ``single-f64``: ``Client.step`` with the compact encoding (PROTOCOL.md 4.12), where the case's
  server and client have it (``-`` otherwise).
* ``pipelined``: 64 step lines written at once, then their 64 replies read (an open-loop action
  sequence), on a raw socket: the server's own rate with the client out of the way, but for
  the time the server waits while the client reads a burst's replies and writes the next.
* ``pipelined-2``: the same with two bursts in flight: the next 64 lines are written before the
  previous burst's replies are read, so the server always has requests queued (the steps sent
  after an episode's end are refused as ``episode_over`` and not counted).

    .venv/bin/python scripts/bench_connection.py --case now=target/release/octopus,.venv/bin/python
    git worktree add /tmp/base fe53635 && (cd /tmp/base && cargo build --release -p octopus-cli)
    python3 -m venv /tmp/base-venv && /tmp/base-venv/bin/pip install -e /tmp/base/clients/python
    .venv/bin/python scripts/bench_connection.py --rounds 7 \\
        --case before=/tmp/base/target/release/octopus,/tmp/base-venv/bin/python \\
        --case now=target/release/octopus,.venv/bin/python \\
        --case now-no-reply-spin=target/release/octopus,.venv/bin/python,--reply-spin-us,0
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import shlex
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Tuple

from bench_machine import cpu_model, loadavg  # scripts/bench_machine.py, beside this script

REPO = Path(__file__).resolve().parent.parent
MODES = ("single", "single-stdlib", "single-f64", "pipelined", "pipelined-2")
PIPELINE = 64


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(binary: str, extra: List[str]) -> Tuple[subprocess.Popen, int]:
    port = free_port()
    proc = subprocess.Popen(
        [binary, "serve", "--port", str(port), *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=5).close()
            return proc, port
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise SystemExit(f"{binary} did not start listening on port {port}")
            time.sleep(0.05)


def measure_single(port: int, scene: str, seconds: float, stdlib: bool, encoding: str = "json") -> float:
    import octopus_arm.client as client_module
    from octopus_arm import Client

    if stdlib and getattr(client_module, "_orjson", None) is not None:
        client_module._orjson = None
        client_module._decode = json.loads
    c = Client("127.0.0.1", port, timeout=120)
    c.hello()
    if hasattr(c, "supports") and c.supports("encoding"):
        spec = c.make(scene, encoding=encoding)
    elif encoding == "json":  # a server or client from before the compact encoding
        spec = c.make(scene)
    else:
        return math.nan
    spec = spec.get("spec", spec) if isinstance(spec, dict) else spec
    n = math.prod(spec["action_space"]["shape"])
    rng = random.Random(0)
    actions = [[rng.random() for _ in range(n)] for _ in range(256)]
    if encoding != "json":
        import numpy as np

        actions = [np.array(a) for a in actions]
    c.reset(seed=0)
    for i in range(50):  # warm-up
        if any(c.step(actions[i & 255])[2:4]):
            c.reset()
    steps, t0 = 0, time.perf_counter()
    while True:
        for i in range(100):
            _, _, term, trunc, _ = c.step(actions[i & 255])
            if term or trunc:
                c.reset()
        steps += 100
        now = time.perf_counter()
        if now - t0 >= seconds:
            c.close()
            return steps / (now - t0)


def measure_pipelined(port: int, scene: str, seconds: float, in_flight: int = 1) -> float:
    try:  # the replies' parsing is the client's share: as little of it as can be had
        from orjson import loads
    except ImportError:
        loads = json.loads
    sock = socket.create_connection(("127.0.0.1", port), timeout=120)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    reader = sock.makefile("rb")

    def request(obj: dict) -> dict:
        sock.sendall((json.dumps(obj) + "\n").encode())
        reply = json.loads(reader.readline())
        if "error" in reply:
            raise SystemExit(f"{obj['type']} failed: {reply['error']}")
        return reply["data"]

    made = request({"id": 1, "type": "make", "data": {"scene": scene}})
    spec = made.get("spec", made)
    n = math.prod(spec["action_space"]["shape"])
    request({"id": 2, "type": "reset", "data": {"seed": 0}})
    rng = random.Random(0)
    lines = [
        (json.dumps({"id": 3, "type": "step", "data": {"action": [rng.random() for _ in range(n)]}}) + "\n").encode()
        for _ in range(PIPELINE)
    ]
    burst = b"".join(lines)

    def replies() -> Tuple[int, bool]:
        """Reads one burst's replies: the steps served, and whether an episode ended."""
        served, over = 0, False
        for _ in range(PIPELINE):
            reply = loads(reader.readline())
            data = reply.get("data")
            if reply.get("type") == "step" and data is not None:
                served += 1
                over = over or data["terminated"] or data["truncated"]
            else:  # episode_over for the steps after an episode's end
                over = True
        return served, over

    steps, t0 = 0, time.perf_counter()
    # NOTE: a burst is about 46 kB of requests; the one written before reading fits in the
    # server's receive buffer (128 kB by default) even while the server waits for us to read
    # its replies, so writing it first cannot deadlock.
    for _ in range(in_flight - 1):
        sock.sendall(burst)
    while True:
        sock.sendall(burst)
        served, over = replies()
        steps += served
        if over:
            for _ in range(in_flight - 1):  # the bursts sent after the end, refused
                steps += replies()[0]
            request({"id": 2, "type": "reset", "data": {"seed": steps}})
            for _ in range(in_flight - 1):
                sock.sendall(burst)
        now = time.perf_counter()
        if now - t0 >= seconds:
            sock.close()
            return steps / (now - t0)


def worker(args: argparse.Namespace) -> int:
    """One measurement in this process: `--worker BINARY MODE` (internal)."""
    binary, mode = args.worker
    proc, port = start_server(binary, args.server_arg)
    try:
        if mode.startswith("pipelined"):
            rate = measure_pipelined(port, args.scene, args.seconds, 2 if mode == "pipelined-2" else 1)
        elif mode == "single-f64":
            rate = measure_single(port, args.scene, args.seconds, stdlib=False, encoding="f64")
        else:
            rate = measure_single(port, args.scene, args.seconds, stdlib=mode == "single-stdlib")
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    print(f"{rate:.1f}" if not math.isnan(rate) else "nan")
    return 0


def parse_case(text: str) -> Tuple[str, str, str, List[str]]:
    name, sep, rest = text.partition("=")
    parts = rest.split(",")
    if not sep or len(parts) < 2 or not name:
        raise argparse.ArgumentTypeError(f"--case NAME=BINARY,PYTHON[,ARGS...], got {text!r}")
    return name, parts[0], parts[1], parts[2:]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", type=parse_case, action="append", default=[],
                    help="NAME=BINARY,PYTHON[,SERVER ARGS...] (repeatable; the first is the reference)")
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--scene", default="food")
    ap.add_argument("--seconds", type=float, default=2.0, help="per cell and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--server-arg", action="append", default=[], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    cases = args.case or [("now", str(REPO / "target/release/octopus"), sys.executable, [])]
    modes = args.modes.split(",")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        ap.error(f"unknown mode(s) {unknown}; known: {', '.join(MODES)}")

    load_before = loadavg()
    rates: Dict[Tuple[str, str], List[float]] = {(c[0], m): [] for c in cases for m in modes}
    for r in range(args.rounds):
        for name, binary, python, extra in cases:
            for mode in modes:
                cmd = [python, __file__, "--worker", binary, mode,
                       "--scene", args.scene, "--seconds", str(args.seconds)]
                cmd += [f"--server-arg={a}" for a in extra]
                out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
                if out.returncode != 0:
                    print(out.stderr, file=sys.stderr)
                    raise SystemExit(f"case {name}, mode {mode} failed")
                rates[(name, mode)].append(float(out.stdout.split()[-1]))
        print(f"round {r + 1}/{args.rounds} done (load {loadavg()})", file=sys.stderr)

    print(f"command: {shlex.join([sys.executable, *sys.argv])}")
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average {load_before} before, {loadavg()} after")
    print(f"scene {args.scene}; {args.rounds} interleaved rounds of {args.seconds} s per cell; "
          f"steps/s, best (median) [best / {cases[0][0]}'s best]")
    print()
    print("| case | " + " | ".join(modes) + " |")
    print("|---|" + "---|" * len(modes))
    first = cases[0][0]
    for name, *_ in cases:
        cells = []
        for mode in modes:
            v = rates[(name, mode)]
            if any(math.isnan(x) for x in v):
                cells.append("-")
                continue
            ref = max(rates[(first, mode)])
            ratio = f" [{max(v) / ref:.2f}]" if not math.isnan(ref) else ""
            cells.append(f"{max(v):.0f} ({statistics.median(v):.0f}){ratio}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
