"""Python client for the octopus-arm environment server.

* :class:`Client` -- a dependency-free client of the line-delimited JSON protocol.
* :mod:`octopus_arm.gym` -- a Gymnasium environment built on it (needs the ``gym`` extra).
* :mod:`octopus_arm.vector` -- a Gymnasium vector environment: N arms stepped by the server as
  one batch over one connection (needs the ``gym`` extra).
"""

from .client import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    DEFAULT_TIMEOUT,
    PROTOCOL_VERSION,
    BoxSpace,
    Client,
    EnvSpec,
    StepInfo,
    connect,
)
from .errors import (
    ERROR_CODES,
    ClientConnectionError,
    ClientTimeoutError,
    OctopusArmError,
    OctopusError,
    ProtocolError,
)

__version__ = "0.1.0"

__all__ = [
    "Client",
    "connect",
    "BoxSpace",
    "EnvSpec",
    "StepInfo",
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
