"""The bad-input catalogue (docs/ROBUSTNESS.md): every class of bad input a client can send,
the exact error code it gets, and a follow-up proving the session (or, when the connection
closes, the server and every other session) still works.

Table-driven: ``CASES`` lists each case once, with the exact bytes sent (or a scripted
behaviour such as "never reads its replies"), the state of the session before, and the
expected code. ``test_the_document_lists_exactly_the_catalogue`` checks that the table in
docs/ROBUSTNESS.md has exactly these ids and codes, so the two cannot drift apart.

Follow-ups, by the state the session was in before the bad input:

- ``fresh`` (no environment): a `hello` succeeds, `observe` still gets `no_env`, then make,
  reset and step succeed;
- ``env`` (made, no episode): `observe` returns the same observation, `step` still gets
  `no_episode`, then reset and step succeed;
- ``episode`` (two steps into an episode): the observation is unchanged and the next step
  continues the episode (``elapsed_steps`` + 1);
- ``over`` (the episode was truncated): `step` still gets `episode_over`, then reset and a
  step succeed;
- a case that closes the connection: the server closed it, a session opened before the bad
  input steps on with correct results, and a fresh connection works.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Union

import pytest

from octopus_harness import REPO, RawConn, Server
from octopus_scenes import mini_food_scene, mini_target_scene

MAX_LINE = 1_048_576
MAX_NAME = 256
MAX_ID = 256
DOC = REPO / "docs" / "ROBUSTNESS.md"
TARGET_ACTIONS = 30  # the built-in `target` scene: 10 compartments x 3 muscles

Bytes = Union[bytes, Callable[[RawConn], bytes]]


@dataclass(frozen=True)
class Case:
    id: str
    send: Bytes  # one request line without its "\n", or a builder that sees the session
    code: str  # expected error code; "ok" = a success reply
    state: str = "episode"  # fresh | env | episode | over
    closes: bool = False  # a broken frame: the reply has no id and the server closes


def line(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode()


def step_with(values: str) -> bytes:
    """A step of the `target` scene whose first action value is written as ``values``."""
    rest = ",".join(["0.5"] * (TARGET_ACTIONS - 1))
    return b'{"id":"c","type":"step","data":{"action":[' + values.encode() + b"," + rest.encode() + b"]}}"


def make_inline(scene: Dict[str, Any]) -> bytes:
    return line({"id": "c", "type": "make", "data": {"scene": scene}})


def inline_arm(compartments: int) -> Dict[str, Any]:
    return mini_target_scene(compartments=compartments)


def negative_mass() -> Dict[str, Any]:
    scene = mini_food_scene()
    scene["arm"]["pairs"][1]["upper"]["mass"] = -1.0
    return scene


def huge_steps() -> Dict[str, Any]:
    scene = mini_target_scene()
    scene["integrator"] = {"method": "rk4", "step": 1e-9, "steps_per_action": 1_000_000_000}
    return scene


def state_edited(edit: Callable[[Dict[str, Any]], None], text: Optional[Callable[[str], str]] = None) -> Callable[[RawConn], bytes]:
    """A set_state of this session's own state after ``edit`` (and a textual ``text`` edit)."""

    def build(conn: RawConn) -> bytes:
        state = conn.request({"type": "get_state"})["data"]["state"]
        edit(state)
        out = json.dumps({"id": "c", "type": "set_state", "data": {"state": state}}, separators=(",", ":"))
        return (text(out) if text else out).encode()

    return build


def nested(depth: int, inside: bytes = b"0.5") -> bytes:
    return b'{"id":"c","type":"step","data":{"action":' + b"[" * depth + inside + b"]" * depth + b"}}"


def _drop_last(key: str) -> Callable[[Dict[str, Any]], None]:
    return lambda s: s[key].pop()


def _set_first(key: str, value: Any) -> Callable[[Dict[str, Any]], None]:
    def edit(s: Dict[str, Any]) -> None:
        s[key][0] = value

    return edit


MARK = "__MARK__"


