"""Python client for the octopus-arm environment server.

* :class:`Client` -- a dependency-free client of the line-delimited JSON protocol (numpy, when
  installed, decodes the compact encoding).
* :func:`spawn_server` / :class:`LocalServer` -- run ``octopus serve`` on this machine and
  learn its address.
* :mod:`octopus_arm.gym` -- a Gymnasium environment built on it (needs the ``gym`` extra).
* :mod:`octopus_arm.vector` -- a Gymnasium vector environment: N arms stepped by the server as
  one batch over one connection (needs the ``gym`` extra).
* :mod:`octopus_arm.sb3` -- a Stable-Baselines3 ``VecEnv`` over one batch (the ``sb3`` extra).
* :mod:`octopus_arm.render` -- RGB frames drawn from observations (``render_mode="rgb_array"``).
"""

from ._version import __version__
from .client import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    DEFAULT_TIMEOUT,
    ENCODINGS,
    PROTOCOL_VERSION,
    BoxSpace,
    Client,
    EnvSpec,
    StepInfo,
    connect,
    decode_numbers,
    encode_numbers,
)
from .errors import (
    ERROR_CODES,
    ClientConnectionError,
    ClientTimeoutError,
    OctopusArmError,
    OctopusError,
    ProtocolError,
)
from .server import LocalServer, ServerStartError, find_server_binary, local_server, spawn_server

__all__ = [
    "Client",
    "connect",
    "spawn_server",
    "local_server",
    "find_server_binary",
    "LocalServer",
    "ServerStartError",
    "BoxSpace",
    "EnvSpec",
    "StepInfo",
    "ENCODINGS",
    "decode_numbers",
    "encode_numbers",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "DEFAULT_TIMEOUT",
    "PROTOCOL_VERSION",
    "ERROR_CODES",
    "OctopusArmError",
    "OctopusError",
    "ProtocolError",
    "ClientConnectionError",
    "ClientTimeoutError",
    "__version__",
]
