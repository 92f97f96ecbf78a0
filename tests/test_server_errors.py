"""Every error code of PROTOCOL.md section 5 that a client can trigger.

Recoverable errors are each followed by a successful request on the same connection (and,
where there is an environment, a check that the session is exactly as it was).  Errors that
close the connection are followed by a check that it is closed and that a new connection works.
``internal`` is not reachable by a client and is not tested here.
"""

from __future__ import annotations

import json
import signal
import socket
import time

import pytest

from octopus_arm import ClientConnectionError, OctopusError
from octopus_scenes import mini_food_scene, mini_target_scene

MAX_LINE = 1_048_576
_MISSING = object()
HELLO = {"type": "hello", "data": {"protocol": 1}}


def assert_error(reply, code, rid=_MISSING):
    assert set(reply) <= {"id", "error"}, reply
    assert reply["error"]["code"] == code, reply
    assert isinstance(reply["error"]["message"], str) and reply["error"]["message"], reply
    if rid is _MISSING:
        assert "id" not in reply, reply
    else:
        assert reply.get("id", _MISSING) == rid, reply


def assert_ok(conn, rid="ok"):
    """A successful request on the same connection."""
    reply = conn.request(dict(HELLO, id=rid))
    assert reply["id"] == rid and reply["type"] == "hello" and "error" not in reply


def stepping(raw, scene="target", seed=1, steps=1):
    """make + reset + steps on a raw connection; returns the last step's data."""
    assert raw.request({"id": "mk", "type": "make", "data": {"scene": scene}})["type"] == "make"
    assert raw.request({"id": "rs", "type": "reset", "data": {"seed": seed}})["type"] == "reset"
    n = raw.request({"type": "spec"})["data"]["spec"]["action_space"]["shape"][0]
    data = None
    for _ in range(steps):
        data = raw.request({"type": "step", "data": {"action": [0.5] * n}})["data"]
    return data, n


def assert_unchanged(raw, last, n):
    """The session is as it was: same observation, and the next step continues the episode."""
    assert raw.request({"type": "observe"})["data"]["observation"] == last["observation"]
    nxt = raw.request({"type": "step", "data": {"action": [0.5] * n}})["data"]
    assert nxt["info"]["elapsed_steps"] == last["info"]["elapsed_steps"] + 1


# --------------------------------------------------------------------------- bad_json


@pytest.mark.parametrize(
    "line",
    [
        b"{nope",
        b"",
        b"   \t ",
        b'{"type":"hello","data":{"protocol":1}',
        b'{"type":"hello","data":{"protocol":NaN}}',
        b'{"type":"hello","data":{"protocol":Infinity}}',
        b'{"type":"step","data":{"action":[1e400]}}',
        b"{'type':'hello'}",
        b'{"type":"hello"} {"type":"hello"}',
    ],
    ids=["garbage", "empty", "whitespace", "truncated", "nan", "infinity", "1e400", "single-quotes", "two-values"],
)
def test_bad_json(raw, line):
    assert_error(raw.line(line), "bad_json")
    assert_ok(raw)


def test_bad_json_keeps_the_episode(raw):
    last, n = stepping(raw, steps=2)
    assert_error(raw.line(b'{"id":5,"type":"step","data":{"action":[NaN]}}'), "bad_json")
    assert_unchanged(raw, last, n)


# --------------------------------------------------------------------------- bad_request


