"""The 30-second version of the load checks (scripts/load.py --mode ci) against the real binary.

It runs, in order: the connection limit (8 sessions served, 5 more each get exactly one `busy`),
a slow reader (pipelines `get_state` and never reads: the server's RSS stays within 32 MiB and
the client is dropped by the 3-second write timeout while four others step without error), and
50 clients stepping for 15 s (no error; RSS from the warm point to the end within 10 % + 8 MiB).
The 500-client run and the 10-minute soak are in docs/ROBUSTNESS.md with their commands.
"""

from __future__ import annotations

import os
import subprocess
import sys

from octopus_harness import REPO, octopus_bin

LOAD = REPO / "scripts" / "load.py"


def run_load(*args: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(LOAD), "--bin", str(octopus_bin()), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ, LOAD_QUIET_SERVER="1"),
    )


def test_load_ci_passes() -> None:
    done = run_load("--mode", "ci", timeout=180)
    report = done.stdout + done.stderr
    assert done.returncode == 0, report
    assert "5 busy (expected 5)" in report, report
    assert "dropped by the server after" in report and "after None s" not in report, report
    assert "errors 0" in report, report
    assert report.rstrip().endswith("PASS"), report


def test_load_fails_on_rss_growth_beyond_the_tolerance() -> None:
    # The checker itself must be able to fail: a tolerance no RSS can meet makes it exit 1.
    done = run_load("--mode", "steps", "--clients", "4", "--duration", "3",
                    "--rss-tolerance", "-100", "--rss-slack-mib", "-1", timeout=60)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "FAIL: RSS grew" in done.stdout, done.stdout
