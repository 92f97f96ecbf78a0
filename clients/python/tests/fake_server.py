"""A tiny in-process TCP server for unit-testing the client without the real binary."""

from __future__ import annotations

import base64
import json
import math
import random
import socket
import struct
import threading
from typing import Callable, List, Optional

# A handler gets the connected socket and a buffered reader and runs the session.
Handler = Callable[[socket.socket, "LineReader"], None]


class LineReader:
    """Reads ``\\n``-terminated lines from a socket; records every line received."""

    def __init__(self, sock: socket.socket, log: List[bytes]) -> None:
        self.sock = sock
        self.buf = b""
        self.log = log

    def readline(self) -> Optional[bytes]:
        while b"\n" not in self.buf:
            try:
                chunk = self.sock.recv(65536)
            except OSError:
                return None
            if not chunk:
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        self.log.append(line)
        return line


class FakeServer:
    """Listens on 127.0.0.1:<ephemeral> and runs ``handler`` for each connection."""

    def __init__(self, handler: Handler) -> None:
        self.handler = handler
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(16)
        self.host, self.port = self.listener.getsockname()
        self.received: List[bytes] = []
        self.connections = 0
        self._stop = threading.Event()
        self._threads: List[threading.Thread] = []
        self._conns: List[socket.socket] = []
        self._accept_thread = threading.Thread(target=self._accept, daemon=True)
        self._accept_thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.listener.accept()
            except OSError:
                return
            self.connections += 1
            self._conns.append(conn)
            t = threading.Thread(target=self._run, args=(conn,), daemon=True)
            # Listed before it runs, so wait_handlers sees every handler that has answered.
            self._threads.append(t)
            t.start()

    def _run(self, conn: socket.socket) -> None:
        try:
            self.handler(conn, LineReader(conn, self.received))
        except OSError:
            pass
        finally:
            try:
                conn.close()
            except OSError:
                pass

    def wait_handlers(self, timeout: float = 60.0) -> None:
        """Waits until every connection's handler has returned (its client closed and every
        line it sent is in ``received``); fails if one is still running after ``timeout``."""
        for t in list(self._threads):
            t.join(timeout=timeout)
            assert not t.is_alive(), f"a handler still runs after {timeout} s"

    def close(self) -> None:
        self._stop.set()
        try:
            self.listener.close()
        except OSError:
            pass
        for c in self._conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            try:
                c.close()
            except OSError:
                pass
        for t in self._threads:
            t.join(timeout=5)

    def __enter__(self) -> "FakeServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def dumps(obj: object) -> bytes:
    return (json.dumps(obj, separators=(",", ":")) + "\n").encode()


def canned(*replies: object) -> Handler:
    """Answer the n-th request line with the n-th reply; then wait for EOF.

    A reply is bytes (sent verbatim), a callable ``f(request_dict) -> bytes``, or
    ``None`` (send nothing and keep reading).  After the script a ``close`` request
    is answered and ends the session.
    """

    def handler(conn: socket.socket, reader: LineReader) -> None:
        for reply in replies:
            line = reader.readline()
            if line is None:
                return
            if reply is None:
                continue
            if callable(reply):
                reply = reply(json.loads(line))
            conn.sendall(reply)  # type: ignore[arg-type]
        # Script exhausted: answer a closing handshake, ignore anything else.
        while True:
            line = reader.readline()
            if line is None:
                return
            try:
                req = json.loads(line)
            except ValueError:
                continue
            if isinstance(req, dict) and req.get("type") == "close":
                conn.sendall(echo_ok()(req))
                return

    return handler


def echo_ok(data: Optional[dict] = None) -> Callable[[dict], bytes]:
    """A reply function answering success with the request's id and type."""

    def reply(req: dict) -> bytes:
        return dumps({"id": req.get("id"), "type": req["type"], "data": data or {}})

    return reply


# --------------------------------------------------------------------------- fake env

OBS_DIM = 6
ACT_DIM = 3
TIME_LIMIT = 5