@pytest.mark.parametrize(
    "line, rid",
    [
        (b"[1,2,3]", _MISSING),
        (b'"hello"', _MISSING),
        (b"42", _MISSING),
        (b"null", _MISSING),
        (b'{"id":true,"type":"hello","data":{"protocol":1}}', _MISSING),
        (b'{"id":[1],"type":"hello","data":{"protocol":1}}', _MISSING),
        (b'{"id":{"a":1},"type":"hello","data":{"protocol":1}}', _MISSING),
        (b'{"id":1}', 1),
        (b'{"id":2,"type":5}', 2),
        (b'{"id":3,"type":null}', 3),
        (b'{"id":4,"type":"hello","data":{"protocol":1},"extra":true}', 4),
        (b'{"id":5,"type":"hello","data":[1]}', 5),
        (b'{"id":6,"type":"hello","data":"x"}', 6),
        (b'{"id":7,"type":"hello","data":{"protocol":1,"bogus":2}}', 7),
        (b'{"id":8,"type":"hello","data":{"protocol":"1"}}', 8),
        (b'{"id":9,"type":"hello","data":{"protocol":1.5}}', 9),
        (b'{"id":10,"type":"hello","data":{}}', 10),
        (b'{"id":11,"type":"make","data":{"overrides":{"pressure":"high"}}}', 11),
        (b'{"id":12,"type":"make","data":{"clamp_actions":"yes"}}', 12),
        (b'{"id":13,"type":"make","data":{"scene":"food","color":"red"}}', 13),
        (b'{"id":14,"type":"observe","data":{"x":1}}', 14),
        (b'{"id":15,"type":"close","data":{"now":true}}', 15),
        (b'{"id":16,"type":"reset","data":{"seed":-1}}', 16),
        (b'{"id":17,"type":"reset","data":{"seed":1.5e0}}', 17),
        (b'{"id":18,"type":"reset","data":{"seed":1e-3}}', 18),
        (b'{"id":19,"type":"reset","data":{"seed":18446744073709551616}}', 19),
        (b'{"id":20,"type":"reset","data":{"seed":"7"}}', 20),
        (b'{"id":21,"type":"step","data":{}}', 21),
        (b'{"id":22,"type":"step","data":{"action":0.5}}', 22),
        (b'{"id":23,"type":"set_state","data":{}}', 23),
    ],
)
def test_bad_request_before_make(raw, line, rid):
    # bad_request (shape of the request) wins over no_env.
    assert_error(raw.line(line), "bad_request", rid)
    assert_ok(raw)


def test_bad_request_during_an_episode_leaves_it_unchanged(raw):
    last, n = stepping(raw, scene="food", steps=3)
    for req in [
        {"id": "a", "type": "reset", "data": {"seed": -5}},
        {"id": "b", "type": "reset", "data": {"options": {"bogus": 1}}},
        {"id": "c", "type": "reset", "data": {"options": {"food_positions": [[0.0, 0.0]] * 7}}},
        {"id": "d", "type": "reset", "data": {"options": {"base_angle": "left"}}},
        {"id": "e", "type": "set_state", "data": {"state": {"bogus": 1}}},
        {"id": "f", "type": "set_state", "data": {"state": 3}},
        {"id": "g", "type": "step", "data": {"action": [0.5] * n, "extra": 1}},
        {"id": "h", "type": "make", "data": {"overrides": {"pressure": None}}},
    ]:
        assert_error(raw.request(req), "bad_request", req["id"])
    assert_unchanged(raw, last, n)


def test_set_state_from_another_scene_is_refused(server):
    with server.client() as a, server.client() as b:
        a.make("food")
        a.reset(seed=1)
        b.make("target")
        b.reset(seed=1)
        obs = b.observe()
        with pytest.raises(OctopusError) as info:
            b.set_state(a.get_state())
        assert info.value.code == "bad_request"
        assert b.observe() == obs


# --------------------------------------------------------------------------- unknown_command


@pytest.mark.parametrize("kind", ["jump", "Step", "STEP", "", "render", "hello "])
def test_unknown_command(raw, kind):
    reply = raw.request({"id": "u", "type": kind})
    assert_error(reply, "unknown_command", "u")
    assert "step" in reply["error"]["message"]  # the message lists the known commands
    assert_ok(raw)


# --------------------------------------------------------------------------- no_env


