#!/usr/bin/env python3
"""Load, soak, connection-limit and slow-reader checks against a real `octopus serve`.

Starts the server itself (``--bin``, default ``target/release/octopus``) on a free loopback
port, runs the chosen mode, stops the server and exits non-zero if anything failed. Every mode
is bounded in time and stops by itself. Standard library only (asyncio), so hundreds of
sockets cost little, plus the ``octopus_arm`` client's ``spawn_server`` to start the server.

Modes:

  steps        N clients (``--clients``) each make a scene, reset and step for ``--duration``
               seconds; reports steps/s, latency percentiles, errors, and the server's RSS
               (VmRSS in /proc/PID/status) and thread count at start, middle and end. Fails on
               any error reply or lost connection, or if RSS grows from the warm point (all
               sessions made, 10 % of the run stepped) to the end by more than
               ``--rss-tolerance`` percent plus ``--rss-slack-mib``.
  soak         ``steps`` with 50 clients for 600 s unless told otherwise.
  busy         a server with ``--limit`` L sessions: L connections are served, ``--extra`` k
               more each get exactly one unsolicited ``busy`` line and are closed; then a
               freed slot is usable again.
  slow-reader  one client pipelines ``get_state`` requests and never reads; the server's RSS
               must stay within ``--slow-rss-mib`` of its start, the client must be dropped by
               the write timeout (the server's ``--idle-timeout``), and clients stepping
               meanwhile must see no error.
  hostile      ``--honest`` clients (default 2) step the ``food`` scene alone for ``--duration``
               seconds, then again while ``--hostile`` clients (default 8, scripts/hostile.py:
               the largest batches and steps the limits admit, clients that leave mid-step,
               that never read, that ask for too much memory, that reset in a loop) run in a
               process of their own. Reports the honest step latency p99 alone and under
               attack and their ratio (fails over ``--max-ratio``, default 3), the server's
               RSS peak against its ``--max-memory`` (fails over it), and checks every honest
               episode's recording (one line per step, none lost). The server runs with
               ``--worker-priority idle`` (``--worker-priority low`` for the default's figure).
  ci           busy, then slow-reader, then steps with 50 clients for 15 s: about 30 s.

Examples:

  scripts/load.py --mode steps --clients 500 --duration 60
  scripts/load.py --mode soak
  scripts/load.py --mode ci --bin target/debug/octopus
  scripts/load.py --mode hostile --duration 30
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from octopus_arm import LocalServer, ServerStartError

REPO = Path(__file__).resolve().parent.parent
MIB = 1024 * 1024


# --------------------------------------------------------------------------- the server


class Server(LocalServer):
    """``octopus serve --port 0`` as a subprocess (:func:`octopus_arm.spawn_server`), with its
    /proc figures."""

    def __init__(self, binary: str, *flags: str) -> None:
        self.log_file = open(os.devnull, "wb") if os.environ.get("LOAD_QUIET_SERVER") else sys.stderr.buffer
        try:
            level = os.environ.get("LOAD_LOG_LEVEL", "error")
            super().__init__("--log-level", level, *flags, binary=binary, stderr=self.log_file)
        except ServerStartError as exc:
            raise SystemExit(f"server did not start: {exc}") from exc

    def status(self) -> Tuple[float, int]:
        """(VmRSS in MiB, thread count) of the server process."""
        rss, threads = 0.0, 0
        with open(f"/proc/{self.proc.pid}/status") as f:
            for row in f:
                if row.startswith("VmRSS:"):
                    rss = int(row.split()[1]) / 1024
                elif row.startswith("Threads:"):
                    threads = int(row.split()[1])
        return rss, threads

    def stop(self) -> int:  # type: ignore[override]
        code = super().stop(timeout=20)
        if self.log_file is not sys.stderr.buffer:
            self.log_file.close()
        return code  # type: ignore[return-value]


# --------------------------------------------------------------------------- one client


class ProtocolError(Exception):
    pass


class Conn:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    @classmethod
    async def open(cls, host: str, port: int) -> "Conn":
        reader, writer = await asyncio.open_connection(host, port, limit=16 * MIB)
        return cls(reader, writer)

    async def request(self, obj: dict) -> dict:
        self.writer.write(json.dumps(obj, separators=(",", ":")).encode() + b"\n")
        await self.writer.drain()
        raw = await self.reader.readline()
        if not raw:
            raise ProtocolError("connection closed by the server")
        return json.loads(raw)

    async def ok(self, obj: dict) -> dict:
        reply = await self.request(obj)
        if "error" in reply:
            raise ProtocolError(f"{obj.get('type')}: {reply['error']}")
        return reply["data"]

    def close(self) -> None:
        self.writer.close()


@dataclass
class Stats:
    steps: int = 0
    errors: List[str] = field(default_factory=list)
    latencies: List[float] = field(default_factory=list)


async def stepper(i: int, srv: Server, scene: str, stop_at: List[float], ready: asyncio.Event, started: List[int], stats: Stats) -> None:
    """make, reset and step until ``stop_at[0]``; every error is recorded, none is fatal to others."""
    conn: Optional[Conn] = None
    try:
        conn = await Conn.open(srv.host, srv.port)
        spec = (await conn.ok({"type": "make", "data": {"scene": scene}}))["spec"]
        n = spec["action_space"]["shape"][0]
        await conn.ok({"type": "reset", "data": {"seed": i}})
        started[0] += 1
        await ready.wait()
        k = 0
        while time.monotonic() < stop_at[0]:
            # A changing action so the sessions do different work.
            a = [((i + k + j) % 11) / 10 for j in range(n)]
            t0 = time.perf_counter()
            data = await conn.ok({"type": "step", "data": {"action": a}})
            stats.latencies.append(time.perf_counter() - t0)
            stats.steps += 1
            k += 1
            if data["terminated"] or data["truncated"]:
                await conn.ok({"type": "reset"})
    except Exception as e:  # noqa: BLE001 - every failure is counted and reported
        stats.errors.append(f"client {i}: {type(e).__name__}: {e}")
        started[0] += 1
    finally:
        if conn:
            conn.close()


def percentile(xs: List[float], p: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, int(p / 100 * len(s)))]


# --------------------------------------------------------------------------- modes


async def run_steps(binary: str, clients: int, duration: float, scene: str, tol_pct: float, slack_mib: float) -> bool:
    srv = Server(binary, "--max-connections", str(clients + 16), "--idle-timeout", "60")
    try:
        idle_rss, idle_threads = srv.status()
        stats = Stats()
        ready = asyncio.Event()
        started = [0]
        stop_at = [float("inf")]
        tasks = [asyncio.create_task(stepper(i, srv, scene, stop_at, ready, started, stats)) for i in range(clients)]
        t_ramp = time.monotonic()
        while started[0] < clients:
            if time.monotonic() - t_ramp > 120:
                stats.errors.append(f"only {started[0]} of {clients} sessions started in 120 s")
                break
            await asyncio.sleep(0.05)
        ramp_s = time.monotonic() - t_ramp
        ramp_rss, ramp_threads = srv.status()
        t0 = time.monotonic()
        stop_at[0] = t0 + duration
        ready.set()
        samples: List[Tuple[float, float, int]] = []
        # Sample once a second, the last one half a second before the end, while every
        # client is still stepping.
        while any(not t.done() for t in tasks):
            left = stop_at[0] - time.monotonic()
            if left < 0.5:
                break
            await asyncio.sleep(min(1.0, left - 0.5))
            rss, threads = srv.status()
            samples.append((time.monotonic() - t0, rss, threads))
        await asyncio.sleep(max(0.0, stop_at[0] - time.monotonic()))
        elapsed = time.monotonic() - t0
        # "end" is the last sample under load; "after" once every client has closed.
        end_rss, end_threads = (samples[-1][1], samples[-1][2]) if samples else srv.status()
        await asyncio.gather(*tasks)
        await asyncio.sleep(0.5)
        after_rss, after_threads = srv.status()
        warm = next((s for s in samples if s[0] >= duration * 0.1), samples[0] if samples else (0, ramp_rss, ramp_threads))
        mid = min(samples, key=lambda s: abs(s[0] - duration / 2)) if samples else warm
        limit = warm[1] * (1 + tol_pct / 100) + slack_mib
        peak = max((s[1] for s in samples), default=end_rss)
        lat = stats.latencies
        print(f"steps: {clients} clients, scene {scene}, {elapsed:.0f} s (ramp-up {ramp_s:.1f} s)")
        print(f"  steps {stats.steps}, {stats.steps / elapsed:.0f} steps/s; errors {len(stats.errors)}")
        print(
            "  latency ms: p50 %.2f  p90 %.2f  p99 %.2f  max %.2f"
            % tuple(1000 * x for x in (percentile(lat, 50), percentile(lat, 90), percentile(lat, 99), max(lat, default=float("nan"))))
        )
        print(f"  server RSS MiB: idle {idle_rss:.1f}; sessions made {ramp_rss:.1f}; warm (t={warm[0]:.0f} s) {warm[1]:.1f}; "
              f"middle (t={mid[0]:.0f} s) {mid[1]:.1f}; end {end_rss:.1f}; peak {peak:.1f}; limit {limit:.1f}; "
              f"after the clients left {after_rss:.1f}")
        print(f"  server threads: idle {idle_threads}; sessions made {ramp_threads}; middle {mid[2]}; end {end_threads}; "
              f"after the clients left {after_threads}")
        for e in stats.errors[:10]:
            print("  error:", e)
        good = not stats.errors and stats.steps > 0 and end_rss <= limit
        if end_rss > limit:
            print(f"  FAIL: RSS grew from {warm[1]:.1f} to {end_rss:.1f} MiB (tolerance {tol_pct}% + {slack_mib} MiB)")
        return good
    finally:
        srv.stop()


async def run_busy(binary: str, limit: int, extra: int) -> bool:
    srv = Server(binary, "--max-connections", str(limit))
    conns: List[Conn] = []
    try:
        for _ in range(limit):
            c = await Conn.open(srv.host, srv.port)
            await c.ok({"type": "hello", "data": {"protocol": 1}})
            conns.append(c)
        busy, other = 0, []
        for _ in range(extra):
            c = await Conn.open(srv.host, srv.port)
            line = await asyncio.wait_for(c.reader.readline(), 10)
            reply = json.loads(line) if line else {}
            if reply.get("error", {}).get("code") == "busy" and "id" not in reply:
                busy += 1
            else:
                other.append(reply)
            eof = await asyncio.wait_for(c.reader.read(), 10)
            if eof:
                other.append({"unexpected": eof[:100].decode(errors="replace")})
            c.close()
        # The served sessions still work, and a freed slot is usable again.
        for c in conns:
            await c.ok({"type": "hello", "data": {"protocol": 1}})
        conns.pop().close()
        reopened = False
        for _ in range(100):
            c = await Conn.open(srv.host, srv.port)
            reply = await c.request({"type": "hello", "data": {"protocol": 1}})
            c.close()
            if "error" not in reply:
                reopened = True
                break
            await asyncio.sleep(0.05)
        print(f"busy: limit {limit}, {limit + extra} connections: {busy} busy (expected {extra}); freed slot reusable: {reopened}")
        for o in other:
            print("  unexpected:", o)
        return busy == extra and not other and reopened
    finally:
        for c in conns:
            c.close()
        srv.stop()


async def run_slow_reader(binary: str, duration: float, write_timeout: int, rss_mib: float) -> bool:
    srv = Server(binary, "--write-timeout", str(write_timeout), "--max-connections", "16")
    try:
        start_rss, _ = srv.status()
        stats = Stats()
        ready = asyncio.Event()
        ready.set()
        started = [0]
        stop_at = [time.monotonic() + duration]
        steppers = [asyncio.create_task(stepper(i, srv, "food", stop_at, ready, started, stats)) for i in range(4)]
        slow = await Conn.open(srv.host, srv.port)
        await slow.ok({"type": "make", "data": {"scene": "arm-200"}})
        sock = slow.writer.get_extra_info("socket")
        # Keep our own receive buffer small, so the server's replies back up quickly.
        import socket as _socket

        sock.setsockopt(_socket.SOL_SOCKET, _socket.SO_RCVBUF, 4096)
        chunk = b'{"type":"get_state"}\n' * 512
        sent, peak = 0, start_rss
        t0 = time.monotonic()
        dropped_after: Optional[float] = None
        while time.monotonic() - t0 < duration:
            # Only top up our own send buffer when the kernel took the last chunk, so it is
            # the server, not this process, that would have to buffer without bound.
            if slow.writer.transport.get_write_buffer_size() < MIB:
                slow.writer.write(chunk)
            try:
                await asyncio.wait_for(slow.writer.drain(), 0.5)
                sent += len(chunk)
            except asyncio.TimeoutError:
                pass
            except (ConnectionResetError, BrokenPipeError):
                dropped_after = time.monotonic() - t0
                break
            if slow.writer.transport.is_closing():
                dropped_after = time.monotonic() - t0
                break
            peak = max(peak, srv.status()[0])
        slow.close()
        stop_at[0] = 0
        await asyncio.gather(*steppers)
        end_rss, threads = srv.status()
        print(f"slow-reader: write timeout {write_timeout} s; sent {sent / MIB:.1f} MiB of requests, never read")
        print(f"  dropped by the server after {dropped_after if dropped_after is None else round(dropped_after, 1)} s; "
              f"server RSS MiB start {start_rss:.1f}, peak {peak:.1f}, end {end_rss:.1f} (bound +{rss_mib}); threads {threads}")
        print(f"  meanwhile 4 clients stepped {stats.steps} times, errors {len(stats.errors)}")
        for e in stats.errors[:10]:
            print("  error:", e)
        return dropped_after is not None and peak - start_rss <= rss_mib and not stats.errors and stats.steps > 0
    finally:
        srv.stop()


async def honest_stepper(i: int, srv: Server, stop_at: List[float], stats: Stats, episodes: List[Tuple[str, int]]) -> None:
    """make ``food``, reset every 100 steps; latencies of every step, every recording and its steps."""
    conn: Optional[Conn] = None
    try:
        conn = await Conn.open(srv.host, srv.port)
        spec = (await conn.ok({"type": "make", "data": {"scene": "food"}}))["spec"]
        n = spec["action_space"]["shape"][0]
        k = 0
        while time.monotonic() < stop_at[0]:
            reset = await conn.ok({"type": "reset", "data": {"seed": 1000 * i + k}})
            if "recording" not in reset:
                stats.errors.append(f"honest {i}: reset not recorded: {reset.get('recording_error')}")
            episode = [reset.get("recording", ""), 0]
            for j in range(100):
                if time.monotonic() >= stop_at[0]:
                    break
                a = [((i + k + j + m) % 11) / 10 for m in range(n)]
                t0 = time.perf_counter()
                data = await conn.ok({"type": "step", "data": {"action": a}})
                stats.latencies.append(time.perf_counter() - t0)
                stats.steps += 1
                episode[1] += 1
                if "recording_error" in data:
                    stats.errors.append(f"honest {i}: {data['recording_error']}")
                if data["terminated"] or data["truncated"]:
                    break
            episodes.append((episode[0], episode[1]))
            k += 1
    except Exception as e:  # noqa: BLE001 - every failure is counted and reported
        stats.errors.append(f"honest {i}: {type(e).__name__}: {e}")
    finally:
        if conn:
            conn.close()


async def honest_phase(srv: Server, clients: int, duration: float, episodes: List[Tuple[str, int]]) -> Tuple[Stats, float]:
    """Honest clients for ``duration`` s; their stats and the server's RSS peak (MiB)."""
    stats = Stats()
    stop_at = [time.monotonic() + duration]
    tasks = [asyncio.create_task(honest_stepper(i, srv, stop_at, stats, episodes)) for i in range(clients)]
    peak = 0.0
    while not all(t.done() for t in tasks):
        peak = max(peak, srv.status()[0])
        await asyncio.sleep(0.2)
    await asyncio.gather(*tasks)
    return stats, peak


