"""Fixtures for the integration tests: the real `octopus` server binary.

``server`` is one ``octopus serve --port 0`` for the whole test session; ``start_server``
starts private servers with extra flags.  The binary is ``target/release/octopus`` or
``$OCTOPUS_BIN``; it is not built here (run ``cargo build --release -p octopus-cli``), and a
missing binary fails the tests that need it with a message saying so.
"""

from __future__ import annotations

from typing import Any, Iterator, List

import pytest

from octopus_harness import RawConn, Server
from octopus_arm import Client


@pytest.fixture(scope="session")
def server() -> Iterator[Server]:
    """The shared server with default settings."""
    srv = Server("--log-level", "warn")
    yield srv
    srv.close()


@pytest.fixture
def start_server() -> Iterator[Any]:
    """Factory for a private server with extra flags; stopped after the test."""
    started: List[Server] = []

    def start(*args: str) -> Server:
        srv = Server(*args)
        started.append(srv)
        return srv

    yield start
    for srv in started:
        srv.close()


@pytest.fixture
def client(server: Server) -> Iterator[Client]:
    c = server.client()
    yield c
    c.close()


@pytest.fixture
def raw(server: Server) -> Iterator[RawConn]:
    conn = server.raw()
    yield conn
    conn.close()