def _mark_first_ode(s: Dict[str, Any]) -> None:
    s["ode"][0] = MARK


CASES: List[Case] = [
    # ----------------------------------------------------------------- framing and JSON syntax
    Case("malformed-json", b"{nope", "bad_json"),
    Case("truncated-json", b'{"id":"c","type":"observe"', "bad_json"),
    Case("single-quotes", b"{'type':'observe'}", "bad_json"),
    Case("two-values-one-line", b'{"type":"observe"} {"type":"observe"}', "bad_json"),
    Case("trailing-comma", b'{"type":"observe",}', "bad_json"),
    Case("empty-line", b"", "bad_json"),
    Case("whitespace-line", b" \t ", "bad_json"),
    Case("nul-byte-between-tokens", b'{"type":"observe"}\x00', "bad_json"),
    Case("nul-byte-in-string", b'{"type":"obs\x00erve"}', "bad_json"),
    Case("deeply-nested-json", nested(100_000), "bad_json"),
    Case("nested-past-depth-limit", nested(200), "bad_json"),
    Case("huge-number-1e400", b'{"id":"c","type":"reset","data":{"seed":1e400}}', "bad_json"),
    Case("invalid-utf8", b'{"type":"hello","data":{"protocol":1,"client":"\xff"}}', "bad_frame", closes=True),
    Case("utf8-surrogate", b'{"type":"observe","x":"\xed\xa0\x80"}', "bad_frame", closes=True),
    Case("line-10mb", b'{"type":"hello","data":{"protocol":1,"client":"' + b"x" * 10_000_000 + b'"}}', "too_large", closes=True),
    Case("inline-million-compartments", b"", "too_large", closes=True),  # built lazily, see _bytes
    # ----------------------------------------------------------------- envelope
    Case("json-array", b"[1,2,3]", "bad_request"),
    Case("json-number", b"42", "bad_request"),
    Case("json-string", b'"step"', "bad_request"),
    Case("json-null", b"null", "bad_request"),
    Case("missing-type", b'{"id":"c"}', "bad_request"),
    Case("type-not-string", b'{"id":"c","type":7}', "bad_request"),
    Case("extra-top-level-field", b'{"id":"c","type":"observe","extra":1}', "bad_request"),
    Case("data-not-object", b'{"id":"c","type":"observe","data":[1]}', "bad_request"),
    Case("id-wrong-type", b'{"id":[1],"type":"observe"}', "bad_request"),
    Case("id-too-long", b'{"id":"' + b"i" * (MAX_ID + 1) + b'","type":"observe"}', "too_large"),
    Case("unknown-command", b'{"id":"c","type":"jump"}', "unknown_command"),
    Case("command-wrong-case", b'{"id":"c","type":"STEP","data":{"action":[]}}', "unknown_command"),
    # ----------------------------------------------------------------- fields of data
    Case("missing-field-action", b'{"id":"c","type":"step","data":{}}', "bad_request"),
    Case("missing-field-protocol", b'{"id":"c","type":"hello","data":{}}', "bad_request"),
    Case("extra-data-field", b'{"id":"c","type":"step","data":{"action":[],"force":1}}', "bad_request"),
    Case("wrong-type-action", b'{"id":"c","type":"step","data":{"action":{"0":0.5}}}', "bad_request"),
    Case("wrong-type-protocol", b'{"id":"c","type":"hello","data":{"protocol":"1"}}', "bad_request"),
    Case("wrong-type-clamp", b'{"id":"c","type":"make","data":{"clamp_actions":"yes"}}', "bad_request"),
    Case("wrong-type-scene", b'{"id":"c","type":"make","data":{"scene":5}}', "bad_request"),
    Case("version-mismatch", b'{"id":"c","type":"hello","data":{"protocol":2}}', "version_mismatch"),
    Case("client-name-too-long", line({"id": "c", "type": "hello", "data": {"protocol": 1, "client": "n" * (MAX_NAME + 1)}}), "too_large"),
    # ----------------------------------------------------------------- life cycle
    Case("step-before-make", step_with("0.5"), "no_env", state="fresh"),
    Case("observe-before-make", b'{"id":"c","type":"observe"}', "no_env", state="fresh"),
    Case("step-before-reset", step_with("0.5"), "no_episode", state="env"),
    Case("step-after-episode-end", step_with("0.5"), "episode_over", state="over"),
    # ----------------------------------------------------------------- actions
    Case("action-too-short", b'{"id":"c","type":"step","data":{"action":[0.5,0.5]}}', "bad_action"),
    Case("action-too-long", step_with("0.5,0.5"), "bad_action"),
    Case("action-empty", b'{"id":"c","type":"step","data":{"action":[]}}', "bad_action"),
    Case("action-NaN", step_with("NaN"), "bad_json"),
    Case("action-nan-lowercase", step_with("nan"), "bad_json"),
    Case("action-minus-NaN", step_with("-NaN"), "bad_json"),
    Case("action-Infinity", step_with("Infinity"), "bad_json"),
    Case("action-minus-Infinity", step_with("-Infinity"), "bad_json"),
    Case("action-inf", step_with("inf"), "bad_json"),
    Case("action-1e999", step_with("1e999"), "bad_json"),
    Case("action-minus-1e999", step_with("-1e999"), "bad_json"),
    Case("action-NaN-string", step_with('"NaN"'), "bad_action"),
    Case("action-Infinity-string", step_with('"Infinity"'), "bad_action"),
    Case("action-null", step_with("null"), "bad_action"),
    Case("action-boolean", step_with("true"), "bad_action"),
    Case("action-above-1", step_with("1.0000001"), "bad_action"),
    Case("action-below-0", step_with("-0.001"), "bad_action"),
    Case("action-1e308", step_with("1e308"), "bad_action"),
    # ----------------------------------------------------------------- seeds
    Case("seed-negative", b'{"id":"c","type":"reset","data":{"seed":-1}}', "bad_request"),
    Case("seed-fractional", b'{"id":"c","type":"reset","data":{"seed":1.5}}', "bad_request"),
    # 1e3 and 1.0 are integral values, accepted as 1000 and 1 (PROTOCOL.md 3.4); 1e-3 is not.
    Case("seed-exponent", b'{"id":"c","type":"reset","data":{"seed":1e-3}}', "bad_request"),
    Case("seed-2-pow-64", b'{"id":"c","type":"reset","data":{"seed":18446744073709551616}}', "bad_request"),
    Case("seed-enormous", b'{"id":"c","type":"reset","data":{"seed":' + b"9" * 30 + b"}}", "bad_request"),
    Case("seed-400-digits", b'{"id":"c","type":"reset","data":{"seed":' + b"9" * 400 + b"}}", "bad_json"),
    Case("seed-string", b'{"id":"c","type":"reset","data":{"seed":"7"}}', "bad_request"),
    Case("reset-options-wrong-count", b'{"id":"c","type":"reset","data":{"options":{"target_positions":[[1,1],[2,2],[3,3]]}}}', "bad_request"),
    # ----------------------------------------------------------------- scenes
    Case("scene-unknown", b'{"id":"c","type":"make","data":{"scene":"nope"}}', "unknown_scene"),
    Case("scene-path-relative", b'{"id":"c","type":"make","data":{"scene":"../../etc/passwd"}}', "unknown_scene"),
    Case("scene-path-absolute", b'{"id":"c","type":"make","data":{"scene":"/etc/passwd"}}', "unknown_scene"),
    Case("scene-path-backslash", b'{"id":"c","type":"make","data":{"scene":"..\\\\food"}}', "unknown_scene"),
    Case("scene-path-toml-file", b'{"id":"c","type":"make","data":{"scene":"crates/octopus-sim/scenes/food.toml"}}', "unknown_scene"),
    Case("scene-nul", b'{"id":"c","type":"make","data":{"scene":"food\\u0000"}}', "unknown_scene"),
    Case("scene-name-too-long", line({"id": "c", "type": "make", "data": {"scene": "s" * (MAX_NAME + 1)}}), "too_large"),
    Case("scene-generated-million", b'{"id":"c","type":"make","data":{"scene":"arm-1000000"}}', "too_large"),
    Case("scene-generated-huge-n", b'{"id":"c","type":"make","data":{"scene":"arm-' + b"9" * 40 + b'"}}', "too_large"),
    Case("inline-over-compartment-limit", make_inline(inline_arm(1001)), "too_large"),
    Case("inline-steps-per-action", make_inline(huge_steps()), "too_large"),
    Case("inline-negative-mass", make_inline(negative_mass()), "invalid_scene"),
    Case("inline-missing-arm", b'{"id":"c","type":"make","data":{"scene":{"name":"x","task":{"kind":"target"}}}}', "invalid_scene"),
    Case("override-unknown", b'{"id":"c","type":"make","data":{"scene":"food","overrides":{"warp":9}}}', "invalid_scene"),
    Case("override-not-number", b'{"id":"c","type":"make","data":{"scene":"food","overrides":{"pressure":"high"}}}', "bad_request"),
    Case("schedule-unknown", b'{"id":"c","type":"make","data":{"scene":"food","schedule":"symplectic_euler"}}', "bad_request"),
    Case("schedule-object", b'{"id":"c","type":"make","data":{"scene":"food","schedule":{"method":"rk4"}}}', "bad_request"),
    # ----------------------------------------------------------------- set_state
    Case("state-wrong-size", state_edited(_drop_last("ode")), "bad_request"),
    Case("state-null-value", state_edited(_set_first("ode", None)), "bad_request"),
    Case("state-NaN-token", state_edited(_mark_first_ode, lambda t: t.replace(f'"{MARK}"', "NaN")), "bad_json"),
    Case("state-1e400", state_edited(_mark_first_ode, lambda t: t.replace(f'"{MARK}"', "1e400")), "bad_json"),
    Case("state-huge-finite", state_edited(_set_first("ode", 1e300)), "bad_request"),
    Case("state-garbage", b'{"id":"c","type":"set_state","data":{"state":{"bogus":1}}}', "bad_request"),
    # ----------------------------------------------------------------- scripted behaviours
    Case("two-requests-one-write", b"", "ok"),
    Case("one-request-many-writes", b"", "ok"),
    Case("crlf-line-ending", b'{"id":"c","type":"observe"}\r', "ok"),
    Case("never-reads-replies", b"", "closed", closes=True),
    Case("connects-sends-nothing", b"", "timeout", closes=True),
    Case("disconnects-mid-step", b"", "closed", closes=True),
    Case("half-close-after-request", b"", "ok", closes=True),
    Case("over-connection-limit", b"", "busy", closes=True),
]

