"""The example agent (clients/python/examples/agent.py) against both kinds of server."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

from octopus_harness import REPO

AGENT = REPO / "clients" / "python" / "examples" / "agent.py"


def run_agent(*args: str) -> str:
    out = subprocess.run([sys.executable, str(AGENT), *args], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_agent_plays_episodes_on_a_normal_server(server) -> None:
    for policy in ("random", "curl"):
        out = run_agent("--host", server.host, "--port", str(server.port), "--policy", policy,
                        "--scene", "arm-4", "--episodes", "2", "--max-steps", "5")
        assert out.count("arm-4 episode") == 2, out
        assert "in 5 steps" in out and "mean return" in out, out


def test_agent_plays_a_whole_evaluation_suite(start_server, tmp_path: Path) -> None:
    suite = tmp_path / "suite.toml"
    suite.write_text(
        'name = "agent-test"\nepisodes = 2\nthink_time_ms = 5000\nmax_steps = 6\n'
        'secret = "s"\n[[scenes]]\nscene = "arm-3"\n[[scenes]]\nscene = "food"\nepisodes = 1\n'
    )
    log = tmp_path / "results.jsonl"
    srv = start_server("--log-level", "warn", "--evaluate", str(suite), "--results", str(log))
    for policy in ("curl", "random"):
        out = run_agent("--port", str(srv.port), "--evaluate", "--policy", policy,
                        "--agent", "pytest")
        assert "suite agent-test: arm-3 x 2, food x 1" in out, out
        assert out.count(" episode ") == 3 and "total" in out, out
    lines = [json.loads(l) for l in log.read_text().splitlines()]
    summaries = [l for l in lines if l["kind"] == "summary"]
    assert [s["agent"] for s in summaries] == ["pytest-curl", "pytest-random"]
    assert all(s["complete"] for s in summaries)
    assert [s["episodes"] for s in summaries[0]["scenes"]] == [2, 1]
    # The curl policy contracts the upper side for food above the arm (action 0 of
    # compartment 0 is dorsal) and the lower side otherwise.
    loader = importlib.util.spec_from_file_location("example_agent", AGENT)
    agent = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(agent)

    food_like = [0.0, 0.0] + [0.0, 1.0, 0.0, 0.0] * 2 + [0.0, 0.0, 0.0, 0.0] * 2 + [5.0, 3.0, 0, 0]
    spec = {"action_space": {"shape": [6]}}
    p = agent.CurlPolicy(ramp=1)
    p.start(spec, food_like)
    assert p.act(food_like, 1)[0] == 1.0 and p.act(food_like, 1)[2] == 0.0
    p.start(spec, food_like[:-4])
    assert p.act(food_like, 1)[2] == 1.0 and p.act(food_like, 1)[0] == 0.0
