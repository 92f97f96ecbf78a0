"""Whole episodes of both tasks, ending terminated and truncated."""

from __future__ import annotations

import copy

import pytest

from octopus_arm import OctopusError
from octopus_scenes import builtin_scene, compartment_centroid, mini_food_scene, mini_target_scene

FAR = [[-50.0, -50.0], [-60.0, -50.0]]


def run_episode(client, action, max_steps=100_000):
    """Steps until terminated or truncated; returns the list of step results."""
    results = []
    for _ in range(max_steps):
        r = client.step(action)
        results.append(r)
        if r[2] or r[3]:
            return results
    raise AssertionError("episode did not end")


@pytest.mark.parametrize("scene", ["food", "legacy-food"])
def test_food_episode_terminates_when_all_food_is_eaten(client, scene):
    mouth = builtin_scene("food")["task"]["mouth"]["center"]
    spec = client.make(scene)
    n = spec["action_space"]["shape"][0]
    obs, info = client.reset(seed=5, options={"food_positions": [mouth, [mouth[0] + 0.3, mouth[1] - 0.2]]})
    names = spec["observation_space"]["names"]
    assert obs[names.index("food[0].x")] == mouth[0] and obs[names.index("food[0].y")] == mouth[1]
    steps = run_episode(client, [0.0] * n)
    assert len(steps) == 1
    obs, reward, terminated, truncated, info = steps[0]
    assert terminated is True and truncated is False
    assert reward == pytest.approx(5.0 + 7.0)
    assert info == {"elapsed_steps": 1, "eaten": [0, 1], "targets_hit": [], "reason": "all_food_eaten"}
    with pytest.raises(OctopusError) as err:
        client.step([0.0] * n)
    assert err.value.code == "episode_over"


def test_food_eaten_one_by_one_then_truncated(client):
    mouth = builtin_scene("food")["task"]["mouth"]["center"]
    spec = client.make("food")
    n = spec["action_space"]["shape"][0]
    assert spec["time_limit"] == 1000
    client.reset(seed=1, options={"food_positions": [FAR[0], mouth]})  # only food 1 in the mouth
    steps = run_episode(client, [0.0] * n)
    assert len(steps) == 1000
    first = steps[0]
    assert first[1] == pytest.approx(7.0) and first[4]["eaten"] == [1] and first[2] is False
    for k, (_, reward, terminated, truncated, info) in enumerate(steps[1:], start=2):
        assert info["elapsed_steps"] == k
        assert reward == pytest.approx(-0.01)
        assert info["eaten"] == []
        assert terminated is False
        assert truncated is (k == 1000)
        assert info["reason"] == (None if k < 1000 else "time_limit")
    assert sum(s[1] for s in steps) == pytest.approx(7.0 - 0.01 * 999)


@pytest.mark.parametrize("scene", ["target", "legacy-target"])
def test_target_episode_terminates_when_the_target_is_hit(client, scene):
    spec = client.make(scene)
    n = spec["action_space"]["shape"][0]
    names = spec["observation_space"]["names"]
    obs, _ = client.reset(seed=2)
    inside = compartment_centroid(obs, names, 5)  # the middle of compartment 5
    client.reset(seed=2, options={"target_positions": [inside]})
    steps = run_episode(client, [0.0] * n)
    assert len(steps) == 1
    _, reward, terminated, truncated, info = steps[0]
    assert terminated is True and truncated is False
    assert reward == pytest.approx(10.0)
    assert info == {"elapsed_steps": 1, "eaten": [], "targets_hit": [0], "reason": "objective_accomplished"}


def test_target_reached_by_bending_the_arm(client):
    """Contracting the ventral muscles curls the arm down onto a target below it; at rest the
    same target is never touched."""
    scene = mini_target_scene(compartments=3, time_limit=300, target=(1.5, -0.5))
    client.make(scene)
    client.reset(seed=0)
    idle = run_episode(client, [0.0] * 9)
    assert len(idle) == 300 and idle[-1][3] is True and idle[-1][2] is False

    # Actions are [dorsal, transversal, ventral] per compartment.
    client.reset(seed=0)
    steps = run_episode(client, [0.0, 0.0, 1.0] * 3)
    _, reward, terminated, truncated, info = steps[-1]
    assert terminated is True and truncated is False, f"target not reached in {len(steps)} steps"
    assert 10 < len(steps) < 300
    assert info == {"elapsed_steps": len(steps), "eaten": [], "targets_hit": [0], "reason": "objective_accomplished"}
    assert reward == pytest.approx(10.0)
    assert all(s[1] == pytest.approx(-0.01) and s[4]["targets_hit"] == [] for s in steps[:-1])


