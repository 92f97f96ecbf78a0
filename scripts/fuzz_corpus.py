#!/usr/bin/env python3
"""Builds the seed corpora of the fuzz targets from the protocol's example transcripts.

    python3 scripts/fuzz_corpus.py [--out fuzz/corpus]

protocol/examples/*.jsonl alternate request and expected reply (protocol/PROTOCOL.md section 8),
so the seeds follow the protocol as documented:

- decode:  every request line on its own, plus two derived requests: a `set_state` carrying a
           state from an example `get_state` reply, and `make` with each built-in scene of
           crates/octopus-sim/scenes/ written inline (the JSON form of the same TOML).
- session: each transcript's requests in order, each derived request after the `make` and
           `reset` it needs, and every request line alone.
- frame:   each transcript as sent on the wire, behind one byte that picks the line cap
           (fuzz/src/frame.rs), once with a cap above its longest line and once with a small one.

Files are named by the SHA-1 of their content, as libFuzzer names corpus entries, so rerunning
the script never duplicates a seed. Only this generator is committed, not the corpus.
"""

import argparse
import hashlib
import json
import pathlib
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "protocol" / "examples"
SCENES = ROOT / "crates" / "octopus-sim" / "scenes"


def compact(value):
    """JSON the way the clients write it: one line, no spaces."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


def transcripts():
    """(name, request lines, reply lines) of every example file."""
    for path in sorted(EXAMPLES.glob("*.jsonl")):
        lines = path.read_text(encoding="utf-8").splitlines()
        if len(lines) % 2:
            raise SystemExit(f"{path}: odd number of lines; expected request/reply pairs")
        yield path.stem, lines[0::2], lines[1::2]


def derived_requests(replies):
    """Requests built from example replies and the built-in scenes, each with its setup."""
    setup = [
        compact({"id": "s1", "type": "make", "data": {"scene": "food"}}),
        compact({"id": "s2", "type": "reset", "data": {"seed": 42}}),
    ]
    for reply in replies:
        obj = json.loads(reply)
        state = obj.get("data", {}).get("state") if obj.get("type") == "get_state" else None
        if isinstance(state, dict):
            request = {"id": "restore", "type": "set_state", "data": {"state": state}}
            yield setup, compact(request)
    for path in sorted(SCENES.glob("*.toml")):
        scene = tomllib.loads(path.read_text(encoding="utf-8"))
        request = {"id": f"inline-{path.stem}", "type": "make", "data": {"scene": scene}}
        yield [], compact(request)


def write(directory, data):
    directory.mkdir(parents=True, exist_ok=True)
    (directory / hashlib.sha1(data).hexdigest()).write_bytes(data)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=ROOT / "fuzz" / "corpus")
    args = parser.parse_args()
    decode, session, frame = (args.out / t for t in ("decode", "session", "frame"))

    all_replies = []
    for _name, requests, replies in transcripts():
        all_replies.extend(replies)
        wire = "".join(line + "\n" for line in requests).encode()
        write(session, wire)
        longest = max(len(line.encode()) for line in requests)
        # The cap byte is cap - 1; 255 is the largest cap the target can pick (256 bytes).
        write(frame, bytes([min(longest, 256) - 1]) + wire)
        write(frame, bytes([31]) + wire)
        for line in requests:
            write(decode, line.encode())
            write(session, (line + "\n").encode())
    for setup, request in derived_requests(all_replies):
        write(decode, request.encode())
        write(session, "".join(line + "\n" for line in setup + [request]).encode())

    for target in (decode, session, frame):
        print(f"{target}: {sum(1 for _ in target.iterdir())} files")


if __name__ == "__main__":
    main()
