"""The protocol's successful paths against the real server: hello, make/spec, ids, framing."""

from __future__ import annotations

import socket

import pytest

from octopus_scenes import mini_food_scene, mini_target_scene

BUILTIN = {
    # scene: (observation size, action size, time limit, variant)
    "food": (106, 36, 1000, "described"),
    "target": (82, 30, None, "described"),
    "legacy-food": (106, 36, 1000, "legacy"),
    "legacy-target": (82, 30, None, "legacy"),
}
CAPABILITIES = {"inline_scene", "generated_scenes", "overrides", "clamp_actions", "reset_options", "get_state", "set_state", "spec", "pipelining"}


def test_hello_describes_the_server(raw):
    reply = raw.request({"id": 1, "type": "hello", "data": {"protocol": 1, "client": "pytest"}})
    assert reply["id"] == 1 and reply["type"] == "hello" and "error" not in reply
    data = reply["data"]
    assert data["server"] == "octopus-arm"
    assert data["protocol"] == 1
    assert isinstance(data["version"], str) and data["version"].count(".") == 2
    assert isinstance(data["session"], int)
    assert data["scenes"] == ["food", "target", "legacy-food", "legacy-target"]
    assert data["default_scene"] == "food"
    assert CAPABILITIES <= set(data["capabilities"])
    assert data["limits"] == {
        "max_line_bytes": 1048576,
        "max_compartments": 1000,
        "max_food": 100,
        "max_targets": 100,
        "max_connections": 64,
        "idle_timeout_s": 300,
        "max_batch": 256,
    }


def test_hello_twice_and_session_ids_differ(server):
    a, b = server.raw(), server.raw()
    try:
        sa = a.request({"type": "hello", "data": {"protocol": 1}})["data"]["session"]
        assert a.request({"type": "hello", "data": {"protocol": 1}})["data"]["session"] == sa
        sb = b.request({"type": "hello", "data": {"protocol": 1}})["data"]["session"]
        assert sa != sb
    finally:
        a.close()
        b.close()


def test_hello_limits_follow_flags(start_server):
    srv = start_server("--max-connections", "3", "--idle-timeout", "0", "--max-compartments", "20",
                       "--max-food", "4", "--max-targets", "5", "--scene", "target",
                       "--max-batch", "6")
    with srv.client(timeout=10) as c:
        info = c.hello()
        assert info["limits"] == {
            "max_line_bytes": 1048576,
            "max_compartments": 20,
            "max_food": 4,
            "max_targets": 5,
            "max_connections": 3,
            "idle_timeout_s": 0,
            "max_batch": 6,
        }
        assert info["default_scene"] == "target"
        assert c.make()["scene"] == "target"


@pytest.mark.parametrize("scene", sorted(BUILTIN))
def test_make_builtin_spec(client, scene):
    obs_n, act_n, time_limit, variant = BUILTIN[scene]
    spec = client.make(scene)
    assert spec["scene"] == scene
    assert spec["variant"] == variant
    obs, act = spec["observation_space"], spec["action_space"]
    assert obs["shape"] == [obs_n] and len(obs["low"]) == len(obs["high"]) == len(obs["names"]) == obs_n
    assert act["shape"] == [act_n] and act["low"] == [0.0] * act_n and act["high"] == [1.0] * act_n
    assert obs["dtype"] == act["dtype"] == "float64"
    assert len(set(obs["names"])) == obs_n and len(set(act["names"])) == act_n
    assert obs["names"][:2] == ["theta", "omega"]
    for lo, hi in zip(obs["low"], obs["high"]):
        assert lo is None or hi is None or lo <= hi
    if time_limit is not None:
        assert spec["time_limit"] == time_limit
    assert isinstance(spec["time_limit"], int) and spec["time_limit"] > 0
    assert spec["action_duration"] == pytest.approx(spec["step"] * spec["steps_per_action"])
    lo, hi = spec["reward_range"]
    assert lo is None or hi is None or lo <= hi
    assert client.spec() == spec
    # observe is valid right after make.
    assert len(client.observe()) == obs_n