@pytest.mark.parametrize("scene", ["food", "target"])
def test_builtin_episode_truncates_at_the_time_limit(client, scene):
    spec = client.make(scene)
    n = spec["action_space"]["shape"][0]
    opts = {"food_positions": FAR} if scene == "food" else {"target_positions": [FAR[0]]}
    client.reset(seed=3, options=opts)
    steps = run_episode(client, [0.2] * n)
    assert len(steps) == spec["time_limit"] == 1000
    obs, reward, terminated, truncated, info = steps[-1]
    assert truncated is True and terminated is False
    assert info == {"elapsed_steps": 1000, "eaten": [], "targets_hit": [], "reason": "time_limit"}
    assert all(s[1] == -0.01 for s in steps)
    assert len(obs) == spec["observation_space"]["shape"][0]


@pytest.mark.parametrize("name", ["food", "target"])
def test_inline_copy_of_builtin_with_short_time_limit(client, name):
    builtin = client.make(name)
    scene = copy.deepcopy(builtin_scene(name))
    scene["task"]["time_limit"] = 5
    scene["name"] = f"short-{name}"
    spec = client.make(scene)
    assert spec == dict(builtin, time_limit=5, scene=f"short-{name}")
    n = spec["action_space"]["shape"][0]
    opts = {"food_positions": FAR} if name == "food" else {"target_positions": [FAR[0]]}
    for episode in range(2):
        _, info = client.reset(seed=8, options=opts) if episode == 0 else client.reset(options=opts)
        assert info == {"seed": 8, "episode": episode}
        steps = run_episode(client, [0.5] * n)
        assert [s[3] for s in steps] == [False] * 4 + [True]
        assert [s[4]["elapsed_steps"] for s in steps] == [1, 2, 3, 4, 5]
        assert steps[-1][4]["reason"] == "time_limit"


def test_inline_copy_of_builtin_behaves_like_the_builtin(server):
    with server.client() as a, server.client() as b:
        a.make("target")
        b.make(builtin_scene("target"))
        for c in (a, b):
            c.reset(seed=4)
        for _ in range(10):
            assert a.step([0.7] * 30) == b.step([0.7] * 30)


def test_mini_food_scene_terminates_on_first_step(client):
    # A wide mouth: food closer than the repulsion threshold (0.7) push each other apart.
    mouth = {"center": [-3.0, -3.0], "radii": [3.0, 2.0]}
    client.make(mini_food_scene(food=[[-3.0, -3.0], [-2.5, -3.2]], mouth=mouth))
    client.reset(seed=0)
    obs, reward, terminated, truncated, info = client.step([0.5] * 9)
    assert (terminated, truncated) == (True, False)
    assert info["eaten"] == [0, 1] and info["reason"] == "all_food_eaten"
    assert reward == pytest.approx(20.0)


def test_food_pushed_out_of_the_mouth_is_not_eaten(client):
    # Two pieces 0.54 apart repel; the second leaves the unit mouth before the action ends.
    client.make(mini_food_scene(food=[[-3.0, -3.0], [-2.5, -3.2]]))
    client.reset(seed=0)
    _, reward, terminated, _, info = client.step([0.5] * 9)
    assert info["eaten"] == [0] and terminated is False and reward == pytest.approx(10.0)


def test_mini_scene_truncates(client):
    client.make(mini_food_scene(time_limit=3))
    client.reset(seed=0)
    results = [client.step([0.5] * 9) for _ in range(3)]
    assert [r[3] for r in results] == [False, False, True]
    assert [r[2] for r in results] == [False, False, False]
    assert results[-1][4]["reason"] == "time_limit"
