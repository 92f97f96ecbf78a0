"""Unit tests of the pieces of octopus_arm.ray that need no server: splitting environments
over actors, joining their infos, planning shards of a suite, writing a shard suite, merging
shard logs and scoring them as the server does."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("tomli_w")
from octopus_arm.evaluation import (  # noqa: E402
    load_suite,
    merge_logs,
    plan_shards,
    score_episodes,
    shard_suite_text,
    tomllib,
)

SUITE = """\
name = "s"
episodes = 4
think_time_ms = 1000
max_steps = 10
secret_file = "secret.txt"

[[scenes]]
scene = "target"
randomize = { target_offset = { x = [-0.5, 0.5], y = [-0.5, 0.5] } }

[[scenes]]
scene = "food"
episodes = 2

[[scenes]]
scene = "arm-8"
label = "arm8"
max_steps = 30
overrides = { pressure = 12.0 }
"""


@pytest.fixture
def suite(tmp_path: Path):
    path = tmp_path / "suite.toml"
    path.write_text(SUITE)
    return load_suite(path)


def test_the_suite_is_read_with_its_labels_and_costs(suite):
    assert suite.name == "s" and suite.labels == ["target", "food", "arm8"]
    assert [s.episodes for s in suite.scenes] == [4, 2, 4]
    assert [s.cost for s in suite.scenes] == [40, 20, 120]


def test_shards_hold_whole_scenes_balanced_longest_first(suite):
    assert plan_shards(suite, 1) == [[0, 1, 2]]
    assert plan_shards(suite, 2) == [[2], [0, 1]]
    assert plan_shards(suite, 3) == [[2], [0], [1]]
    assert plan_shards(suite, 9) == [[2], [0], [1]], "never more shards than scenes"
    with pytest.raises(ValueError):
        plan_shards(suite, 0)


def test_a_shard_suite_keeps_name_secret_settings_and_labels(suite, tmp_path):
    data = tomllib.loads(shard_suite_text(suite, [0, 2]))
    assert data["name"] == "s" and data["think_time_ms"] == 1000 and data["max_steps"] == 10
    assert data["secret_file"] == str((tmp_path / "secret.txt").resolve()), "made absolute"
    assert [s["label"] for s in data["scenes"]] == ["target", "arm8"]
    assert data["scenes"][0]["randomize"] == {"target_offset": {"x": [-0.5, 0.5], "y": [-0.5, 0.5]}}
    assert data["scenes"][1]["overrides"] == {"pressure": 12.0} and data["scenes"][1]["max_steps"] == 30


def episode(scene, e, score, run="r1", aborted=False, index=0):
    return {"kind": "episode", "suite": "s", "agent": "a", "run": run, "scene_name": scene,
            "seed_hash": f"{scene}{e}", "scene_index": index, "scene": scene, "episode": e,
            "return": score, "score": score, "steps": 3, "terminated": False, "truncated": True,
            "aborted": aborted, "think_ms": None, "wall_ms": 1.0, "finished_at": 100.0 + e}


def summary(run, complete=True, wall=5.0):
    return {"kind": "summary", "suite": "s", "agent": "a", "run": run, "complete": complete,
            "scenes": [], "total": 0.0, "wall_ms": wall, "finished_at": 200.0}


def log(*records):
    return "".join(json.dumps(r) + "\n" for r in records)


def test_merged_shards_are_one_run_in_suite_order(suite):
    # Shard 0 played arm8 (its scene 0), shard 1 target and food; a torn line is skipped.
    shard0 = log(*(episode("arm8", e, 0.5 * e, "x-1") for e in range(4)), summary("x-1", wall=9.0))
    shard1 = log(*(episode("target", e, 1.0 + e, "y-1") for e in range(4)),
                 episode("food", 0, 0.1, "y-1", index=1), episode("food", 1, 0.3, "y-1", index=1),
                 summary("y-1", wall=4.0)) + '{"kind":"episode","su'
    lines = merge_logs(suite, [shard0, shard1])
    episodes = [l for l in lines if l["kind"] == "episode"]
    assert [(e["scene_index"], e["scene"], e["episode"]) for e in episodes] == (
        [(0, "target", e) for e in range(4)] + [(1, "food", 0), (1, "food", 1)] + [(2, "arm8", e) for e in range(4)]
    )
    assert {e["run"] for e in episodes} == {"x-1/shards-2"}
    assert [e["shard"] for e in episodes] == [1] * 6 + [0] * 4
    assert [e["shard_run"] for e in episodes] == ["y-1"] * 6 + ["x-1"] * 4
    last = lines[-1]
    assert last["kind"] == "summary" and last["complete"] is True and last["run"] == "x-1/shards-2"
    assert [s["scene"] for s in last["scenes"]] == ["target", "food", "arm8"]
    assert last["scenes"][0] == {"scene": "target", "episodes": 4, "aborted": 0, "mean": 2.5,
                                 "std": np.sqrt(1.25), "mean_return": 2.5}
    assert last["total"] == 2.5 + 0.2 + 0.75
    assert last["wall_ms"] == 9.0 and last["shard_wall_ms"] == [9.0, 4.0]


def test_an_unfinished_shard_leaves_the_run_without_summary_and_an_incomplete_one_incomplete(suite):
    full = log(episode("arm8", 0, 1.0, "x-1"), summary("x-1"))
    killed = log(episode("target", 0, 1.0, "y-1"))
    assert [l["kind"] for l in merge_logs(suite, [full, killed])] == ["episode", "episode"]
    left = log(episode("target", 0, 1.0, "y-1"), episode("target", 1, -3.0, "y-1", aborted=True),
               summary("y-1", complete=False))
    merged = merge_logs(suite, [full, left])
    assert merged[-1]["complete"] is False and merged[-1]["scenes"][0]["aborted"] == 1


def test_a_shard_the_agent_never_connected_to_leaves_the_run_incomplete(suite):
    played = log(episode("arm8", 0, 1.0, "x-1"), summary("x-1"))
    merged = merge_logs(suite, [played, ""])
    assert [l["kind"] for l in merged] == ["episode", "summary"] and merged[-1]["complete"] is False
    assert merge_logs(suite, ["", ""]) == []


def test_bad_shard_sets_are_refused(suite):
    one = log(episode("arm8", 0, 1.0, "x-1"), summary("x-1"))
    with pytest.raises(ValueError, match="in shards 0 and 1"):
        merge_logs(suite, [one, one.replace("x-1", "x-2")])
    with pytest.raises(ValueError, match="not in suite"):
        merge_logs(suite, [log(episode("nope", 0, 1.0))])
    with pytest.raises(ValueError, match="expected one run"):
        merge_logs(suite, [one + log(episode("target", 0, 1.0, "z-9"))])


def test_scores_add_term_by_term_as_the_server_does():
    # 0.1 + 0.2 + 0.3 in order is 0.6000000000000001; a compensated sum would give 0.6.
    eps = [{"scene": "a", "score": x, "return": x, "aborted": False} for x in (0.1, 0.2, 0.3)]
    assert 0.1 + 0.2 + 0.3 != math.fsum([0.1, 0.2, 0.3])
    assert score_episodes(eps, ["a"])["scenes"][0]["mean"] == (0.1 + 0.2 + 0.3) / 3


ray = pytest.importorskip("ray")


def test_envs_split_into_contiguous_near_equal_shares():
    from octopus_arm.ray import split_envs

    assert split_envs(5, 2) == [(0, 3), (3, 5)]
    assert split_envs(7, 3) == [(0, 3), (3, 5), (5, 7)]
    assert split_envs(4, 4) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    for bad in (0, 5):
        with pytest.raises(ValueError):
            split_envs(4, bad)


def test_infos_of_parts_join_as_one_vector_envs_infos():
    from octopus_arm.ray.infos import concat_infos

    a = {"elapsed_steps": np.array([1, 2]), "_elapsed_steps": np.array([True, True])}
    b = {"elapsed_steps": np.array([4]), "_elapsed_steps": np.array([True]),
         "reason": np.array(["time_limit"], dtype=object), "_reason": np.array([True]),
         "autoreset": {"seed": np.array([7], dtype=np.uint64), "_seed": np.array([True])},
         "_autoreset": np.array([True])}
    out = concat_infos([a, b], [2, 1])
    assert list(out) == ["elapsed_steps", "_elapsed_steps", "reason", "_reason", "autoreset", "_autoreset"]
    assert out["elapsed_steps"].tolist() == [1, 2, 4] and out["_elapsed_steps"].all()
    assert out["reason"].tolist() == [None, None, "time_limit"] and out["_reason"].tolist() == [False, False, True]
    assert out["autoreset"]["seed"].dtype == np.uint64 and out["autoreset"]["seed"].tolist() == [0, 0, 7]
    assert out["autoreset"]["_seed"].tolist() == [False, False, True]
    assert out["_autoreset"].tolist() == [False, False, True]
