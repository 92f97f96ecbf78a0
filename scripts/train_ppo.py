#!/usr/bin/env python3
"""Train Stable-Baselines3 PPO on the octopus arm and plot its learning curve (docs/LEARNING.md).

The environments are one batched server session (:class:`octopus_arm.sb3.OctopusArmVecEnv`,
same-step autoreset on the server); a local server is started unless ``--port`` is given.
Before training, and after it, the script plays ``--eval-episodes`` episodes of a uniformly
random policy and of the trained policy (deterministic) on fresh seeds, so the curve has its
two reference lines.  Outputs, in ``--out``:

* ``<name>.csv``: timesteps, mean return of the episodes finished in each rollout, wall seconds;
* ``<name>.png``: the learning curve with the random and trained scores;
* ``<name>.json``: the command, settings, scores and the machine.

    .venv/bin/python scripts/train_ppo.py                              # reach, 8 envs, 300k steps
    .venv/bin/python scripts/train_ppo.py --smoke                      # a few thousand steps (tests)
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def evaluate(env: Any, policy: Any, episodes: int, seed: int) -> List[float]:
    """Returns of ``episodes`` whole episodes on ``env`` (an SB3 VecEnv), seeds from ``seed``.

    Each environment plays the same number of episodes (the first ones it finishes), so that
    quick episodes are not over-represented.
    """
    env.seed(seed)
    obs = env.reset()
    n = env.num_envs
    per_env = -(-episodes // n)
    returns: List[List[float]] = [[] for _ in range(n)]
    running = np.zeros(n)
    rng = np.random.default_rng(seed)
    while min(len(r) for r in returns) < per_env:
        if policy is None:
            actions = rng.uniform(0.0, 1.0, size=(n, env.action_space.shape[0]))
        else:
            actions, _ = policy.predict(obs, deterministic=True)
        obs, rewards, dones, _ = env.step(actions)
        running += rewards
        for i in np.flatnonzero(dones):
            returns[i].append(float(running[i]))
            running[i] = 0.0
    return [x for r in returns for x in r[:per_env]]


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="reach", help="a scene name (reach, food, target, arm-N)")
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-episodes", type=int, default=32)
    ap.add_argument("--host", default=None)
    ap.add_argument("--port", type=int, default=None)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "learning")
    ap.add_argument("--name", default=None, help="output file stem (default: ppo-<scene>)")
    ap.add_argument("--smoke", action="store_true", help="a few thousand steps, small rollouts, no plot")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from octopus_arm.sb3 import OctopusArmVecEnv

    torch.set_num_threads(1)  # the server's simulation threads need the other core
    if args.smoke:
        args.steps, args.eval_episodes = min(args.steps, 2048), min(args.eval_episodes, 4)
    name = args.name or f"ppo-{args.scene}" + ("-smoke" if args.smoke else "")
    args.out.mkdir(parents=True, exist_ok=True)

    venv = VecMonitor(OctopusArmVecEnv(args.envs, args.scene, args.host, args.port))
    eval_env = OctopusArmVecEnv(args.envs, args.scene, args.host, args.port)
    t_start = time.perf_counter()
    random_returns = evaluate(eval_env, None, args.eval_episodes, seed=10_000)

    rows: List[Dict[str, float]] = []

    class Curve(BaseCallback):
        def _on_rollout_end(self) -> None:
            infos = list(self.model.ep_info_buffer)
            if infos:
                rows.append(
                    {
                        "timesteps": self.num_timesteps,
                        "mean_return": float(np.mean([e["r"] for e in infos])),
                        "mean_length": float(np.mean([e["l"] for e in infos])),
                        "seconds": time.perf_counter() - t_start,
                    }
                )
                print(f"{rows[-1]['timesteps']:>8} steps  mean return {rows[-1]['mean_return']:7.2f}  "
                      f"{rows[-1]['seconds']:6.0f} s", file=sys.stderr, flush=True)

        def _on_step(self) -> bool:
            return True

    n_steps = 64 if args.smoke else 256
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=n_steps * args.envs // 4,
        n_epochs=4 if args.smoke else 10,
        learning_rate=3e-4,
        gamma=0.99,
        gae_lambda=0.95,
        ent_coef=0.0,
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=args.steps, callback=Curve())
    train_seconds = time.perf_counter() - t_start
    trained_returns = evaluate(eval_env, model, args.eval_episodes, seed=20_000)
    venv.close()
    eval_env.close()

    with open(args.out / f"{name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["timesteps", "mean_return", "mean_length", "seconds"])
        w.writeheader()
        w.writerows(rows)
    summary = {
        "command": shlex.join([sys.executable, *sys.argv]),
        "scene": args.scene,
        "envs": args.envs,
        "timesteps": int(model.num_timesteps),
        "seconds": round(train_seconds, 1),
        "random_mean_return": float(np.mean(random_returns)),
        "random_returns": random_returns,
        "trained_mean_return": float(np.mean(trained_returns)),
        "trained_returns": trained_returns,
        "cpu": os.cpu_count(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }
    (args.out / f"{name}.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"{name}: {model.num_timesteps} steps in {train_seconds:.0f} s; random policy "
        f"{summary['random_mean_return']:.2f}, trained (deterministic) {summary['trained_mean_return']:.2f} "
        f"mean return over {args.eval_episodes} episodes"
    )
    if not args.smoke:
        plot(rows, summary, args.out / f"{name}.png")
    return 0


def plot(rows: List[Dict[str, float]], summary: Dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.plot([r["timesteps"] for r in rows], [r["mean_return"] for r in rows], color="#b73779",
            label="PPO, mean return of recent training episodes")
    ax.axhline(summary["random_mean_return"], color="#6b6f7a", ls="--",
               label=f"random policy ({summary['random_mean_return']:.2f})")
    ax.axhline(summary["trained_mean_return"], color="#2f9e44", ls=":",
               label=f"trained, deterministic ({summary['trained_mean_return']:.2f})")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(f"PPO on {summary['scene']} ({summary['envs']} arms in one batch, "
                 f"{summary['seconds'] / 60:.1f} min on {summary['cpu']} cores)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
