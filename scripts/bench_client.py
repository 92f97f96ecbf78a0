#!/usr/bin/env python3
"""Steps per second of the Python client: one connection, and the batched vector env, with JSON
arrays and with the compact encoding (PROTOCOL.md 4.12), next to the in-process rate and the
Rust client's (``crates/octopus-server/examples/bench_batch.rs``), all in one run.

Starts ``octopus serve --port 0`` through :func:`octopus_arm.spawn_server` (the binary:
``--bin``, ``$OCTOPUS_BIN`` or ``target/release/octopus``), then measures every cell ``--rounds``
times, interleaved (round 1 of every cell, then round 2, ...), so that a change in the
machine's load hits every cell alike; each cell reports its best and median round:

* ``single``: :meth:`Client.step` on one connection (fixed random actions, a reset whenever an
  episode ends, resets not counted), with the client's default spin-wait for replies and
  with ``spin=0`` (it sleeps in ``recv`` for every reply);
* ``vector N``: :class:`~octopus_arm.vector.OctopusArmVectorEnv` ``.step`` over a batch of N
  (env-steps/s = N x steps/s);
* ``rust N``: ``bench_batch`` (if built) on the same server binary, the server's own ceiling;
* ``in-process``: ``octopus bench speed --quick``'s actions/s for the scene (no server at all).

    .venv/bin/python scripts/bench_client.py                       # food, N = 1, 8, 64, 5 rounds
    .venv/bin/python scripts/bench_client.py --profile f64         # cProfile of the f64 step loop
    .venv/bin/python scripts/bench_client.py --min-single 10000    # exit 1 below a floor
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from octopus_arm import Client, spawn_server
from octopus_arm.vector import OctopusArmVectorEnv

from bench_machine import cpu_model, loadavg  # scripts/bench_machine.py, beside this script

REPO = Path(__file__).resolve().parent.parent


def single_cell(host: str, port: int, scene: str, encoding: str, spin: Optional[float] = None) -> Tuple[Callable[[float], float], Callable[[], None]]:
    c = Client(host, port, timeout=120, spin=spin)
    c.hello()
    spec = c.make(scene, encoding=encoding)
    n = spec["action_space"]["shape"][0]
    actions = list(np.random.default_rng(0).uniform(0, 1, size=(256, n)))
    if encoding == "json":
        actions = [a.tolist() for a in actions]
    c.reset(seed=0)

    def run(seconds: float) -> float:
        step, reset = c.step, c.reset
        for i in range(50):  # warm-up
            if any(step(actions[i & 255])[2:4]):
                reset()
        steps, t0 = 0, time.perf_counter()
        deadline = t0 + seconds
        while True:
            for i in range(100):
                _, _, term, trunc, _ = step(actions[i & 255])
                if term or trunc:
                    reset()
            steps += 100
            now = time.perf_counter()
            if now >= deadline:
                return steps / (now - t0)

    return run, c.close


def vector_cell(host: str, port: int, scene: str, n: int, encoding: str) -> Tuple[Callable[[float], float], Callable[[], None]]:
    envs = OctopusArmVectorEnv(n, scene, host, port, encoding=encoding, timeout=120)
    envs.reset(seed=0)
    actions = list(np.random.default_rng(0).uniform(0, 1, size=(16, n, envs.single_action_space.shape[0])))

    def run(seconds: float) -> float:
        step = envs.step
        for i in range(5):
            step(actions[i & 15])
        steps, t0 = 0, time.perf_counter()
        deadline = t0 + seconds
        while True:
            for i in range(10):
                step(actions[i & 15])
            steps += 10
            now = time.perf_counter()
            if now >= deadline:
                return steps * n / (now - t0)

    return run, envs.close


def in_process_rate(binary: str, scene: str) -> Optional[float]:
    """``octopus bench speed --quick``'s actions/s for ``scene`` (``None`` if unavailable)."""
    out_dir = Path(os.environ.get("TMPDIR", "/tmp")) / "octopus-bench-client"
    try:
        out = subprocess.run(
            [binary, "bench", "speed", "--quick", "--out", str(out_dir)],
            capture_output=True, text=True, timeout=600,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    for line in out.stdout.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] == scene and len(cells) > 2:
            try:
                return float(cells[2])
            except ValueError:
                return None
    return None


