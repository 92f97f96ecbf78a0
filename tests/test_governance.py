"""Resource governance against the real binary (docs/ROBUSTNESS.md, "Resource governance").

Each test starts its own server with the flags it needs and provokes one class of abuse:
memory a `make` would take, a step whose client leaves, a shutdown with a client that does not
read, a process out of file descriptors, unauthenticated clients holding the slots, and
client-chosen text in the log. The Rust tests in crates/octopus-server/tests/governance.rs
and record.rs cover the same budgets in process; these check what only a real process shows
(RSS, signals, `ulimit -n`, stderr).

Every wait is on an event (a reply, a closed socket, a process exit, RSS reaching a value)
with a generous deadline: a loaded 2-core machine only makes them slower, never wrong. Where a
figure of time is asserted it is an ordering against something far longer (a step that would
run for minutes, a write timeout of ten minutes), not a latency.
"""

from __future__ import annotations

import os
import signal
import socket
import stat
import subprocess
import time
from pathlib import Path
from typing import Any, Callable, Dict, List

import pytest

from octopus_harness import RawConn, Server, octopus_bin
from octopus_scenes import mini_food_scene

MIB = 1024 * 1024
#: Deadline for any event; only a hang reaches it.
EVENTUALLY = 120.0


def rss_bytes(srv: Server) -> int:
    with open(f"/proc/{srv.proc.pid}/status") as f:
        for row in f:
            if row.startswith("VmRSS:"):
                return int(row.split()[1]) * 1024
    raise AssertionError("no VmRSS")