@pytest.mark.parametrize(
    "req",
    [
        {"type": "reset"},
        {"type": "reset", "data": {"seed": 3}},
        {"type": "step", "data": {"action": [0.5] * 36}},
        {"type": "observe"},
        {"type": "get_state"},
        {"type": "spec"},
    ],
    ids=lambda r: r["type"],
)
def test_no_env(raw, req):
    assert_error(raw.request(dict(req, id="n")), "no_env", "n")
    assert_ok(raw)


def test_no_env_for_set_state_of_a_valid_state(server, raw):
    with server.client() as other:
        other.make("food")
        other.reset(seed=1)
        state = other.get_state()
    assert_error(raw.request({"id": "n", "type": "set_state", "data": {"state": state}}), "no_env", "n")
    assert_ok(raw)


def test_unparsable_state_is_bad_request_even_before_make(raw):
    # bad_request (shape) is reported before no_env.
    assert_error(raw.request({"id": 1, "type": "set_state", "data": {"state": {}}}), "bad_request", 1)
    assert_ok(raw)


def test_failed_make_leaves_no_env(raw):
    assert_error(raw.request({"id": 1, "type": "make", "data": {"scene": "nope"}}), "unknown_scene", 1)
    assert_error(raw.request({"id": 2, "type": "observe"}), "no_env", 2)
    assert raw.request({"id": 3, "type": "make"})["type"] == "make"


def test_failed_make_keeps_the_previous_environment(raw):
    last, n = stepping(raw, scene="target", steps=2)
    assert_error(raw.request({"id": 1, "type": "make", "data": {"scene": "nope"}}), "unknown_scene", 1)
    assert_error(raw.request({"id": 2, "type": "make", "data": {"scene": {"bogus": 1}}}), "invalid_scene", 2)
    assert_error(raw.request({"id": 3, "type": "make", "data": {"overrides": {"nope": 1.0}}}), "invalid_scene", 3)
    assert raw.request({"type": "spec"})["data"]["spec"]["scene"] == "target"
    assert_unchanged(raw, last, n)


# --------------------------------------------------------------------------- bad_action


@pytest.mark.parametrize(
    "action",
    [
        [0.5] * 29,
        [0.5] * 31,
        [],
        [0.5] * 29 + [1.0000001],
        [-1e-9] + [0.5] * 29,
        [0.5] * 29 + [None],
        [0.5] * 29 + ["0.5"],
        [0.5] * 29 + [[0.5]],
        [0.5] * 29 + [True],
        [2] + [0.5] * 29,
    ],
    ids=["short", "long", "empty", "above-1", "below-0", "null", "string", "nested", "bool", "int-2"],
)
def test_bad_action_leaves_the_episode_unchanged(raw, action):
    last, n = stepping(raw, scene="target", steps=2)
    assert n == 30
    assert_error(raw.request({"id": "s", "type": "step", "data": {"action": action}}), "bad_action", "s")
    assert_unchanged(raw, last, n)


def test_bad_action_length_message_names_both_lengths(raw):
    stepping(raw, scene="food", steps=0)
    reply = raw.request({"id": 1, "type": "step", "data": {"action": [0.5] * 30}})
    assert_error(reply, "bad_action", 1)
    assert "30" in reply["error"]["message"] and "36" in reply["error"]["message"]
    assert_ok(raw)


def test_integer_actions_in_range_are_accepted(raw):
    stepping(raw, scene="target", steps=0)
    reply = raw.request({"type": "step", "data": {"action": [0, 1] * 15}})
    assert reply["type"] == "step", reply


def test_clamping_still_refuses_null(raw):
    raw.request({"type": "make", "data": {"scene": "target", "clamp_actions": True}})
    raw.request({"type": "reset", "data": {"seed": 1}})
    assert raw.request({"type": "step", "data": {"action": [7.0] * 30}})["type"] == "step"
    assert_error(raw.request({"id": 1, "type": "step", "data": {"action": [None] * 30}}), "bad_action", 1)
    assert_error(raw.request({"id": 2, "type": "step", "data": {"action": [0.5] * 3}}), "bad_action", 2)
    assert_ok(raw)


