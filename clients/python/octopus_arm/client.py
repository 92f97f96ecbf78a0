"""A small, fast, dependency-free client for the octopus-arm environment server.

The server speaks line-delimited JSON over TCP: one JSON object per line each way.
A :class:`Client` owns one connection, which holds at most one environment.  Requests
are strictly request/reply, so a client sends one request and reads one reply; it is
safe to share a client between threads (calls are serialised by a lock), but each
connection steps only one environment, so for parallel rollouts open one client per
thread.

Example::

    from octopus_arm import Client

    with Client("127.0.0.1", 7350) as c:
        c.hello()
        spec = c.make("food", encoding="auto")
        obs, info = c.reset(seed=1)
        action = [0.5] * spec["action_space"]["shape"][0]
        obs, reward, terminated, truncated, info = c.step(action)

Observations travel as JSON arrays by default.  ``make(encoding="f64")`` (or ``"auto"``,
which picks it when the server offers it) switches the session to the compact encoding of
protocol section 4.12: observations arrive as base64 of packed little-endian floats, which
this client turns into numpy arrays with one ``frombuffer`` (or, without numpy, into lists
with the standard library's :mod:`array`), and actions go out the same way.  That removes
nearly all per-number Python work from a step.
"""

from __future__ import annotations

import array
import binascii
import json
import math
import operator
import os
import select
import socket
import sys
import threading
import time
import weakref
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from ._version import __version__
from .errors import ClientConnectionError, ClientTimeoutError, OctopusError, ProtocolError

try:
    import numpy as _np
except ImportError:  # pragma: no cover - exercised by the stdlib fallback tests
    _np = None  # type: ignore[assignment]

try:  # optional (the `fast` extra): a faster JSON for requests and replies, used when installed
    import orjson as _orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None  # type: ignore[assignment]

if sys.version_info >= (3, 11):  # pragma: no cover - version switch
    from typing import NotRequired, TypedDict
else:  # pragma: no cover - version switch
    from typing import TypedDict

    NotRequired = Optional  # type: ignore[assignment]

__all__ = [
    "Client",
    "connect",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "PROTOCOL_VERSION",
    "DEFAULT_TIMEOUT",
    "BoxSpace",
    "EnvSpec",
    "StepInfo",
    "Observation",
    "StepResult",
    "ResetResult",
    "BatchResetResult",
    "BatchStepResult",
    "ENCODINGS",
    "decode_numbers",
    "encode_numbers",
]

#: Address the server binds by default.
DEFAULT_HOST = "127.0.0.1"
#: Port the server binds by default.
DEFAULT_PORT = 7350
#: Protocol version this client speaks.
PROTOCOL_VERSION = 1
#: Seconds to wait for a connection or a reply before raising :class:`ClientTimeoutError`.
DEFAULT_TIMEOUT = 30.0
#: Longest request line the server accepts (protocol section 2); replies are unlimited.
MAX_REQUEST_LINE_BYTES = 1_048_576

#: Error codes after which the server closes the connection when they come without an
#: ``id`` (framing errors and unsolicited errors, protocol section 5).
CLOSING_CODES = frozenset({"bad_frame", "too_large", "busy", "timeout", "shutting_down"})

#: Error codes after which the server closes the connection even when they answer a request
#: (PROTOCOL.md section 5): ``internal`` means a contained bug, and the session is gone.
ALWAYS_CLOSING_CODES = frozenset({"internal"})

CLIENT_NAME = f"octopus_arm-python/{__version__}"

#: The values of ``make``'s ``encoding`` (protocol section 4.12).
ENCODINGS = ("json", "f64", "f32")
# Per packed encoding: numpy dtype, array typecode, bytes per value.
_PACKED = {"f64": ("<f8", "d", 8), "f32": ("<f4", "f", 4)}
_BIG_ENDIAN = sys.byteorder == "big"

Observation = List[float]
ResetResult = Tuple[Observation, Dict[str, Any]]
StepResult = Tuple[Observation, float, bool, bool, Dict[str, Any]]
Action = Union[Sequence[float], Any]  # any sequence of numbers or an object with .tolist()
BatchResetResult = Tuple[List[Observation], List[Dict[str, Any]]]
BatchStepResult = Tuple[
    List[Observation], List[float], List[bool], List[bool], List[Dict[str, Any]]
]


class BoxSpace(TypedDict):
    """A box space as described by the server (``None`` bounds are unbounded)."""

    shape: List[int]
    low: List[Optional[float]]
    high: List[Optional[float]]
    dtype: str
    names: List[str]


class EnvSpec(TypedDict):
    """The ``spec`` object returned by :meth:`Client.make`."""

    scene: str
    variant: str
    observation_space: BoxSpace
    action_space: BoxSpace
    reward_range: List[Optional[float]]
    time_limit: int
    steps_per_action: int
    step: float
    action_duration: float


