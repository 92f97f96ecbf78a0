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
from octopus_scenes import mini_food_scene, mini_target_scene  # noqa: E402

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
                assert list(got[4]["autoreset"]["episode_index"]) == [autoreset_steps] * N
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
        assert list(infos["seed"]) == [7, 9] and list(infos["episode_index"]) == [1, 1]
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


def randomised_scene(time_limit: int = LIMIT):
    """A small food scene whose every episode differs (base angle and food drawn per episode)."""
    scene = mini_food_scene(compartments=3, time_limit=time_limit)
    scene["randomize"] = {"base_angle": [-0.3, 0.3], "food_offset": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]}}
    return scene


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_randomised_episodes_match_sync_vector_env_across_autoresets(server, mode):
    # SyncVectorEnv resets each env with reset() (no seed): the next episode of its seed, which
    # is what the server's autoreset does for the batch. Both must draw the same episodes.
    scene = randomised_scene()
    ours = OctopusArmVectorEnv(N, scene, server.host, server.port, autoreset_mode=mode)
    reference = SyncVectorEnv(
        [lambda: OctopusArmEnv(scene, server.host, server.port) for _ in range(N)],
        autoreset_mode=mode,
    )
    try:
        assert ours.metadata["autoreset_mode"] == mode
        obs, _ = ours.reset(seed=3)
        ref_obs, _ = reference.reset(seed=3)
        np.testing.assert_array_equal(obs, ref_obs)
        ours.action_space.seed(2)
        starts = {tuple(obs[0])}
        episodes = 1
        for k in range(3 * LIMIT + 2):
            actions = ours.action_space.sample()
            got = ours.step(actions)
            want = reference.step(actions)
            for name, a, b in zip(("obs", "reward", "terminated", "truncated"), got[:4], want[:4]):
                np.testing.assert_array_equal(a, b, err_msg=f"{name} at step {k} ({mode})")
            if mode == AutoresetMode.SAME_STEP and got[3].any():
                assert got[4]["_final_obs"].tolist() == want[4]["_final_obs"].tolist()
                for i in np.flatnonzero(got[4]["_final_obs"]):
                    np.testing.assert_array_equal(got[4]["final_obs"][i], want[4]["final_obs"][i])
                np.testing.assert_array_equal(
                    got[4]["final_info"]["elapsed_steps"][got[4]["_final_info"]], [LIMIT] * N
                )
                starts.add(tuple(got[0][0]))
                episodes += 1
            if mode == AutoresetMode.NEXT_STEP and "autoreset" in got[4]:
                starts.add(tuple(got[0][0]))
                episodes += 1
        assert episodes >= 3 and len(starts) == episodes, "every episode of env 0 started differently"
    finally:
        ours.close()
        reference.close()


def test_make_vec_entry_point_and_episode_statistics(server):
    # The report: RecordEpisodeStatistics over make_vec raised IndexError because the
    # reset info's `episode` collided with the statistics' `episode`.
    scene = mini_target_scene(time_limit=LIMIT, target=(50.0, 50.0))
    for mode in ("vector_entry_point", "sync"):
        envs = RecordEpisodeStatistics(
            gymnasium.make_vec(
                "OctopusArm-v0", 2, vectorization_mode=mode, scene=scene, host=server.host, port=server.port
            )
        )
        try:
            if mode == "vector_entry_point":
                assert isinstance(envs.unwrapped, OctopusArmVectorEnv)
            envs.reset(seed=1)
            lengths, returns = [], []
            for _ in range(LIMIT + 1):
                _, _, _, _, infos = envs.step(envs.action_space.sample())
                if "episode" in infos:
                    lengths.extend(infos["episode"]["l"][infos["_episode"]].tolist())
                    returns.extend(infos["episode"]["r"][infos["_episode"]].tolist())
            assert lengths == [LIMIT, LIMIT], mode
            assert returns == pytest.approx([-0.01 * LIMIT] * 2), mode
        finally:
            envs.close()