def test_bad_action_wins_over_no_episode(raw):
    raw.request({"type": "make", "data": {"scene": "target"}})
    assert_error(raw.request({"id": 1, "type": "step", "data": {"action": [0.5]}}), "bad_action", 1)
    assert_error(raw.request({"id": 2, "type": "step", "data": {"action": [0.5] * 30}}), "no_episode", 2)


def test_no_env_wins_over_bad_action(raw):
    assert_error(raw.request({"id": 1, "type": "step", "data": {"action": [9.0]}}), "no_env", 1)


# --------------------------------------------------------------------------- no_episode / episode_over


def test_no_episode(raw):
    raw.request({"type": "make", "data": {"scene": "food"}})
    obs = raw.request({"type": "observe"})["data"]["observation"]
    assert_error(raw.request({"id": "e", "type": "step", "data": {"action": [0.5] * 36}}), "no_episode", "e")
    assert raw.request({"type": "observe"})["data"]["observation"] == obs
    assert raw.request({"type": "reset"})["type"] == "reset"
    assert raw.request({"type": "step", "data": {"action": [0.5] * 36}})["data"]["info"]["elapsed_steps"] == 1


def test_episode_over_after_truncation_until_reset(raw):
    raw.request({"type": "make", "data": {"scene": mini_target_scene(time_limit=2)}})
    raw.request({"type": "reset", "data": {"seed": 1}})
    n = 9
    assert raw.request({"type": "step", "data": {"action": [0.0] * n}})["data"]["truncated"] is False
    last = raw.request({"type": "step", "data": {"action": [0.0] * n}})["data"]
    assert last["truncated"] is True
    for rid in ("x1", "x2"):
        assert_error(raw.request({"id": rid, "type": "step", "data": {"action": [0.0] * n}}), "episode_over", rid)
    assert raw.request({"type": "observe"})["data"]["observation"] == last["observation"]
    assert raw.request({"type": "reset"})["type"] == "reset"
    assert raw.request({"type": "step", "data": {"action": [0.0] * n}})["data"]["info"]["elapsed_steps"] == 1


def test_episode_over_after_termination(raw):
    scene = mini_food_scene(food=[[-3.0, -3.0]])  # the food starts inside the mouth
    raw.request({"type": "make", "data": {"scene": scene}})
    raw.request({"type": "reset", "data": {"seed": 1}})
    data = raw.request({"type": "step", "data": {"action": [0.0] * 9}})["data"]
    assert data["terminated"] is True
    assert_error(raw.request({"id": 1, "type": "step", "data": {"action": [0.0] * 9}}), "episode_over", 1)
    assert_ok(raw)


# --------------------------------------------------------------------------- scenes


@pytest.mark.parametrize(
    "name",
    ["nope", "Food", "food ", "arm-0", "arm-", "arm-x", "arm--1", "arm-1.5", "../etc/passwd", "/etc/passwd", "scenes/food", "a\\b", "..", "fo\u0000od", "food.toml"],
)
def test_unknown_scene(raw, name):
    reply = raw.request({"id": "s", "type": "make", "data": {"scene": name}})
    assert_error(reply, "unknown_scene", "s")
    assert "food" in reply["error"]["message"] and "target" in reply["error"]["message"]
    assert_ok(raw)


@pytest.mark.parametrize(
    "scene, overrides",
    [
        ({"bogus": 1}, None),
        ({}, None),
        (dict(mini_food_scene(), colour="red"), None),
        (mini_food_scene(compartments=1) | {"arm": {"pairs": []}}, None),
        ("food", {"no_such_constant": 1.0}),
        ("target", {"Pressure": 1.0}),
    ],
    ids=["garbage", "empty", "unknown-field", "no-arm", "unknown-constant", "wrong-case-constant"],
)
def test_invalid_scene(raw, scene, overrides):
    data = {"scene": scene}
    if overrides is not None:
        data["overrides"] = overrides
    assert_error(raw.request({"id": "i", "type": "make", "data": data}), "invalid_scene", "i")
    assert_ok(raw)


