"""Unit tests of the client against a fake in-process server: framing, errors, timeouts."""

from __future__ import annotations

import json
import socket
import threading
import time

import pytest

from octopus_arm import (
    Client,
    ClientConnectionError,
    ClientTimeoutError,
    OctopusArmError,
    OctopusError,
    ProtocolError,
    __version__,
    connect,
)

from fake_server import FakeServer, canned, dumps, echo_ok, fake_env_handler


def error_reply(code: str, message: str = "msg"):
    def reply(req: dict) -> bytes:
        return dumps({"id": req.get("id"), "error": {"code": code, "message": message}})

    return reply


# --------------------------------------------------------------------------- framing


def test_request_is_one_compact_json_line_with_increasing_ids():
    with FakeServer(canned(echo_ok(), echo_ok(), echo_ok())) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        c.request("observe")
        c.request("make", {"scene": "food", "overrides": {"pressure": 1.5}})
        c.request("spec")
        c._abort()
        srv.wait_handlers()
    assert srv.received[0] == b'{"id":1,"type":"observe"}'
    assert srv.received[1] == b'{"id":2,"type":"make","data":{"scene":"food","overrides":{"pressure":1.5}}}'
    assert json.loads(srv.received[2]) == {"id": 3, "type": "spec"}


def test_each_request_is_a_single_sendall():
    step = {"observation": [0.0], "reward": 0.0, "terminated": False, "truncated": False, "info": {}}
    with FakeServer(canned(echo_ok(step), echo_ok({"observation": [0.0]}))) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        calls = []
        real = c._sock

        class Spy:
            def __getattr__(self, name):
                return getattr(real, name)

            def sendall(self, data):
                calls.append(data)
                return real.sendall(data)

        c._sock = Spy()  # type: ignore[assignment]
        c.step([0.5, 0.25])
        c.observe()
        c._sock = real
        c._abort()
    assert len(calls) == 2
    assert calls[0] == b'{"id":1,"type":"step","data":{"action":[0.5,0.25]}}\n'
    assert calls[1].endswith(b"\n") and calls[1].count(b"\n") == 1


def test_reply_split_across_segments_is_reassembled():
    reply = dumps({"id": 1, "type": "observe", "data": {"observation": [1.5, 2.5, -3.0]}})

    def handler(conn, reader):
        reader.readline()
        for i in range(0, len(reply), 7):
            conn.sendall(reply[i : i + 7])
            time.sleep(0.005)
        reader.readline()

    with FakeServer(handler) as srv, Client(srv.host, srv.port, timeout=5) as c:
        assert c.observe() == [1.5, 2.5, -3.0]


def test_two_replies_in_one_segment_are_both_delivered_in_order():
    def handler(conn, reader):
        reader.readline()
        conn.sendall(
            dumps({"id": 1, "type": "observe", "data": {"observation": [1.0]}})
            + dumps({"id": 2, "type": "observe", "data": {"observation": [2.0]}})
        )
        reader.readline()
        reader.readline()

    with FakeServer(handler) as srv, Client(srv.host, srv.port, timeout=5) as c:
        assert c.observe() == [1.0]
        assert c.observe() == [2.0]


def test_very_long_reply_line_is_accepted():
    state = {"blob": "x" * (5 * 1024 * 1024)}
    with FakeServer(canned(echo_ok({"state": state}))) as srv, Client(srv.host, srv.port, timeout=10) as c:
        assert c.get_state() == state


def test_reply_line_over_explicit_limit_is_protocol_error():
    with FakeServer(canned(echo_ok({"state": "y" * 1000}))) as srv:
        c = Client(srv.host, srv.port, timeout=5, max_line_bytes=100)
        with pytest.raises(ProtocolError):
            c.get_state()
        assert not c.connected


