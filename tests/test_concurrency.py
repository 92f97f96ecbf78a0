"""Determinism across connections and many clients stepping at once."""

from __future__ import annotations

import copy
import random
import threading

import pytest

from octopus_scenes import builtin_scene

N_CLIENTS = 16
STEPS = 40


def actions(seed, n, count):
    rng = random.Random(seed)
    return [[rng.random() for _ in range(n)] for _ in range(count)]


def rollout(client, scene, seed, acts):
    """make + reset + steps; returns (reset observation, list of step results)."""
    client.make(scene)
    obs, _ = client.reset(seed=seed)
    return obs, [client.step(a) for a in acts]


@pytest.mark.parametrize("scene", ["food", "target", "legacy-food"])
def test_same_seed_and_actions_give_identical_results_on_two_connections(server, scene):
    with server.client() as a, server.client() as b:
        n = a.make(scene)["action_space"]["shape"][0]
        acts = actions(11, n, 60)
        ra = rollout(a, scene, 123, acts)
        rb = rollout(b, scene, 123, acts)
    assert ra == rb  # bit-for-bit: observations, rewards, flags and infos
    # and the trajectory is not trivially constant
    assert ra[1][0][0] != ra[1][-1][0]


def randomized_food_scene():
    scene = copy.deepcopy(builtin_scene("food"))
    scene["name"] = "food-randomized"
    scene["randomize"] = {
        "base_angle": [-0.3, 0.3],
        "food_offset": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
    }
    return scene


def test_seed_drives_reset_randomisation(server):
    scene = randomized_food_scene()
    with server.client() as a, server.client() as b:
        a.make(scene)
        b.make(scene)
        o1, i1 = a.reset(seed=7)
        o2, i2 = b.reset(seed=7)
        assert o1 == o2 and i1["seed"] == i2["seed"] == 7
        o3, _ = b.reset(seed=8)
        assert o3 != o1
        # a seedless reset continues the seed's episode sequence, identically on both
        assert a.reset(seed=7)[0] == o1
        b.reset(seed=7)
        n1, j1 = a.reset()
        n2, j2 = b.reset()
        assert n1 == n2 and j1 == j2 == {"seed": 7, "episode": 1}
        assert n1 != o1
        acts = actions(3, 36, 20)
        assert [a.step(x) for x in acts] == [b.step(x) for x in acts]
        # the seed in force on a fresh environment is 0
        a.make(scene)
        b.make(scene)
        fresh, info = a.reset()
        assert info == {"seed": 0, "episode": 0}
        assert b.reset(seed=0)[0] == fresh
        assert a.reset()[0] == b.reset()[0] != fresh


def test_reset_with_same_seed_repeats_the_episode_on_one_connection(client):
    client.make("target")
    acts = actions(5, 30, 25)
    obs1, _ = client.reset(seed=99)
    first = [client.step(a) for a in acts]
    obs2, _ = client.reset(seed=99)
    second = [client.step(a) for a in acts]
    assert obs1 == obs2 and first == second


def test_sixteen_clients_stepping_at_once_get_independent_results(server):
    scenes = ["food" if i % 2 == 0 else "target" for i in range(N_CLIENTS)]
    dims = {"food": 36, "target": 30}
    plans = [actions(1000 + i, dims[scenes[i]], STEPS) for i in range(N_CLIENTS)]

    # Reference: each plan run alone, one after another, on one connection.
    with server.client() as ref_client:
        expected = [rollout(ref_client, scenes[i], i, plans[i]) for i in range(N_CLIENTS)]

    results = [None] * N_CLIENTS
    errors = []
    barrier = threading.Barrier(N_CLIENTS)
    overlap = threading.Event()
    in_flight = [0]
    lock = threading.Lock()

    def worker(i):
        try:
            with server.client(timeout=60) as c:
                c.make(scenes[i])
                obs, _ = c.reset(seed=i)
                barrier.wait(30)
                steps = []
                for a in plans[i]:
                    with lock:
                        in_flight[0] += 1
                        if in_flight[0] >= 2:
                            overlap.set()
                    steps.append(c.step(a))
                    with lock:
                        in_flight[0] -= 1
                results[i] = (obs, steps)
        except Exception as exc:  # reported by the main thread
            errors.append((i, repr(exc)))

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(N_CLIENTS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not any(t.is_alive() for t in threads), "a client hung"
    assert errors == []
    assert overlap.is_set(), "the clients never had requests in flight together"
    for i in range(N_CLIENTS):
        assert results[i] == expected[i], f"client {i} differs from its solo run"
    # Different action plans really gave different trajectories.
    assert results[0][1][-1][0] != results[2][1][-1][0]
