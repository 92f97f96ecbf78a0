"""The Gymnasium vector environment (octopus_arm.vector) against the real server.

The reference is Gymnasium's own ``SyncVectorEnv`` over N single ``OctopusArmEnv``s, in
``NEXT_STEP`` autoreset mode: the batched environment must agree with it exactly, resets
included.
"""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402
from gymnasium.wrappers.vector import RecordEpisodeStatistics  # noqa: E402

from octopus_arm import OctopusError  # noqa: E402
from octopus_arm.gym import OctopusArmEnv  # noqa: E402
from octopus_arm.vector import OctopusArmVectorEnv  # noqa: E402
from octopus_scenes import mini_food_scene  # noqa: E402

N = 3
LIMIT = 4  # short episodes, so that the comparison crosses autoresets


def test_batched_env_matches_gymnasiums_sync_vector_env(server):
    scene = mini_food_scene(compartments=3, time_limit=LIMIT)
    ours = OctopusArmVectorEnv(N, scene, server.host, server.port)
    reference = SyncVectorEnv(
        [lambda: OctopusArmEnv(scene, server.host, server.port) for _ in range(N)],
        autoreset_mode=AutoresetMode.NEXT_STEP,
    )
    try:
        assert ours.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert ours.single_observation_space == reference.single_observation_space
        assert ours.single_action_space == reference.single_action_space
        assert ours.observation_space == reference.observation_space
        assert ours.action_space == reference.action_space

        obs, infos = ours.reset(seed=21)
        ref_obs, ref_infos = reference.reset(seed=21)  # env i gets 21 + i there too
        np.testing.assert_array_equal(obs, ref_obs)
        assert list(infos["seed"]) == [21, 22, 23] == list(ref_infos["seed"])
        ours.action_space.seed(5)
        autoreset_steps = 0
        for k in range(3 * LIMIT):
            actions = ours.action_space.sample()
            got = ours.step(actions)
            want = reference.step(actions)
            for name, a, b in zip(("obs", "reward", "terminated", "truncated"), got[:4], want[:4]):
                np.testing.assert_array_equal(a, b, err_msg=f"{name} at step {k}")
            assert got[1].dtype == np.float64 and got[2].dtype == np.bool_
            assert ours.observation_space.contains(got[0])
            if "autoreset" in got[4]:
                mask = got[4]["_autoreset"]
                autoreset_steps += 1
                assert mask.all()  # every env has the same time limit
                np.testing.assert_array_equal(got[1], np.zeros(N))
                # Gymnasium's vector infos nest dicts: one array per field.
                assert list(got[4]["autoreset"]["episode"]) == [autoreset_steps] * N
        assert autoreset_steps == 2  # after steps LIMIT and 2 * LIMIT + 1
    finally:
        ours.close()
        reference.close()
    assert ours.closed and not ours.client.connected


def test_gymnasium_episode_statistics_see_full_episodes(server):
    # RecordEpisodeStatistics relies on the NEXT_STEP contract to count episodes.
    envs = RecordEpisodeStatistics(
        OctopusArmVectorEnv(2, mini_food_scene(time_limit=LIMIT), server.host, server.port)
    )
    try:
        envs.reset(seed=1)
        finished = []
        for _ in range(2 * LIMIT + 1):
            _, _, term, trunc, infos = envs.step(envs.action_space.sample())
            if "episode" in infos:
                finished.extend(infos["episode"]["l"][infos["_episode"]].tolist())
        assert finished == [LIMIT] * 4
    finally:
        envs.close()


def test_seeds_lists_reproducibility_and_errors(server):
    envs = OctopusArmVectorEnv(2, "target", server.host, server.port)
    twin = OctopusArmVectorEnv(2, "target", server.host, server.port)
    try:
        obs, infos = envs.reset(seed=[7, 9])
        assert list(infos["seed"]) == [7, 9]
        twin_obs, _ = twin.reset(seed=7)
        np.testing.assert_array_equal(obs[0], twin_obs[0])
        # Without a seed: the next episode of each environment's seed.
        _, infos = envs.reset()
        assert list(infos["seed"]) == [7, 9] and list(infos["episode"]) == [1, 1]
        with pytest.raises(ValueError, match="expected 2 seeds"):
            envs.reset(seed=[1, 2, 3])
        with pytest.raises(OctopusError) as err:
            envs.step(np.full((2, 3), 0.5))
        assert err.value.code == "bad_action" and "actions[0]" in err.value.message
        # Nothing stepped: the next step is every env's first.
        _, _, _, _, infos = envs.step(envs.action_space.sample())
        assert list(infos["elapsed_steps"]) == [1, 1]
    finally:
        envs.close()
        twin.close()


def test_unseeded_first_reset_draws_distinct_seeds(server):
    envs = OctopusArmVectorEnv(4, "food", server.host, server.port)
    try:
        _, infos = envs.reset()
        seeds = list(infos["seed"])
        assert len(set(seeds)) == 4 and seeds == list(range(seeds[0], seeds[0] + 4))
    finally:
        envs.close()