def test_nan_action_is_refused_locally_and_connection_stays_usable():
    with FakeServer(canned(echo_ok({"observation": [0.0]}))) as srv, Client(srv.host, srv.port, timeout=5) as c:
        with pytest.raises(ValueError):
            c.step([0.5, float("nan")])
        with pytest.raises(ValueError):
            c.step([float("inf")])
        assert c.connected
        assert c.observe() == [0.0]
    assert json.loads(srv.received[0]) == {"id": 3, "type": "observe"}


def test_numpy_actions_are_serialised_as_plain_numbers():
    np = pytest.importorskip("numpy")
    obs = {"observation": [0.0], "reward": 0.0, "terminated": False, "truncated": False, "info": {}}
    with FakeServer(canned(echo_ok(obs), echo_ok(obs), echo_ok(obs))) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            c.step(np.array([0.25, 0.5], dtype=np.float64))
            c.step(np.array([0.25, 0.5], dtype=np.float32))
            c.step([np.float32(0.75), np.float64(1.0), 0])
    assert json.loads(srv.received[0])["data"]["action"] == [0.25, 0.5]
    assert json.loads(srv.received[1])["data"]["action"] == [0.25, 0.5]
    assert json.loads(srv.received[2])["data"]["action"] == [0.75, 1.0, 0]


# --------------------------------------------------------------------------- commands


def test_commands_send_the_documented_data_and_unpack_replies():
    step_data = {
        "observation": [0.1, 0.2],
        "reward": -0.5,
        "terminated": True,
        "truncated": False,
        "info": {"elapsed_steps": 3, "eaten": [0], "targets_hit": [], "reason": "all_food_eaten"},
    }
    spec = {"scene": "food", "action_space": {"shape": [2]}}
    with FakeServer(
        canned(
            echo_ok({"server": "octopus-arm", "protocol": 1}),
            echo_ok({"spec": spec}),
            echo_ok({"observation": [1.0, 2.0], "info": {"seed": 9, "episode": 1}}),
            echo_ok(step_data),
            echo_ok({"state": {"t": 1}}),
            echo_ok(),
            echo_ok({"spec": spec}),
            echo_ok(),
        )
    ) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            assert c.hello()["server"] == "octopus-arm"
            assert c.server_info == {"server": "octopus-arm", "protocol": 1}
            assert c.make("food", overrides={"pressure": 2}, clamp_actions=True) == spec
            assert c.env_spec == spec
            assert c.reset(seed=9, options={"base_angle": 0.1}) == ([1.0, 2.0], {"seed": 9, "episode": 1})
            obs, reward, terminated, truncated, info = c.step((0.0, 1.0))
            assert (obs, reward, terminated, truncated) == ([0.1, 0.2], -0.5, True, False)
            assert info["reason"] == "all_food_eaten"
            assert c.get_state() == {"t": 1}
            assert c.set_state({"t": 1}) is None
            assert c.spec() == spec
        srv.wait_handlers()
    sent = [json.loads(line) for line in srv.received]
    assert sent[0]["data"] == {"protocol": 1, "client": f"octopus_arm-python/{__version__}"}
    assert sent[1]["data"] == {"scene": "food", "overrides": {"pressure": 2}, "clamp_actions": True}
    assert sent[2]["data"] == {"seed": 9, "options": {"base_angle": 0.1}}
    assert sent[3]["data"] == {"action": [0.0, 1.0]}
    assert sent[4] == {"id": 5, "type": "get_state"}
    assert sent[5]["data"] == {"state": {"t": 1}}
    assert sent[6] == {"id": 7, "type": "spec"}
    assert sent[7] == {"id": 8, "type": "close"}  # sent by the context manager


def test_make_and_reset_without_arguments_send_empty_data():
    with FakeServer(canned(echo_ok({"spec": {}}), echo_ok({"observation": [], "info": {}}))) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            c.make()
            c.reset()
        srv.wait_handlers()
    assert json.loads(srv.received[0])["data"] == {}
    assert json.loads(srv.received[1])["data"] == {}


