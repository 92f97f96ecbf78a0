"""Stable-Baselines3 on the octopus arm: its env checker, the batched ``VecEnv`` (same-step
autoreset checked against a manual loop of single environments), and a short PPO run."""

from __future__ import annotations

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor  # noqa: E402

from octopus_arm.gym import OctopusArmEnv  # noqa: E402
from octopus_arm.sb3 import OctopusArmVecEnv  # noqa: E402
from octopus_scenes import mini_food_scene  # noqa: E402

LIMIT = 3


def test_sb3_check_env_passes_on_the_gymnasium_env(server):
    env = OctopusArmEnv("target", server.host, server.port, finite_bounds=True)
    try:
        check_env(env, warn=True)
    finally:
        env.close()


def test_same_step_autoreset_is_a_manual_step_and_reset_loop(server):
    scene = mini_food_scene(compartments=3, time_limit=LIMIT)
    scene["randomize"] = {"base_angle": [-0.2, 0.2]}
    venv = OctopusArmVecEnv(2, scene, server.host, server.port)
    singles = [OctopusArmEnv(scene, server.host, server.port) for _ in range(2)]
    try:
        venv.seed(40)
        obs = venv.reset()
        for i, env in enumerate(singles):
            first, _ = env.reset(seed=40 + i)
            np.testing.assert_array_equal(obs[i], first)
        rng = np.random.default_rng(0)
        dones_seen = 0
        for k in range(3 * LIMIT + 1):
            actions = rng.uniform(0, 1, size=(2, venv.action_space.shape[0]))
            venv.step_async(actions)
            obs, rewards, dones, infos = venv.step_wait()
            assert rewards.dtype == np.float32 and dones.dtype == np.bool_
            for i, env in enumerate(singles):
                want, reward, terminated, truncated, _ = env.step(actions[i])
                assert rewards[i] == np.float32(reward)
                assert dones[i] == (terminated or truncated)
                if dones[i]:
                    dones_seen += 1
                    np.testing.assert_array_equal(infos[i]["terminal_observation"], want)
                    assert infos[i]["TimeLimit.truncated"] == (truncated and not terminated)
                    want, _ = env.reset()  # the next episode of the seed in force
                else:
                    assert "terminal_observation" not in infos[i]
                np.testing.assert_array_equal(obs[i], want, err_msg=f"step {k} env {i}")
        assert dones_seen == 2 * 3
    finally:
        venv.close()
        for env in singles:
            env.close()


def test_ppo_smoke_run_on_the_batched_vec_env(server):
    # End to end only (a few thousand steps, no score asserted): PPO collects rollouts across
    # same-step autoresets, VecMonitor sees whole episodes, and learning runs.
    venv = VecMonitor(OctopusArmVecEnv(4, "reach", server.host, server.port))
    try:
        model = PPO("MlpPolicy", venv, n_steps=128, batch_size=128, n_epochs=2, seed=0, device="cpu", verbose=0)
        model.learn(total_timesteps=2048)
        assert model.num_timesteps >= 2048
        assert len(model.ep_info_buffer) > 0, "episodes finished and were recorded"
        action, _ = model.predict(venv.reset(), deterministic=True)
        assert action.shape == (4, venv.action_space.shape[0])
    finally:
        venv.close()
