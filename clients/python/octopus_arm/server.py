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

With ``--legacy-port 0`` the server also serves the 2006 text protocol on a free port:
:meth:`LocalServer.legacy_address` waits for and parses that address.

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
from collections import deque
from typing import IO, Any, Deque, List, Optional, Tuple, Union

from .client import DEFAULT_HOST, DEFAULT_PORT, DEFAULT_TIMEOUT, Client
from .errors import OctopusArmError

#: Stdout lines of a :class:`LocalServer` kept from its start (its address lines among them).
STDOUT_HEAD = 16
#: Latest stdout lines of a :class:`LocalServer` kept after the first :data:`STDOUT_HEAD`.
STDOUT_TAIL = 1000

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
#: The second stdout line of ``octopus serve --legacy-port PORT`` (the 2006 text protocol).
LEGACY_LISTEN_RE = re.compile(r"^legacy listening on (\S+):(\d+)\s*$")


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


def _parent_death_signal() -> Optional[Any]:
    """A ``preexec_fn`` that makes the child get SIGTERM when this process dies, however it
    dies (Linux ``PR_SET_PDEATHSIG``); ``None`` where that does not exist.

    It runs between fork and exec, so it only calls ``prctl`` (libc is loaded here, before
    the fork) and checks that the parent did not die before the call took effect. The signal
    comes when the *thread* that started the child ends: start it from a thread that lives
    as long as the process (a Ray actor's or task's main thread does).
    """
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError):  # pragma: no cover - unusual libc
        return None
    parent = os.getpid()

    def preexec() -> None:
        prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        if os.getppid() != parent:
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


