"""A third-party-style 2006 agent, unchanged, against the legacy port (issue 13).

The agent (``scripts/legacy_agent.py``) writes one token per ``send``, leaves Nagle's algorithm
on and writes its action values with a decimal comma (``str(a).replace('.', ',')``). It must
run 1,000 steps, and its trajectory must be the one protocol v1 computes for the same actions
read with a point: a comma read as digit grouping (``0,125`` as 125) or a closed connection
would both show. Its speed is printed; whether delayed ACKs stall it is checked as a ratio
against the same agent with ``TCP_NODELAY``, timed in interleaved rounds on the same machine
(a stall costs ~40 ms per step, ~100 times the step itself; load slows both agents alike).
"""

from __future__ import annotations

import importlib.util
from typing import List, Tuple

from octopus_harness import REPO
from test_legacy_protocol import JsonSession

# The agent is a script of its own (BENCHMARKS.md runs it); loaded from its file.
_spec = importlib.util.spec_from_file_location("legacy_agent", REPO / "scripts" / "legacy_agent.py")
assert _spec is not None and _spec.loader is not None
legacy_agent = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(legacy_agent)
CommaAgent, comma, run_steps = legacy_agent.CommaAgent, legacy_agent.comma, legacy_agent.run_steps

STEPS = 1000


def test_comma_agent_with_one_value_per_write_runs_1000_steps(start_server) -> None:
    srv = start_server("--legacy-port", "0", "--log-level", "warn")
    host, port = srv.legacy_address()
    assert comma(0.4375) == "0,4375" and comma(1.0) == "1,0"

    agent = CommaAgent(host, port)
    assert not agent.nodelay, "the agent must keep Nagle's algorithm on"
    trajectory: List[Tuple[List[float], float, bool, List[float]]] = []
    try:
        first = agent.start()
        seconds = run_steps(agent, STEPS, on_step=lambda *s: trajectory.append(s))
    finally:
        agent.close()
    assert len(trajectory) == STEPS
    print(f"\ncomma agent, one value per write, Nagle on: {STEPS / seconds:.0f} steps/s")

    # The same actions through protocol v1, written with a point.
    v1 = JsonSession(srv.host, srv.port)
    try:
        v1.request("make", scene="legacy-food")
        assert v1.request("reset", seed=0)["observation"] == first
        for t, (action, reward, terminal, obs) in enumerate(trajectory):
            r = v1.request("step", action=action)
            assert [x.hex() for x in obs] == [x.hex() for x in r["observation"]], f"step {t}"
            assert reward == r["reward"], f"step {t}"
            assert terminal == (r["terminated"] or r["truncated"]), f"step {t}"
            if terminal:
                v1.request("reset")
    finally:
        v1.close()
    moved = {tuple(obs) for _, _, _, obs in trajectory}
    assert len(moved) > STEPS // 2, "the arm must move under the agent's actions"


def test_the_server_does_not_stall_an_agent_that_keeps_nagle_on(start_server) -> None:
    srv = start_server("--legacy-port", "0", "--log-level", "warn")
    host, port = srv.legacy_address()
    best = {False: 0.0, True: 0.0}
    for _ in range(3):
        for nodelay in (False, True):
            agent = CommaAgent(host, port, nodelay=nodelay)
            try:
                agent.start()
                best[nodelay] = max(best[nodelay], 100 / run_steps(agent, 100))
            finally:
                agent.close()
    print(f"\nbest of 3 x 100 steps: Nagle on {best[False]:.0f} steps/s, "
          f"TCP_NODELAY {best[True]:.0f} steps/s")
    assert best[False] * 10 > best[True], (
        f"Nagle on {best[False]:.0f} steps/s against {best[True]:.0f} with TCP_NODELAY: "
        "the server's delayed ACKs stall one-value-per-write agents"
    )
