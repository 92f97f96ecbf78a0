"""The Gymnasium wrapper against the real server, including gymnasium's env checker."""

from __future__ import annotations

import warnings

import pytest

np = pytest.importorskip("numpy")
gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import octopus_arm.gym  # noqa: E402,F401  (registers the ids)
from octopus_arm import Client  # noqa: E402
from octopus_arm.gym import OctopusArmEnv  # noqa: E402
from octopus_scenes import mini_target_scene  # noqa: E402

@pytest.mark.parametrize("env_id, scene", [("OctopusArmFood-v0", None), ("OctopusArmTarget-v0", None), ("OctopusArm-v0", "legacy-food")])
def test_check_env_passes_with_warnings_as_errors(server, env_id, scene):
    # The server's observation bounds are finite (the scene's divergence bound), so the
    # default wrapper passes the checker with no warning at all.
    kwargs = {"host": server.host, "port": server.port}
    if scene:
        kwargs["scene"] = scene
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gymnasium.make(env_id, **kwargs)
        check_env(env.unwrapped)
        env.close()


def test_spaces_match_the_spec(server):
    env = OctopusArmEnv("food", server.host, server.port)
    spec = env.octopus_spec
    assert env.observation_space.shape == (106,) and env.action_space.shape == (36,)
    assert env.observation_space.dtype == np.float64 and env.action_space.dtype == np.float64
    # Observations never leave the divergence bound (1e6 by default): the space says so.
    assert np.all(env.observation_space.low == -1e6) and np.all(env.observation_space.high == 1e6)
    assert spec["observation_space"]["low"][0] == -1e6
    assert env.observation_space.is_bounded()
    assert np.all(env.action_space.low == 0.0) and np.all(env.action_space.high == 1.0)
    assert env.observation_names == spec["observation_space"]["names"]
    env.close()


def test_episode_through_gym_make_truncates(server):
    env = gymnasium.make("OctopusArm-v0", scene=mini_target_scene(time_limit=4), host=server.host, port=server.port)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float64 and obs.shape == env.observation_space.shape
    assert info["seed"] == 3
    env.action_space.seed(0)
    flags = []
    for _ in range(4):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float) and obs in env.observation_space
        flags.append((terminated, truncated))
    assert flags == [(False, False)] * 3 + [(False, True)]
    assert info["reason"] == "time_limit"
    env.close()


def test_gym_seeding_is_reproducible_across_envs(server):
    a = OctopusArmEnv("target", server.host, server.port)
    b = OctopusArmEnv("target", server.host, server.port)
    a.action_space.seed(1)
    acts = [a.action_space.sample() for _ in range(10)]
    for env in (a, b):
        env.reset(seed=77)
    for act in acts:
        ra, rb = a.step(act), b.step(act)
        assert np.array_equal(ra[0], rb[0]) and ra[1:] == rb[1:]
    _, ia = a.reset()
    _, ib = b.reset()
    assert ia["seed"] == ib["seed"] == 77 and ia["episode_index"] == 1  # the next episode of seed 77
    a.close()
    b.close()


def test_env_on_a_given_client(server):
    with Client(server.host, server.port) as c:
        env = OctopusArmEnv("target", client=c)
        env.reset(seed=1)
        state = env.get_state()
        first = env.step(np.full(30, 0.4))[0]
        env.set_state(state)
        assert np.array_equal(env.step(np.full(30, 0.4))[0], first)
        env.close()
        assert c.connected
        assert c.observe() is not None