# --------------------------------------------------------------------------- errors


def test_error_reply_raises_octopus_error_and_session_continues():
    with FakeServer(canned(error_reply("bad_action", "action has 1 values, expected 36"), echo_ok({"observation": [3.0]}))) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            with pytest.raises(OctopusError) as info:
                c.step([0.5])
            assert info.value.code == "bad_action"
            assert info.value.message == "action has 1 values, expected 36"
            assert info.value.request_id == 1
            assert str(info.value) == "bad_action: action has 1 values, expected 36"
            assert isinstance(info.value, OctopusArmError)
            assert c.connected
            assert c.observe() == [3.0]


@pytest.mark.parametrize("code", ["bad_frame", "too_large", "busy", "timeout", "shutting_down"])
def test_closing_error_without_id_closes_the_client(code):
    def reply(req):
        return dumps({"error": {"code": code, "message": "bye"}})

    with FakeServer(canned(reply)) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        with pytest.raises(OctopusError) as info:
            c.observe()
        assert info.value.code == code
        assert info.value.request_id is None
        assert not c.connected
        with pytest.raises(ClientConnectionError):
            c.observe()


def test_internal_error_with_id_closes_the_client():
    # The server closes a session after a contained panic (PROTOCOL.md section 5), so the
    # client must not offer a connection that is already gone.
    with FakeServer(canned(error_reply("internal", "a bug"))) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        with pytest.raises(OctopusError) as info:
            c.observe()
        assert info.value.code == "internal"
        assert info.value.request_id == 1
        assert not c.connected
        with pytest.raises(ClientConnectionError):
            c.observe()


def test_recoverable_too_large_with_id_keeps_connection():
    with FakeServer(canned(error_reply("too_large", "1001 compartments"), echo_ok({"spec": {}}))) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            with pytest.raises(OctopusError, match="too_large"):
                c.make({"big": 1})
            assert c.connected
            assert c.make("food") == {}


@pytest.mark.parametrize(
    "reply",
    [
        b"this is not json\n",
        b"[1,2,3]\n",
        b'{"id":999,"type":"observe","data":{"observation":[]}}\n',
        b'{"id":1,"type":"step","data":{"observation":[]}}\n',
        b'{"id":1,"type":"observe","data":[1]}\n',
        b'{"id":1,"error":"oops"}\n',
        b'{"id":7,"error":{"code":"bad_json","message":"x"}}\n',
    ],
    ids=["not-json", "not-object", "wrong-id", "wrong-type", "data-not-object", "bad-error", "error-wrong-id"],
)
def test_malformed_reply_is_protocol_error_and_closes(reply):
    with FakeServer(canned(reply)) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        with pytest.raises(ProtocolError):
            c.observe()
        assert not c.connected


def test_server_closing_without_reply_is_connection_error():
    def handler(conn, reader):
        reader.readline()

    with FakeServer(handler) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        with pytest.raises(ClientConnectionError) as info:
            c.observe()
        assert isinstance(info.value, ConnectionError)
        assert not c.connected


def test_server_closing_mid_reply_is_connection_error():
    def handler(conn, reader):
        reader.readline()
        conn.sendall(b'{"id":1,"type":"obs')

    with FakeServer(handler) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        with pytest.raises(ClientConnectionError, match="middle"):
            c.observe()


def test_connection_refused_is_connection_error():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(ClientConnectionError) as info:
        Client("127.0.0.1", port, timeout=2)
    assert isinstance(info.value, ConnectionError)
    assert not isinstance(info.value, TimeoutError)


def test_not_connected_client_raises_connection_error():
    c = Client(connect=False)
    assert not c.connected
    with pytest.raises(ClientConnectionError):
        c.observe()
    c.close()  # closing a never-connected client is fine


# --------------------------------------------------------------------------- timeouts