SCRIPTED = {
    "two-requests-one-write",
    "one-request-many-writes",
    "never-reads-replies",
    "connects-sends-nothing",
    "disconnects-mid-step",
    "half-close-after-request",
    "over-connection-limit",
}
LINE_CASES = [c for c in CASES if c.id not in SCRIPTED]
BY_ID = {c.id: c for c in CASES}


def _bytes(case: Case, conn: RawConn) -> bytes:
    if case.id == "inline-million-compartments":
        # A million compartments cannot be written in MAX_LINE bytes: the frame breaks first.
        pairs = ",".join(['{"upper":{"mass":1,"position":[%d,1]},"lower":{"mass":1,"position":[%d,0]}}' % (j, j) for j in range(1_000_001)])
        return b'{"type":"make","data":{"scene":{"name":"m","task":{"kind":"target","time_limit":9,"step_reward":0,"objective":{"target":{"position":[1,1],"reward":1}}},"arm":{"pairs":[' + pairs.encode() + b"]}}}}"
    return case.send(conn) if callable(case.send) else case.send


# --------------------------------------------------------------------------- session helpers


def _send_ignoring_close(conn: RawConn, data: bytes) -> None:
    try:
        conn.send(data)
    except OSError:  # the server closed first: expected for a broken frame
        pass


