"""The compact encoding (PROTOCOL.md 4.12) through the Python client, against the real server:
bit-identical to JSON arrays with numpy and with the standard library alone, actions packed
too, and a NaN in an action named by its index whichever the encoding."""

from __future__ import annotations

import base64

import random
import struct

import pytest

import octopus_arm.client as client_module
from octopus_arm import OctopusError, decode_numbers, encode_numbers

np = pytest.importorskip("numpy")


def actions(n: int, count: int, seed: int = 0):
    rng = random.Random(seed)
    return [[rng.random() for _ in range(n)] for _ in range(count)]


def bits(values) -> bytes:
    return struct.pack(f"<{len(values)}d", *[float(x) for x in values])


def test_the_worked_example_of_the_protocol():
    # PROTOCOL.md 4.12: [1.0, -2.5].
    assert encode_numbers([1.0, -2.5], "f64") == b"AAAAAAAA8D8AAAAAAAAEwA=="
    assert encode_numbers([1.0, -2.5], "f32") == b"AACAPwAAIMA="
    assert list(decode_numbers("AAAAAAAA8D8AAAAAAAAEwA==", "f64")) == [1.0, -2.5]
    assert decode_numbers([1.0, -2.5], "json") == [1.0, -2.5]


def test_single_env_f64_is_bit_identical_to_json(server):
    with server.client() as j, server.client() as b:
        j.hello()
        b.hello()
        spec = j.make("food")
        assert j.encoding == "json"
        b.make("food", encoding="auto")
        assert b.encoding == "f64", "the server offers the encoding and numpy is here"
        n = spec["action_space"]["shape"][0]
        oj, _ = j.reset(seed=5)
        ob, _ = b.reset(seed=5)
        assert isinstance(oj, list) and isinstance(ob, np.ndarray) and ob.dtype == np.float64
        assert bits(oj) == ob.tobytes()
        for a in actions(n, 20):
            rj = j.step(a)
            rb = b.step(np.array(a))
            assert bits(rj[0]) == rb[0].tobytes()
            assert rj[1:] == rb[1:]
        assert bits(j.observe()) == b.observe().tobytes()


def test_batch_f64_is_bit_identical_to_json_and_one_string_on_the_wire(server):
    with server.client() as j, server.client() as b:
        b.hello()
        spec = j.make("food", count=3)
        b.make("food", count=3, encoding="f64")
        n = spec["action_space"]["shape"][0]
        oj, ij = j.reset_batch(seed=9)
        ob, ib = b.reset_batch(seed=9)
        assert ob.shape == (3, len(oj[0])) and ij == ib
        assert b"".join(bits(row) for row in oj) == ob.tobytes()
        for k in range(10):
            acts = actions(n, 3, seed=k)
            rj = j.step_batch(acts)
            rb = b.step_batch(np.array(acts))
            assert b"".join(bits(row) for row in rj[0]) == rb[0].tobytes()
            assert rj[1:] == rb[1:]
        # The batch's observations are one base64 string of N x L values on the wire.
        raw = b.raw_exchange('{"id":"x","type":"observe"}')["data"]["observations"]
        assert isinstance(raw, str) and len(base64.b64decode(raw)) == ob.size * 8


def test_the_stdlib_fallback_decodes_the_same_bits(server, monkeypatch):
    with server.client() as ref:
        spec = ref.make("target")
        n = spec["action_space"]["shape"][0]
        want, _ = ref.reset(seed=2)
        step_want = ref.step([0.3] * n)[0]
    monkeypatch.setattr(client_module, "_np", None)
    with server.client() as c:
        c.make("target", encoding="f64")
        got, _ = c.reset(seed=2)
        assert isinstance(got, list) and bits(got) == bits(want)
        step_got = c.step([0.3] * n)[0]
        assert isinstance(step_got, list) and bits(step_got) == bits(step_want)
        c.make("target", count=2, encoding="f64")
        rows, _ = c.reset_batch(seed=2)
        assert len(rows) == 2 and bits(rows[0]) == bits(want)
        rows = c.step_batch([[0.3] * n, [0.3] * n])[0]
        assert bits(rows[0]) == bits(step_want)


def test_f32_is_each_value_rounded_to_binary32(server):
    with server.client() as j, server.client() as f:
        j.make("food")
        f.make("food", encoding="f32")
        oj, _ = j.reset(seed=1)
        of, _ = f.reset(seed=1)
        np.testing.assert_array_equal(of, np.array(oj, dtype=np.float32).astype(np.float64))


@pytest.mark.parametrize("encoding", ["json", "f64"])
def test_nan_in_an_action_is_named_by_index(server, encoding):
    with server.client() as c:
        spec = c.make("food", encoding=encoding)
        n = spec["action_space"]["shape"][0]
        c.reset(seed=0)
        bad = [0.5] * n
        bad[7] = float("nan")
        if encoding == "json":
            with pytest.raises(ValueError, match=r"action\[7\] is nan"):
                c.step(bad)
        else:
            with pytest.raises(OctopusError) as err:
                c.step(bad)
            assert err.value.code == "bad_action"
            assert err.value.message.startswith("action[7] is NaN")
        c.make("food", count=2, encoding=encoding)
        c.reset_batch(seed=0)
        rows = [[0.5] * n, [0.5] * n]
        rows[1][3] = float("inf")
        if encoding == "json":
            with pytest.raises(ValueError, match=r"actions\[1\]\[3\] is inf"):
                c.step_batch(rows)
        else:
            with pytest.raises(OctopusError, match=r"actions\[1\]\[3\] is inf"):
                c.step_batch(np.array(rows))
        # Nothing stepped, the session goes on.
        assert c.step_batch([[0.5] * n] * 2)[4][0]["elapsed_steps"] == 1


def test_a_wrongly_shaped_action_is_refused_as_in_a_json_session(server):
    with server.client() as c:
        spec = c.make("food", encoding="f64")
        n = spec["action_space"]["shape"][0]
        c.reset(seed=0)
        with pytest.raises(OctopusError, match=f"action has 3 values, expected {n}"):
            c.step(np.full(3, 0.5))
        c.make("food", count=2, encoding="f64")
        c.reset_batch()
        with pytest.raises(OctopusError, match=r"actions\[0\] has 3 values"):
            c.step_batch(np.full((2, 3), 0.5))