@pytest.mark.parametrize("n", [1, 5, 40])
def test_make_generated_arm_scene(client, n):
    spec = client.make(f"arm-{n}")
    assert spec["scene"] == f"arm-{n}"
    assert spec["action_space"]["shape"] == [3 * n]
    assert spec["observation_space"]["shape"] == [2 + 8 * n]  # a target task: no food
    obs, _ = client.reset(seed=1)
    assert len(obs) == 2 + 8 * n
    assert client.step([0.5] * 3 * n)[4]["elapsed_steps"] == 1


def test_make_generated_arm_up_to_the_limit(client):
    assert client.make("arm-1000")["action_space"]["shape"] == [3000]


def test_make_default_scene_is_food(client):
    assert client.make()["scene"] == "food"


def test_make_replaces_environment_and_ends_episode(client):
    client.make("food")
    client.reset(seed=1)
    client.step([0.0] * 36)
    spec = client.make("target")
    assert spec["action_space"]["shape"] == [30]
    from octopus_arm import OctopusError

    with pytest.raises(OctopusError) as info:
        client.step([0.0] * 30)
    assert info.value.code == "no_episode"


def test_make_overrides_are_applied(client):
    base = client.make("food")
    client.reset(seed=3)
    ref = [client.step([1.0] * 36)[0] for _ in range(3)]
    assert client.make("food", overrides={"pressure": 10.0})  == base  # the default value: same spec
    client.reset(seed=3)
    same = [client.step([1.0] * 36)[0] for _ in range(3)]
    assert same == ref
    client.make("food", overrides={"pressure": 20.0, "muscle_active": 0.3})
    client.reset(seed=3)
    other = [client.step([1.0] * 36)[0] for _ in range(3)]
    assert other != ref


def test_inline_scenes_are_accepted(client):
    spec = client.make(mini_food_scene(compartments=3, time_limit=7))
    assert spec["scene"] == "mini-food"
    assert spec["time_limit"] == 7
    assert spec["action_space"]["shape"] == [9]
    assert spec["observation_space"]["shape"] == [2 + 2 * 4 * 3 + 4 * 1]
    spec = client.make(mini_target_scene(compartments=4))
    assert spec["action_space"]["shape"] == [12]
    assert spec["observation_space"]["shape"] == [2 + 2 * 4 * 4]


@pytest.mark.parametrize(
    "rid", ["m1", 7, 0, -3, 2**53, 1.5, None, "", "ünï"], ids=lambda v: repr(v)
)
def test_ids_are_echoed_verbatim(raw, rid):
    reply = raw.request({"id": rid, "type": "hello", "data": {"protocol": 1}})
    assert "id" in reply and reply["id"] == rid and type(reply["id"]) is type(rid)
    err = raw.request({"id": rid, "type": "nope"})
    assert err["id"] == rid and err["error"]["code"] == "unknown_command"


def test_missing_id_is_omitted_in_replies(raw):
    reply = raw.request({"type": "hello", "data": {"protocol": 1}})
    assert "id" not in reply and reply["type"] == "hello"
    err = raw.request({"type": "nope"})
    assert "id" not in err and set(err) == {"error"}


def test_exponent_id_comes_back_as_the_same_number(raw):
    reply = raw.line(b'{"id":1e3,"type":"hello","data":{"protocol":1}}')
    assert reply["id"] == 1000


def test_data_null_and_omitted_mean_empty(raw):
    assert raw.request({"id": 1, "type": "observe", "data": None})["error"]["code"] == "no_env"
    assert raw.request({"id": 2, "type": "make"})["type"] == "make"
    assert raw.request({"id": 3, "type": "observe", "data": None})["type"] == "observe"
    assert raw.request({"id": 4, "type": "close", "data": {}}) == {"id": 4, "type": "close", "data": {}}


