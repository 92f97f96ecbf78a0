"""The real `octopus` server as a subprocess, and a raw protocol connection, for the tests.

The binary is ``target/release/octopus`` at the repository root, or ``$OCTOPUS_BIN``.
It is not built here: run ``cargo build --release -p octopus-cli`` first. Starting it is
:func:`octopus_arm.spawn_server`'s job; this module only turns a failure into a test failure.
"""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path
from typing import Any, Dict

import pytest

from octopus_arm import Client, LocalServer, ServerStartError

REPO = Path(__file__).resolve().parent.parent
DEFAULT_BIN = REPO / "target" / "release" / "octopus"
STARTUP_TIMEOUT = 30.0


def octopus_bin() -> Path:
    return Path(os.environ.get("OCTOPUS_BIN", str(DEFAULT_BIN)))


class Server(LocalServer):
    """One running ``octopus serve --port 0`` process (:class:`octopus_arm.LocalServer`), failing
    the test with the server's log when it cannot start."""

    def __init__(self, *args: str) -> None:
        binary = octopus_bin()
        if not binary.is_file() or not os.access(binary, os.X_OK):
            pytest.fail(
                f"octopus server binary not found or not executable at {binary}. Build it with "
                "`cargo build --release -p octopus-cli` at the repository root, or point "
                "OCTOPUS_BIN at a built binary.",
                pytrace=False,
            )
        try:
            super().__init__(*args, binary=binary, startup_timeout=STARTUP_TIMEOUT)
        except ServerStartError as exc:
            pytest.fail(str(exc), pytrace=False)

    def client(self, timeout: float = 30.0) -> Client:  # type: ignore[override]
        return Client(self.host, self.port, timeout=timeout)

    def raw(self, timeout: float = 30.0) -> "RawConn":
        return RawConn(self.host, self.port, timeout)


class RawConn:
    """A plain socket speaking the protocol byte for byte (no client library)."""

    def __init__(self, host: str, port: int, timeout: float = 30.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.buf = b""

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def send_obj(self, obj: Any) -> None:
        self.send(json.dumps(obj, separators=(",", ":")).encode() + b"\n")

    def recv_line(self) -> bytes:
        """The next reply line without its ``\\n``; raises EOFError if the server closed."""
        while b"\n" not in self.buf:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise EOFError(f"connection closed; pending bytes {self.buf[:200]!r}")
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line

    def recv(self) -> Dict[str, Any]:
        return json.loads(self.recv_line())

    def request(self, obj: Any) -> Dict[str, Any]:
        self.send_obj(obj)
        return self.recv()

    def line(self, data: bytes) -> Dict[str, Any]:
        """Send ``data`` + ``\\n`` verbatim and return the decoded reply."""
        self.send(data + b"\n")
        return self.recv()

    def is_closed_by_peer(self, wait: float = 5.0) -> bool:
        """True if the server closed the connection (EOF or reset) within ``wait`` seconds."""
        self.sock.settimeout(wait)
        try:
            while True:
                chunk = self.sock.recv(65536)
                if not chunk:
                    return True
                self.buf += chunk
        except (ConnectionResetError, BrokenPipeError):
            return True
        except socket.timeout:
            return False

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass

    def __enter__(self) -> "RawConn":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