def test_reply_timeout_raises_timeout_error_quickly_and_closes():
    release = threading.Event()

    def handler(conn, reader):
        reader.readline()
        release.wait(10)

    with FakeServer(handler) as srv:
        c = Client(srv.host, srv.port, timeout=0.3)
        t0 = time.monotonic()
        with pytest.raises(ClientTimeoutError) as info:
            c.observe()
        elapsed = time.monotonic() - t0
        release.set()
    assert 0.25 <= elapsed < 2.0
    assert isinstance(info.value, TimeoutError)
    assert not isinstance(info.value, OctopusError)
    assert not c.connected


def test_settimeout_applies_to_open_connection():
    release = threading.Event()

    def handler(conn, reader):
        reader.readline()
        release.wait(10)

    with FakeServer(handler) as srv:
        c = Client(srv.host, srv.port, timeout=30)
        c.settimeout(0.2)
        t0 = time.monotonic()
        with pytest.raises(ClientTimeoutError):
            c.observe()
        release.set()
    assert time.monotonic() - t0 < 2.0


def test_slow_but_timely_reply_is_not_a_timeout():
    def handler(conn, reader):
        reader.readline()
        time.sleep(0.2)
        conn.sendall(dumps({"id": 1, "type": "observe", "data": {"observation": [4.0]}}))
        reader.readline()

    with FakeServer(handler) as srv, Client(srv.host, srv.port, timeout=2) as c:
        assert c.observe() == [4.0]


# --------------------------------------------------------------------------- lifecycle


def test_context_manager_sends_close_and_close_is_idempotent():
    with FakeServer(canned()) as srv:
        with connect(srv.host, srv.port, timeout=5) as c:
            assert c.connected
        assert not c.connected
        c.close()
        srv.wait_handlers()
    assert [json.loads(x)["type"] for x in srv.received] == ["close"]


def test_reconnect_after_close():
    with FakeServer(fake_env_handler()) as srv:
        c = Client(srv.host, srv.port, timeout=5)
        c.make()
        c.close()
        c.connect()
        assert c.make()["scene"] == "fake"
        c.close()
    assert srv.connections == 2


def test_raw_exchange_returns_error_replies_unraised():
    with FakeServer(canned(b'{"error":{"code":"bad_json","message":"msg"}}\n')) as srv, Client(
        srv.host, srv.port, timeout=5
    ) as c:
        reply = c.raw_exchange(b"{nope")
        assert reply == {"error": {"code": "bad_json", "message": "msg"}}
    assert srv.received[0] == b"{nope"


