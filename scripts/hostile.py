"""Hostile clients for ``scripts/load.py --mode hostile`` (docs/ROBUSTNESS.md, "Resource governance").

Each kind asks for the largest thing the server's limits allow, over and over, and never
stops on an error (an error reply is the server doing its job). They run in a process of their
own (:func:`run`), so that the honest clients' latencies measure the server, not this
process's event loop. Requests are built once and sent as bytes; replies are read as lines and
not parsed unless needed, so a hostile client costs the machine little and the server a lot.

Kinds:

  batch        the largest batch of ``arm-1000`` the session's memory budget admits (halving
               ``count`` from 256 on ``over_budget``), stepped as fast as the server answers
  heavy        one inline 1,000-compartment RK4 arm with the most steps per action the
               step budget admits (halving from 100,000), stepped as fast as the server answers
  leaver       the heavy arm: start a step, leave 0.2 s later, reconnect, again
  slow-reader  pipelines ``get_state`` and never reads (the write timeout drops it), again
  hog          asks for 256 ros2 arms of 1,000 compartments (about 1.1 GB with the banded
               Jacobian: refused by load.py's 1 GiB --max-memory, not by every budget) and
               then the largest ``arm-1000`` batch, and holds it
  recorder     resets in a loop on a recording server (the disk quota's per-session share)

Not in the default mix, for ``HOSTILE_KINDS``:

  remake       makes the 1,000-compartment inline scene over and over on one connection
  churn        connects, makes ``food`` and leaves, again (a stream of new sessions)
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import struct
import time
from typing import Any, Dict, List, Optional, Tuple

MIB = 1024 * 1024
KINDS = ["batch", "heavy", "leaver", "slow-reader", "hog", "recorder", "batch", "heavy"]
if os.environ.get("HOSTILE_KINDS"):
    # Only these kinds (comma-separated), to find which one costs the honest clients most.
    KINDS = os.environ["HOSTILE_KINDS"].split(",")


def line(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode() + b"\n"


def straight_arm(compartments: int) -> Dict[str, Any]:
    pairs = []
    for j in range(compartments + 1):
        m = 1.0 - 0.3 * j / compartments
        pairs.append({"upper": {"mass": m, "position": [float(j), 1.0]}, "lower": {"mass": m, "position": [float(j), 0.0]}})
    return {"pairs": pairs}


def heavy_scene(compartments: int, method: str, steps_per_action: int) -> Dict[str, Any]:
    return {
        "name": f"hostile-{method}-{compartments}",
        "task": {
            "kind": "food",
            "time_limit": 1000,
            "step_reward": -0.01,
            "mouth": {"center": [-3.0, -3.0], "radii": [1.0, 1.0]},
            "food": [{"mass": 1.0, "position": [compartments + 3.0, 3.0], "reward": 10.0}],
        },
        "arm": straight_arm(compartments),
        "integrator": {"method": method, "steps_per_action": steps_per_action},
    }


class Peer:
    """One connection; replies read as raw lines."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    @classmethod
    async def open(cls, host: str, port: int) -> "Peer":
        reader, writer = await asyncio.open_connection(host, port, limit=256 * MIB)
        return cls(reader, writer)

    async def send(self, data: bytes) -> None:
        self.writer.write(data)
        await self.writer.drain()

    async def raw(self, data: bytes) -> bytes:
        await self.send(data)
        reply = await self.reader.readline()
        if not reply:
            raise ConnectionError("closed by the server")
        return reply

    async def obj(self, obj: Any) -> Dict[str, Any]:
        return json.loads(await self.raw(line(obj)))

    def close(self) -> None:
        self.writer.close()


def code_of(reply: Dict[str, Any]) -> Optional[str]:
    return reply.get("error", {}).get("code") if "error" in reply else None


class Tally:
    def __init__(self) -> None:
        self.counts: Dict[str, int] = {}

    def add(self, what: str, n: int = 1) -> None:
        self.counts[what] = self.counts.get(what, 0) + n


