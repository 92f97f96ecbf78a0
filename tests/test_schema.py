"""Requests and replies against protocol/schema/*.json (JSON Schema draft 2020-12)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

jsonschema = pytest.importorskip("jsonschema")

from octopus_scenes import mini_food_scene  # noqa: E402

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "protocol" / "schema"
EXAMPLES = Path(__file__).resolve().parent.parent / "protocol" / "examples"


def validator(name):
    schema = json.loads((SCHEMA_DIR / name).read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.fixture(scope="module")
def reply_schema():
    return validator("reply.schema.json")


@pytest.fixture(scope="module")
def request_schema():
    return validator("request.schema.json")


def errors_of(v, obj):
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in v.iter_errors(obj)]


def test_example_lines_match_the_schemas(request_schema, reply_schema):
    files = sorted(EXAMPLES.glob("*.jsonl"))
    assert files
    for path in files:
        lines = [ln for ln in path.read_text().split("\n") if ln]
        for i, line in enumerate(lines):
            obj = json.loads(line)
            if i % 2 == 0:
                # requests that the example expects to be refused need not be schema-valid
                reply = json.loads(lines[i + 1])
                if "error" not in reply:
                    assert not errors_of(request_schema, obj), (path.name, i + 1, errors_of(request_schema, obj))
            else:
                if "$any" in line:
                    continue  # placeholders are not real values
                assert not errors_of(reply_schema, obj), (path.name, i + 1, errors_of(reply_schema, obj))


def session_requests():
    n = 36
    return [
        {"id": 1, "type": "hello", "data": {"protocol": 1, "client": "schema-test"}},
        {"id": 2, "type": "hello", "data": {"protocol": 3}},
        {"id": 3, "type": "observe"},
        {"id": 4, "type": "make", "data": {"scene": "food", "clamp_actions": True}},
        {"id": 5, "type": "spec"},
        {"id": 6, "type": "observe"},
        {"id": 7, "type": "step", "data": {"action": [0.5] * n}},
        {"id": 8, "type": "reset", "data": {"seed": 3, "options": {"base_angle": 0.1}}},
        {"id": 9, "type": "step", "data": {"action": [0.5] * n}},
        {"id": 10, "type": "step", "data": {"action": [0.5]}},
        {"id": 11, "type": "get_state"},
        {"id": 12, "type": "set_state", "data": {"state": {"bogus": 1}}},
        {"id": "s", "type": "make", "data": {"scene": mini_food_scene(time_limit=1, food=[[-3.0, -3.0]])}},
        {"id": None, "type": "reset"},
        {"type": "step", "data": {"action": [0.0] * 9}},
        {"type": "step", "data": {"action": [0.0] * 9}},
        {"id": 13, "type": "make", "data": {"scene": "nope"}},
        {"id": 14, "type": "make", "data": {"scene": "arm-3"}},
        {"id": 15, "type": "nope"},
        {"id": 16, "type": "close"},
    ]


def test_a_whole_session_matches_the_schemas(server, request_schema, reply_schema):
    with server.raw() as conn:
        state_reply = None
        for req in session_requests():
            reply = conn.request(req)
            assert not errors_of(reply_schema, reply), (req["type"], errors_of(reply_schema, reply))
            if "error" not in reply:  # an accepted request is schema-valid
                assert not errors_of(request_schema, req), (req, errors_of(request_schema, req))
            if req["type"] == "get_state":
                state_reply = reply
        assert state_reply is not None and "state" in state_reply["data"]


def test_set_state_request_with_a_real_state_matches_the_schema(client, request_schema):
    client.make("target")
    client.reset(seed=1)
    req = {"id": 1, "type": "set_state", "data": {"state": client.get_state()}}
    assert not errors_of(request_schema, req)


def test_unsolicited_and_framing_errors_match_the_schema(start_server, reply_schema):
    srv = start_server("--max-connections", "1")
    with srv.raw() as first:
        first.request({"type": "hello", "data": {"protocol": 1}})
        with srv.raw() as second:
            busy = second.recv()
        assert busy["error"]["code"] == "busy"
        assert not errors_of(reply_schema, busy)
        first.send(b"\xff\n")
        frame = first.recv()
        assert frame["error"]["code"] == "bad_frame"
        assert not errors_of(reply_schema, frame)


def test_the_python_client_sends_schema_valid_requests(request_schema):
    """Every request line the client library writes (captured by a fake server) is valid."""
    import importlib.util

    path = Path(__file__).resolve().parent.parent / "clients" / "python" / "tests" / "fake_server.py"
    loader = importlib.util.spec_from_file_location("fake_server", path)
    fake = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(fake)
    FakeServer, fake_env_handler = fake.FakeServer, fake.fake_env_handler

    from octopus_arm import Client

    with FakeServer(fake_env_handler()) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            c.hello()
            c.make("food", overrides={"pressure": 11.0}, clamp_actions=True)
            c.make({"name": "x", "task": {}, "arm": {}})
            c.reset(seed=2**64 - 1, options={"food_positions": [[1.0, 2.0]]})
            c.reset()
            c.step([0.1, 0.2, 0.3])
            c.observe()
    lines = [json.loads(x) for x in srv.received]
    assert [x["type"] for x in lines] == ["hello", "make", "make", "reset", "reset", "step", "observe", "close"]
    for obj in lines:
        assert not errors_of(request_schema, obj), (obj, errors_of(request_schema, obj))


def test_the_boundary_cases_get_their_verdict_from_the_schema(request_schema):
    """protocol/schema/request-boundaries.json: the verdicts the server gives too
    (crates/octopus-server/tests/schema_boundaries.rs sends each case to the server)."""
    cases = json.loads((SCHEMA_DIR / "request-boundaries.json").read_text())["cases"]
    assert len(cases) > 40
    wrong = [
        (c["why"], c["request"], errors_of(request_schema, c["request"]))
        for c in cases
        if (not errors_of(request_schema, c["request"])) != c["valid"]
    ]
    assert not wrong, wrong


def test_the_boundary_cases_get_the_same_verdict_from_the_server(server):
    cases = json.loads((SCHEMA_DIR / "request-boundaries.json").read_text())["cases"]
    for c in cases:
        with server.raw() as conn:
            reply = conn.request(c["request"])
        refused = reply.get("error", {}).get("code") in ("bad_request", "unknown_command", "bad_json")
        assert refused != c["valid"], (c["why"], c["request"], reply)


def test_scene_schema_accepts_the_built_in_scenes_as_the_cli_prints_them():
    import subprocess

    from octopus_harness import octopus_bin

    scene_schema = validator("scene.schema.json")
    xml = Path(__file__).resolve().parent.parent / "crates" / "octopus-sim" / "scenes" / "2006"
    for path in sorted(xml.glob("*.xml"))[:3]:
        out = subprocess.run(
            [str(octopus_bin()), "convert", str(path), "--to", "json"],
            check=True, capture_output=True, text=True,
        )
        scene = json.loads(out.stdout)
        assert not errors_of(scene_schema, scene), (path.name, errors_of(scene_schema, scene))