def fake_spec() -> dict:
    return {
        "scene": "fake",
        "variant": "described",
        "observation_space": {
            "shape": [OBS_DIM],
            "low": [-10.0] * (OBS_DIM - 1) + [None],
            "high": [10.0] * (OBS_DIM - 1) + [None],
            "dtype": "float64",
            "names": [f"o{i}" for i in range(OBS_DIM)],
        },
        "action_space": {
            "shape": [ACT_DIM],
            "low": [0.0] * ACT_DIM,
            "high": [1.0] * ACT_DIM,
            "dtype": "float64",
            "names": [f"a{i}" for i in range(ACT_DIM)],
        },
        "reward_range": [None, 0.0],
        "time_limit": TIME_LIMIT,
        "steps_per_action": 10,
        "step": 0.01,
        "action_duration": 0.1,
    }


def fake_env_handler(finite_space: bool = False, capabilities: Optional[List[str]] = None) -> Handler:
    """A deterministic stand-in for the server: same seed + actions -> same observations.

    With ``capabilities`` (e.g. ``["encoding"]``) its ``hello`` lists them, and ``make`` with
    ``"encoding": "f64"`` makes it send observations as base64 and accept base64 actions.
    """

    def handler(conn: socket.socket, reader: LineReader) -> None:
        spec = fake_spec()
        packed = False

        def wire(values: List[float]) -> object:
            return base64.b64encode(struct.pack(f"<{len(values)}d", *values)).decode() if packed else values

        if finite_space:
            spec["observation_space"]["low"][-1] = -1000.0
            spec["observation_space"]["high"][-1] = 1000.0
        obs: Optional[List[float]] = None
        made = False
        t = 0
        over = False
        while True:
            line = reader.readline()
            if line is None:
                return
            req = json.loads(line)
            rid, kind, data = req.get("id"), req["type"], req.get("data") or {}

            def ok(payload: dict) -> None:
                conn.sendall(dumps({"id": rid, "type": kind, "data": payload}))

            def err(code: str, message: str) -> None:
                conn.sendall(dumps({"id": rid, "error": {"code": code, "message": message}}))

            if kind == "hello":
                hello = {"server": "fake", "version": "0.0.0", "protocol": 1}
                if capabilities is not None:
                    hello["capabilities"] = list(capabilities)
                    hello["limits"] = {"idle_timeout_s": 300}
                ok(hello)
            elif kind == "make":
                made, obs, t, over = True, [0.0] * OBS_DIM, 0, False
                packed = data.get("encoding") == "f64"
                ok({"spec": spec, **({"encoding": data["encoding"]} if "encoding" in data else {})})
            elif kind == "spec":
                ok({"spec": spec})
            elif not made and kind in ("reset", "step", "observe"):
                err("no_env", "make first")
            elif kind == "reset":
                seed = data.get("seed", 0)
                rng = random.Random(seed)
                obs = [rng.uniform(-1, 1) for _ in range(OBS_DIM)]
                t, over = 0, False
                ok({"observation": wire(obs), "info": {"seed": seed, "episode": 1}})
            elif kind == "step":
                action = data.get("action")
                if packed and isinstance(action, str):
                    raw = base64.b64decode(action)
                    action = list(struct.unpack(f"<{len(raw) // 8}d", raw))
                if not isinstance(action, list) or len(action) != ACT_DIM:
                    err("bad_action", f"action must have {ACT_DIM} values")
                    continue
                if any(not isinstance(a, (int, float)) or not 0 <= a <= 1 for a in action):
                    err("bad_action", "values must be in [0, 1]")
                    continue
                if over:
                    err("episode_over", "reset first")
                    continue
                assert obs is not None
                t += 1
                obs = [math.tanh(o + 0.1 * action[i % ACT_DIM]) for i, o in enumerate(obs)]
                truncated = t >= TIME_LIMIT
                over = truncated
                ok(
                    {
                        "observation": wire(obs),
                        "reward": -sum(action),
                        "terminated": False,
                        "truncated": truncated,
                        "info": {
                            "elapsed_steps": t,
                            "eaten": [],
                            "targets_hit": [],
                            "reason": "time_limit" if truncated else None,
                        },
                    }
                )
            elif kind == "observe":
                ok({"observation": wire(obs) if obs is not None else obs})
            elif kind == "close":
                ok({})
                return
            else:
                err("unknown_command", kind)

    return handler