def test_partial_reset_with_reset_mask(server):
    envs = OctopusArmVectorEnv(3, "target", server.host, server.port)
    try:
        envs.reset(seed=[1, 2, 3])
        for _ in range(2):
            envs.step(envs.action_space.sample())
        before = envs.step(envs.action_space.sample())[0]
        obs, infos = envs.reset(seed=[None, 9, None], options={"reset_mask": np.array([False, True, False])})
        np.testing.assert_array_equal(obs[[0, 2]], before[[0, 2]])
        assert infos["_seed"].tolist() == [False, True, False] and infos["seed"][1] == 9
        single = OctopusArmEnv("target", server.host, server.port)
        fresh, _ = single.reset(seed=9)
        single.close()
        np.testing.assert_array_equal(obs[1], fresh)
        _, _, _, _, infos = envs.step(envs.action_space.sample())
        assert infos["elapsed_steps"].tolist() == [4, 1, 4]
        with pytest.raises(ValueError, match="reset_mask"):
            envs.reset(options={"reset_mask": np.array([True, False])})
    finally:
        envs.close()


def test_pickled_envs_open_their_own_sessions(server):
    import pickle

    single = OctopusArmEnv("target", server.host, server.port)
    envs = OctopusArmVectorEnv(2, "target", server.host, server.port, autoreset_mode="same_step")
    try:
        for original in (single, envs):
            copy = pickle.loads(pickle.dumps(original))
            try:
                assert copy.client is not original.client and copy.client.connected
                a, _ = original.reset(seed=5)
                b, _ = copy.reset(seed=5)
                np.testing.assert_array_equal(a, b)
                act = original.action_space.sample()
                np.testing.assert_array_equal(original.step(act)[0], copy.step(act)[0])
            finally:
                copy.close()
        assert pickle.loads(pickle.dumps(envs))._mode == "same_step"
    finally:
        single.close()
        envs.close()


def test_a_named_schedule_reaches_every_env_and_survives_pickling(server):
    import pickle

    single = OctopusArmEnv("legacy-food", server.host, server.port, schedule="symplectic_euler_75")
    envs = OctopusArmVectorEnv(2, "legacy-food", server.host, server.port, schedule="symplectic_euler_75")
    plain = OctopusArmEnv("legacy-food", server.host, server.port)
    copy = pickle.loads(pickle.dumps(single))
    try:
        for env in (single, envs, copy):
            assert env.octopus_spec["steps_per_action"] == 75
            assert env.octopus_spec["step"] == 5.0 / 75.0
        assert plain.octopus_spec["steps_per_action"] == 25
        act = np.full(single.action_space.shape, 0.7)
        first = []
        for env in (single, copy, plain):
            env.reset(seed=9)
            first.append(env.step(act)[0])
        envs.reset(seed=[9, 9])
        batch = envs.step(np.stack([act, act]))[0]
        np.testing.assert_array_equal(first[0], first[1])
        np.testing.assert_array_equal(batch[0], first[0])
        np.testing.assert_array_equal(batch[1], first[0])
        assert not np.array_equal(first[0], first[2]), "the schedule changed nothing"
        with pytest.raises(OctopusError) as refused:
            OctopusArmEnv("food", server.host, server.port, schedule="fastest")
        assert refused.value.code == "bad_request" and "symplectic_euler_75" in str(refused.value)
    finally:
        for env in (single, envs, plain, copy):
            env.close()


def test_a_session_closed_by_the_server_is_reopened_by_reset(start_server):
    import select

    srv = start_server("--idle-timeout", "1", "--log-level", "warn")
    env = OctopusArmEnv("target", srv.host, srv.port, keepalive=None)
    try:
        env.reset(seed=1)
        # Wait (generously) until the server has timed the session out and closed it.
        readable, _, _ = select.select([env.client._sock], [], [], 60)
        assert readable, "the server never closed the idle session"
        obs, info = env.reset(seed=1)
        assert info["seed"] == 1 and env.client.connected
        env.step(env.action_space.sample())
    finally:
        env.close()


def test_keep_alive_holds_an_idle_session_open(start_server):
    import time

    srv = start_server("--idle-timeout", "2", "--log-level", "warn")
    env = OctopusArmEnv("target", srv.host, srv.port, keepalive=0.25)
    try:
        env.reset(seed=1)
        sock = env.client._sock
        env.step(env.action_space.sample())
        time.sleep(5)  # longer than the idle timeout: only the pings keep the session
        _, _, _, _, info = env.step(env.action_space.sample())
        assert info["elapsed_steps"] == 2 and env.client._sock is sock, "the episode survived"
    finally:
        env.close()
