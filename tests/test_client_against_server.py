"""The Python client's error types and timeouts against the real server."""

from __future__ import annotations

import signal
import socket
import time

import pytest

from octopus_arm import (
    Client,
    ClientConnectionError,
    ClientTimeoutError,
    OctopusArmError,
    OctopusError,
    ProtocolError,
)


def test_error_reply_is_octopus_error_and_client_stays_usable(client):
    with pytest.raises(OctopusError) as info:
        client.reset()
    assert info.value.code == "no_env" and info.value.message
    assert isinstance(info.value, OctopusArmError)
    assert not isinstance(info.value, (ProtocolError, ConnectionError, TimeoutError))
    assert client.connected
    client.make("target")
    with pytest.raises(OctopusError) as info:
        client.step([0.5] * 3)
    assert info.value.code == "bad_action" and info.value.request_id is not None
    client.reset(seed=1)
    assert client.step([0.5] * 30)[4]["elapsed_steps"] == 1


def test_version_mismatch_through_the_client(client):
    with pytest.raises(OctopusError) as info:
        client.hello(protocol=2)
    assert info.value.code == "version_mismatch"
    assert client.hello()["protocol"] == 1


def test_request_after_close_is_connection_error(server):
    c = server.client()
    c.close()
    with pytest.raises(ClientConnectionError):
        c.observe()


def test_server_side_close_is_seen_as_connection_error(client):
    client.request("close")  # the raw command, without the client's own bookkeeping
    with pytest.raises(ClientConnectionError):
        for _ in range(3):  # the first send may still succeed; the read then sees EOF
            client.hello()


def test_connection_refused_is_connection_error():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(ClientConnectionError):
        Client("127.0.0.1", port, timeout=2)


def test_timeout_when_the_server_does_not_answer(start_server):
    srv = start_server()
    c = srv.client(timeout=0.5)
    c.make("food")
    srv.proc.send_signal(signal.SIGSTOP)
    try:
        # kill() returns before the process has stopped: wait until it has (state T), or a
        # request sent meanwhile may still be answered.
        deadline = time.monotonic() + 30
        while open(f"/proc/{srv.proc.pid}/stat").read().rsplit(")", 1)[1].split()[0] != "T":
            assert time.monotonic() < deadline, "the server never stopped"
            time.sleep(0.01)
        t0 = time.monotonic()
        with pytest.raises(ClientTimeoutError) as info:
            c.observe()
        elapsed = time.monotonic() - t0
    finally:
        srv.proc.send_signal(signal.SIGCONT)
    assert 0.45 <= elapsed < 3.0, elapsed
    assert isinstance(info.value, TimeoutError) and not isinstance(info.value, OctopusError)
    assert not c.connected
    # the server is fine afterwards: a new connection works
    with srv.client(timeout=10) as again:
        again.make("food")
        assert len(again.observe()) == 106


def test_unsolicited_idle_timeout_surfaces_as_octopus_error(start_server):
    srv = start_server("--idle-timeout", "1")
    c = srv.client(timeout=10)
    c.hello()
    time.sleep(2.0)
    with pytest.raises((OctopusError, ClientConnectionError)) as info:
        c.hello()
    if isinstance(info.value, OctopusError):
        assert info.value.code == "timeout"
    assert not c.connected


def test_busy_surfaces_as_octopus_error(start_server):
    srv = start_server("--max-connections", "1")
    with srv.client() as first:
        first.hello()
        second = Client(srv.host, srv.port, timeout=10)
        time.sleep(0.2)  # let the unsolicited `busy` line arrive before the request
        with pytest.raises((OctopusError, ClientConnectionError)) as info:
            second.hello()
        if isinstance(info.value, OctopusError):
            assert info.value.code == "busy"
        assert not second.connected
        assert first.hello()["server"] == "octopus-arm"


def test_large_replies_are_read(client):
    from octopus_scenes import mini_target_scene

    spec = client.make(mini_target_scene(compartments=900, time_limit=10))
    assert spec["action_space"]["shape"] == [2700]
    obs, _ = client.reset(seed=1)
    assert len(obs) == 2 + 8 * 900
    client.step([0.5] * 2700)
    state = client.get_state()
    client.set_state(state)
    assert client.get_state() == state


def test_nan_action_never_reaches_the_server(client):
    client.make("target")
    client.reset(seed=1)
    with pytest.raises(ValueError):
        client.step([float("nan")] * 30)
    assert client.step([0.5] * 30)[4]["elapsed_steps"] == 1


def test_client_avoids_the_delayed_ack_stall_on_large_replies(client):
    """With quickack=None the client turns TCP_QUICKACK on once replies are large, so a
    server that splits big replies into several writes (without TCP_NODELAY) costs no 40 ms
    per step."""
    from octopus_scenes import mini_target_scene

    client.make(mini_target_scene(compartments=60, time_limit=1000))
    client.reset(seed=1)
    client.step([0.5] * 180)  # the first large reply switches TCP_QUICKACK on
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        client.step([0.5] * 180)
        times.append(time.perf_counter() - t0)
    median = sorted(times)[len(times) // 2]
    assert median < 0.025, f"steps took {[round(x * 1e3, 1) for x in times]} ms"
