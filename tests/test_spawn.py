"""``spawn_server(die_with_parent=True)``: the server does not outlive the process that
started it, however that process dies (what a crashed Ray worker needs)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from octopus_harness import octopus_bin

CHILD = """
import sys, time
from octopus_arm import spawn_server
srv = spawn_server("--log-level", "warn", binary=sys.argv[1], die_with_parent=True)
print(srv.proc.pid, flush=True)
time.sleep(600)
"""


def gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_the_server_exits_when_its_parent_is_killed():
    parent = subprocess.Popen([sys.executable, "-c", CHILD, str(octopus_bin())],
                              stdout=subprocess.PIPE, text=True)
    try:
        line = parent.stdout.readline()  # the server listens: its pid
        assert line.strip().isdigit(), line
        server = int(line)
        assert not gone(server)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(60)
        deadline = time.monotonic() + 60
        while not gone(server):
            assert time.monotonic() < deadline, "the server outlived its parent by 60 s"
            time.sleep(0.05)
    finally:
        if parent.poll() is None:
            parent.kill()
