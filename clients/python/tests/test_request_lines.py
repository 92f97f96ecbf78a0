"""Request lines: orjson (the ``fast`` extra) and the standard library write the same requests."""

from __future__ import annotations

import json
import math

import pytest

import octopus_arm.client as client_module
from octopus_arm import Client

from fake_server import ACT_DIM, FakeServer, fake_env_handler

np = pytest.importorskip("numpy")

MESSAGES = [
    {"id": 1, "type": "step", "data": {"action": [0.1, 0.2, 1.0, 0.0, 1e-300, 5e-324, 0.30000000000000004]}},
    {"id": 2, "type": "reset", "data": {"seed": None, "options": {"food": [[1.5, -2.0]]}}},
    {"id": 3, "type": "step", "data": {"actions": np.linspace(0.0, 1.0, 12).reshape(3, 4)}},
    {"id": 4, "type": "step", "data": {"action": [np.float32(0.1), np.float64(0.7), np.int64(1)]}},
    {"id": 5, "type": "make", "data": {"scene": "food", "overrides": {"gravity": 9.81}, "count": 2}},
    {"id": 6, "type": "hello", "data": {"client": "agent \u00e9\u4e2d", "token": "null-and-void"}},
    {"id": 7, "type": "make", "data": {"overrides": {1: 2.0}}},
    {"id": 2**70, "type": "observe"},
]


def _stdlib_line(msg):
    return (client_module._encode(msg) + "\n").encode()


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: str(m["id"]))
def test_orjson_and_the_standard_library_write_the_same_request(msg):
    pytest.importorskip("orjson")
    assert client_module._orjson is not None
    fast = client_module._encode_line(msg)
    assert fast.endswith(b"\n") and fast.count(b"\n") == 1
    # Same JSON values: every double reads back to the same bits, keys in the same order.
    assert json.loads(fast) == json.loads(_stdlib_line(msg))
    assert list(json.loads(fast)) == list(json.loads(_stdlib_line(msg)))


def test_a_float32_action_goes_out_as_its_exact_double_value():
    pytest.importorskip("orjson")
    line = client_module._encode_line({"a": [np.float32(0.1)]})
    assert json.loads(line)["a"][0] == float(np.float32(0.1)) != 0.1


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("with_orjson", [True, False])
def test_non_finite_numbers_are_refused_with_or_without_orjson(monkeypatch, bad, with_orjson):
    if with_orjson:
        pytest.importorskip("orjson")
    else:
        monkeypatch.setattr(client_module, "_orjson", None)
    with pytest.raises(ValueError):
        client_module._encode_line({"id": 1, "type": "step", "data": {"action": [0.5, bad]}})


@pytest.mark.parametrize("with_orjson", [True, False])
def test_a_session_sends_the_same_lines_with_either_encoder(monkeypatch, with_orjson):
    if with_orjson:
        pytest.importorskip("orjson")
    else:
        monkeypatch.setattr(client_module, "_orjson", None)
    with FakeServer(fake_env_handler()) as srv:
        with Client(srv.host, srv.port, timeout=60) as c:
            c.make("fake")
            c.reset(seed=3)
            for k in range(5):
                c.step(np.full(ACT_DIM, k / 5, dtype=np.float32))
            with pytest.raises(ValueError, match=r"action\[1\] is nan"):
                c.step([0.5, math.nan] + [0.5] * (ACT_DIM - 2))
        srv.wait_handlers()
    steps = [json.loads(line) for line in srv.received if b'"step"' in line]
    assert len(steps) == 5, "the NaN action was not sent"
    assert [s["data"]["action"] for s in steps] == [
        [float(np.float32(k / 5))] * ACT_DIM for k in range(5)
    ]
