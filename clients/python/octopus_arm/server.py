"""Start an ``octopus serve`` process on this machine and learn its address.

:func:`spawn_server` runs ``octopus serve --port 0`` (the server picks a free port and prints
``listening on ADDR`` as its first line of stdout) and returns a :class:`LocalServer` that
knows the address, keeps the log and stops the process on :meth:`LocalServer.close` (or at
the end of a ``with`` block)::

    from octopus_arm import spawn_server

    with spawn_server("--sim-threads", "2") as srv:
        with srv.client() as c:
            c.hello()
            c.make("food")

:func:`local_server` is one shared server for the whole process, started on first use and
stopped at exit; the Gymnasium environments use it when they are given no address.

The binary is, in this order: the ``binary`` argument, ``$OCTOPUS_BIN``, the ``octopus``
installed next to this Python (the ``octopus-arm`` wheel carries one), or ``octopus`` on
``PATH``.
"""

from __future__ import annotations

import atexit
import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import threading
from pathlib import Path
from typing import IO, Any, List, Optional, Tuple, Union

from .client import DEFAULT_HOST, DEFAULT_PORT, DEFAULT_TIMEOUT, Client
from .errors import OctopusArmError

__all__ = [
    "LocalServer",
    "ServerStartError",
    "find_server_binary",
    "local_server",
    "resolve_address",
    "spawn_server",
]

#: The first stdout line of ``octopus serve``.
LISTEN_RE = re.compile(r"^listening on (\S+):(\d+)\s*$")


class ServerStartError(OctopusArmError, RuntimeError):
    """The server binary was not found, or did not start and print its address."""


def find_server_binary(binary: Union[str, Path, None] = None) -> str:
    """The path of the ``octopus`` binary to run (see the module docs for the search order).

    Raises:
        ServerStartError: No binary was found.
    """
    tried: List[str] = []
    for candidate in (binary, os.environ.get("OCTOPUS_BIN")):
        if candidate:
            path = Path(candidate)
            if path.is_file() and os.access(path, os.X_OK):
                return str(path)
            tried.append(str(path))
    exe = "octopus.exe" if os.name == "nt" else "octopus"
    scripts = sysconfig.get_path("scripts")
    for directory in (scripts, str(Path(sys.executable).parent)):
        path = Path(directory) / exe
        if path.is_file() and os.access(path, os.X_OK):
            return str(path)
    found = shutil.which("octopus")
    if found:
        return found
    raise ServerStartError(
        "no `octopus` server binary found (tried "
        + ", ".join(tried + [f"{scripts}/{exe}", "PATH"])
        + "): install the `octopus-arm` wheel, build it with `cargo build --release -p "
        "octopus-cli` and set OCTOPUS_BIN, or pass a host and port of a running server"
    )


class LocalServer:
    """A running ``octopus serve --port 0`` child process.

    Attributes:
        host: The address it listens on.
        port: Its TCP port.
        args: The command line.
        proc: The :class:`subprocess.Popen`.
        stdout_lines: Its stdout so far (the first line is the address).
    """

    def __init__(
        self,
        *args: str,
        binary: Union[str, Path, None] = None,
        host: Optional[str] = None,
        startup_timeout: float = 30.0,
        stderr: Optional[IO[bytes]] = None,
    ) -> None:
        exe = find_server_binary(binary)
        self.args = [exe, "serve", "--port", "0"]
        if host is not None:
            self.args += ["--host", host]
        self.args += list(args)
        # stderr goes to a file (not a pipe nobody reads, which would block a chatty server).
        self._own_stderr = stderr is None
        self.stderr: IO[bytes] = tempfile.TemporaryFile() if stderr is None else stderr
        self.proc = subprocess.Popen(
            self.args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self.stderr
        )
        self.stdout_lines: List[str] = []
        self._first_line = threading.Event()
        self._reader = threading.Thread(target=self._read_stdout, name="octopus-stdout", daemon=True)
        self._reader.start()
        if not self._first_line.wait(startup_timeout) or not self.stdout_lines:
            log = self.log()
            self.close()
            raise ServerStartError(f"`{' '.join(self.args)}` did not print its address within {startup_timeout} s\n{log}")
        m = LISTEN_RE.search(self.stdout_lines[0])
        if not m:
            log = self.log()
            self.close()
            raise ServerStartError(f"unexpected first line {self.stdout_lines[0]!r} from `{' '.join(self.args)}`\n{log}")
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
        """``(host, port)``."""
        return self.host, self.port

    def log(self) -> str:
        """Everything the server wrote to stderr so far."""
        try:
            self.stderr.flush()
            self.stderr.seek(0)
            return self.stderr.read().decode("utf-8", "replace")
        except (OSError, ValueError):
            return ""

    def client(self, timeout: Optional[float] = DEFAULT_TIMEOUT, **kwargs: Any) -> Client:
        """A :class:`Client` connected to this server."""
        return Client(self.host, self.port, timeout=timeout, **kwargs)

    def running(self) -> bool:
        """Whether the process is still running."""
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> Optional[int]:
        """Send ``sig`` (graceful shutdown by default), wait, kill if needed; the exit code."""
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
        """Stop the server and release its log."""
        self.stop()
        if self._own_stderr:
            self.stderr.close()

    def __enter__(self) -> "LocalServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.running() else f"exited {self.proc.returncode}"
        return f"<LocalServer {getattr(self, 'host', '?')}:{getattr(self, 'port', '?')} {state}>"


def spawn_server(*args: str, **kwargs: Any) -> LocalServer:
    """Start ``octopus serve --port 0 ARGS...`` and return it once it listens.

    Keyword arguments are those of :class:`LocalServer` (``binary``, ``host``,
    ``startup_timeout``, ``stderr``).

    Raises:
        ServerStartError: No binary, or it did not start.
    """
    return LocalServer(*args, **kwargs)


_shared: Optional[LocalServer] = None
_shared_lock = threading.Lock()


def local_server() -> LocalServer:
    """The process-wide local server, started on first use (``--log-level warn``) and
    stopped when the interpreter exits; restarted if it has died."""
    global _shared
    with _shared_lock:
        if _shared is None or not _shared.running():
            _shared = spawn_server("--log-level", "warn")
            atexit.register(_shared.close)
        return _shared


def resolve_address(host: Optional[str], port: Optional[int]) -> Tuple[str, int]:
    """The server address an environment connects to.

    With a host or a port, that address (the other part defaulting to 127.0.0.1 / 7350).
    With neither: ``$OCTOPUS_SERVER`` (``HOST:PORT``) if set, else :func:`local_server`.
    """
    if host is not None or port is not None:
        return (host or DEFAULT_HOST, DEFAULT_PORT if port is None else int(port))
    env = os.environ.get("OCTOPUS_SERVER")
    if env:
        h, _, p = env.rpartition(":")
        if not h or not p.isdigit():
            raise ValueError(f"OCTOPUS_SERVER must be HOST:PORT, got {env!r}")
        return h.strip("[]"), int(p)
    return local_server().address