def ok(reply: Dict[str, Any], ty: str) -> Dict[str, Any]:
    assert "error" not in reply, reply
    assert reply["type"] == ty, reply
    return reply["data"]


def err(reply: Dict[str, Any], code: str) -> str:
    assert set(reply) <= {"id", "error"}, reply
    assert reply["error"]["code"] == code, reply
    assert isinstance(reply["error"]["message"], str) and reply["error"]["message"], reply
    return reply["error"]["message"]


def step(conn: RawConn, n: int = TARGET_ACTIONS) -> Dict[str, Any]:
    return ok(conn.request({"type": "step", "data": {"action": [0.5] * n}}), "step")


def setup(conn: RawConn, state: str) -> Optional[Dict[str, Any]]:
    """Brings a fresh session into ``state``; returns the last step, if any."""
    if state == "fresh":
        return None
    if state == "over":
        # Ten compartments, as `target`, so the same 30-value action fits.
        scene = mini_target_scene(compartments=10, time_limit=2)
        ok(conn.request({"type": "make", "data": {"scene": scene}}), "make")
        ok(conn.request({"type": "reset", "data": {"seed": 1}}), "reset")
        step(conn)
        last = step(conn)
        assert last["truncated"], last
        return last
    ok(conn.request({"type": "make", "data": {"scene": "target"}}), "make")
    if state == "env":
        return None
    ok(conn.request({"type": "reset", "data": {"seed": 1}}), "reset")
    step(conn)
    return step(conn)