async def run_hostile(binary: str, honest: int, hostile: int, duration: float, max_memory_mib: int, max_ratio: float,
                      worker_priority: str = "idle") -> bool:
    """The hostile mix; its recordings (about 0.9 GB a run, the `recorder` kind's share of the
    disk quota included) are deleted afterwards unless ``LOAD_KEEP_RECORDINGS=1``."""
    import shutil
    import tempfile

    record_dir = tempfile.mkdtemp(prefix="octopus-hostile-")
    try:
        return await _run_hostile(record_dir, binary, honest, hostile, duration, max_memory_mib, max_ratio,
                                  worker_priority)
    finally:
        if os.environ.get("LOAD_KEEP_RECORDINGS"):
            print(f"  recordings kept in {record_dir}")
        else:
            shutil.rmtree(record_dir, ignore_errors=True)


async def _run_hostile(record_dir: str, binary: str, honest: int, hostile: int, duration: float, max_memory_mib: int,
                       max_ratio: float, worker_priority: str) -> bool:
    import multiprocessing

    import hostile as hostile_clients  # scripts/hostile.py, beside this script

    srv = Server(
        binary, "--max-memory", f"{max_memory_mib}MiB", "--record-dir", record_dir,
        "--write-timeout", "5", "--max-connections", str(honest + hostile + 16),
        "--worker-priority", worker_priority,
    )
    episodes: List[Tuple[str, int]] = []
    try:
        alone, peak_alone = await honest_phase(srv, honest, duration, episodes)
        ctx = multiprocessing.get_context("spawn")
        ready, out = ctx.Event(), ctx.Queue()
        # The hostile clients run through the honest phase and a margin either side.
        proc = ctx.Process(target=hostile_clients.run, args=(srv.host, srv.port, hostile, duration + 30, ready, out))
        proc.start()
        ready.wait(60)
        attacked, peak_attacked = await honest_phase(srv, honest, duration, episodes)
        counts = out.get(timeout=120)
        proc.join(30)
    finally:
        code = srv.stop()
    # Every honest episode is on disk, one line per step plus the header and the reset.
    lost = []
    for name, steps in episodes:
        path = Path(record_dir) / name
        lines = sum(1 for _ in open(path)) if name and path.is_file() else -1
        if lines != steps + 2:
            lost.append(f"{name or '(not recorded)'}: {lines} lines, expected {steps + 2}")
    p99a = percentile(alone.latencies, 99)
    p99h = percentile(attacked.latencies, 99)
    ratio = p99h / p99a if p99a > 0 else float("inf")
    peak = max(peak_alone, peak_attacked)
    print(f"hostile: {honest} honest clients (food), {hostile} hostile clients, {duration:.0f} s per phase, "
          f"--max-memory {max_memory_mib} MiB, --worker-priority {worker_priority}")
    for name, st in (("alone", alone), ("under attack", attacked)):
        lat = st.latencies
        print(f"  honest {name}: {st.steps} steps; latency ms p50 %.2f p90 %.2f p99 %.2f max %.2f; errors {len(st.errors)}"
              % tuple(1000 * x for x in (percentile(lat, 50), percentile(lat, 90), percentile(lat, 99), max(lat, default=float("nan")))))
    print(f"  p99 ratio (under attack / alone): {ratio:.2f} (limit {max_ratio})")
    print(f"  server RSS peak MiB: alone {peak_alone:.1f}, under attack {peak_attacked:.1f} (budget {max_memory_mib})")
    print(f"  honest episodes recorded: {len(episodes)}, lost or short: {len(lost)}; server exit status {code}")
    print("  hostile requests:", ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    for e in (alone.errors + attacked.errors)[:10]:
        print("  error:", e)
    for e in lost[:10]:
        print("  lost:", e)
    good = (not alone.errors and not attacked.errors and ratio <= max_ratio and peak <= max_memory_mib
            and not lost and attacked.steps > 0 and code == 0)
    return good


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mode", choices=["steps", "soak", "busy", "slow-reader", "hostile", "ci"], default="steps")
    p.add_argument("--bin", default=os.environ.get("OCTOPUS_BIN", str(REPO / "target" / "release" / "octopus")))
    p.add_argument("--clients", type=int, default=None, help="stepping clients (steps: 100, soak: 50)")
    p.add_argument("--duration", type=float, default=None, help="seconds of stepping (steps: 30, soak: 600)")
    p.add_argument("--scene", default="target")
    p.add_argument("--rss-tolerance", type=float, default=10.0, help="allowed RSS growth, percent (default 10)")
    p.add_argument("--rss-slack-mib", type=float, default=8.0, help="allowed RSS growth on top, MiB (default 8)")
    p.add_argument("--limit", type=int, default=8, help="busy: the connection limit")
    p.add_argument("--extra", type=int, default=5, help="busy: connections over the limit")
    p.add_argument("--write-timeout", type=int, default=3, help="slow-reader: the server's --write-timeout")
    p.add_argument("--slow-rss-mib", type=float, default=32.0, help="slow-reader: allowed RSS growth, MiB")
    p.add_argument("--honest", type=int, default=2, help="hostile: honest clients")
    p.add_argument("--hostile", type=int, default=8, help="hostile: hostile clients")
    p.add_argument("--max-memory-mib", type=int, default=1024, help="hostile: the server's --max-memory, MiB")
    p.add_argument("--max-ratio", type=float, default=3.0, help="hostile: allowed honest p99 ratio")
    p.add_argument("--worker-priority", choices=["idle", "low", "normal"], default="idle",
                   help="hostile: the server's --worker-priority (default idle, the setting for a server "
                        "whose clients compete; docs/ROBUSTNESS.md)")
    a = p.parse_args()
    if not (os.path.isfile(a.bin) and os.access(a.bin, os.X_OK)):
        print(f"no server binary at {a.bin}: build it (cargo build --release -p octopus-cli) or pass --bin", file=sys.stderr)
        return 2

    async def go() -> bool:
        if a.mode == "steps":
            return await run_steps(a.bin, a.clients or 100, a.duration or 30, a.scene, a.rss_tolerance, a.rss_slack_mib)
        if a.mode == "soak":
            return await run_steps(a.bin, a.clients or 50, a.duration or 600, a.scene, a.rss_tolerance, a.rss_slack_mib)
        if a.mode == "busy":
            return await run_busy(a.bin, a.limit, a.extra)
        if a.mode == "slow-reader":
            return await run_slow_reader(a.bin, a.duration or 15, a.write_timeout, a.slow_rss_mib)
        if a.mode == "hostile":
            return await run_hostile(a.bin, a.honest, a.hostile, a.duration or 30, a.max_memory_mib, a.max_ratio,
                                     a.worker_priority)
        results = [
            await run_busy(a.bin, a.limit, a.extra),
            await run_slow_reader(a.bin, a.duration or 10, a.write_timeout, a.slow_rss_mib),
            await run_steps(a.bin, a.clients or 50, a.duration or 15, a.scene, a.rss_tolerance, a.rss_slack_mib),
        ]
        return all(results)

    good = asyncio.run(go())
    print("PASS" if good else "FAIL")
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