def test_success_reply_shape(raw):
    reply = raw.request({"id": 1, "type": "make", "data": {"scene": "target"}})
    assert set(reply) == {"id", "type", "data"}
    reply = raw.request({"id": 2, "type": "reset", "data": {"seed": 5}})
    assert set(reply) == {"id", "type", "data"}
    assert set(reply["data"]) == {"observation", "info"}
    assert set(reply["data"]["info"]) == {"seed", "episode"} and reply["data"]["info"]["seed"] == 5
    reply = raw.request({"id": 3, "type": "step", "data": {"action": [0.5] * 30}})
    assert set(reply["data"]) == {"observation", "reward", "terminated", "truncated", "info"}
    assert reply["data"]["info"] == {"elapsed_steps": 1, "eaten": [], "targets_hit": [], "reason": None}
    assert isinstance(reply["data"]["reward"], float)


def test_reset_info_counts_episodes_since_the_seed(client):
    """PROTOCOL.md 4.3: `episode` counts episodes since the seed was given, 0 for the first; a
    seedless reset keeps the seed in force (0 on a fresh environment)."""
    client.make("food")
    assert client.reset(seed=42)[1] == {"seed": 42, "episode": 0}
    assert client.reset()[1] == {"seed": 42, "episode": 1}
    assert client.reset()[1] == {"seed": 42, "episode": 2}
    assert client.reset(seed=2**64 - 1)[1] == {"seed": 2**64 - 1, "episode": 0}
    assert client.reset(seed=42)[1] == {"seed": 42, "episode": 0}
    client.make("food")
    assert client.reset()[1] == {"seed": 0, "episode": 0}
    assert client.reset()[1] == {"seed": 0, "episode": 1}


def test_crlf_is_accepted(raw):
    raw.send(b'{"id":1,"type":"hello","data":{"protocol":1}}\r\n')
    assert raw.recv()["type"] == "hello"


def test_replies_are_compact_lf_terminated_json(raw):
    raw.send(b'{"id":1,"type":"make","data":{"scene":"target"}}\n')
    line = raw.recv_line()
    assert not line.endswith(b"\r")
    assert b": " not in line and b", " not in line and b"\n" not in line


def test_pipelined_requests_are_answered_in_order(raw):
    batch = (
        b'{"id":1,"type":"make","data":{"scene":"target"}}\n'
        b'{"id":2,"type":"reset","data":{"seed":1}}\n'
        b'{"id":3,"type":"nope"}\n'
        + b"".join(b'{"id":%d,"type":"step","data":{"action":[%s]}}\n' % (i, b",".join([b"0.5"] * 30)) for i in range(4, 24))
        + b'{"id":24,"type":"observe"}\n'
    )
    raw.send(batch)
    replies = [raw.recv() for _ in range(24)]
    assert [r.get("id") for r in replies] == list(range(1, 25))
    assert replies[2]["error"]["code"] == "unknown_command"
    assert [r["data"]["info"]["elapsed_steps"] for r in replies[3:23]] == list(range(1, 21))
    assert replies[23]["data"]["observation"] == replies[22]["data"]["observation"]