def rust_rates(example: Path, binary: str, counts: List[int], seconds: float, rounds: int, encoding: str) -> Dict[int, float]:
    if not example.is_file():
        return {}
    cmd = [str(example), "--bin", binary, "--threads", str(os.cpu_count() or 1), "--counts", ",".join(map(str, counts)),
           "--seconds", str(seconds), "--rounds", str(rounds), "--encoding", encoding]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    except (OSError, subprocess.TimeoutExpired):
        return {}
    rates = {}
    for line in out.stdout.splitlines():
        m = re.match(r"\|\s*(\d+)\s*\|\s*(\d+)", line)
        if m:
            rates[int(m.group(1))] = float(m.group(2))
    return rates


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=os.environ.get("OCTOPUS_BIN", str(REPO / "target/release/octopus")))
    ap.add_argument("--rust", type=Path, default=REPO / "target/release/examples/bench_batch",
                    help="the bench_batch example binary (skipped if missing)")
    ap.add_argument("--scene", default="food")
    ap.add_argument("--counts", default="1,8,64")
    ap.add_argument("--encodings", default="json,f64")
    ap.add_argument("--seconds", type=float, default=1.0, help="per cell and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-in-process", action="store_true")
    ap.add_argument("--profile", metavar="ENCODING", help="print a cProfile of the single-connection loop and exit")
    ap.add_argument("--min-single", type=float, default=0.0, help="exit 1 if the best f64 single rate is below")
    args = ap.parse_args()
    counts = [int(x) for x in args.counts.split(",")]
    encodings = args.encodings.split(",")

    load_before = loadavg()
    with spawn_server("--log-level", "warn", binary=args.bin) as srv:
        if args.profile:
            import cProfile
            import pstats

            run, close = single_cell(srv.host, srv.port, args.scene, args.profile)
            prof = cProfile.Profile()
            prof.enable()
            rate = run(args.seconds * 3)
            prof.disable()
            close()
            pstats.Stats(prof).sort_stats("tottime").print_stats(12)
            print(f"{rate:.0f} steps/s under the profiler")
            return 0
        cells: Dict[Tuple[str, int, str], Tuple[Callable[[float], float], Callable[[], None]]] = {}
        for enc in encodings:
            cells[("single", 1, enc)] = single_cell(srv.host, srv.port, args.scene, enc)
            cells[("single-nospin", 1, enc)] = single_cell(srv.host, srv.port, args.scene, enc, spin=0.0)
            for n in counts:
                cells[("vector", n, enc)] = vector_cell(srv.host, srv.port, args.scene, n, enc)
        rates: Dict[Tuple[str, int, str], List[float]] = {k: [] for k in cells}
        for r in range(args.rounds):
            for key, (run, _) in cells.items():
                rates[key].append(run(args.seconds))
            print(f"round {r + 1}/{args.rounds} done (load {loadavg()})", file=sys.stderr)
        for _, close in cells.values():
            close()
    rust = {enc: rust_rates(args.rust, args.bin, counts, args.seconds, args.rounds, enc) for enc in encodings}
    in_proc = None if args.no_in_process else in_process_rate(args.bin, args.scene)
    load_after = loadavg()

    print(f"command: {shlex.join([sys.executable, *sys.argv])}")
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average {load_before} before, {load_after} after")
    print(f"scene {args.scene}; {args.rounds} interleaved rounds of {args.seconds} s per cell; best (median)")
    print()
    head = " | ".join(f"{e}" for e in encodings)
    print(f"| client | {head} |" + (" rust client (json / f64) |" if any(rust.values()) else ""))
    print("|---|" + "---|" * len(encodings) + ("---|" if any(rust.values()) else ""))

    def cell(key: Tuple[str, int, str]) -> str:
        v = rates[key]
        return f"{max(v):.0f} ({statistics.median(v):.0f})"

    print("| one connection, steps/s | " + " | ".join(cell(("single", 1, e)) for e in encodings) + " |" +
          (" |" if any(rust.values()) else ""))
    print("| one connection, `spin=0`, steps/s | " + " | ".join(cell(("single-nospin", 1, e)) for e in encodings)
          + " |" + (" |" if any(rust.values()) else ""))
    for n in counts:
        rr = " / ".join(f"{rust[e][n]:.0f}" if n in rust.get(e, {}) else "-" for e in encodings)
        print(f"| vector env N = {n}, env-steps/s | " + " | ".join(cell(("vector", n, e)) for e in encodings) + " |" +
              (f" {rr} |" if any(rust.values()) else ""))
    if in_proc:
        print(f"\nin-process (`octopus bench speed --quick`, one thread): {in_proc:.0f} actions/s")
    best_single = max(rates.get(("single", 1, "f64"), [0.0]))
    if best_single < args.min_single:
        print(f"single-connection f64 rate {best_single:.0f} is below {args.min_single:.0f}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