_MAKE_LINES: Dict[Tuple[str, str, int], bytes] = {}


def make_line(make: Dict[str, Any], field: str, n: int) -> bytes:
    """The ``make`` request with ``field`` = ``n``, encoded once: a 1,000-compartment scene is
    130 KB of JSON, and encoding it per request would make this process, not the server,
    what the honest clients wait for on a small machine."""
    key = (json.dumps(make, sort_keys=True), field, n)
    if key not in _MAKE_LINES:
        data = dict(make)
        if field == "count":
            data["count"] = n
        else:
            data["scene"] = heavy_scene(1000, "rk4", n)
        _MAKE_LINES[key] = line({"type": "make", "data": data})
    return _MAKE_LINES[key]


async def largest(peer: Peer, make: Dict[str, Any], field: str, start: int, tally: Tally) -> Optional[Dict[str, Any]]:
    """``make`` with ``field`` halved from ``start`` until admitted; the reply's data."""
    n = start
    while n >= 1:
        reply = json.loads(await peer.raw(make_line(make, field, n)))
        code = code_of(reply)
        if code is None:
            tally.add(f"made {field}={n}")
            return reply["data"]
        tally.add(f"make refused: {code}")
        n //= 2
    return None


async def batch(host: str, port: int, stop: float, tally: Tally) -> None:
    peer = await Peer.open(host, port)
    made = await largest(peer, {"scene": "arm-1000", "encoding": "f64"}, "count", 256, tally)
    if made is None:
        return
    n, a = made["count"], made["spec"]["action_space"]["shape"][0]
    actions = base64.b64encode(struct.pack(f"<{n * a}d", *([0.7] * (n * a)))).decode()
    await peer.raw(line({"type": "reset", "data": {"seed": 1}}))
    step = line({"type": "step", "data": {"actions": actions}})
    while time.monotonic() < stop:
        reply = await peer.raw(step)
        ok = b'"error"' not in reply[:64]
        tally.add("batch step" if ok else "batch step error")
        if ok:
            # Batches differ in size (each client halves `count` until the budget admits
            # it): the environment steps are the work the attack got done.
            tally.add("batch environment steps", n)


async def heavy_make(peer: Peer, tally: Tally) -> Optional[bytes]:
    made = await largest(peer, {}, "steps_per_action", 100_000, tally)
    if made is None:
        return None
    await peer.raw(line({"type": "reset"}))
    a = made["spec"]["action_space"]["shape"][0]
    return line({"type": "step", "data": {"action": [0.7] * a}})


async def heavy(host: str, port: int, stop: float, tally: Tally) -> None:
    peer = await Peer.open(host, port)
    step = await heavy_make(peer, tally)
    if step is None:
        return
    while time.monotonic() < stop:
        reply = json.loads(await peer.raw(step))
        code = code_of(reply)
        tally.add(f"heavy step {code or 'ok'}")
        if code or reply["data"]["terminated"] or reply["data"]["truncated"]:
            await peer.raw(line({"type": "reset"}))


async def leaver(host: str, port: int, stop: float, tally: Tally) -> None:
    while time.monotonic() < stop:
        peer = await Peer.open(host, port)
        step = await heavy_make(peer, tally)
        if step is None:
            return
        await peer.send(step)
        await asyncio.sleep(0.2)
        peer.close()
        tally.add("left mid-step")
        await asyncio.sleep(0.05)


async def slow_reader(host: str, port: int, stop: float, tally: Tally) -> None:
    import socket

    while time.monotonic() < stop:
        peer = await Peer.open(host, port)
        peer.writer.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        await peer.send(line({"type": "make", "data": {"scene": "arm-1000"}}))
        chunk = line({"type": "get_state"}) * 512
        try:
            while time.monotonic() < stop:
                if peer.writer.transport.get_write_buffer_size() < MIB:
                    peer.writer.write(chunk)
                try:
                    await asyncio.wait_for(peer.writer.drain(), 0.5)
                except asyncio.TimeoutError:
                    pass
                if peer.writer.transport.is_closing():
                    break
        except (ConnectionError, OSError):
            pass
        tally.add("slow reader dropped")
        peer.close()


