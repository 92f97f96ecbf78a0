"""The client's compact encoding, NaN messages and keep-alive against the fake server."""

from __future__ import annotations

import base64
import json
import struct
import time

import pytest

import octopus_arm.client as client_module
from octopus_arm import Client, decode_numbers, encode_numbers

from fake_server import ACT_DIM, OBS_DIM, FakeServer, fake_env_handler

np = pytest.importorskip("numpy")


@pytest.fixture
def server():
    with FakeServer(fake_env_handler(capabilities=["encoding"])) as srv:
        yield srv


def test_auto_picks_f64_when_offered_and_the_step_line_is_one_packed_string(server):
    c = Client(server.host, server.port, timeout=5)
    c.hello()
    c.make("fake", encoding="auto")
    assert c.encoding == "f64"
    c.reset(seed=1)
    obs, *_ = c.step(np.array([0.25, 0.5, 1.0]))
    assert obs.dtype == np.float64 and obs.shape == (OBS_DIM,)
    c.close()
    step = [json.loads(x) for x in server.received if b'"step"' in x][0]
    assert step["data"]["action"] == base64.b64encode(struct.pack("<3d", 0.25, 0.5, 1.0)).decode()
    assert list(step) == ["id", "type", "data"]


def test_auto_is_json_without_the_capability():
    with FakeServer(fake_env_handler()) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        c.hello()
        c.make("fake", encoding="auto")
        assert c.encoding == "json"
        obs, _ = c.reset(seed=1)
        assert isinstance(obs, list)
        c.close()
    make = [json.loads(x) for x in srv.received if b'"make"' in x][0]
    assert "encoding" not in make["data"]


def test_packed_and_json_sessions_see_the_same_numbers(server):
    a = Client(server.host, server.port, timeout=5)
    b = Client(server.host, server.port, timeout=5)
    a.make("fake")
    b.make("fake", encoding="f64")
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    assert struct.pack(f"<{OBS_DIM}d", *oa) == ob.tobytes()
    for _ in range(3):
        ra, rb = a.step([0.1, 0.2, 0.3]), b.step([0.1, 0.2, 0.3])
        assert struct.pack(f"<{OBS_DIM}d", *ra[0]) == rb[0].tobytes()
    a.close()
    b.close()


def test_decoding_without_numpy(monkeypatch):
    monkeypatch.setattr(client_module, "_np", None)
    text = base64.b64encode(struct.pack("<4d", 1.0, 2.0, 3.0, 4.0)).decode()
    assert decode_numbers(text, "f64") == [1.0, 2.0, 3.0, 4.0]
    assert decode_numbers(text, "f64", rows=2) == [[1.0, 2.0], [3.0, 4.0]]
    assert encode_numbers([[1.0, 2.0], [3.0, 4.0]], "f64").decode() == text
    assert encode_numbers([1.0, -2.5], "f32") == b"AACAPwAAIMA="


def test_nan_in_a_json_action_names_the_element():
    with FakeServer(fake_env_handler()) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        c.make("fake")
        c.reset(seed=0)
        with pytest.raises(ValueError, match=r"action\[1\] is nan"):
            c.step([0.5, float("nan"), 0.5])
        with pytest.raises(ValueError, match=r"actions\[2\]\[0\] is -inf"):
            c.request("step", {"actions": [[0.5], [0.5], [float("-inf")]]})
        # Nothing was sent: the session is still in step.
        assert c.step([0.5] * ACT_DIM)[4]["elapsed_steps"] == 1
        c.close()


def test_keep_alive_pings_an_idle_connection_and_stops_with_the_client(server):
    c = Client(server.host, server.port, timeout=5)
    c.make("fake")
    c.keep_alive(0.05)
    deadline = time.monotonic() + 30
    while sum(b'"spec"' in x for x in server.received) < 2:
        assert time.monotonic() < deadline, "no keep-alive pings"
        time.sleep(0.01)
    # Requests still work in between, and their replies are not confused with pings'.
    c.reset(seed=1)
    assert len(c.step([0.5] * ACT_DIM)[0]) == OBS_DIM
    c.keep_alive(None)
    c.close()
