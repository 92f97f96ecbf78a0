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
        spec = c.make("food")
        obs, info = c.reset(seed=1)
        action = [0.5] * spec["action_space"]["shape"][0]
        obs, reward, terminated, truncated, info = c.step(action)
"""

from __future__ import annotations

import json
import socket
import sys
import threading
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from .errors import ClientConnectionError, ClientTimeoutError, OctopusError, ProtocolError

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

CLIENT_NAME = "octopus_arm-python/0.1.0"

Observation = List[float]
ResetResult = Tuple[Observation, Dict[str, Any]]
StepResult = Tuple[Observation, float, bool, bool, Dict[str, Any]]
Action = Union[Sequence[float], Any]  # any sequence of numbers or an object with .tolist()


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
_decode = json.loads

# Linux only; None elsewhere.
_TCP_QUICKACK: Optional[int] = getattr(socket, "TCP_QUICKACK", None)
# Replies longer than this make the next read use TCP_QUICKACK (``quickack=None``).
_QUICKACK_THRESHOLD = 4096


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
    ) -> None:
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
        self._sock: Optional[socket.socket] = None
        self._rfile: Any = None
        self._next_id = 0
        self._lock = threading.Lock()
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
        sock = self._sock
        if sock is None:
            raise ClientConnectionError("the client is not connected")
        try:
            sock.sendall(line)
            if self._quickack:
                try:
                    sock.setsockopt(socket.IPPROTO_TCP, _TCP_QUICKACK, 1)
                except OSError:  # pragma: no cover - not supported here after all
                    self._quickack = self._quickack_mode = False
            limit = self.max_line_bytes
            raw = self._rfile.readline() if limit is None else self._rfile.readline(limit + 1)
            if self._quickack_mode is None:
                self._quickack = len(raw) > _QUICKACK_THRESHOLD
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
            line = (_encode(msg) + "\n").encode()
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
                if reply_id is None and code in CLOSING_CODES:
                    # A framing or unsolicited error: the server closes the connection.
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
        clamp_actions: Optional[bool] = None,
        **extra: Any,
    ) -> EnvSpec:
        """Create the connection's environment (replacing any previous one).

        Args:
            scene: A built-in scene name (``"food"``, ``"target"``, ...), an inline
                scene object, or ``None`` for the server's default scene.
            overrides: Scene constants to override, e.g. ``{"pressure": 12.0}``.
            clamp_actions: Clamp out-of-range actions to [0, 1] instead of
                rejecting them with ``bad_action``.
            **extra: Further ``make`` fields, passed through unchanged.

        Returns:
            The environment's spec (also kept in :attr:`env_spec`).

        Raises:
            OctopusError: ``unknown_scene``, ``invalid_scene``, ``bad_request``, ...
        """
        data: Dict[str, Any] = {}
        if scene is not None:
            data["scene"] = scene
        if overrides is not None:
            data["overrides"] = dict(overrides)
        if clamp_actions is not None:
            data["clamp_actions"] = bool(clamp_actions)
        data.update(extra)
        reply = self.request("make", data)
        spec = reply.get("spec")
        if type(spec) is not dict:
            raise ProtocolError(f"make reply has no spec object: {reply!r}")
        self.env_spec = spec  # type: ignore[assignment]
        return spec  # type: ignore[return-value]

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
        return reply["observation"], reply.get("info", {})

    def step(self, action: Action) -> StepResult:
        """Apply one action; returns ``(observation, reward, terminated, truncated, info)``.

        Args:
            action: One number in [0, 1] per action dimension (a list, tuple or numpy array).

        Raises:
            OctopusError: ``bad_action``, ``no_episode``, ``episode_over``, ``no_env``.
            ValueError: The action holds NaN or infinity.
        """
        reply = self.request("step", {"action": _as_list(action)})
        try:
            return (
                reply["observation"],
                reply["reward"],
                reply["terminated"],
                reply["truncated"],
                reply.get("info", {}),
            )
        except KeyError as exc:
            raise ProtocolError(f"step reply lacks field {exc}: {reply!r}") from None

    def observe(self) -> Observation:
        """Return the current observation without advancing the simulation."""
        reply = self.request("observe")
        if "observation" not in reply:
            raise ProtocolError(f"observe reply lacks field 'observation': {reply!r}")
        return reply["observation"]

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


def connect(
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    timeout: Optional[float] = DEFAULT_TIMEOUT,
) -> Client:
    """Open a :class:`Client` connected to ``host:port``."""
    return Client(host, port, timeout=timeout)