def test_invalid_scene_negative_mass(raw):
    scene = mini_food_scene()
    scene["arm"]["pairs"][1]["upper"]["mass"] = -1.0
    reply = raw.request({"id": 1, "type": "make", "data": {"scene": scene}})
    assert_error(reply, "invalid_scene", 1)
    assert "mass" in reply["error"]["message"]
    assert raw.request({"id": 2, "type": "make", "data": {"scene": mini_food_scene()}})["id"] == 2


# --------------------------------------------------------------------------- version_mismatch


@pytest.mark.parametrize("version", [0, 2, 999])
def test_version_mismatch(raw, version):
    reply = raw.request({"id": "v", "type": "hello", "data": {"protocol": version}})
    assert_error(reply, "version_mismatch", "v")
    assert str(version) in reply["error"]["message"]
    assert_ok(raw)


# --------------------------------------------------------------------------- too_large


def test_too_large_scene_is_recoverable(start_server):
    srv = start_server("--max-compartments", "5", "--max-food", "1", "--max-targets", "1")
    conn = srv.raw()
    try:
        for rid, scene in [
            (1, "food"),  # 12 compartments > 5
            (2, mini_food_scene(compartments=6)),
            (3, mini_food_scene(compartments=3, food=[[5.0, 3.0], [6.0, 3.0]])),  # 2 food > 1
        ]:
            reply = conn.request({"id": rid, "type": "make", "data": {"scene": scene}})
            assert_error(reply, "too_large", rid)
        assert conn.request({"id": 4, "type": "make", "data": {"scene": mini_food_scene(compartments=5)}})["type"] == "make"
        assert_ok(conn)
    finally:
        conn.close()


def test_generated_arm_over_the_limit_is_too_large(raw):
    reply = raw.request({"id": 1, "type": "make", "data": {"scene": "arm-1001"}})
    assert_error(reply, "too_large", 1)
    assert "1001" in reply["error"]["message"] and "1000" in reply["error"]["message"]
    assert raw.request({"id": 2, "type": "make", "data": {"scene": "arm-3"}})["type"] == "make"


def test_generated_arm_over_a_lower_limit_is_too_large(start_server):
    srv = start_server("--max-compartments", "8")
    with srv.raw() as conn:
        assert_error(conn.request({"id": 1, "type": "make", "data": {"scene": "arm-9"}}), "too_large", 1)
        assert conn.request({"id": 2, "type": "make", "data": {"scene": "arm-8"}})["type"] == "make"


def test_request_line_of_exactly_max_bytes_is_accepted(raw):
    prefix = b'{"id":"big","type":"hello","data":{"protocol":1,"client":"'
    suffix = b'"}}'
    line = prefix + b"x" * (MAX_LINE - len(prefix) - len(suffix)) + suffix
    assert len(line) == MAX_LINE
    assert raw.line(line)["id"] == "big"
    assert_ok(raw)


def test_request_line_over_max_bytes_closes(server, raw):
    raw.send(b"{" + b" " * MAX_LINE)  # MAX_LINE + 1 bytes, no newline
    assert_error(raw.recv(), "too_large")
    assert raw.is_closed_by_peer()
    with server.raw() as fresh:
        assert_ok(fresh)


# --------------------------------------------------------------------------- bad_frame