async def hog(host: str, port: int, stop: float, tally: Tally) -> None:
    peer = await Peer.open(host, port)
    ros2 = line({"type": "make", "data": {"scene": heavy_scene(1000, "ros2", 1), "count": 256}})
    while time.monotonic() < stop:
        reply = json.loads(await peer.raw(ros2))
        tally.add(f"ros2 batch {code_of(reply) or 'made'}")
        if await largest(peer, {"scene": "arm-1000"}, "count", 256, tally) is not None:
            await peer.raw(line({"type": "reset"}))
        await asyncio.sleep(1.0)


async def recorder(host: str, port: int, stop: float, tally: Tally) -> None:
    peer = await Peer.open(host, port)
    await peer.obj({"type": "make", "data": {"scene": "food"}})
    reset = line({"type": "reset"})
    while time.monotonic() < stop:
        reply = await peer.raw(reset)
        tally.add("reset recorded" if b"recording_error" not in reply else "reset: recording_error")


async def remake(host: str, port: int, stop: float, tally: Tally) -> None:
    """One connection that makes a 1,000-compartment inline scene over and over: each is
    110 KB of JSON to read and an arm to build, units of work that cannot be interrupted."""
    peer = await Peer.open(host, port)
    make = make_line({}, "steps_per_action", 1)
    while time.monotonic() < stop:
        reply = json.loads(await peer.raw(make))
        tally.add(f"remake {code_of(reply) or 'made'}")


async def churn(host: str, port: int, stop: float, tally: Tally) -> None:
    """Connect, make ``food``, leave, again: a stream of new sessions with short requests."""
    while time.monotonic() < stop:
        peer = await Peer.open(host, port)
        reply = json.loads(await peer.raw(line({"type": "make", "data": {"scene": "food"}})))
        tally.add(f"churn {code_of(reply) or 'made'}")
        peer.close()


KIND_FN = {"remake": remake, "churn": churn, "batch": batch, "heavy": heavy, "leaver": leaver, "slow-reader": slow_reader, "hog": hog, "recorder": recorder}


async def one(kind: str, host: str, port: int, stop: float, tally: Tally) -> None:
    # A hostile client that the server drops comes back until the time is up.
    while time.monotonic() < stop:
        try:
            await KIND_FN[kind](host, port, stop, tally)
        except (ConnectionError, OSError, asyncio.IncompleteReadError, json.JSONDecodeError) as e:
            tally.add(f"{kind}: {type(e).__name__}")
            await asyncio.sleep(0.1)


def run(host: str, port: int, clients: int, seconds: float, ready: Any, out: Any) -> None:
    """Entry point of the hostile process: ``clients`` hostile clients for ``seconds``."""
    # The hostile clients share the machine with the server and the honest clients, which a
    # real attacker, on its own machines, would not: at the same priority this process would
    # take CPU from the honest clients' own process, and the benchmark would measure that
    # rather than the server. HOSTILE_NICE=0 runs it at the same priority.
    os.nice(int(os.environ.get("HOSTILE_NICE", "10")))

    async def go() -> Dict[str, int]:
        stop = time.monotonic() + seconds
        tally = Tally()
        kinds: List[str] = [KINDS[i % len(KINDS)] for i in range(clients)]
        tasks = [asyncio.create_task(one(k, host, port, stop, tally)) for k in kinds]
        # Ready once every kind had time to make its environments.
        await asyncio.sleep(min(5.0, seconds / 4))
        ready.set()
        await asyncio.gather(*tasks, return_exceptions=True)
        return tally.counts

    out.put(asyncio.run(go()))
