"""Unit tests of the Gymnasium wrapper against the fake server."""

from __future__ import annotations

import warnings

import pytest

np = pytest.importorskip("numpy")
gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from octopus_arm import Client, OctopusError  # noqa: E402
from octopus_arm.gym import ENV_IDS, OctopusArmEnv, box_from_spec  # noqa: E402

from fake_server import ACT_DIM, OBS_DIM, FakeServer, fake_env_handler, fake_spec  # noqa: E402


@pytest.fixture
def server():
    with FakeServer(fake_env_handler(finite_space=True)) as srv:
        yield srv


def test_box_from_spec_maps_null_to_infinity_and_uses_float64():
    box = box_from_spec(fake_spec()["observation_space"])
    assert box.shape == (OBS_DIM,)
    assert box.dtype == np.float64
    assert box.low[0] == -10.0 and box.high[0] == 10.0
    assert box.low[-1] == -np.inf and box.high[-1] == np.inf


def test_box_from_spec_refuses_other_dtypes():
    space = dict(fake_spec()["action_space"], dtype="float32")
    with pytest.raises(ValueError):
        box_from_spec(space)


def test_env_spaces_observations_and_step(server):
    env = OctopusArmEnv("fake", server.host, server.port, timeout=5)
    assert env.action_space.shape == (ACT_DIM,)
    assert env.observation_names == [f"o{i}" for i in range(OBS_DIM)]
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float64 and obs.shape == (OBS_DIM,)
    assert info["seed"] == 3
    obs2, reward, terminated, truncated, info = env.step(np.full(ACT_DIM, 0.5))
    assert type(reward) is float and reward == -1.5
    assert terminated is False and truncated is False
    assert not np.array_equal(obs, obs2)
    env.close()
    env.close()
    assert not env.client.connected


def test_unseeded_resets_draw_a_seed_once_then_continue_the_seed_in_force(server):
    # As the batched vector env does on autoreset, so that SyncVectorEnv agrees with it.
    import json

    env = OctopusArmEnv("fake", server.host, server.port, timeout=5)
    env.reset()
    env.reset()
    env.reset(seed=11)
    env.reset()
    env.close()
    resets = [json.loads(x).get("data") or {} for x in server.received if b'"reset"' in x]
    assert 0 <= resets[0]["seed"] < 2**53
    assert "seed" not in resets[1]
    assert resets[2]["seed"] == 11
    assert "seed" not in resets[3]
    twin = OctopusArmEnv("fake", server.host, server.port, timeout=5)
    twin.reset()
    twin.close()
    first = json.loads([x for x in server.received if b'"reset"' in x][-1])["data"]["seed"]
    assert first != resets[0]["seed"], "two unseeded environments draw different seeds"


def test_reset_info_does_not_collide_with_episode_statistics(server):
    env = OctopusArmEnv("fake", server.host, server.port, timeout=5)
    _, info = env.reset(seed=4)
    assert "episode" not in info and info["seed"] == 4 and "episode_index" in info
    env.close()


def test_reset_options_are_merged(server):
    env = OctopusArmEnv("fake", server.host, server.port, timeout=5, reset_options={"base_angle": 0.5})
    env.reset(seed=1, options={"food_positions": [[0.0, 0.0]]})
    env.reset(seed=1)
    env.close()
    import json

    resets = [json.loads(x) for x in server.received if b'"reset"' in x]
    assert resets[0]["data"]["options"] == {"base_angle": 0.5, "food_positions": [[0.0, 0.0]]}
    assert resets[1]["data"]["options"] == {"base_angle": 0.5}


def test_given_client_is_not_closed_unless_asked(server):
    c = Client(server.host, server.port, timeout=5)
    env = OctopusArmEnv("fake", client=c)
    env.close()
    assert c.connected
    env2 = OctopusArmEnv("fake", client=c, close_client=True)
    env2.close()
    assert not c.connected


def test_server_errors_surface_as_octopus_error(server):
    env = OctopusArmEnv("fake", server.host, server.port, timeout=5)
    env.reset(seed=0)
    with pytest.raises(OctopusError) as info:
        env.step(np.full(ACT_DIM, 2.0))
    assert info.value.code == "bad_action"
    env.close()


def test_unknown_render_mode_is_refused(server):
    with pytest.raises(ValueError, match="render_mode"):
        OctopusArmEnv("fake", server.host, server.port, render_mode="ansi")


def test_registered_ids():
    for env_id in ENV_IDS:
        spec = gymnasium.spec(env_id)
        assert spec.entry_point == "octopus_arm.gym:OctopusArmEnv"
        assert spec.vector_entry_point == "octopus_arm.vector:OctopusArmVectorEnv"
    assert gymnasium.spec("OctopusArmTarget-v0").kwargs == {"scene": "target"}
    assert gymnasium.spec("OctopusArmTarget-v0").max_episode_steps == 1000
    assert gymnasium.spec("OctopusArmArm20-v0").kwargs == {"compartments": 20}
    assert gymnasium.spec("OctopusArmReach-v0").max_episode_steps > 0


def test_max_episode_steps_comes_from_the_scene_for_the_generic_id(server):
    env = gymnasium.make("OctopusArm-v0", scene="fake", host=server.host, port=server.port, timeout=5)
    assert env.spec.max_episode_steps == fake_spec()["time_limit"]
    env.close()


def test_check_env_passes_without_warnings(server):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gymnasium.make("OctopusArm-v0", scene="fake", host=server.host, port=server.port, timeout=5)
        check_env(env.unwrapped)
        env.close()


INFINITY_WARNINGS = {
    "A Box observation space minimum value is -infinity. This is probably too low.",
    "A Box observation space maximum value is infinity. This is probably too high.",
}


def test_check_env_on_unbounded_space_warns_only_about_infinity():
    with FakeServer(fake_env_handler(finite_space=False)) as srv:
        env = gymnasium.make("OctopusArm-v0", scene="fake", host=srv.host, port=srv.port, timeout=5)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)
        env.close()
    messages = {str(w.message).split("\x1b[0m")[0].split("WARN: ")[-1] for w in caught}
    assert messages == INFINITY_WARNINGS


def test_finite_bounds_silences_check_env_and_keeps_limits():
    with FakeServer(fake_env_handler(finite_space=False)) as srv:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            env = gymnasium.make(
                "OctopusArm-v0", scene="fake", host=srv.host, port=srv.port, timeout=5, finite_bounds=True
            )
            check_env(env.unwrapped)
        space = env.unwrapped.observation_space
        assert space.high[-1] == np.finfo(np.float64).max and space.low[-1] == -np.finfo(np.float64).max
        assert space.low[0] == -10.0 and space.high[0] == 10.0
        env.close()


def test_the_vector_env_imports_on_gymnasium_1_0_without_autoreset_mode():
    # gymnasium 1.0.0 (allowed by the `gymnasium>=1.0` bound) has no AutoresetMode; checked
    # by hand against 1.0.0 in a venv of its own, and here by hiding the name.
    import subprocess
    import sys

    code = (
        "import gymnasium.vector as gv; del gv.AutoresetMode; "
        "import octopus_arm.vector as v; "
        "assert v.AutoresetMode is None; "
        "assert 'autoreset_mode' not in v.OctopusArmVectorEnv.metadata; "
        "print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