def follow_up(conn: RawConn, state: str, last: Optional[Dict[str, Any]], before: Optional[List[float]]) -> None:
    """Proves the session is as it was before the bad input and still works."""
    if state == "fresh":
        ok(conn.request({"type": "hello", "data": {"protocol": 1}}), "hello")
        err(conn.request({"type": "observe"}), "no_env")
        ok(conn.request({"type": "make", "data": {"scene": "target"}}), "make")
        ok(conn.request({"type": "reset", "data": {"seed": 1}}), "reset")
        assert step(conn)["info"]["elapsed_steps"] == 1
    elif state == "env":
        assert ok(conn.request({"type": "observe"}), "observe")["observation"] == before
        err(conn.request({"type": "step", "data": {"action": [0.5] * TARGET_ACTIONS}}), "no_episode")
        ok(conn.request({"type": "reset", "data": {"seed": 1}}), "reset")
        assert step(conn)["info"]["elapsed_steps"] == 1
    elif state == "episode":
        assert last is not None
        assert ok(conn.request({"type": "observe"}), "observe")["observation"] == last["observation"]
        assert step(conn)["info"]["elapsed_steps"] == last["info"]["elapsed_steps"] + 1
    elif state == "over":
        assert last is not None
        assert ok(conn.request({"type": "observe"}), "observe")["observation"] == last["observation"]
        err(conn.request({"type": "step", "data": {"action": [0.5] * TARGET_ACTIONS}}), "episode_over")
        ok(conn.request({"type": "reset", "data": {"seed": 1}}), "reset")
        assert step(conn)["info"]["elapsed_steps"] == 1
    else:  # pragma: no cover
        raise AssertionError(state)


