#!/usr/bin/env python3
"""An example agent for the octopus-arm server: a random policy and a scripted "curl".

Against a normal server it makes a scene and plays episodes itself::

    python3 clients/python/examples/agent.py --port 7350 --scene target --episodes 3

Against an evaluation server (``octopus serve --evaluate SUITE --results LOG``) it plays the
whole suite: the server picks the scenes and seeds, the agent only steps::

    python3 clients/python/examples/agent.py --port 7350 --evaluate --agent my-bot

Needs only the standard library and the ``octopus_arm`` client (``pip install -e
clients/python``).
"""

from __future__ import annotations

import argparse
import random
import sys
from typing import Any, Dict, List, Optional, Sequence

from octopus_arm import Client, OctopusError


class RandomPolicy:
    """Every activation uniform in [0, 1], from a seeded generator."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = random.Random(seed)

    def start(self, spec: Dict[str, Any], observation: Sequence[float]) -> None:
        self.n = spec["action_space"]["shape"][0]

    def act(self, observation: Sequence[float], step: int) -> List[float]:
        return [self.rng.random() for _ in range(self.n)]


class CurlPolicy:
    """Curls the arm towards one side, base to tip, then lets go and curls again.

    Activations are ``[dorsal, transversal, ventral]`` per compartment, base first. The
    contracted side is the upper (dorsal) one when there is food above the arm (the food
    task: the mouth is above too) and the lower (ventral) one otherwise (the target tasks
    put the target below the arm). A wave of contraction runs from the base to the tip
    over ``ramp`` actions, holds, and repeats every ``period`` actions, sweeping the tip
    through the space around the arm.
    """

    def __init__(self, ramp: int = 12, period: int = 40, strength: float = 1.0) -> None:
        self.ramp = ramp
        self.period = period
        self.strength = strength

    def start(self, spec: Dict[str, Any], observation: Sequence[float]) -> None:
        self.n = spec["action_space"]["shape"][0]
        self.compartments = self.n // 3
        # Observation: theta, omega, (x, y, vx, vy) of upper nodes 1..C, lower nodes 1..C,
        # then of each food piece.
        arm_end = 2 + 8 * self.compartments
        food_y = [observation[i + 1] for i in range(arm_end, len(observation), 4)]
        arm_y = [observation[2 + 4 * k + 1] for k in range(self.compartments)]
        arm_mean = sum(arm_y) / max(1, len(arm_y))
        self.side = 0 if food_y and min(food_y) > arm_mean - 0.5 else 2

    def act(self, observation: Sequence[float], step: int) -> List[float]:
        t = step % self.period
        front = self.compartments * min(1.0, t / self.ramp)
        action = [0.0] * self.n
        for i in range(self.compartments):
            level = min(1.0, max(0.0, front - i)) * self.strength
            action[3 * i + self.side] = level
            action[3 * i + 1] = 0.1  # a little transversal tone keeps the arm slender
        return action


def make_policy(name: str, seed: int) -> Any:
    if name == "random":
        return RandomPolicy(seed)
    if name == "curl":
        return CurlPolicy()
    raise SystemExit(f"unknown policy {name!r}: use random or curl")


def play_local(c: Client, policy: Any, scene: str, episodes: int, seed: int,
               max_steps: Optional[int]) -> List[float]:
    """Plays ``episodes`` episodes of ``scene`` on a normal server; returns the returns."""
    spec = c.make(scene)
    returns = []
    for ep in range(episodes):
        obs, _ = c.reset(seed=seed + ep)
        policy.start(spec, obs)
        total, steps = 0.0, 0
        while True:
            obs, reward, terminated, truncated, _ = c.step(policy.act(obs, steps))
            total += reward
            steps += 1
            if terminated or truncated or (max_steps is not None and steps >= max_steps):
                break
        print(f"{scene} episode {ep}: return {total:.4f} in {steps} steps", flush=True)
        returns.append(total)
    return returns


def play_suite(c: Client, policy: Any, agent: str, token: Optional[str] = None) -> Dict[str, Any]:
    """Plays a whole evaluation suite; returns the server's score (``evaluation.done``).

    The first ``hello`` starts the suite (its reply holds the first episode), so it is
    sent once, with the token if the server has one.
    """
    ev = c.hello(agent=agent, token=token)["evaluation"]
    plan = ev["plan"]
    print(f"suite {ev['suite']}: " + ", ".join(
        f"{s['scene']} x {s['episodes']}" for s in plan["scenes"]
    ) + f"; think time {plan['think_time_ms']} ms", flush=True)
    started = ev["started"]
    while True:
        obs = started["observation"]
        policy.start(started["spec"], obs)
        step = 0
        while True:
            try:
                data = c.request("step", {"action": policy.act(obs, step)})
            except OctopusError as e:
                if e.code != "think_time_exceeded":
                    raise
                # Too slow: the server aborted the episode and has started the next one.
                print(f"aborted: {e.message}", flush=True)
                data = c.request("observe")
            step += 1
            obs = data["observation"]
            ev = data["evaluation"]
            done = ev.get("finished")
            if done is not None:
                how = done.get("abort_reason") or ("terminated" if done["terminated"] else "truncated")
                print(f"{done['scene']} episode {done['episode']}: return {done['return']:.4f} "
                      f"in {done['steps']} steps ({how})", flush=True)
            if "done" in ev:
                return ev["done"]
            if "started" in ev:
                started = ev["started"]
                break


def print_score(score: Dict[str, Any]) -> None:
    print(f"{'scene':<20} {'episodes':>8} {'aborted':>8} {'mean':>10} {'std':>10}")
    for s in score["scenes"]:
        print(f"{s['scene']:<20} {s['episodes']:>8} {s['aborted']:>8} {s['mean']:>10.4f} {s['std']:>10.4f}")
    print(f"{'total':<20} {'':>8} {'':>8} {score['total']:>10.4f}", flush=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=7350)
    p.add_argument("--policy", choices=["random", "curl"], default="curl")
    p.add_argument("--evaluate", action="store_true",
                   help="play the suite of an evaluation server instead of making scenes")
    p.add_argument("--agent", default="example-agent", help="agent name for the results log")
    p.add_argument("--scene", default="target", help="scene to make (normal server)")
    p.add_argument("--episodes", type=int, default=3, help="episodes to play (normal server)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="stop an episode after this many steps (normal server)")
    p.add_argument("--seed", type=int, default=0, help="first reset seed, and the random policy's")
    p.add_argument("--token", default=None, help="the server's access token, if it has one")
    args = p.parse_args(argv)

    policy = make_policy(args.policy, args.seed)
    with Client(args.host, args.port) as c:
        if args.evaluate:
            print_score(play_suite(c, policy, f"{args.agent}-{args.policy}", args.token))
        else:
            c.hello(token=args.token)
            returns = play_local(c, policy, args.scene, args.episodes, args.seed, args.max_steps)
            print(f"mean return {sum(returns) / len(returns):.4f} over {len(returns)} episodes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
