"""``observe_targets`` (issue 11) against the real server.

Targets can be randomised, so without their positions a target task is only partially
observable.  A target task with ``"observe_targets": true`` appends this episode's target
positions (``x, y`` per target, depth-first file order) to the observation: the ``make``
spec shows the longer, bounded observation, ``reset`` and ``step`` observations end with
the positions, and the Gymnasium wrapper's ``observation_space`` grows with them.  The
server only passes the scene through, so inline scenes and scene files made by name both
work.
"""

from __future__ import annotations

import json
from typing import Any, Dict, List

import pytest

from octopus_scenes import mini_target_scene

TARGETS = [[2.0, -2.0], [1.0, 3.0]]


def scene(observe: bool, name: str = "mini-observed") -> Dict[str, Any]:
    """A small arm with two randomised targets in a sequence."""
    s = mini_target_scene(compartments=3, time_limit=20, name=name)
    s["task"]["objective"] = {
        "sequence": [{"target": {"position": p, "reward": 1.0}} for p in TARGETS]
    }
    s["randomize"] = {"target_offset": {"x": [-0.5, 0.5], "y": [-0.5, 0.5]}}
    if observe:
        s["task"]["observe_targets"] = True
    return s


def tail(observation: List[float]) -> List[List[float]]:
    """The last ``2 * len(TARGETS)`` values as positions."""
    flat = list(observation)[-2 * len(TARGETS):]
    return [flat[i:i + 2] for i in range(0, len(flat), 2)]


def test_make_spec_reset_and_step_carry_the_targets(server):
    off, on = server.client(), server.client()
    try:
        spec_off = off.make(scene(False))
        spec = on.make(scene(True))
        d = spec_off["observation_space"]["shape"][0]
        space = spec["observation_space"]
        assert space["shape"] == [d + 4]
        assert space["names"][:d] == spec_off["observation_space"]["names"]
        assert space["names"][d:] == ["target[0].x", "target[0].y", "target[1].x", "target[1].y"]
        assert space["low"] == [-1e6] * (d + 4) and space["high"] == [1e6] * (d + 4)

        obs_off, _ = off.reset(seed=5)
        obs, _ = on.reset(seed=5)
        assert len(obs) == d + 4
        assert list(obs[:d]) == list(obs_off), "the arm's observation is the same"
        drawn = tail(obs)
        assert drawn == on.get_state()["task"]["targets"], "this episode's targets"
        assert drawn != TARGETS, "randomised, and the agent sees where"
        obs2, _ = on.reset(seed=6)
        assert tail(obs2) != drawn, "drawn anew for another seed"

        for _ in range(2):
            out = on.step([0.5] * 9)
            out_off = off.step([0.5] * 9)
            assert len(out[0]) == d + 4 and tail(out[0]) == tail(obs2)
            # Only targets are randomised, so the arm moves the same in both.
            assert list(out[0][:d]) == list(out_off[0])
        given = [[0.25, -1.5], [-1.0, 2.5]]
        obs3, _ = on.reset(seed=7, options={"target_positions": given})
        assert tail(obs3) == given
        assert tail(on.observe()) == given
    finally:
        off.close()
        on.close()


def test_a_scene_file_made_by_name_observes_its_targets(start_server, tmp_path):
    path = tmp_path / "observed.json"
    path.write_text(json.dumps(scene(True, name="observed")))
    srv = start_server("--log-level", "warn", "--scenes", str(tmp_path))
    c = srv.client()
    try:
        spec = c.make("observed")
        assert spec["observation_space"]["names"][-4:] == [
            "target[0].x",
            "target[0].y",
            "target[1].x",
            "target[1].y",
        ]
        obs, _ = c.reset(seed=1)
        assert len(obs) == spec["observation_space"]["shape"][0]
        assert tail(obs) == c.get_state()["task"]["targets"]
    finally:
        c.close()


def test_gymnasium_env_has_the_bigger_space_and_the_targets(server):
    np = pytest.importorskip("numpy")
    pytest.importorskip("gymnasium")
    from octopus_arm.gym import OctopusArmEnv

    plain = OctopusArmEnv(scene(False), server.host, server.port)
    env = OctopusArmEnv(scene(True), server.host, server.port)
    try:
        (d,) = plain.observation_space.shape
        assert env.observation_space.shape == (d + 4,)
        assert env.observation_names[d:] == ["target[0].x", "target[0].y", "target[1].x", "target[1].y"]
        obs, _ = env.reset(seed=11)
        assert obs.shape == (d + 4,) and obs in env.observation_space
        targets = np.asarray(env.client.get_state()["task"]["targets"], dtype=np.float64)
        assert np.array_equal(obs[d:].reshape(2, 2), targets)
        assert not np.array_equal(targets, np.asarray(TARGETS)), "randomised"
        obs, *_ = env.step(np.full(env.action_space.shape, 0.5))
        assert obs in env.observation_space
        assert np.array_equal(obs[d:].reshape(2, 2), targets), "fixed for the episode"
    finally:
        plain.close()
        env.close()