class Bystander:
    """A session opened before a connection-breaking input; it must step on unaffected."""

    def __init__(self, srv: Server) -> None:
        self.conn = srv.raw()
        self.expected = self._trajectory(srv, 4)
        self.conn_setup()

    def conn_setup(self) -> None:
        ok(self.conn.request({"type": "make", "data": {"scene": "target"}}), "make")
        ok(self.conn.request({"type": "reset", "data": {"seed": 7}}), "reset")
        self.seen = [step(self.conn)["observation"], step(self.conn)["observation"]]

    @staticmethod
    def _trajectory(srv: Server, n: int) -> List[List[float]]:
        with srv.raw() as c:
            ok(c.request({"type": "make", "data": {"scene": "target"}}), "make")
            ok(c.request({"type": "reset", "data": {"seed": 7}}), "reset")
            return [step(c)["observation"] for _ in range(n)]

    @contextlib.contextmanager
    def kept_alive(self) -> Iterator[None]:
        """Pings while the caller waits on another connection, so a short idle timeout only
        catches the connection under test."""
        stop = threading.Event()
        failures: List[BaseException] = []

        def ping() -> None:
            try:
                while not stop.wait(0.25):
                    ok(self.conn.request({"type": "hello", "data": {"protocol": 1}}), "hello")
            except BaseException as e:  # noqa: BLE001 - re-raised on the test's thread
                failures.append(e)

        t = threading.Thread(target=ping, daemon=True)
        t.start()
        try:
            yield
        finally:
            stop.set()
            # NOTE: wait for the ping in flight to be answered, however long a loaded
            # machine takes: giving up after a few seconds left the thread reading from
            # the connection that `check` then steps on, and the replies crossed.
            t.join(120)
        assert not t.is_alive(), "the bystander's ping got no reply in 120 s"
        if failures:
            raise failures[0]

    def check(self, srv: Server) -> None:
        self.seen += [step(self.conn)["observation"], step(self.conn)["observation"]]
        assert self.seen == self.expected, "a concurrent session's results changed"
        self.conn.close()
        # And the server takes new connections. The slot just closed frees when the server's
        # handler notices the close, which on a loaded machine can come after the next
        # connect (it once answered `busy` under --max-connections 2): wait for it.
        with connect_when_free(srv):
            pass


# --------------------------------------------------------------------------- the line cases


@pytest.mark.parametrize("case", LINE_CASES, ids=[c.id for c in LINE_CASES])
def test_bad_input(server: Server, case: Case) -> None:
    bystander = Bystander(server) if case.closes else None
    with server.raw() as conn:
        last = setup(conn, case.state)
        before = conn.request({"type": "observe"}).get("data", {}).get("observation") if case.state == "env" else None
        data = _bytes(case, conn)
        if case.closes:
            # The server refuses a long line as soon as it has buffered MAX_LINE bytes and
            # closes while we may still be sending the rest: send from a thread, read here.
            sender = threading.Thread(target=_send_ignoring_close, args=(conn, data + b"\n"))
            sender.start()
            reply = conn.recv()
            sender.join(30)
            err(reply, case.code)
            assert "id" not in reply, reply
            assert conn.is_closed_by_peer(), "the connection stayed open after a broken frame"
        else:
            reply = conn.line(data)
            if case.code == "ok":
                assert reply.get("id") == "c" and "error" not in reply, reply
            else:
                err(reply, case.code)
                if data.startswith(b'{"id":"c"') and case.code not in ("bad_json",):
                    assert reply.get("id") == "c", reply  # the id is echoed once the envelope parsed
            follow_up(conn, case.state, last, before)
    if bystander is not None:
        bystander.check(server)


# --------------------------------------------------------------------------- scripted cases


def test_two_requests_in_one_write(raw: RawConn) -> None:
    last = setup(raw, "episode")
    raw.send(b'{"id":1,"type":"observe"}\n{"id":2,"type":"step","data":{"action":[' + b",".join([b"0.5"] * TARGET_ACTIONS) + b"]}}\n")
    first, second = raw.recv(), raw.recv()
    assert first["id"] == 1 and ok(first, "observe")["observation"] == last["observation"]
    assert second["id"] == 2 and ok(second, "step")["info"]["elapsed_steps"] == 3
    follow_up(raw, "episode", ok(second, "step"), None)


def test_one_request_split_across_many_writes(raw: RawConn) -> None:
    last = setup(raw, "episode")
    request = step_with("0.5") + b"\n"
    for i in range(len(request)):  # one byte per write, with TCP_NODELAY: one segment each
        raw.send(request[i : i + 1])
        if i % 50 == 0:
            time.sleep(0.001)
    reply = raw.recv()
    assert reply["id"] == "c" and ok(reply, "step")["info"]["elapsed_steps"] == last["info"]["elapsed_steps"] + 1
    follow_up(raw, "episode", ok(reply, "step"), None)


