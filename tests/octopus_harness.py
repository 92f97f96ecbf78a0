"""The real `octopus` server as a subprocess, and a raw protocol connection, for the tests.

The binary is ``target/release/octopus`` at the repository root, or ``$OCTOPUS_BIN``.
It is not built here: run ``cargo build --release -p octopus-cli`` first.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "clients" / "python"))  # usable without `pip install -e`

from octopus_arm import Client  # noqa: E402

DEFAULT_BIN = REPO / "target" / "release" / "octopus"
STARTUP_TIMEOUT = 30.0
LISTEN_RE = re.compile(r"listening on (\S+):(\d+)\s*$")


def octopus_bin() -> Path:
    return Path(os.environ.get("OCTOPUS_BIN", str(DEFAULT_BIN)))


class Server:
    """One running ``octopus serve --port 0`` process."""

    def __init__(self, *args: str) -> None:
        binary = octopus_bin()
        if not binary.is_file() or not os.access(binary, os.X_OK):
            pytest.fail(
                f"octopus server binary not found or not executable at {binary}. Build it with "
                "`cargo build --release -p octopus-cli` at the repository root, or point "
                "OCTOPUS_BIN at a built binary.",
                pytrace=False,
            )
        self.args = [str(binary), "serve", "--port", "0", *args]
        self.stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            self.args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self.stderr,
        )
        self.stdout_lines: List[str] = []
        self._first_line = threading.Event()
        self._reader = threading.Thread(target=self._read_stdout, daemon=True)
        self._reader.start()
        if not self._first_line.wait(STARTUP_TIMEOUT) or not self.stdout_lines:
            log = self.log()
            self.close()
            pytest.fail(f"server did not print its address: {self.args}\n{log}", pytrace=False)
        first = self.stdout_lines[0]
        m = LISTEN_RE.search(first)
        if not m:
            log = self.log()
            self.close()
            pytest.fail(f"unexpected first stdout line {first!r} from {self.args}\n{log}", pytrace=False)
        self.host = m.group(1).strip("[]")
        self.port = int(m.group(2))

    def _read_stdout(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            self.stdout_lines.append(raw.decode("utf-8", "replace").rstrip("\n"))
            self._first_line.set()
        self._first_line.set()

    @property
    def address(self) -> Tuple[str, int]:
        return self.host, self.port

    def log(self) -> str:
        self.stderr.seek(0)
        return self.stderr.read().decode("utf-8", "replace")

    def client(self, timeout: float = 30.0) -> Client:
        return Client(self.host, self.port, timeout=timeout)

    def raw(self, timeout: float = 30.0) -> "RawConn":
        return RawConn(self.host, self.port, timeout)

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> Optional[int]:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        self._reader.join(timeout=5)
        if self.proc.stdout is not None and not self._reader.is_alive():
            self.proc.stdout.close()
        return self.proc.returncode

    def close(self) -> None:
        """Stop the server and release its log file."""
        self.stop()
        self.stderr.close()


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