def test_threads_sharing_one_client_are_serialised():
    with FakeServer(fake_env_handler()) as srv, Client(srv.host, srv.port, timeout=5) as c:
        c.make()
        c.reset(seed=1)
        errors = []

        def work():
            try:
                for _ in range(50):
                    assert len(c.observe()) == 6
            except Exception as exc:  # pragma: no cover - reported below
                errors.append(exc)

        threads = [threading.Thread(target=work) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == []


@pytest.mark.skipif(not hasattr(socket, "TCP_QUICKACK"), reason="Linux only")
@pytest.mark.parametrize("mode, expected", [(None, [False, False, True, False]), (True, [True] * 4), (False, [False] * 4)])
def test_quickack_is_set_before_reads_after_large_replies(mode, expected):
    small = echo_ok({"observation": [0.0]})
    large = echo_ok({"observation": [0.5] * 2000})  # > 4 KiB
    with FakeServer(canned(small, large, small, small)) as srv:
        c = Client(srv.host, srv.port, timeout=5, quickack=mode)
        real = c._sock
        seen = []

        class Spy:
            def __getattr__(self, name):
                return getattr(real, name)

            def sendall(self, data):
                seen.append(False)
                return real.sendall(data)

            def setsockopt(self, level, opt, value):
                if opt == socket.TCP_QUICKACK:
                    seen[-1] = True
                return real.setsockopt(level, opt, value)

        c._sock = Spy()  # type: ignore[assignment]
        for _ in range(4):
            c.observe()
        c._sock = real
        c.close()
    assert seen == expected


# --------------------------------------------------------------------------- spin-wait


def _slow(seconds: float, reply):
    def slow_reply(req: dict) -> bytes:
        time.sleep(seconds)
        return reply(req)

    return slow_reply


def _spy_spins(c: Client) -> list:
    """Records, per request, whether the client busy-waited for its reply."""
    spins: list = []
    real_exchange, real_wait = c._exchange, c._spin_wait

    def exchange(line):
        spins.append(False)
        return real_exchange(line)

    def spin_wait(deadline):
        spins[-1] = True
        return real_wait(deadline)

    c._exchange = exchange  # type: ignore[method-assign]
    c._spin_wait = spin_wait  # type: ignore[method-assign]
    return spins


@pytest.mark.skipif(not hasattr(__import__("select"), "poll"), reason="needs select.poll")
def test_the_client_spins_only_while_replies_come_within_the_spin():
    spin = 0.05
    script = [echo_ok(), _slow(0.3, echo_ok()), echo_ok(), echo_ok(), echo_ok()]
    with FakeServer(canned(*script)) as srv:
        c = Client(srv.host, srv.port, timeout=10, spin=spin)
        spins = _spy_spins(c)
        hot_after, elapsed = [], []
        for _ in script:
            t0 = time.perf_counter()
            c.request("observe")
            elapsed.append(time.perf_counter() - t0)
            hot_after.append(c._spin_hot)
        c.close()  # the closing handshake is one more exchange
    assert len(spins) == len(script) + 1
    # The first request spins; the one after the slow reply (0.3 s > 50 ms) does not.
    assert spins[0] is True
    assert hot_after[1] is False
    assert spins[2] is False
    # Each request spins exactly when the reply before it came within the spin (on a loaded
    # machine a "fast" reply may take longer, so the rule is checked, not a fixed pattern).
    for k in range(1, len(script)):
        assert spins[k] is hot_after[k - 1], (k, spins, hot_after)
        if elapsed[k - 1] <= spin:
            assert hot_after[k - 1] is True, (k, elapsed)


def test_a_reply_split_across_the_spin_arrives_whole():
    def halves(conn, reader):
        line = reader.readline()
        req = json.loads(line)
        reply = dumps({"id": req["id"], "type": req["type"], "data": {"observation": [0.25] * 500}})
        conn.sendall(reply[:100])
        time.sleep(0.2)  # longer than the spin: the rest comes after the client sleeps
        conn.sendall(reply[100:])
        while reader.readline() is not None:
            pass

    with FakeServer(halves) as srv:
        c = Client(srv.host, srv.port, timeout=10, spin=0.05)
        assert c.observe() == [0.25] * 500
        c._abort()


def test_spin_zero_never_spins_and_bad_spins_are_refused(monkeypatch):
    with FakeServer(canned(echo_ok(), echo_ok())) as srv:
        c = Client(srv.host, srv.port, timeout=5, spin=0)
        spins = _spy_spins(c)
        c.request("observe")
        c.request("observe")
        c.close()
    assert spins == [False, False, False]  # the two requests and the closing handshake
    for bad in (-1e-6, float("nan"), float("inf"), "1", True):
        with pytest.raises(ValueError, match="spin"):
            Client(connect=False, spin=bad)  # type: ignore[arg-type]
    monkeypatch.setenv("OCTOPUS_CLIENT_SPIN_US", "25")
    assert Client(connect=False).spin in (pytest.approx(25e-6), 0.0)  # 0 without select.poll
    monkeypatch.setenv("OCTOPUS_CLIENT_SPIN_US", "0")
    assert Client(connect=False).spin == 0.0
    monkeypatch.setenv("OCTOPUS_CLIENT_SPIN_US", "fast")
    with pytest.raises(ValueError, match="OCTOPUS_CLIENT_SPIN_US"):
        Client(connect=False)