class LocalServer:
    """A running ``octopus serve --port 0`` child process.

    Attributes:
        host: The address it listens on.
        port: Its TCP port.
        args: The command line.
        proc: The :class:`subprocess.Popen`.
        stdout_lines: Its stdout so far (the first line is the address; with
            ``--legacy-port`` the second is the legacy one, see :meth:`legacy_address`):
            the first :data:`STDOUT_HEAD` lines and the last :data:`STDOUT_TAIL`, so that a
            server that runs for months (an evaluation server prints a line per agent) does
            not grow this process without bound.

    With ``die_with_parent`` (Linux) the server gets SIGTERM when the process that started it
    dies, even by SIGKILL, so that a crashed Ray worker leaves no server behind.
    """

    def __init__(
        self,
        *args: str,
        binary: Union[str, Path, None] = None,
        host: Optional[str] = None,
        startup_timeout: float = 30.0,
        stderr: Optional[IO[bytes]] = None,
        die_with_parent: bool = False,
    ) -> None:
        exe = find_server_binary(binary)
        self.args = [exe, "serve", "--port", "0"]
        if host is not None:
            self.args += ["--bind", host]
        self.args += list(args)
        # stderr goes to a file (not a pipe nobody reads, which would block a chatty server).
        self._own_stderr = stderr is None
        self.stderr: IO[bytes] = tempfile.TemporaryFile() if stderr is None else stderr
        self.proc = subprocess.Popen(
            self.args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self.stderr,
            preexec_fn=_parent_death_signal() if die_with_parent else None,
        )
        self._head: List[str] = []
        self._tail: "Deque[str]" = deque(maxlen=STDOUT_TAIL)
        # Lines read so far, kept or not: wait_for_line's position survives the tail's turning.
        self._stdout_count = 0
        # The reader thread appends a line and notifies; waiters wake on each line and at end
        # of file instead of polling.
        self._stdout_changed = threading.Condition()
        self._stdout_closed = False
        self._reader = threading.Thread(target=self._read_stdout, name="octopus-stdout", daemon=True)
        self._reader.start()
        with self._stdout_changed:
            self._stdout_changed.wait_for(lambda: self._head or self._stdout_closed, startup_timeout)
            first = self._head[0] if self._head else None
        if first is None:
            exited = self._stdout_closed
            log = self.log()
            self.close()
            why = (
                f"exited (status {self.proc.returncode}) before printing its address"
                if exited
                else f"did not print its address within {startup_timeout} s"
            )
            raise ServerStartError(f"`{' '.join(self.args)}` {why}\n{log}")
        m = LISTEN_RE.search(first)
        if not m:
            log = self.log()
            self.close()
            raise ServerStartError(f"unexpected first line {first!r} from `{' '.join(self.args)}`\n{log}")
        self.host, self.port = _address(m)

    @property
    def stdout_lines(self) -> List[str]:
        """A copy of the stdout lines kept (see the class's attributes)."""
        with self._stdout_changed:
            return self._head + list(self._tail)

    def _lines_since(self, seen: int) -> List[str]:
        """The kept lines after the first ``seen`` read (the lock held); lines that were
        dropped from the tail meanwhile are skipped."""
        kept = self._head + list(self._tail)
        dropped = self._stdout_count - len(kept)
        if seen < len(self._head):
            return kept[seen:]
        return kept[max(seen - dropped, len(self._head)) :]

    def _read_stdout(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            line = raw.decode("utf-8", "replace").rstrip("\n")
            with self._stdout_changed:
                (self._head if len(self._head) < STDOUT_HEAD else self._tail).append(line)
                self._stdout_count += 1
                self._stdout_changed.notify_all()
        with self._stdout_changed:
            self._stdout_closed = True
            self._stdout_changed.notify_all()

    def wait_for_line(self, pattern: "Union[str, re.Pattern[str]]", timeout: float = 30.0) -> "re.Match[str]":
        """The first stdout line that matches ``pattern`` (``re.search``), waiting up to
        ``timeout`` seconds for the server to print it.

        Raises:
            ServerStartError: The server closed its stdout (it exited) or the time ran out
                without such a line.
        """
        regex = re.compile(pattern) if isinstance(pattern, str) else pattern
        seen = 0
        found: "Optional[re.Match[str]]" = None

        def ready() -> bool:
            nonlocal seen, found
            for line in self._lines_since(seen):
                seen += 1
                found = regex.search(line)
                if found:
                    return True
            seen = self._stdout_count
            return self._stdout_closed

        with self._stdout_changed:
            self._stdout_changed.wait_for(ready, timeout)
            lines = self.stdout_lines
            closed = self._stdout_closed
        if found is None:
            why = "exited" if closed else f"printed nothing like it within {timeout} s"
            raise ServerStartError(
                f"no stdout line matching {regex.pattern!r} from `{' '.join(self.args)}`: it {why}; "
                f"stdout {lines}\n{self.log()}"
            )
        return found

    def legacy_address(self, timeout: float = 30.0) -> Tuple[str, int]:
        """``(host, port)`` of the 2006 text-protocol listener of a server started with
        ``--legacy-port`` (``0`` picks a free port), from its ``legacy listening on`` line.

        The server prints that line right after its first one, in the same write, but the
        reader thread may not have seen it yet when :func:`spawn_server` returns; this waits.

        Raises:
            ServerStartError: The server was started without ``--legacy-port``, or did not
                print the line.
        """
        if not any(a == "--legacy-port" or a.startswith("--legacy-port=") for a in self.args):
            raise ServerStartError(f"`{' '.join(self.args)}` has no --legacy-port: it serves no legacy protocol")
        return _address(self.wait_for_line(LEGACY_LISTEN_RE, timeout))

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


def _address(m: "re.Match[str]") -> Tuple[str, int]:
    """``(host, port)`` from a listening line's match; an IPv6 host loses its brackets."""
    return m.group(1).strip("[]"), int(m.group(2))


def spawn_server(*args: str, **kwargs: Any) -> LocalServer:
    """Start ``octopus serve --port 0 ARGS...`` and return it once it listens.

    Keyword arguments are those of :class:`LocalServer` (``binary``, ``host``,
    ``startup_timeout``, ``stderr``, ``die_with_parent``).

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
