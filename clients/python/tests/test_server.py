"""``spawn_server`` / ``LocalServer``: reading the addresses a server prints, against stand-in
binaries (small Python scripts) that print what ``octopus serve`` would, or not."""

from __future__ import annotations

import re
import stat
import sys
import textwrap
from pathlib import Path

import pytest

from octopus_arm import ServerStartError, spawn_server


def fake_binary(tmp_path: Path, body: str) -> Path:
    """An executable that runs ``body`` (Python, with ``sys`` and ``time`` imported) and then
    stays up until it is signalled, as a server would; it writes its argv to ``argv.txt``."""
    path = tmp_path / "octopus"
    argv = tmp_path / "argv.txt"
    path.write_text(
        f"#!{sys.executable}\n"
        "import sys, time\n"
        f"open({str(argv)!r}, 'w').write(' '.join(sys.argv[1:]))\n"
        + textwrap.dedent(body)
        + "\ntime.sleep(600)\n"
    )
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


def test_the_address_and_the_legacy_address_are_parsed(tmp_path: Path) -> None:
    # The legacy line comes late, so that legacy_address has to wait for it.
    binary = fake_binary(
        tmp_path,
        """
        print("listening on 127.0.0.1:4242", flush=True)
        time.sleep(0.3)
        print("legacy listening on [::1]:4243", flush=True)
        """,
    )
    with spawn_server("--legacy-port", "0", binary=binary) as srv:
        assert srv.address == ("127.0.0.1", 4242)
        assert srv.legacy_address() == ("::1", 4243)
        assert srv.stdout_lines == ["listening on 127.0.0.1:4242", "legacy listening on [::1]:4243"]
    assert (tmp_path / "argv.txt").read_text() == "serve --port 0 --legacy-port 0"


def test_stdout_kept_is_bounded_and_wait_for_line_sees_every_line(tmp_path: Path) -> None:
    # An evaluation server prints a line per agent for as long as it runs: the client keeps
    # the first lines (its addresses) and the latest ones, not all of them.
    from octopus_arm.server import STDOUT_HEAD, STDOUT_TAIL

    total = STDOUT_HEAD + 3 * STDOUT_TAIL
    binary = fake_binary(
        tmp_path,
        f"""
        print("listening on 127.0.0.1:4242", flush=True)
        for i in range(1, {total}):
            print(f"line {{i}}", flush=(i % 97 == 0))
        print("done", flush=True)
        """,
    )
    with spawn_server(binary=binary) as srv:
        srv.wait_for_line(r"^done$")
        lines = srv.stdout_lines
        assert len(lines) == STDOUT_HEAD + STDOUT_TAIL
        assert lines[0] == "listening on 127.0.0.1:4242"
        assert lines[STDOUT_HEAD - 1] == f"line {STDOUT_HEAD - 1}"
        assert lines[-1] == "done"
        assert lines[STDOUT_HEAD] == f"line {total - STDOUT_TAIL + 1}"
        # A line still kept is found; one dropped from the middle is not (everything up to
        # "done" has been read, so looking once, without waiting, says so).
        assert srv.wait_for_line(rf"^line {total - 1}$")
        with pytest.raises(ServerStartError):
            srv.wait_for_line(rf"^line {STDOUT_HEAD + 1}$", timeout=0)


def test_wait_for_line_returns_the_first_match(tmp_path: Path) -> None:
    binary = fake_binary(
        tmp_path,
        """
        print("listening on 127.0.0.1:1", flush=True)
        print("ready 1", flush=True)
        print("ready 2", flush=True)
        """,
    )
    with spawn_server(binary=binary) as srv:
        assert srv.wait_for_line(r"^ready (\d)").group(1) == "1"
        assert srv.wait_for_line(re.compile(r"ready 2")).group(0) == "ready 2"


def test_a_server_that_exits_without_the_legacy_line_is_an_error_at_once(tmp_path: Path) -> None:
    binary = fake_binary(tmp_path, 'print("listening on 127.0.0.1:1", flush=True)\nsys.exit(3)')
    with spawn_server("--legacy-port=0", binary=binary) as srv:
        # The stand-in exits at once: the error comes when its stdout closes, not after the
        # (hour-long) timeout.
        with pytest.raises(ServerStartError, match="it exited"):
            srv.legacy_address(timeout=3600)


def test_legacy_address_without_a_legacy_port_is_an_error(tmp_path: Path) -> None:
    binary = fake_binary(tmp_path, 'print("listening on 127.0.0.1:1", flush=True)')
    with spawn_server(binary=binary) as srv:
        with pytest.raises(ServerStartError, match="no --legacy-port"):
            srv.legacy_address(timeout=3600)


def test_a_first_line_that_is_not_the_address_is_an_error(tmp_path: Path) -> None:
    binary = fake_binary(tmp_path, 'print("hello", flush=True)')
    with pytest.raises(ServerStartError, match="unexpected first line 'hello'"):
        spawn_server(binary=binary)


def test_a_binary_that_exits_silently_is_an_error_with_its_log(tmp_path: Path) -> None:
    binary = fake_binary(tmp_path, 'sys.stderr.write("octopus: the port is taken\\n")\nsys.exit(1)')
    with pytest.raises(ServerStartError, match="the port is taken"):
        spawn_server(binary=binary, startup_timeout=3600)
