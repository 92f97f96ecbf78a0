"""Replays every protocol/examples/*.jsonl transcript against the server (PROTOCOL.md section 8).

Each file is one session on a fresh connection; odd lines are requests sent verbatim, each
followed by its expected reply.  A reply matches when it equals the expected line as JSON,
except that the string ``"$any"`` matches any value and numbers (other than two integers)
match within ``1e-9 * max(1, |a|, |b|)``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, List, Tuple

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "protocol" / "examples"
FILES = sorted(EXAMPLES.glob("*.jsonl"))
ANY = "$any"


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def mismatch(expected: Any, actual: Any, path: str = "$") -> str:
    """Empty string when ``actual`` matches ``expected``; otherwise where and how it differs."""
    if expected == ANY:
        return ""
    if is_number(expected) and is_number(actual):
        if isinstance(expected, int) and isinstance(actual, int):
            return "" if expected == actual else f"{path}: {actual!r} != {expected!r}"
        a, b = float(actual), float(expected)
        if math.isfinite(a) and abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b)):
            return ""
        return f"{path}: {actual!r} != {expected!r}"
    if type(expected) is not type(actual):
        return f"{path}: {type(actual).__name__} {actual!r} != {type(expected).__name__} {expected!r}"
    if isinstance(expected, dict):
        if expected.keys() != actual.keys():
            return f"{path}: keys {sorted(actual)} != {sorted(expected)}"
        for k in expected:
            m = mismatch(expected[k], actual[k], f"{path}.{k}")
            if m:
                return m
        return ""
    if isinstance(expected, list):
        if len(expected) != len(actual):
            return f"{path}: length {len(actual)} != {len(expected)}"
        for i, (e, a) in enumerate(zip(expected, actual)):
            m = mismatch(e, a, f"{path}[{i}]")
            if m:
                return m
        return ""
    return "" if expected == actual else f"{path}: {actual!r} != {expected!r}"


def load(path: Path) -> List[Tuple[int, bytes, Any]]:
    """(line number, request bytes, expected reply) pairs."""
    lines = [ln for ln in path.read_bytes().split(b"\n")]
    if lines and lines[-1] == b"":
        lines.pop()
    assert lines, f"{path.name} is empty"
    assert len(lines) % 2 == 0, f"{path.name} has an odd number of lines"
    pairs = []
    for i in range(0, len(lines), 2):
        json.loads(lines[i])  # every line is a JSON object
        pairs.append((i + 1, lines[i], json.loads(lines[i + 1])))
    return pairs


def test_there_are_examples():
    assert FILES, f"no transcripts in {EXAMPLES}"


def test_matcher_allowances():
    assert mismatch({"a": [1.0, "$any"]}, {"a": [1.0 + 1e-12, {"x": 1}]}) == ""
    assert mismatch({"a": 1.0}, {"a": 1.1}) != ""
    assert mismatch({"a": 1}, {"a": 2}) != ""
    assert mismatch({"a": 1}, {"a": 1, "b": 2}) != ""
    assert mismatch([True], [1]) != ""
    assert mismatch({"id": None}, {}) != ""


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_transcript(server, path):
    pairs = load(path)
    with server.raw(timeout=30) as conn:
        for lineno, request, expected in pairs:
            conn.send(request + b"\n")
            try:
                actual_line = conn.recv_line()
            except EOFError:
                pytest.fail(f"{path.name}:{lineno}: connection closed instead of a reply to {request[:200]!r}")
            actual = json.loads(actual_line)
            diff = mismatch(expected, actual)
            assert not diff, (
                f"{path.name}:{lineno}: reply differs at {diff}\n"
                f"request:  {request[:500]!r}\nexpected: {json.dumps(expected)[:500]}\nactual:   {actual_line[:500]!r}"
            )
        last = json.loads(pairs[-1][1])
        if isinstance(last, dict) and last.get("type") == "close":
            assert conn.is_closed_by_peer(), f"{path.name}: connection still open after close"
