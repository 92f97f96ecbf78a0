#!/usr/bin/env python3
"""A 2006-protocol agent written the way public third-party agents of the time were, and the
benchmark of the legacy port it drives (BENCHMARKS.md, "Legacy port").

Such agents write every token with its own ``send`` (``"STEP\\n"``, the count, then one value
per write), leave Nagle's algorithm on (no ``TCP_NODELAY``) and format values for a
comma-locale Java runtime: ``str(a).replace('.', ',')``. With Nagle on, each small write after
the first waits for the server's ACK of the previous one, so a server that delays its ACKs
stalls such an agent for ~40 ms per step; the server must not depend on the client's socket
options.

    pip install -e clients/python   # once, for octopus_arm.spawn_server
    python3 scripts/legacy_agent.py --bin target/release/octopus [--rounds 5 --steps 200] [--point]

starts ``BIN serve`` with a legacy port and times this agent with Nagle on and, interleaved, the
same agent with ``TCP_NODELAY``, printing steps/s per round and the best of each.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from typing import Callable, List, Optional, Tuple

def comma(x: float) -> str:
    """A value as a comma-locale agent writes it."""
    return str(x).replace(".", ",")


class CommaAgent:
    """A third-party-style 2006 agent: one write per token, decimal commas."""

    def __init__(
        self, host: str, port: int, nodelay: bool = False, point: bool = False, timeout: float = 60.0
    ) -> None:
        # `point` writes values with a decimal point, for servers that refuse commas.
        self.format = str if point else comma
        self.sock = socket.create_connection((host, port), timeout=timeout)
        if nodelay:
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.buf = b""

    @property
    def nodelay(self) -> bool:
        return bool(self.sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))

    def write(self, token: str) -> None:
        self.sock.sendall((token + "\n").encode("ascii"))

    def line(self) -> str:
        while b"\n" not in self.buf:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError("the server closed the connection")
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode("ascii")

    def state(self) -> List[float]:
        return [float(self.line()) for _ in range(int(self.line()))]

    def get_task(self) -> Tuple[int, int]:
        self.write("GET_TASK")
        return int(self.line()), int(self.line())

    def start(self) -> List[float]:
        self.write("START")
        if int(self.line()) != 0:
            raise AssertionError("START must not be terminal")
        return self.state()

    def step(self, action: List[float]) -> Tuple[float, bool, List[float]]:
        self.write("STEP")
        self.write(str(len(action)))
        for a in action:
            self.write(self.format(a))
        reward = float(self.line())
        terminal = int(self.line())
        return reward, terminal == 1, self.state()

    def close(self) -> None:
        self.sock.close()


def wave(t: int, n: int) -> List[float]:
    """A deterministic action for step ``t`` with values from 0 to 1, most with decimals."""
    return [((i * 7 + t * 3) % 17) / 16.0 for i in range(n)]


def run_steps(
    agent: CommaAgent,
    steps: int,
    policy: Callable[[int, int], List[float]] = wave,
    first: int = 0,
    on_step: Optional[Callable[[List[float], float, bool, List[float]], None]] = None,
) -> float:
    """Plays ``steps`` steps (a START after every terminal one); returns the seconds taken."""
    _, n_action = agent.get_task()
    began = time.perf_counter()
    for t in range(first, first + steps):
        action = policy(t, n_action)
        reward, terminal, obs = agent.step(action)
        if on_step is not None:
            on_step(action, reward, terminal, obs)
        if terminal:
            agent.start()
    return time.perf_counter() - began


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default="target/release/octopus", help="the octopus binary")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds per agent")
    ap.add_argument("--steps", type=int, default=200, help="steps per round")
    ap.add_argument("--scene", default="legacy-food", help="--legacy-scene of the server")
    ap.add_argument("--point", action="store_true",
                    help="write values with a point (for servers without decimal commas)")
    args = ap.parse_args()
    # Only the benchmark needs the client package (to start the server); the agent above is
    # the standard library alone, as the agents of 2006 were.
    from octopus_arm import ServerStartError, spawn_server

    server = spawn_server(
        "--legacy-port", "0", "--legacy-scene", args.scene, "--log-level", "warn", binary=args.bin
    )
    try:
        try:
            host, port = server.legacy_address()
        except ServerStartError as e:
            raise SystemExit(str(e)) from e
        best = {False: 0.0, True: 0.0}
        for r in range(args.rounds):
            for nodelay in (False, True):
                agent = CommaAgent(host, port, nodelay=nodelay, point=args.point)
                try:
                    agent.start()
                    rate = args.steps / run_steps(agent, args.steps)
                finally:
                    agent.close()
                best[nodelay] = max(best[nodelay], rate)
                name = "TCP_NODELAY" if nodelay else "Nagle on   "
                print(f"round {r}: {name} {rate:9.1f} steps/s", flush=True)
        print(f"best of {args.rounds}: Nagle on {best[False]:.1f} steps/s, "
              f"TCP_NODELAY {best[True]:.1f} steps/s, ratio {best[True] / best[False]:.2f}")
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