class StepInfo(TypedDict):
    """The ``info`` object of a step reply."""

    elapsed_steps: int
    eaten: List[int]
    targets_hit: List[int]
    reason: NotRequired[Optional[str]]


def _json_default(obj: Any) -> Any:
    """Serialise numpy scalars/arrays (and anything with ``tolist`` or ``__float__``)."""
    tolist = getattr(obj, "tolist", None)
    if tolist is not None:
        return tolist()
    if hasattr(obj, "__float__"):
        return float(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serializable")


_encode = json.JSONEncoder(
    separators=(",", ":"),
    ensure_ascii=False,
    allow_nan=False,
    default=_json_default,
).encode
_decode = _orjson.loads if _orjson is not None else json.loads


def _encode_line(msg: Mapping[str, Any]) -> bytes:
    """``msg`` as one request line (UTF-8 JSON and a ``\n``).

    With orjson installed it writes the line (a step of 36 numbers: about 1 µs against the
    standard library's 20 µs). The two give the same numbers (both write the shortest text
    that reads back as the same double) and the same values for numpy arrays and scalars
    (both through ``_json_default``), but orjson writes NaN and infinity as ``null`` where
    the standard library refuses them, and refuses what it cannot encode (integer keys,
    integers past 64 bits) where the standard library may not: so any line with a ``null``
    in it, and anything orjson refuses, is written by the standard library instead, with
    its errors.
    """
    if _orjson is not None:
        try:
            line = _orjson.dumps(msg, default=_json_default, option=_orjson.OPT_APPEND_NEWLINE)
        except TypeError:  # orjson.JSONEncodeError is a TypeError
            pass
        else:
            if b"null" not in line:
                return line
    return (_encode(msg) + "\n").encode()


def decode_numbers(value: Any, encoding: str, rows: Optional[int] = None) -> Any:
    """Turn an observation (or a batch's observations) from the wire into numbers.

    ``value`` is a JSON array (returned as is) or, in a packed encoding, a base64 string:
    with numpy it becomes a writable float64 array (shape ``(rows, L)`` when ``rows`` is
    given), without numpy a list of floats (a list of ``rows`` lists).
    """
    if type(value) is not str:
        return value
    raw = binascii.a2b_base64(value)
    dtype, code, width = _PACKED.get(encoding, _PACKED["f64"])
    if len(raw) % width or (rows and len(raw) % (rows * width)):
        raise ProtocolError(f"packed observation of {len(raw)} bytes does not split into {encoding} rows")
    if _np is not None:
        arr = _np.frombuffer(raw, dtype=dtype).astype(_np.float64)
        return arr.reshape(rows, -1) if rows else arr
    values = array.array(code, raw)
    if _BIG_ENDIAN:  # pragma: no cover - no big-endian CI
        values.byteswap()
    flat = values.tolist()
    if not rows:
        return flat
    width_row = len(flat) // rows
    return [flat[i * width_row : (i + 1) * width_row] for i in range(rows)]


def encode_numbers(values: Any, encoding: str) -> bytes:
    """Base64 (ASCII bytes, no newline) of ``values`` packed as ``encoding``'s floats.

    ``values`` is a sequence of numbers, a sequence of sequences (flattened row by row) or a
    numpy array.  A JSON session's base64 actions are float64.
    """
    dtype, code, _ = _PACKED.get(encoding, _PACKED["f64"])
    if _np is not None:
        raw = _np.ascontiguousarray(values, dtype=dtype).tobytes()
    else:
        flat = values
        if flat and not isinstance(flat[0], (int, float)):
            flat = [x for row in flat for x in _as_list(row)]
        packed = array.array(code, _as_list(flat))
        if _BIG_ENDIAN:  # pragma: no cover - no big-endian CI
            packed.byteswap()
        raw = packed.tobytes()
    return binascii.b2a_base64(raw, newline=False)


def _non_finite(values: Any, label: str) -> Optional[str]:
    """``"action[3] is nan"`` for the first non-finite element of ``values`` (or ``None``)."""
    for i, x in enumerate(_as_list(values)):
        if isinstance(x, (list, tuple)) or hasattr(x, "tolist") and not hasattr(x, "__float__"):
            found = _non_finite(x, f"{label}[{i}]")
            if found:
                return found
            continue
        try:
            f = float(x)
        except (TypeError, ValueError):
            continue
        if not math.isfinite(f):
            return f"{label}[{i}] is {f}"
    return None

# Linux only; None elsewhere.
_TCP_QUICKACK: Optional[int] = getattr(socket, "TCP_QUICKACK", None)
# Replies longer than this make the next read use TCP_QUICKACK (``quickack=None``).
_QUICKACK_THRESHOLD = 4096

#: How long :class:`Client` busy-waits for a reply by default before it sleeps, in seconds
#: (``spin``); the environment variable ``OCTOPUS_CLIENT_SPIN_US`` (microseconds) changes
#: it for every client of the process, ``0`` turns it off.
DEFAULT_SPIN = 150e-6


def _default_spin() -> float:
    value = os.environ.get("OCTOPUS_CLIENT_SPIN_US")
    if value is None or value.strip() == "":
        return DEFAULT_SPIN
    try:
        micros = float(value)
    except ValueError:
        raise ValueError(
            f"OCTOPUS_CLIENT_SPIN_US must be a number of microseconds, got {value!r}"
        ) from None
    if not math.isfinite(micros) or micros < 0:
        raise ValueError(f"OCTOPUS_CLIENT_SPIN_US must be >= 0, got {value!r}")
    return micros / 1e6


# Spinning needs a readiness check that never blocks whatever the socket's timeout
# (``poll`` with a zero timeout); where there is none the client always sleeps.
_HAS_POLL = hasattr(select, "poll")
_sched_yield = getattr(os, "sched_yield", lambda: None)


def _as_list(action: Action) -> list:
    """Return ``action`` as a list without copying when it already is one."""
    if type(action) is list:
        return action
    tolist = getattr(action, "tolist", None)
    if tolist is not None:
        result = tolist()
        if isinstance(result, list):
            return result
        return [result]
    return list(action)


class Client:
    """One connection to an octopus-arm server.

    Args:
        host: Server host name or address.
        port: Server TCP port.
        timeout: Seconds to wait for the connection and for each reply; ``None``
            waits forever.  When it expires :class:`ClientTimeoutError` is raised
            and the connection is closed (the late reply could not be told apart
            from the next one).
        connect: Open the connection now (default).  With ``False`` call
            :meth:`connect` later.
        max_line_bytes: Longest reply line accepted (``None``: no limit, the
            default, as the protocol puts no bound on replies).
        quickack: On Linux, set ``TCP_QUICKACK`` before reading a reply so that
            its data is acknowledged at once.  This avoids a ~40 ms stall per
            reply when a server writes one reply in several pieces without
            ``TCP_NODELAY`` (Nagle's algorithm then waits for our delayed ACK),
            which happens for large replies.  ``None`` (default): only after a
            reply longer than 4 KiB, i.e. while replies are large; ``True``:
            always; ``False``: never.  Ignored where unsupported.
        spin: Seconds to busy-wait for a reply before sleeping in ``recv``
            (default :data:`DEFAULT_SPIN`, 150 µs, or ``$OCTOPUS_CLIENT_SPIN_US``;
            ``0`` never spins).  A client that sleeps while the server steps has its
            CPU woken up for every reply, which on virtual machines costs more than a
            small environment's whole step (measured: one ``food`` connection about
            1.3x faster with the spin, BENCHMARKS.md "Python client").
            The spin is bounded and adaptive, like OpenMP's spin-then-sleep wait: it
            yields the CPU to anything else runnable (``sched_yield``) between checks,
            and it is used only while replies come back within ``spin`` of their
            request, so slow requests (big batches, a loaded machine) cost no spinning
            after the first.  Ignored where ``select.poll`` is missing.

    Raises:
        ClientConnectionError: The connection could not be opened.
        ClientTimeoutError: The connection was not accepted within ``timeout``.
    """

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        timeout: Optional[float] = DEFAULT_TIMEOUT,
        connect: bool = True,
        max_line_bytes: Optional[int] = None,
        quickack: Optional[bool] = None,
        spin: Optional[float] = None,
    ) -> None:
        if spin is None:
            spin = _default_spin()
        elif (
            isinstance(spin, bool)
            or not isinstance(spin, (int, float))
            or not (math.isfinite(spin) and spin >= 0)
        ):
            raise ValueError(f"spin must be a number of seconds >= 0, got {spin!r}")
        #: Seconds to busy-wait for a reply before sleeping (see ``spin``).
        self.spin = float(spin) if _HAS_POLL else 0.0
        # Whether the last reply came within `spin` of its request (see `_exchange`).
        self._spin_hot = True
        self._poll: Any = None
        self.host = host
        self.port = port
        self.timeout = timeout
        self.max_line_bytes = max_line_bytes
        self._quickack_mode = quickack if _TCP_QUICKACK is not None else False
        self._quickack = bool(self._quickack_mode)
        #: The data of the last successful :meth:`hello` reply.
        self.server_info: Optional[Dict[str, Any]] = None
        #: The spec of the environment made by the last successful :meth:`make`.
        self.env_spec: Optional[EnvSpec] = None
        #: The number of environments of the batch made by the last successful
        #: :meth:`make` (``None`` when it made a single environment).
        self.batch_count: Optional[int] = None
        self._sock: Optional[socket.socket] = None
        self._rfile: Any = None
        self._next_id = 0
        self._lock = threading.Lock()
        #: The encoding of the session's observations (``make``'s ``encoding``).
        self.encoding = "json"
        self._packed: Optional[str] = None
        self._action_size: Optional[int] = None
        self._last_use = time.monotonic()
        self._keepalive: Optional[float] = None
        self._keepalive_thread: Optional[threading.Thread] = None
        if connect:
            self.connect()

    # ------------------------------------------------------------------ transport

    def connect(
        self,
        host: Optional[str] = None,
        port: Optional[int] = None,
        timeout: Optional[float] = ...,  # type: ignore[assignment]
    ) -> "Client":
        """Open the connection (closing a previous one first).

        Arguments left out keep the values given to the constructor.  Returns ``self``.

        Raises:
            ClientConnectionError: The server refused or could not be reached.
            ClientTimeoutError: The connection was not accepted within the timeout.
        """
        if host is not None:
            self.host = host
        if port is not None:
            self.port = port
        if timeout is not ...:
            self.timeout = timeout
        self._abort()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        except socket.timeout as exc:
            raise ClientTimeoutError(
                f"connecting to {self.host}:{self.port} timed out after {self.timeout} s"
            ) from exc
        except OSError as exc:
            raise ClientConnectionError(
                f"cannot connect to {self.host}:{self.port}: {exc}"
            ) from exc
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:  # pragma: no cover - e.g. non-TCP sockets
            pass
        sock.settimeout(self.timeout)
        self._sock = sock
        self._rfile = sock.makefile("rb", buffering=65536)
        if _HAS_POLL:
            self._poll = select.poll()
            self._poll.register(sock, select.POLLIN)
        self._spin_hot = True
        return self

    @property
    def connected(self) -> bool:
        """Whether the connection is open (as far as the client knows)."""
        return self._sock is not None

    def settimeout(self, timeout: Optional[float]) -> None:
        """Change the per-reply timeout of the open connection (and later ones)."""
        self.timeout = timeout
        if self._sock is not None:
            self._sock.settimeout(timeout)

    def _abort(self) -> None:
        """Close the socket without the ``close`` handshake."""
        sock, rfile = self._sock, self._rfile
        self._sock = None
        self._rfile = None
        self._poll = None
        if rfile is not None:
            try:
                rfile.close()
            except OSError:  # pragma: no cover
                pass
        if sock is not None:
            try:
                sock.close()
            except OSError:  # pragma: no cover
                pass

    def _exchange(self, line: bytes) -> bytes:
        """Send one encoded line and return the reply line (with its ``\\n``)."""
        self._last_use = time.monotonic()
        sock = self._sock
        if sock is None:
            raise ClientConnectionError("the client is not connected")
        try:
            sock.sendall(line)
            spin = self.spin
            if spin:
                sent = time.perf_counter()
            if self._quickack:
                try:
                    sock.setsockopt(socket.IPPROTO_TCP, _TCP_QUICKACK, 1)
                except OSError:  # pragma: no cover - not supported here after all
                    self._quickack = self._quickack_mode = False
            if spin and self._spin_hot:
                self._spin_wait(sent + spin)
            limit = self.max_line_bytes
            raw = self._rfile.readline() if limit is None else self._rfile.readline(limit + 1)
            if self._quickack_mode is None:
                self._quickack = len(raw) > _QUICKACK_THRESHOLD
            if spin:
                self._spin_hot = time.perf_counter() - sent <= spin
        except socket.timeout as exc:
            self._abort()
            raise ClientTimeoutError(
                f"no reply from {self.host}:{self.port} within {self.timeout} s"
            ) from exc
        except (OSError, ValueError) as exc:  # ValueError: file closed under us
            self._abort()
            raise ClientConnectionError(f"connection to {self.host}:{self.port} failed: {exc}") from exc
        if raw[-1:] != b"\n":
            self._abort()
            if not raw:
                raise ClientConnectionError(
                    f"connection closed by {self.host}:{self.port} before a reply"
                )
            if self.max_line_bytes is not None and len(raw) > self.max_line_bytes:
                raise ProtocolError(f"reply line longer than {self.max_line_bytes} bytes")
            raise ClientConnectionError(
                f"connection closed by {self.host}:{self.port} in the middle of a reply"
            )
        return raw

    def _spin_wait(self, deadline: float) -> None:
        """Busy-wait until the socket has data to read or ``deadline`` (``perf_counter``)
        has passed, yielding the CPU between checks.

        NOTE: only the kernel's buffer is checked, not the reader's: the reader is empty
        here because requests and replies alternate one at a time."""
        poll = self._poll.poll
        clock = time.perf_counter
        while not poll(0):
            if clock() >= deadline:
                return
            _sched_yield()

    def _decode_reply(self, raw: bytes) -> Dict[str, Any]:
        try:
            reply = _decode(raw)
        except ValueError as exc:
            self._abort()
            raise ProtocolError(f"reply is not valid JSON: {raw[:200]!r}") from exc
        if type(reply) is not dict:
            self._abort()
            raise ProtocolError(f"reply is not a JSON object: {raw[:200]!r}")
        return reply

    def request(self, command: str, data: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
        """Send one request and return the ``data`` of its successful reply.

        Args:
            command: The request ``type``, e.g. ``"step"``.
            data: The request ``data`` object; omitted from the request when ``None``.

        Raises:
            OctopusError: The server answered with an error reply.
            ProtocolError: The reply was malformed or did not match the request.
            ClientTimeoutError: No reply within the timeout.
            ClientConnectionError: The connection is closed or failed.
            ValueError: ``data`` holds NaN or infinity (not representable in JSON).
            TypeError: ``data`` holds something that cannot be serialised.
        """
        with self._lock:
            self._next_id += 1
            rid = self._next_id
            if data is None:
                msg: Dict[str, Any] = {"id": rid, "type": command}
            else:
                msg = {"id": rid, "type": command, "data": data}
            try:
                line = _encode_line(msg)
            except ValueError as exc:
                # The stdlib says "Out of range float values are not JSON compliant":
                # name the element instead.
                where = _non_finite(_action_of(data), "actions" if data and "actions" in data else "action")
                if where is None:
                    raise
                raise ValueError(
                    f"{where}: an action must be finite numbers in [0, 1] (JSON cannot carry "
                    "NaN or infinity)"
                ) from exc
            return self._roundtrip(line, rid, command)

    def _roundtrip(self, line: bytes, rid: int, command: str) -> Dict[str, Any]:
        """Exchange an encoded request with id ``rid`` (the lock held) and check its reply."""
        raw = self._exchange(line)
        reply = self._decode_reply(raw)
        if "error" in reply:
            err = reply["error"]
            reply_id = reply.get("id")
            if reply_id is not None and reply_id != rid:
                self._abort()
                raise ProtocolError(f"error reply id {reply_id!r} does not match request id {rid}")
            if type(err) is not dict or type(err.get("code")) is not str:
                self._abort()
                raise ProtocolError(f"malformed error object: {err!r}")
            code = err["code"]
            if (reply_id is None and code in CLOSING_CODES) or code in ALWAYS_CLOSING_CODES:
                # A framing or unsolicited error, or a contained server bug: the
                # server closes the connection after this line.
                self._abort()
            raise OctopusError(code, str(err.get("message", "")), reply_id, reply)
        if reply.get("id") != rid:
            self._abort()
            raise ProtocolError(f"reply id {reply.get('id')!r} does not match request id {rid}")
        if reply.get("type") != command:
            self._abort()
            raise ProtocolError(f"reply type {reply.get('type')!r} does not match request type {command!r}")
        result = reply.get("data", {})
        if type(result) is not dict:
            self._abort()
            raise ProtocolError(f"reply data is not an object: {result!r}")
        return result

    def raw_exchange(self, line: Union[bytes, str]) -> Dict[str, Any]:
        """Send ``line`` verbatim (a ``\\n`` is appended if missing) and return the decoded reply.

        No id or type checks are made and error replies are returned, not raised; meant
        for debugging and protocol tests.
        """
        if isinstance(line, str):
            line = line.encode()
        if not line.endswith(b"\n"):
            line += b"\n"
        with self._lock:
            return self._decode_reply(self._exchange(line))

    # ------------------------------------------------------------------ commands

    def hello(
        self,
        protocol: int = PROTOCOL_VERSION,
        client: str = CLIENT_NAME,
        token: Optional[str] = None,
        agent: Optional[str] = None,
    ) -> Dict[str, Any]:
        """Introduce the client; returns the server's description.

        Optional in protocol 1, unless the server was started with an access
        token: then a ``hello`` carrying ``token`` must come first.  The reply
        holds ``server``, ``version``, ``protocol``, ``session``, ``scenes``,
        ``default_scene``, ``capabilities`` and ``limits``; it is also kept in
        :attr:`server_info`.

        On an evaluation server (protocol section 10) ``agent`` names the agent
        in the results log, and the reply's ``evaluation`` object holds the
        suite's plan and the first episode (``evaluation["started"]``).

        Raises:
            OctopusError: ``version_mismatch`` if the server does not speak
                ``protocol``; ``unauthorized`` for a missing or wrong token.
        """
        data: Dict[str, Any] = {"protocol": protocol, "client": client}
        if token is not None:
            data["token"] = token
        if agent is not None:
            data["agent"] = agent
        info = self.request("hello", data)
        self.server_info = info
        return info

    def make(
        self,
        scene: Union[str, Mapping[str, Any], None] = None,
        *,
        overrides: Optional[Mapping[str, float]] = None,
        schedule: Optional[str] = None,
        clamp_actions: Optional[bool] = None,
        count: Optional[int] = None,
        autoreset: Optional[str] = None,
        encoding: Optional[str] = None,
        **extra: Any,
    ) -> EnvSpec:
        """Create the connection's environment (replacing any previous one).

        Args:
            scene: A built-in scene name (``"food"``, ``"target"``, ...), an inline
                scene object, or ``None`` for the server's default scene.
            overrides: Scene constants to override, e.g. ``{"pressure": 12.0}``.
            schedule: A named integration schedule instead of the scene's own
                integrator, over the same action duration (protocol 4.2):
                ``"rk4_25"`` (the 2006 setting) or ``"symplectic_euler_75"`` (as
                accurate on the legacy scenes with 75 force evaluations per action
                instead of 100).
            clamp_actions: Clamp out-of-range actions to [0, 1] instead of
                rejecting them with ``bad_action``.
            count: Make a batch of this many environments of the scene instead
                of one (protocol 4.10); use :meth:`reset_batch`,
                :meth:`step_batch` and :meth:`observe_batch` with it.
            autoreset: A batch's autoreset mode, ``"next_step"`` (the server's
                default, Gymnasium's ``NEXT_STEP``), ``"same_step"`` (SB3's
                convention: the ending step resets, its observation goes into the
                info's ``final_observation``) or ``"disabled"``.
            encoding: ``"json"`` (arrays of numbers), ``"f64"`` (base64 of packed
                float64, bit-exact), ``"f32"`` (base64 of float32, lossy), ``"auto"``
                (``"f64"`` when the server's ``hello`` listed ``"encoding"``), or
                ``None`` (the server's default, JSON).  With a packed encoding
                observations come back as numpy float64 arrays (lists without numpy)
                and actions are sent packed too; see :attr:`encoding`.
            **extra: Further ``make`` fields, passed through unchanged.

        Returns:
            The environment's spec (also kept in :attr:`env_spec`); for a batch,
            the spec of each of its environments (the count is kept in
            :attr:`batch_count`).

        Raises:
            OctopusError: ``unknown_scene``, ``invalid_scene``, ``bad_request``, ...
        """
        data: Dict[str, Any] = {}
        if scene is not None:
            data["scene"] = scene
        if overrides is not None:
            data["overrides"] = dict(overrides)
        if schedule is not None:
            data["schedule"] = schedule
        if clamp_actions is not None:
            data["clamp_actions"] = bool(clamp_actions)
        if count is not None:
            data["count"] = int(count)
        if autoreset is not None:
            data["autoreset"] = autoreset
        if encoding == "auto":
            encoding = "f64" if self.supports("encoding") else None
        if encoding is not None:
            if encoding not in ENCODINGS:
                raise ValueError(f"encoding must be one of {', '.join(ENCODINGS)} or 'auto', got {encoding!r}")
            data["encoding"] = encoding
        data.update(extra)
        reply = self.request("make", data)
        spec = reply.get("spec")
        if type(spec) is not dict:
            raise ProtocolError(f"make reply has no spec object: {reply!r}")
        self.env_spec = spec  # type: ignore[assignment]
        self.batch_count = reply.get("count")
        self.encoding = reply.get("encoding") or "json"
        self._packed = self.encoding if self.encoding in _PACKED else None
        try:
            size = 1
            for d in spec["action_space"]["shape"]:
                size *= int(d)
            self._action_size: Optional[int] = size
        except (KeyError, TypeError, ValueError):
            self._action_size = None
        return spec  # type: ignore[return-value]

    def _packable(self, values: Any, rows: Optional[int]) -> Any:
        """``values`` ready to pack when they have the session's action shape (``rows``
        actions, or one when ``None``), else ``None`` (then they go as JSON)."""
        size = getattr(self, "_action_size", None)
        if size is None:
            return None
        shape = (size,) if rows is None else (rows, size)
        if _np is not None:
            try:
                arr = _np.asarray(values, dtype=_np.float64)
            except (TypeError, ValueError):
                return None
            return arr if arr.shape == shape else None
        try:
            flat = [float(x) for x in _as_list(values)] if rows is None else [
                float(x) for row in _as_list(values) for x in _as_list(row)
            ]
        except (TypeError, ValueError):
            return None
        if rows is not None and (len(_as_list(values)) != rows or any(len(_as_list(r)) != size for r in _as_list(values))):
            return None
        return flat if len(flat) == size * (rows or 1) else None

    def supports(self, capability: str) -> bool:
        """Whether the server listed ``capability`` in its ``hello`` reply (``False`` before
        :meth:`hello`)."""
        info = self.server_info
        return bool(info) and capability in (info.get("capabilities") or ())

    def spec(self) -> EnvSpec:
        """Return the spec of the connection's environment (the ``spec`` command)."""
        spec = self.request("spec").get("spec")
        if type(spec) is not dict:
            raise ProtocolError("spec reply has no spec object")
        self.env_spec = spec  # type: ignore[assignment]
        return spec

    def reset(
        self,
        seed: Optional[int] = None,
        options: Optional[Mapping[str, Any]] = None,
    ) -> ResetResult:
        """Start a new episode; returns ``(observation, info)``.

        Args:
            seed: Seed of the episode's randomness, 0 to 2**64 - 1.  ``None`` keeps
                the seed in force (the last one given, or 0) and starts its next
                episode.  ``info`` reports ``seed`` and ``episode`` (episodes since
                that seed was given, 0 for the first).
            options: Reset options, e.g. ``{"base_angle": 0.1}``,
                ``{"food_positions": [[x, y], ...]}`` or
                ``{"target_positions": [[x, y], ...]}``.

        Raises:
            OctopusError: ``no_env`` before :meth:`make`, ``bad_request`` for bad options.
        """
        data: Dict[str, Any] = {}
        if seed is not None:
            data["seed"] = seed
        if options is not None:
            data["options"] = options
        reply = self.request("reset", data)
        if "observation" not in reply:
            raise ProtocolError(f"reset reply lacks field 'observation': {reply!r}")
        return decode_numbers(reply["observation"], self.encoding), reply.get("info", {})

    def step(self, action: Action) -> StepResult:
        """Apply one action; returns ``(observation, reward, terminated, truncated, info)``.

        Args:
            action: One number in [0, 1] per action dimension (a list, tuple or numpy array).

        Raises:
            OctopusError: ``bad_action`` (naming the bad element), ``no_episode``,
                ``episode_over``, ``no_env``.
            ValueError: The action holds NaN or infinity and could not be packed (the
                message names the element).

        In a packed session an action of the right shape is sent as base64 (the server
        names a NaN by index); anything else is sent as a JSON array, so that the
        server's ``bad_action`` names what is wrong exactly as in a JSON session.
        """
        packed = self._packed
        values = None if packed is None else self._packable(action, None)
        if values is None:
            reply = self.request("step", {"action": _as_list(action)})
        else:
            # The hot path: no dict, no JSON encoder, one format of ready bytes.
            payload = encode_numbers(values, packed)
            with self._lock:
                self._next_id += 1
                rid = self._next_id
                line = b'{"id":%d,"type":"step","data":{"action":"%s"}}\n' % (rid, payload)
                reply = self._roundtrip(line, rid, "step")
        try:
            return (
                decode_numbers(reply["observation"], self.encoding),
                reply["reward"],
                reply["terminated"],
                reply["truncated"],
                reply.get("info", {}),
            )
        except KeyError as exc:
            raise ProtocolError(f"step reply lacks field {exc}: {reply!r}") from None

    def reset_batch(
        self,
        seed: Union[int, Sequence[Optional[int]], None] = None,
        options: Optional[Mapping[str, Any]] = None,
        mask: Optional[Sequence[bool]] = None,
    ) -> BatchResetResult:
        """Start a new episode in every environment of a batch (or those of ``mask``).

        Args:
            seed: ``None`` (each environment keeps its seed in force and starts
                its next episode), an integer ``s`` (environment ``i`` gets
                ``s + i``), or a list with one seed (or ``None``) per environment.
            options: Reset options, the same for every environment.
            mask: Reset only the environments whose entry is true (protocol 4.10,
                capability ``"partial_reset"``); the others keep their episode, their
                observation is the current one and their info ``None``.  With a list
                of seeds, the seeds of the others must be ``None``.

        Returns:
            ``(observations, infos)``, one entry per environment.

        Raises:
            OctopusError: ``no_env``; ``bad_request`` for a wrong number of seeds,
                bad options, or a session with a single environment.
        """
        data: Dict[str, Any] = {}
        if seed is not None:
            try:
                data["seed"] = operator.index(seed)  # an int, or a numpy integer
            except TypeError:
                data["seeds"] = [None if s is None else operator.index(s) for s in _as_list(seed)]
        if options is not None:
            data["options"] = options
        if mask is not None:
            data["mask"] = [bool(m) for m in _as_list(mask)]
        reply = self.request("reset", data)
        try:
            return decode_numbers(reply["observations"], self.encoding, self.batch_count), reply["infos"]
        except KeyError as exc:
            raise ProtocolError(f"batch reset reply lacks field {exc}: {reply!r}") from None

    def step_batch(self, actions: Any) -> BatchStepResult:
        """Step every environment of a batch, environment ``i`` with ``actions[i]``.

        Args:
            actions: One action per environment: a list of lists, or a 2-D numpy
                array of shape ``(count, action_dim)``.

        Returns:
            ``(observations, rewards, terminated, truncated, infos)``, each a list
            with one entry per environment (observations: a ``(count, L)`` float64
            array in a packed encoding, with numpy).  With ``next_step`` autoreset an
            environment whose episode ended on the previous step is reset instead
            (reward 0, its info's ``autoreset`` holds the new seed and episode); with
            ``same_step`` the ending step resets it, its observation is the new
            episode's first and its info's ``final_observation`` the ending one
            (decoded, see :meth:`final_observation`).

        Raises:
            OctopusError: ``bad_action`` naming the environment (nothing steps),
                ``no_episode``, ``episode_over`` (autoreset disabled), ``no_env``.
            ValueError: NaN or infinity that could not be packed (named).
        """
        packed = self._packed
        values = None if packed is None else self._packable(actions, self.batch_count)
        if values is None:
            reply = self.request("step", {"actions": [_as_list(a) for a in _as_list(actions)]})
        else:
            payload = encode_numbers(values, packed)
            with self._lock:
                self._next_id += 1
                rid = self._next_id
                line = b'{"id":%d,"type":"step","data":{"actions":"%s"}}\n' % (rid, payload)
                reply = self._roundtrip(line, rid, "step")
        try:
            return (
                decode_numbers(reply["observations"], self.encoding, self.batch_count),
                reply["rewards"],
                reply["terminated"],
                reply["truncated"],
                reply["infos"],
            )
        except KeyError as exc:
            raise ProtocolError(f"batch step reply lacks field {exc}: {reply!r}") from None

    def observe_batch(self) -> List[Observation]:
        """Return the current observation of every environment of a batch."""
        reply = self.request("observe")
        if "observations" not in reply:
            raise ProtocolError(f"observe reply lacks field 'observations': {reply!r}")
        return decode_numbers(reply["observations"], self.encoding, self.batch_count)

    def observe(self) -> Observation:
        """Return the current observation without advancing the simulation."""
        reply = self.request("observe")
        if "observation" not in reply:
            raise ProtocolError(f"observe reply lacks field 'observation': {reply!r}")
        return decode_numbers(reply["observation"], self.encoding)

    def final_observation(self, info: Mapping[str, Any]) -> Any:
        """The decoded ``final_observation`` of a same-step batch info (``None`` if absent)."""
        value = info.get("final_observation")
        return None if value is None else decode_numbers(value, self.encoding)

    def get_state(self) -> Any:
        """Return the environment's complete state (an opaque JSON value)."""
        reply = self.request("get_state")
        if "state" not in reply:
            raise ProtocolError(f"get_state reply lacks field 'state': {reply!r}")
        return reply["state"]

    def set_state(self, state: Any) -> None:
        """Restore a state previously returned by :meth:`get_state`."""
        self.request("set_state", {"state": state})

    def close(self) -> None:
        """Say ``close`` to the server and close the connection.

        Safe to call more than once; errors during the handshake are ignored.
        """
        if self._sock is None:
            return
        try:
            self.request("close")
        except (OctopusError, ProtocolError, ClientConnectionError, ClientTimeoutError):
            pass
        finally:
            self._abort()

    # ------------------------------------------------------------------ keep-alive

    def keep_alive(self, interval: Optional[float]) -> None:
        """Send a cheap request whenever the connection has been idle for ``interval`` s.

        A server closes sessions idle longer than its ``idle_timeout_s`` (``hello``'s
        ``limits``; ``octopus serve --idle-timeout``, 300 s by default).  A notebook that
        pauses between cells would lose its environment; with a keep-alive below that
        timeout a background thread sends ``spec`` on the idle connection (any reply,
        even an error, counts as activity).  ``None`` or ``0`` stops it.  The thread holds
        only a weak reference, so it never keeps the client alive.
        """
        self._keepalive = interval if interval and interval > 0 else None
        if self._keepalive is None or (self._keepalive_thread and self._keepalive_thread.is_alive()):
            return
        thread = threading.Thread(
            target=_keep_alive_loop, args=(weakref.ref(self),), name="octopus-keepalive", daemon=True
        )
        self._keepalive_thread = thread
        thread.start()

    def _ping(self) -> None:
        """One keep-alive request, unless the connection is busy or closed."""
        if self._sock is None or not self._lock.acquire(blocking=False):
            return
        try:
            self._next_id += 1
            rid = self._next_id
            try:
                self._roundtrip(b'{"id":%d,"type":"spec"}\n' % rid, rid, "spec")
            except OctopusError:
                pass
        except (ClientConnectionError, ClientTimeoutError, ProtocolError):
            pass  # the connection is closed now; the next request says so
        finally:
            self._lock.release()

    # ------------------------------------------------------------------ niceties

    def __enter__(self) -> "Client":
        if self._sock is None:
            self.connect()
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self._abort()
        except Exception:
            pass

    def __repr__(self) -> str:
        state = "connected" if self._sock is not None else "closed"
        return f"<Client {self.host}:{self.port} {state}>"


def _action_of(data: Any) -> Any:
    """The action(s) of a request's data, for naming a non-finite element."""
    if isinstance(data, Mapping):
        return data.get("action", data.get("actions", ()))
    return ()


def _keep_alive_loop(ref: "weakref.ReferenceType[Client]") -> None:
    """Body of the keep-alive thread: ping the client while it lives and wants it."""
    while True:
        client = ref()
        if client is None or client._keepalive is None:
            return
        interval = client._keepalive
        idle = time.monotonic() - client._last_use
        if idle >= interval and client._sock is not None:
            client._ping()
            wait = interval
        else:
            wait = max(interval - idle, 0.05)
        del client
        time.sleep(wait)


def connect(
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    timeout: Optional[float] = DEFAULT_TIMEOUT,
) -> Client:
    """Open a :class:`Client` connected to ``host:port``."""
    return Client(host, port, timeout=timeout)