@pytest.mark.parametrize(
    "line",
    [
        b'{"type":"hello","data":{"protocol":1,"client":"\xff"}}',
        b'{"type":"hello","data":{"protocol":1,"client":"\xc3"}}',  # truncated 2-byte sequence
        b"\xed\xa0\x80",  # encoded surrogate
    ],
)
def test_bad_frame_closes(server, raw, line):
    raw.send(line + b"\n" + json.dumps(HELLO).encode() + b"\n")
    assert_error(raw.recv(), "bad_frame")
    assert raw.is_closed_by_peer()
    assert raw.buf == b""  # the request after the broken frame was not answered
    with server.raw() as fresh:
        assert_ok(fresh)


def test_valid_utf8_is_not_a_bad_frame(raw):
    reply = raw.line('{"id":"ü","type":"hello","data":{"protocol":1,"client":"octopus 🐙"}}'.encode())
    assert reply["id"] == "ü"


# --------------------------------------------------------------------------- busy


def test_busy_when_max_connections_reached(start_server):
    srv = start_server("--max-connections", "2")
    a, b = srv.raw(), srv.raw()
    try:
        assert_ok(a)
        assert_ok(b)
        c = srv.raw(timeout=10)
        assert_error(c.recv(), "busy")  # unsolicited, first and only line
        assert c.is_closed_by_peer()
        c.close()
        assert_ok(a)  # the existing sessions are unaffected
        b.request({"type": "close"})
        b.close()
        deadline = time.monotonic() + 10
        while True:  # the freed slot becomes available
            d = srv.raw(timeout=10)
            reply = d.request(dict(HELLO, id="d"))
            if "error" not in reply:
                break
            assert_error(reply, "busy")
            d.close()
            assert time.monotonic() < deadline, "slot never freed"
            time.sleep(0.05)
        d.close()
    finally:
        a.close()
        b.close()


def test_busy_with_one_slot_leaves_the_first_session_working(start_server):
    srv = start_server("--max-connections", "1")
    with srv.client() as first:
        first.hello()
        conn = srv.raw()
        try:
            assert_error(conn.recv(), "busy")
        finally:
            conn.close()
        first.hello()


# --------------------------------------------------------------------------- timeout


def test_idle_timeout_closes_the_session(start_server):
    srv = start_server("--idle-timeout", "1")
    conn = srv.raw(timeout=10)
    try:
        assert_ok(conn)
        t0 = time.monotonic()
        conn.send(b'{"type":"hel')  # an incomplete request does not count
        reply = conn.recv()
        elapsed = time.monotonic() - t0
        assert_error(reply, "timeout")
        assert 0.8 <= elapsed < 5.0, elapsed
        assert conn.is_closed_by_peer()
    finally:
        conn.close()
    with srv.raw() as fresh:
        assert_ok(fresh)


def test_activity_keeps_the_session_alive(start_server):
    srv = start_server("--idle-timeout", "1")
    with srv.raw(timeout=10) as conn:
        for i in range(6):
            assert_ok(conn, rid=i)
            time.sleep(0.4)
        assert_ok(conn)


# --------------------------------------------------------------------------- shutting_down


def test_shutting_down_on_sigterm(start_server):
    srv = start_server()
    conns = [srv.raw(timeout=10) for _ in range(3)]
    for c in conns:
        assert_ok(c)
    srv.proc.send_signal(signal.SIGTERM)
    for c in conns:
        assert_error(c.recv(), "shutting_down")
        assert c.is_closed_by_peer()
        c.close()
    assert srv.proc.wait(10) == 0
    with pytest.raises(ClientConnectionError):
        srv.client(timeout=2)


def test_error_codes_list_matches_the_protocol():
    """The client's ERROR_CODES are exactly the codes of PROTOCOL.md section 5."""
    import re
    from pathlib import Path

    from octopus_arm import ERROR_CODES

    text = (Path(__file__).resolve().parent.parent / "protocol" / "PROTOCOL.md").read_text()
    section = text[text.index("## 5. Error codes") : text.index("## 6.")]
    documented = set(re.findall(r"^\| `([a-z_]+)`", section, re.M))
    assert documented == set(ERROR_CODES)