def test_pipelined_replies_are_not_held_back(raw):
    """Ten pipelined requests are answered in well under the 40 ms that Nagle's algorithm
    (no TCP_NODELAY on the server socket) plus the peer's delayed ACK would add."""
    import time

    batch = b'{"type":"hello","data":{"protocol":1}}\n' * 10
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        raw.send(batch)
        for _ in range(10):
            raw.recv_line()
        times.append(time.perf_counter() - t0)
    median = sorted(times)[len(times) // 2]
    assert median < 0.025, f"10 pipelined replies took {[round(x * 1e3, 1) for x in times]} ms"


def test_replies_over_8_kib_are_not_held_back(raw):
    """A step of a 60-compartment arm (a ~10 KiB reply) is as quick as a small one: the reply
    is not split into writes that Nagle's algorithm holds until the peer's delayed ACK.
    (A bare socket, without the Python client's TCP_QUICKACK workaround.)"""
    import time

    raw.request({"type": "make", "data": {"scene": mini_target_scene(compartments=60, time_limit=1000)}})
    raw.request({"type": "reset", "data": {"seed": 1}})
    step = {"type": "step", "data": {"action": [0.5] * 180}}
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        line = (raw.send_obj(step), raw.recv_line())[1]
        times.append(time.perf_counter() - t0)
    assert len(line) > 8192
    median = sorted(times)[len(times) // 2]
    assert median < 0.025, f"steps took {[round(x * 1e3, 1) for x in times]} ms"


def test_request_split_over_many_writes(raw):
    import time

    line = b'{"id":"split","type":"hello","data":{"protocol":1}}\n'
    for i in range(0, len(line), 5):
        raw.send(line[i : i + 5])
        time.sleep(0.002)
    assert raw.recv()["id"] == "split"


def test_close_replies_then_closes_and_skips_pipelined_requests(raw):
    raw.send(b'{"id":1,"type":"close"}\n{"id":2,"type":"hello","data":{"protocol":1}}\n')
    assert raw.recv() == {"id": 1, "type": "close", "data": {}}
    assert raw.is_closed_by_peer()
    assert raw.buf == b""


def test_half_close_finishes_received_requests(raw):
    raw.send(b'{"id":1,"type":"hello","data":{"protocol":1}}\n{"id":2,"type":"make"}\n{"id":3,"type":"hel')
    raw.sock.shutdown(socket.SHUT_WR)
    assert raw.recv()["id"] == 1
    assert raw.recv()["id"] == 2
    assert raw.is_closed_by_peer()
    assert raw.buf == b""  # the partial third line was discarded, not answered


def test_get_state_set_state_round_trip(client):
    client.make("food")
    client.reset(seed=9)
    for _ in range(3):
        client.step([0.3] * 36)
    state = client.get_state()
    assert isinstance(state, dict)
    obs_at_state = client.observe()
    future = [client.step([0.8] * 36)[0] for _ in range(5)]
    client.set_state(state)
    assert client.observe() == obs_at_state
    assert [client.step([0.8] * 36)[0] for _ in range(5)] == future
    assert client.get_state() != state  # it moved on


def test_state_transfers_between_connections(server, client):
    client.make("target")
    client.reset(seed=4)
    client.step([0.6] * 30)
    state = client.get_state()
    expected = [client.step([0.2] * 30)[0] for _ in range(4)]
    with server.client() as other:
        other.make("target")
        other.reset(seed=99)
        other.set_state(state)
        assert [other.step([0.2] * 30)[0] for _ in range(4)] == expected


def test_clamp_actions_clamps_to_the_unit_interval(server):
    with server.client() as clamped, server.client() as plain:
        clamped.make("target", clamp_actions=True)
        plain.make("target")
        clamped.reset(seed=1)
        plain.reset(seed=1)
        wild = [5.0, -3.0, 1.5, -0.5, 0.25] * 6
        tame = [1.0, 0.0, 1.0, 0.0, 0.25] * 6
        for _ in range(3):
            assert clamped.step(wild)[0] == plain.step(tame)[0]
        # each make sets clamp_actions anew: omitted -> false
        clamped.make("target")
        clamped.reset(seed=1)
        from octopus_arm import OctopusError

        with pytest.raises(OctopusError) as info:
            clamped.step(wild)
        assert info.value.code == "bad_action"


def test_scenes_subcommand_lists_builtins_and_the_generated_family():
    import subprocess

    from octopus_harness import octopus_bin

    binary = octopus_bin()
    if not binary.is_file():
        pytest.fail(f"octopus binary missing at {binary}; run `cargo build --release -p octopus-cli`", pytrace=False)
    out = subprocess.run([str(binary), "scenes"], capture_output=True, text=True, timeout=30, check=True)
    names = [line.split("\t")[0] for line in out.stdout.splitlines()]
    assert names == ["food", "target", "legacy-food", "legacy-target", "arm-N"]