def cpu_seconds(srv: Server) -> float:
    """User + system CPU time of the server process so far."""
    with open(f"/proc/{srv.proc.pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


def eventually(what: str, check: Callable[[], bool], deadline: float = EVENTUALLY) -> float:
    """Poll ``check`` until it holds; the seconds it took. Fails after ``deadline``."""
    t0 = time.monotonic()
    while not check():
        if time.monotonic() - t0 > deadline:
            pytest.fail(f"timed out after {deadline} s waiting until {what}")
        time.sleep(0.05)
    return time.monotonic() - t0


def arm_scene(compartments: int, method: str, steps_per_action: int, **integrator: Any) -> Dict[str, Any]:
    scene = mini_food_scene(compartments=compartments, name=f"arm-{compartments}-{method}")
    scene["integrator"] = {"method": method, "steps_per_action": steps_per_action, **integrator}
    return scene


def hello(conn: RawConn, **data: Any) -> Dict[str, Any]:
    return conn.request({"id": "h", "type": "hello", "data": {"protocol": 1, **data}})


def ok(reply: Dict[str, Any]) -> Dict[str, Any]:
    assert "error" not in reply, reply
    return reply["data"]


def error_code(reply: Dict[str, Any]) -> str:
    assert "error" in reply, reply
    return reply["error"]["code"]


# --------------------------------------------------------------------------- memory


def test_a_make_over_the_budget_is_refused_before_anything_is_built(start_server) -> None:
    srv = start_server("--max-memory", "1GiB", "--max-session-memory", "256MiB", "--log-level", "warn")
    with srv.raw() as c:
        ok(hello(c))
        before = rss_bytes(srv)
        # 256 ros2 arms of 1,000 compartments: with the banded Jacobian about 1.1 GB, over the
        # session's 256 MiB (refused for its memory, or for its CPU time: both are estimates).
        reply = c.request({"id": 1, "type": "make", "data": {"scene": arm_scene(1000, "ros2", 1), "count": 256}})
        assert error_code(reply) == "over_budget"
        message = reply["error"]["message"]
        assert "needs an estimated" in message and "256 environments" in message, message
        # The built-in arm of 1,000 compartments, 256 of them: about 0.5 GiB, over the session's 256 MiB.
        reply = c.request({"id": 2, "type": "make", "data": {"scene": "arm-1000", "count": 256}})
        assert error_code(reply) == "over_budget"
        assert "256.0 MiB" in reply["error"]["message"], reply
        grown = rss_bytes(srv) - before
        assert grown < 16 * MIB, f"a refused make grew the server by {grown / MIB:.1f} MiB"
        # The session goes on: a make that fits is served.
        ok(c.request({"id": 3, "type": "make", "data": {"scene": "arm-100", "count": 4}}))
        ok(c.request({"id": 4, "type": "reset", "data": {"seed": 1}}))


def test_memory_goes_back_when_sessions_close(start_server) -> None:
    srv = start_server("--max-memory", "4GiB", "--log-level", "warn")
    baseline = rss_bytes(srv)
    conns: List[RawConn] = []
    for i in range(4):
        c = srv.raw()
        ok(hello(c))
        ok(c.request({"id": 1, "type": "make", "data": {"scene": "arm-1000", "count": 64}}))
        ok(c.request({"id": 2, "type": "reset", "data": {"seed": i}}))
        conns.append(c)
    peak = rss_bytes(srv)
    assert peak - baseline > 256 * MIB, f"the sessions took only {(peak - baseline) / MIB:.1f} MiB; the test proves nothing"
    for c in conns:
        c.close()
    # Back to within a quarter of what the sessions took, not the peak: mimalloc keeps about
    # 60 MiB of its first arena (committed before `main` can configure it) and its caches.
    target = baseline + (peak - baseline) / 4
    eventually(
        f"RSS falls under {target / MIB:.0f} MiB (baseline {baseline / MIB:.0f}, peak {peak / MIB:.0f})",
        lambda: rss_bytes(srv) < target,
    )


# --------------------------------------------------------------------------- time


def test_a_step_is_cancelled_when_its_client_leaves(start_server) -> None:
    srv = start_server("--max-connections", "1", "--max-step-seconds", "3600", "--log-level", "warn")
    c = srv.raw()
    ok(hello(c))
    # 100,000 RK4 steps of a 1,000-compartment arm: minutes of work for one `step`.
    spec = ok(c.request({"id": 1, "type": "make", "data": {"scene": arm_scene(1000, "rk4", 100_000)}}))["spec"]
    ok(c.request({"id": 2, "type": "reset"}))
    action = [0.5] * spec["action_space"]["shape"][0]
    cpu0 = cpu_seconds(srv)
    c.send_obj({"id": 3, "type": "step", "data": {"action": action}})
    eventually("the step is running (the server spends CPU)", lambda: cpu_seconds(srv) - cpu0 > 0.3)
    c.close()

    def slot_free() -> bool:
        with srv.raw() as probe:
            return "error" not in hello(probe)

    took = eventually("the only slot is free again", slot_free, deadline=60.0)
    # The work stopped, it was not left running without a client: over five seconds the
    # server spends far less than one core's worth (a step alone takes a whole core).
    cpu1, t1 = cpu_seconds(srv), time.monotonic()
    time.sleep(5.0)
    spent = cpu_seconds(srv) - cpu1
    window = time.monotonic() - t1
    assert spent < 0.5 * window, f"the server spent {spent:.2f} s CPU in {window:.1f} s after the client left"
    print(f"slot free {took:.2f} s after the close")


def test_sigterm_exits_within_the_grace_with_a_client_that_does_not_read(start_server) -> None:
    grace = 2
    # Nothing but the grace can end that connection: no idle timeout, a ten-minute write timeout.
    srv = start_server(
        "--shutdown-grace", str(grace), "--idle-timeout", "0", "--write-timeout", "600", "--log-level", "warn"
    )
    hog = socket.create_connection(srv.address, timeout=10)
    hog.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    hog.sendall(b'{"type":"make","data":{"scene":"food"}}\n')
    hog.settimeout(0.5)
    # Pipeline until our sends block: the server's writes to us are stuck.
    blocked_since = None
    t0 = time.monotonic()
    while time.monotonic() - t0 < EVENTUALLY:
        try:
            hog.send(b'{"type":"get_state"}\n' * 256)
            blocked_since = None
        except socket.timeout:
            if blocked_since is None:
                blocked_since = time.monotonic()
            elif time.monotonic() - blocked_since > 2.0:
                break
    assert blocked_since is not None, "the server never stopped reading"
    with srv.raw() as bystander:
        ok(hello(bystander))
        t_term = time.monotonic()
        srv.proc.send_signal(signal.SIGTERM)
        # The reading client is told.
        assert error_code(bystander.recv()) == "shutting_down"
    try:
        code = srv.proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("the server did not exit within 60 s of SIGTERM (its write timeout is 600 s)")
    took = time.monotonic() - t_term
    hog.close()
    assert code == 0, f"exit status {code}\n{srv.log()}"
    assert took >= grace * 0.5, f"exited after {took:.2f} s, before the grace could matter"
    print(f"exited {took:.2f} s after SIGTERM (grace {grace} s)")


# --------------------------------------------------------------------------- file descriptors


def test_the_accept_loop_survives_running_out_of_file_descriptors(start_server, tmp_path: Path) -> None:
    wrapper = tmp_path / "octopus-ulimit"
    wrapper.write_text(f'#!/bin/sh\nulimit -n 64 || exit 99\nexec "{octopus_bin()}" "$@"\n')
    wrapper.chmod(wrapper.stat().st_mode | stat.S_IXUSR)
    old = os.environ.get("OCTOPUS_BIN")
    os.environ["OCTOPUS_BIN"] = str(wrapper)
    try:
        srv = start_server("--max-connections", "200", "--log-level", "warn")
    finally:
        if old is None:
            del os.environ["OCTOPUS_BIN"]
        else:
            os.environ["OCTOPUS_BIN"] = old
    flood: List[socket.socket] = []
    for _ in range(150):  # far more than 64 descriptors
        try:
            flood.append(socket.create_connection(srv.address, timeout=10))
        except OSError:
            break
    # Wait for the event itself (the accept loop logged running out), not for a time.
    eventually(
        "the server logs that accept ran out of descriptors",
        lambda: not srv.running() or "Too many open files" in srv.log() or "file descriptors" in srv.log(),
    )
    assert srv.running(), f"the server exited with {srv.proc.returncode}\n{srv.log()}"
    for s in flood:
        s.close()

    def served() -> bool:
        try:
            with srv.raw(timeout=10) as c:
                return "error" not in hello(c) and "error" not in c.request({"id": 1, "type": "make", "data": {"scene": "food"}})
        except OSError:
            return False

    eventually("a new client is served after the flood", served)
    assert srv.running()
    assert "file descriptors" in srv.log() or "Too many open files" in srv.log(), srv.log()


# --------------------------------------------------------------------------- authentication


def test_the_token_holder_gets_a_slot_while_unauthenticated_clients_flood(start_server) -> None:
    srv = start_server(
        "--token", "sesame", "--max-connections", "4", "--max-unauthenticated", "4",
        "--auth-timeout", "30", "--log-level", "warn",
    )
    # 24 clients without the token, each sending a request now and then (which must not keep
    # them alive) and never authenticating.
    flood = [socket.create_connection(srv.address, timeout=10) for _ in range(24)]
    for s in flood:
        try:
            s.sendall(b'{"type":"hello","data":{"protocol":1}}\n{"type":"make","data":{"scene":"food"}}\n')
        except OSError:
            pass
    served = 0
    for attempt in range(12):
        with srv.raw() as c:
            reply = hello(c, token="sesame")
            if "error" not in reply:
                ok(c.request({"id": 1, "type": "make", "data": {"scene": "food"}}))
                served += 1
        for s in flood:
            try:
                s.sendall(b'{"type":"observe"}\n')
            except OSError:
                pass
    for s in flood:
        s.close()
    assert served == 12, f"the token holder was served {served} of 12 times"


def test_a_hello_refused_for_its_version_does_not_authenticate(start_server) -> None:
    srv = start_server("--token", "sesame", "--log-level", "warn")
    with srv.raw() as c:
        assert error_code(hello(c, protocol=99, token="sesame")) == "version_mismatch"
        assert error_code(c.request({"id": 1, "type": "make", "data": {"scene": "food"}})) == "unauthorized"


# --------------------------------------------------------------------------- logs


def test_client_text_cannot_forge_a_log_line(start_server) -> None:
    srv = start_server("--log-level", "debug")
    forged = "x\n2026-01-01T00:00:00Z ERROR forged: the server is on fire\x1b[31m"
    with srv.raw() as c:
        ok(hello(c, client=forged))
        ok(c.request({"id": 1, "type": "make", "data": {"scene": mini_food_scene(name=forged)}}))
        c.request({"id": 2, "type": "make", "data": {"scene": forged}})
    log = srv.log()
    assert "forged" in log, "the test needs the server to log the client's text"
    assert "\x1b" not in log, "a raw escape sequence reached the log"
    for line in log.splitlines():
        assert not line.startswith("2026-01-01T00:00:00Z ERROR forged"), line