def test_crlf_is_one_line_ending(raw: RawConn) -> None:
    # covered by the line case "crlf-line-ending"; here the two-request form.
    raw.send(b'{"id":1,"type":"hello","data":{"protocol":1}}\r\n{"id":2,"type":"hello","data":{"protocol":1}}\r\n')
    assert raw.recv()["id"] == 1 and raw.recv()["id"] == 2


def test_a_client_that_never_reads_is_dropped(start_server) -> None:
    srv = start_server("--write-timeout", "2", "--log-level", "warn")
    bystander = Bystander(srv)
    hog = socket.create_connection(srv.address, timeout=10)
    hog.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    observe = b'{"type":"get_state"}\n'
    make = b'{"type":"make","data":{"scene":"food"}}\n'
    hog.sendall(make)
    hog.settimeout(0.5)
    sent, t0 = 0, time.monotonic()
    closed = False
    # Pipeline requests and never read: the server's writes block, it stops reading, our
    # sends block, and after the write timeout (2 s) the server drops us. The deadline is
    # only for a hang: a loaded machine may take far longer than 2 s to get there.
    with bystander.kept_alive():
        while time.monotonic() - t0 < 120:
            try:
                sent += hog.send(observe * 256)
            except socket.timeout:
                continue
            except (BrokenPipeError, ConnectionResetError):
                closed = True
                break
    hog.close()
    assert closed, f"the server kept a client that never reads (sent {sent} bytes)"
    assert time.monotonic() - t0 >= 1.5, "closed before the write timeout"
    bystander.check(srv)


def test_a_client_that_sends_nothing_times_out(start_server) -> None:
    srv = start_server("--idle-timeout", "1", "--log-level", "warn")
    bystander = Bystander(srv)
    with srv.raw(timeout=10) as silent, bystander.kept_alive():
        t0 = time.monotonic()
        err(silent.recv(), "timeout")
        assert 0.8 <= time.monotonic() - t0 < 5
        assert silent.is_closed_by_peer()
    bystander.check(srv)


def connect_when_free(srv: Server) -> RawConn:
    """A new connection that `hello` has answered, retrying `busy` for up to 60 s.

    A slot frees when the server's handler notices that its client has gone, which happens
    shortly after the close, not at once: a test that closes one connection and opens the next
    under a tight limit must allow for that. A leaked slot stays busy past the deadline."""
    deadline = time.monotonic() + 60
    while True:
        conn = srv.raw()
        reply = conn.request({"type": "hello", "data": {"protocol": 1}})
        if "error" not in reply:
            return conn
        conn.close()
        err(reply, "busy")
        assert time.monotonic() < deadline, "a closed connection's slot was never freed"
        time.sleep(0.1)


def test_a_client_that_disconnects_mid_step(start_server) -> None:
    srv = start_server("--max-connections", "2", "--log-level", "warn")
    bystander = Bystander(srv)  # holds one of the two slots

    for _ in range(3):
        with connect_when_free(srv) as leaver:
            spec = ok(leaver.request({"type": "make", "data": {"scene": "arm-400"}}), "make")["spec"]
            ok(leaver.request({"type": "reset", "data": {"seed": 1}}), "reset")
            leaver.send(line({"type": "step", "data": {"action": [0.5] * spec["action_space"]["shape"][0]}}) + b"\n")
        # closed while the step runs
    connect_when_free(srv).close()
    bystander.check(srv)


def test_half_close_after_a_request(server: Server) -> None:
    bystander = Bystander(server)
    with server.raw() as conn:
        conn.send(b'{"id":"c","type":"hello","data":{"protocol":1}}\n{"id":"d","type":"hel')
        conn.sock.shutdown(socket.SHUT_WR)
        assert ok(conn.recv(), "hello")
        assert conn.is_closed_by_peer()  # the partial line is dropped, nothing else comes
        assert conn.buf == b""
    bystander.check(server)


