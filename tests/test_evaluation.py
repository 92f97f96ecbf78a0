"""Evaluation mode of the real binary: a SIGKILL mid-suite loses no finished episode."""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path
from typing import Any, Dict, List, Tuple

from octopus_harness import RawConn, octopus_bin

SECRET = "kill-test-secret-93d1"


def write_suite(dir: Path, episodes: int, max_steps: int, think_ms: int = 10_000) -> Path:
    suite = dir / "suite.toml"
    suite.write_text(
        f'name = "kill"\nepisodes = {episodes}\nthink_time_ms = {think_ms}\n'
        f'max_steps = {max_steps}\nsecret = "{SECRET}"\n'
        '[[scenes]]\nscene = "arm-3"\nrandomize = { base_angle = [-0.3, 0.3] }\n'
        '[[scenes]]\nscene = "arm-2"\n'
    )
    return suite


def read_log(path: Path) -> List[Dict[str, Any]]:
    """Every line of the log, each of which must be complete JSON (no torn line)."""
    text = path.read_text()
    assert text == "" or text.endswith("\n"), "the last line is torn"
    return [json.loads(line) for line in text.splitlines()]


def test_sigkill_mid_episode_loses_no_finished_episode(start_server, tmp_path: Path) -> None:
    log = tmp_path / "results.jsonl"
    srv = start_server("--log-level", "warn", "--evaluate", str(write_suite(tmp_path, 20, 4)),
                       "--results", str(log))
    conn: RawConn = srv.raw()
    hello = conn.request({"id": 0, "type": "hello", "data": {"protocol": 1, "agent": "victim"}})
    started = hello["data"]["evaluation"]["started"]
    n = started["spec"]["action_space"]["shape"][0]
    seen: List[Tuple[int, int, float]] = []
    steps_in_episode = 0
    # Play seven whole episodes, then two steps into the eighth, and kill the server.
    while len(seen) < 7 or steps_in_episode < 2:
        reply = conn.request({"type": "step", "data": {"action": [0.4] * n}})
        ev = reply["data"]["evaluation"]
        steps_in_episode += 1
        if "finished" in ev:
            f = ev["finished"]
            seen.append((f["scene_index"], f["episode"], f["return"]))
            steps_in_episode = 0
    srv.stop(signal.SIGKILL)
    conn.close()
    assert srv.proc.returncode == -signal.SIGKILL

    lines = read_log(log)
    episodes = [l for l in lines if l["kind"] == "episode"]
    logged = [(e["scene_index"], e["episode"], e["return"]) for e in episodes]
    assert logged == seen, "every episode the agent saw finish is logged, and nothing else"
    assert all(l["kind"] != "summary" for l in lines), "a killed run has no summary"
    for e in episodes:
        assert e["agent"] == "victim" and e["steps"] == 4 and not e["aborted"]
        assert len(e["seed_hash"]) == 64 and SECRET not in json.dumps(e)

    # The score table of the killed run, from the log alone.
    out = subprocess.run([str(octopus_bin()), "evaluate-summary", str(log)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "agent victim" in out.stdout and "unfinished" in out.stdout, out.stdout
    assert "arm-3" in out.stdout and "total" in out.stdout

    # Once the secret is revealed anyone can confirm the logged episodes were the suite's:
    # every logged seed hash is the hash of the seed the secret gives.
    suite = tmp_path / "suite.toml"
    seeds = subprocess.run([str(octopus_bin()), "evaluate-seeds", str(suite)],
                           capture_output=True, text=True, timeout=60)
    assert seeds.returncode == 0, seeds.stderr
    table = {(r.split("\t")[0], int(r.split("\t")[1])): r.split("\t")[3]
             for r in seeds.stdout.splitlines()[1:]}
    assert len(table) == 2 * 20, "two scenes of 20 episodes each"
    for e in episodes:
        assert table[(e["scene"], e["episode"])] == e["seed_hash"]
    check = subprocess.run([str(octopus_bin()), "evaluate-seeds", str(suite), "--check", str(log)],
                           capture_output=True, text=True, timeout=60)
    assert check.returncode == 0, check.stdout + check.stderr
    assert f"{len(episodes)} episode(s) match" in check.stdout and "0 do not" in check.stdout
    # A log checked against another secret fails, naming the records.
    other = tmp_path / "other.toml"
    other.write_text(suite.read_text().replace(SECRET, "not-the-secret"))
    bad = subprocess.run([str(octopus_bin()), "evaluate-seeds", str(other), "--check", str(log)],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert "0 episode(s) match" in bad.stdout and "seed_hash" in bad.stdout


def test_a_restarted_server_appends_to_the_log(start_server, tmp_path: Path) -> None:
    """Two runs into one log: nothing is truncated, both runs are tabled."""
    log = tmp_path / "results.jsonl"
    suite = write_suite(tmp_path, 1, 2)
    for agent in ("first", "second"):
        srv = start_server("--log-level", "warn", "--evaluate", str(suite), "--results", str(log))
        with srv.raw() as conn:
            r = conn.request({"type": "hello", "data": {"protocol": 1, "agent": agent}})
            ev = r["data"]["evaluation"]
            started = ev["started"]
            while "done" not in ev:
                n = started["spec"]["action_space"]["shape"][0]
                ev = conn.request({"type": "step", "data": {"action": [0.5] * n}})["data"]["evaluation"]
                started = ev.get("started", started)
        srv.stop()
        # The server printed the table when the suite ended.
        assert any(f"agent {agent}" in line for line in srv.stdout_lines), srv.stdout_lines
    lines = read_log(log)
    assert [l["kind"] for l in lines] == ["episode", "episode", "summary"] * 2
    assert [l["agent"] for l in lines] == ["first"] * 3 + ["second"] * 3
    assert lines[2]["complete"] is True
    out = subprocess.run([str(octopus_bin()), "evaluate-summary", str(log)],
                         capture_output=True, text=True, timeout=60)
    assert out.stdout.count("(complete)") == 2, out.stdout
