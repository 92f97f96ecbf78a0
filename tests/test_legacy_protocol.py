"""The 2006 text protocol (``octopus serve --legacy-port``), driven by an agent written from
section 11 of LEGACY-MODEL.md alone: raw sockets, one token per line, no octopus_arm import.

Two agents stay connected at once and run episodes with different actions; their
observations must agree bit for bit (after parsing) with protocol v1's for the same scene,
seed and actions. That comparison is possible because each legacy connection's first
episode uses the seed ``--legacy-seed`` (0 by default) and later START commands draw the
next episodes of it, exactly like a v1 ``reset`` with that seed followed by ``reset``
without one (and the built-in scenes have no randomisation at all).
"""

from __future__ import annotations

import json
import re
import socket
import threading
from typing import List, Tuple

import pytest

class LegacyAgent:
    """A 2006-style agent: commands and numbers, each on its own line."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.create_connection((host, port), timeout=30)
        self.buf = b""

    def send(self, *tokens: str) -> None:
        self.sock.sendall("".join(t + "\n" for t in tokens).encode("utf-8"))

    def token(self) -> str:
        while b"\n" not in self.buf:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError("server closed the connection")
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode("utf-8")

    def integer(self) -> int:
        tok = self.token()
        assert re.fullmatch(r"-?\d+", tok), f"integer expected, got {tok!r}"
        return int(tok)

    def double(self) -> float:
        tok = self.token()
        # Double.toString: digits with a point, optionally E and an exponent.
        assert re.fullmatch(r"-?(\d+\.\d+(E-?\d+)?|NaN|Infinity)", tok), tok
        return float(tok)

    def state(self) -> List[float]:
        n = self.integer()
        return [self.double() for _ in range(n)]

    def get_task(self) -> Tuple[int, int]:
        self.send("GET_TASK")
        return self.integer(), self.integer()

    def start(self) -> List[float]:
        self.send("START")
        assert self.integer() == 0, "START must not be terminal"
        return self.state()

    def step(self, action: List[float]) -> Tuple[float, int, List[float]]:
        self.send("STEP", str(len(action)), *(repr(a) for a in action))
        reward = self.double()
        terminal = self.integer()
        assert terminal in (0, 1)
        return reward, terminal, self.state()

    def close(self) -> None:
        self.sock.close()


class JsonSession:
    """Protocol v1 over a raw socket, for the reference observations."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.create_connection((host, port), timeout=30)
        self.file = self.sock.makefile("rb")
        self.next_id = 0

    def request(self, kind: str, **data: object) -> dict:
        self.next_id += 1
        msg = {"id": self.next_id, "type": kind, "data": data}
        self.sock.sendall(json.dumps(msg, allow_nan=False).encode() + b"\n")
        reply = json.loads(self.file.readline())
        assert "error" not in reply, reply
        return reply["data"]

    def close(self) -> None:
        self.file.close()
        self.sock.close()


def policy(k: int, step: int, n: int) -> List[float]:
    """A deterministic action per agent k and step, spanning [0, 1]."""
    return [((i * (k + 3) + step * (2 * k + 1)) % 9) / 8.0 for i in range(n)]


STEPS = 25


def test_two_legacy_agents_at_once_agree_with_protocol_v1(start_server) -> None:
    srv = start_server("--legacy-port", "0", "--log-level", "warn")
    host, port = srv.legacy_address()
    agents = [LegacyAgent(host, port), LegacyAgent(host, port)]
    try:
        tasks = [a.get_task() for a in agents]
        assert tasks == [(106, 36), (106, 36)]
        n_state, n_action = tasks[0]
        starts = [a.start() for a in agents]
        assert all(len(s) == n_state for s in starts)

        # Both connected, stepping in turn with different actions: their sessions are
        # independent, so each trajectory is that of its own actions alone.
        legacy = [[s] for s in starts]
        rewards: List[List[float]] = [[], []]
        for t in range(STEPS):
            for k, agent in enumerate(agents):
                reward, terminal, obs = agent.step(policy(k, t, n_action))
                assert terminal == 0 and len(obs) == n_state
                rewards[k].append(reward)
                legacy[k].append(obs)
        assert legacy[0][-1] != legacy[1][-1], "different actions must move the arms differently"

        for k in range(2):
            v1 = JsonSession(srv.host, srv.port)
            try:
                v1.request("make", scene="legacy-food")
                ref = [v1.request("reset", seed=0)["observation"]]
                ref_rewards = []
                for t in range(STEPS):
                    r = v1.request("step", action=policy(k, t, n_action))
                    ref.append(r["observation"])
                    ref_rewards.append(r["reward"])
            finally:
                v1.close()
            assert rewards[k] == ref_rewards
            for t, (a, b) in enumerate(zip(legacy[k], ref)):
                # float.hex is exact and tells -0.0 from 0.0: a bit-for-bit comparison.
                assert [x.hex() for x in a] == [x.hex() for x in b], (
                    f"agent {k}, step {t}: legacy and v1 observations differ"
                )

        # A second episode on one agent while the other keeps stepping: START is the
        # initial state again, and the other session is untouched.
        assert agents[0].start() == starts[0]
        _, _, obs = agents[1].step(policy(1, STEPS, n_action))
        assert obs != starts[1]
    finally:
        for a in agents:
            a.close()


def test_concurrent_agents_in_threads_and_a_malformed_one(start_server) -> None:
    srv = start_server("--legacy-port", "0", "--log-level", "warn")
    host, port = srv.legacy_address()
    results: dict = {}

    def run(k: int) -> None:
        agent = LegacyAgent(host, port)
        try:
            _, n_action = agent.get_task()
            agent.start()
            results[k] = [agent.step(policy(k, t, n_action))[2] for t in range(10)]
        finally:
            agent.close()

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    # Meanwhile an agent sends a count over the 2006 limit: its connection closes at once
    # (2006 left it hanging), and the others are unaffected.
    bad = LegacyAgent(host, port)
    bad.send("STEP", "10001")
    with pytest.raises((EOFError, ConnectionResetError)):
        bad.token()
    bad.close()
    for t in threads:
        t.join(60)
    assert sorted(results) == [0, 1]
    assert results[0] != results[1]
    assert "STEP count 10001 is over the limit" in srv.log()