def test_over_the_connection_limit_is_busy(start_server) -> None:
    srv = start_server("--max-connections", "2", "--log-level", "warn")
    bystander = Bystander(srv)  # its set-up connection may still hold the second slot briefly
    with connect_when_free(srv) as second:
        with srv.raw(timeout=10) as third:
            reply = third.recv()
            err(reply, "busy")
            assert "id" not in reply
            assert third.is_closed_by_peer()
        ok(second.request({"type": "hello", "data": {"protocol": 1}}), "hello")
    bystander.check(srv)


SCRIPT_TESTS = {
    "two-requests-one-write": test_two_requests_in_one_write,
    "one-request-many-writes": test_one_request_split_across_many_writes,
    "never-reads-replies": test_a_client_that_never_reads_is_dropped,
    "connects-sends-nothing": test_a_client_that_sends_nothing_times_out,
    "disconnects-mid-step": test_a_client_that_disconnects_mid_step,
    "half-close-after-request": test_half_close_after_a_request,
    "over-connection-limit": test_over_the_connection_limit_is_busy,
}


def test_every_scripted_case_has_a_test() -> None:
    assert set(SCRIPT_TESTS) == SCRIPTED


# --------------------------------------------------------------------------- the document


def doc_table() -> Dict[str, str]:
    """``id -> expected`` from the catalogue table of docs/ROBUSTNESS.md."""
    text = DOC.read_text(encoding="utf-8")
    section = text.split("## 1. Bad-input catalogue", 1)[1].split("\n## ", 1)[0]
    rows: Dict[str, str] = {}
    for row in section.splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        m = re.fullmatch(r"`([A-Za-z0-9-]+)`", cells[0]) if len(cells) >= 4 else None
        if not m:
            continue
        code = re.search(r"`([a-z_]+)`", cells[3])
        assert code, f"no code in the expected column of {row!r}"
        assert m.group(1) not in rows, f"{m.group(1)} listed twice"
        rows[m.group(1)] = code.group(1)
    return rows


def test_the_document_lists_exactly_the_catalogue() -> None:
    table = doc_table()
    assert len(CASES) >= 30
    assert len({c.id for c in CASES}) == len(CASES), "duplicate case ids"
    assert table == {c.id: c.code for c in CASES}


def test_closing_cases_are_marked_in_the_document() -> None:
    text = DOC.read_text(encoding="utf-8")
    for c in CASES:
        row = next(r for r in text.splitlines() if r.startswith(f"| `{c.id}`"))
        assert ("closes" in row) == c.closes, row


# --------------------------------------------------------------------------- paths


def test_no_request_reads_a_client_chosen_path(server: Server) -> None:
    """Scene names are looked up among the built-ins only: the path of a real scene file, in
    any spelling, is an unknown scene, and a path as the `name` of an inline scene is only a
    label. The server holds no regular file open afterwards (only sockets, pipes, /dev/null)."""
    food_toml = REPO / "crates" / "octopus-sim" / "scenes" / "food.toml"
    assert food_toml.is_file()
    with server.raw() as conn:
        for name in [str(food_toml), "food.toml", "scenes/food.toml", "file://" + str(food_toml), "~/food", "$HOME"]:
            err(conn.request({"id": "p", "type": "make", "data": {"scene": name}}), "unknown_scene")
        scene = mini_target_scene(name="/etc/passwd")
        spec = ok(conn.request({"type": "make", "data": {"scene": scene}}), "make")["spec"]
        assert spec["scene"] == "/etc/passwd" and spec["action_space"]["shape"] == [9]
        ok(conn.request({"type": "reset", "data": {"seed": 1}}), "reset")
        step(conn, 9)
        fds = Path(f"/proc/{server.proc.pid}/fd")
        if fds.is_dir():
            # 0-2 are the stdio the harness gave it (its log is a deleted temporary file).
            targets = [os.readlink(p) for p in fds.iterdir() if int(p.name) > 2]
            files = [t for t in targets if t.startswith("/") and not t.startswith("/dev/")]
            assert files == [], f"the server holds files open: {files}"
