"""Exception types raised by the octopus-arm client.

The hierarchy separates three different kinds of failure:

* :class:`OctopusError` -- the server understood the request and answered with an
  error reply (``{"error": {"code": ..., "message": ...}}``).  The connection is still
  usable afterwards.
* :class:`ProtocolError` -- the server sent something that is not a valid reply
  (not JSON, not an object, wrong id, ...).  The connection is closed.
* :class:`ClientConnectionError` / :class:`ClientTimeoutError` -- the transport
  failed: the connection could not be made, was closed or reset, or no reply arrived
  within the timeout.  The connection is closed.

All of them derive from :class:`OctopusArmError`.
"""

from __future__ import annotations

from typing import Any, Optional

__all__ = [
    "OctopusArmError",
    "OctopusError",
    "ProtocolError",
    "ClientConnectionError",
    "ClientTimeoutError",
    "ERROR_CODES",
]

#: Every error code of protocol version 1.
ERROR_CODES = frozenset(
    {
        "bad_json",
        "bad_frame",
        "unknown_command",
        "bad_request",
        "bad_action",
        "no_env",
        "no_episode",
        "episode_over",
        "unknown_scene",
        "invalid_scene",
        "version_mismatch",
        "too_large",
        "busy",
        "timeout",
        "internal",
        "shutting_down",
        "unauthorized",
        "forbidden",
        "think_time_exceeded",
        "over_budget",
        "deadline_exceeded",
    }
)


class OctopusArmError(Exception):
    """Base class of every exception raised by :mod:`octopus_arm`."""


class OctopusError(OctopusArmError):
    """The server answered a request with an error reply.

    Attributes:
        code: The machine-readable error code, e.g. ``"bad_action"``.
        message: The human-readable message sent by the server.
        request_id: The ``id`` echoed in the error reply (``None`` if absent).
        reply: The whole decoded reply object.
    """

    def __init__(
        self,
        code: str,
        message: str,
        request_id: Any = None,
        reply: Optional[dict] = None,
    ) -> None:
        super().__init__(code, message)
        self.code = code
        self.message = message
        self.request_id = request_id
        self.reply = reply if reply is not None else {}

    def __str__(self) -> str:
        return f"{self.code}: {self.message}"

    def __repr__(self) -> str:
        return f"OctopusError({self.code!r}, {self.message!r})"


class ProtocolError(OctopusArmError):
    """The server sent a reply that violates the protocol (the connection is closed)."""


class ClientConnectionError(OctopusArmError, ConnectionError):
    """The connection could not be opened, was closed by the peer, or is not open."""


class ClientTimeoutError(OctopusArmError, TimeoutError):
    """No complete reply arrived within the client's timeout (the connection is closed)."""
