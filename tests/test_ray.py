"""octopus_arm.ray against the real binary on a local Ray instance that this module starts.

* The Ray vector env over M actors equals the single-server vector env step for step, for
  the same seeds, whatever M is (M = 1, 2; both autoreset modes; a partial reset included).
* An actor killed mid-run (``ray.kill``), an actor whose server is killed, and one whose
  server hangs are replaced: the run goes on, the failure is in ``infos``, and the replaced
  environments start exactly the episodes they would have played next.
* With SB3 installed (the opt-in SB3 run): the SB3 ``VecEnv`` over Ray equals the one-server
  SB3 ``VecEnv`` step for step, infos included; a killed actor ends its environments' episodes
  in SB3's terms and the run goes on; PPO learns on it for a few steps.
* Sharded evaluation: a suite's scenes split over two shards and merged give the
  ``octopus evaluate-summary`` of one server playing the whole suite, for a policy agent and
  a program agent.

Small on purpose (CI budget): short episodes, few environments, one Ray start per module.
Every wait has a generous deadline; nothing is timed.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Dict, List

import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("gymnasium")

from octopus_arm import Client  # noqa: E402
from octopus_arm.evaluation import AgentCommand, load_suite, play_suite, read_log  # noqa: E402
from octopus_arm.ray import OctopusArmRayVectorEnv, evaluate_sharded  # noqa: E402
from octopus_arm.vector import OctopusArmVectorEnv  # noqa: E402
from octopus_harness import octopus_bin  # noqa: E402
from octopus_scenes import mini_food_scene  # noqa: E402

LIMIT = 4  # steps per episode: the runs cross several autoresets
REPO = Path(__file__).resolve().parent.parent


def scene() -> Dict[str, Any]:
    """A small food scene whose every episode differs (base angle and food drawn per episode)."""
    s = mini_food_scene(compartments=3, time_limit=LIMIT)
    s["randomize"] = {"base_angle": [-0.3, 0.3], "food_offset": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]}}
    return s


@pytest.fixture(scope="module")
def local_ray():
    """A Ray instance of this machine, on loopback, for this module only."""
    ray.init(num_cpus=2, include_dashboard=False, address="local", log_to_driver=False,
             _node_ip_address="127.0.0.1")
    # The policies below are defined in this test module, which the workers cannot import.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


def ray_env(n: int, m: int, **kwargs: Any) -> OctopusArmRayVectorEnv:
    return OctopusArmRayVectorEnv(n, scene(), num_actors=m, binary=str(octopus_bin()), **kwargs)


def assert_infos_equal(got: Dict[str, Any], want: Dict[str, Any], where: str) -> None:
    assert list(sorted(got)) == list(sorted(want)), f"{where}: keys {sorted(got)} != {sorted(want)}"
    for key, value in want.items():
        if isinstance(value, dict):
            assert_infos_equal(got[key], value, f"{where}.{key}")
        elif value.dtype == object:
            assert len(got[key]) == len(value), f"{where}.{key}"
            for a, b in zip(got[key], value):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=f"{where}.{key}")
        else:
            assert got[key].dtype == value.dtype, f"{where}.{key}: {got[key].dtype} != {value.dtype}"
            np.testing.assert_array_equal(got[key], value, err_msg=f"{where}.{key}")


@pytest.mark.parametrize(
    "actors, mode", [(1, "next_step"), (2, "next_step"), (2, "same_step")]
)
def test_ray_vector_env_equals_the_local_vector_env(local_ray, server, actors, mode):
    n = 5  # over two actors: 3 + 2
    ours = ray_env(n, actors, autoreset_mode=mode)
    local = OctopusArmVectorEnv(n, scene(), server.host, server.port, autoreset_mode=mode)
    try:
        assert ours.num_actors == actors
        assert ours.observation_space == local.observation_space
        assert ours.action_space == local.action_space
        assert ours.metadata["autoreset_mode"] == local.metadata["autoreset_mode"]
        obs, infos = ours.reset(seed=11)
        want_obs, want_infos = local.reset(seed=11)
        np.testing.assert_array_equal(obs, want_obs)
        assert_infos_equal(infos, want_infos, "reset")
        rng = np.random.default_rng(3)
        autoresets = 0
        for k in range(3 * LIMIT + 1):
            if k == LIMIT + 1:
                # A partial reset across the actors' boundary, with a new seed for one env.
                mask = np.array([False, False, True, True, False])
                seeds = [None, None, 99, None, None]
                got = ours.reset(seed=seeds, options={"reset_mask": mask})
                want = local.reset(seed=seeds, options={"reset_mask": mask})
                np.testing.assert_array_equal(got[0], want[0])
                assert_infos_equal(got[1], want[1], f"partial reset at {k}")
            actions = rng.random((n, ours.single_action_space.shape[0]))
            got = ours.step(actions)
            want = local.step(actions)
            for name, a, b in zip(("obs", "reward", "terminated", "truncated"), got[:4], want[:4]):
                assert a.dtype == b.dtype, name
                np.testing.assert_array_equal(a, b, err_msg=f"{name} at step {k}")
            assert_infos_equal(got[4], want[4], f"step {k}")
            autoresets += int("autoreset" in got[4] or "final_obs" in got[4])
        assert autoresets >= 2, "the run crossed autoresets"
        assert ours.failures == [] and ours.restarts == [0] * actors
    finally:
        ours.close()
        local.close()


def episode_start(server, seed: int, episode: int) -> np.ndarray:
    """The first observation of episode ``episode`` of ``seed``, on a single environment."""
    with server.client() as c:
        c.hello()
        c.make(scene(), encoding="auto")
        obs, info = c.reset(seed=seed)
        for _ in range(episode):
            obs, info = c.reset()
        assert info == {"seed": seed, "episode": episode}
        return np.asarray(obs, dtype=np.float64)


def process_state(pid: int) -> str:
    """The state letter of ``/proc/PID/stat`` (``R``, ``S``, ``T`` stopped, ``Z``), ``""`` when gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0]
    except FileNotFoundError:
        return ""


def process_gone(pid: int) -> bool:
    return process_state(pid) in ("", "Z")  # exited (not yet reaped, or reaped)


def wait_for(predicate, what: str, deadline: float = 60.0) -> None:
    end = time.monotonic() + deadline
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"waited {deadline} s for {what}")
        time.sleep(0.1)


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_a_killed_actor_is_replaced_and_the_run_finishes(local_ray, server, mode):
    n = 4
    envs = ray_env(n, 2, autoreset_mode=mode)
    try:
        obs, infos = envs.reset(seed=40)
        rng = np.random.default_rng(0)
        act = lambda: rng.random((n, envs.single_action_space.shape[0]))  # noqa: E731
        obs, *_ = envs.step(act())  # one step into episode 0
        victim = envs.actor_info[1]
        ray.kill(envs.actors[1])
        wait_for(lambda: process_gone(victim["pid"]), "the killed actor to exit")

        before = obs
        obs, rewards, terminated, truncated, infos = envs.step(act())
        assert envs.restarts == [0, 1] and len(envs.failures) == 1
        assert list(infos["_failure"]) == [False, False, True, True]
        assert "actor 1 (envs 2..3" in infos["failure"][2]
        assert list(truncated[2:]) == [True, True] and list(rewards[2:]) == [0.0, 0.0]
        assert not terminated[2:].any() and not truncated[:2].any()
        # The new actor runs a new server; the killed one's server went with its actor.
        assert envs.actor_info[1]["server_pid"] != victim["server_pid"]
        wait_for(lambda: process_gone(victim["server_pid"]), "the killed actor's server to exit")
        if mode == "next_step":
            np.testing.assert_array_equal(obs[2:], before[2:])  # the last observation they had
            obs, rewards, terminated, truncated, infos = envs.step(act())
            assert list(infos["_autoreset"]) == [False, False, True, True]
            assert list(infos["autoreset"]["episode_index"][2:]) == [1, 1]
            assert list(rewards[2:]) == [0.0, 0.0]
        else:
            np.testing.assert_array_equal(np.stack(infos["final_obs"][2:]), before[2:])
            assert list(infos["final_info"]["_failure"]) == [False, False, True, True]
            assert list(infos["episode_index"][2:]) == [1, 1]
        # They start the episode they would have played next: episode 1 of their seeds.
        for i in (2, 3):
            np.testing.assert_array_equal(obs[i], episode_start(server, 40 + i, 1), err_msg=f"env {i}")

        # Now the server under actor 0 dies (the actor lives): replaced the same way.
        os.kill(envs.actor_info[0]["server_pid"], signal.SIGKILL)
        for _ in range(3 * LIMIT):
            obs, rewards, terminated, truncated, infos = envs.step(act())
            assert envs.observation_space.contains(obs)
        assert envs.restarts == [1, 1] and len(envs.failures) == 2
        assert "actor 0 (envs 0..1" in envs.failures[1]["error"]

        # And a crash of an actor's process (SIGKILL, as the OOM killer does) leaves no server.
        crashed = envs.actor_info[1]
        os.kill(crashed["pid"], signal.SIGKILL)
        wait_for(lambda: process_gone(crashed["server_pid"]), "the crashed actor's server to exit")
        envs.step(act())
        assert envs.restarts == [1, 2]
        obs, infos = envs.reset(seed=40)  # and a whole reset works on the new actors
        np.testing.assert_array_equal(obs[3], episode_start(server, 43, 0))
    finally:
        envs.close()


def test_the_sb3_vec_env_over_ray_equals_the_one_server_sb3_vec_env(local_ray, server):
    pytest.importorskip("stable_baselines3")
    from octopus_arm.ray.sb3 import OctopusArmRayVecEnv
    from octopus_arm.sb3 import OctopusArmVecEnv

    n = 3
    local = OctopusArmVecEnv(n, scene(), server.host, server.port)
    remote = OctopusArmRayVecEnv(n, scene(), num_actors=2, binary=str(octopus_bin()))
    try:
        assert remote.observation_space == local.observation_space
        assert remote.action_space == local.action_space
        local.seed(7)
        remote.seed(7)
        np.testing.assert_array_equal(remote.reset(), local.reset())
        assert remote.reset_infos == local.reset_infos
        rng = np.random.default_rng(3)
        dones_seen = 0
        for k in range(3 * LIMIT + 1):
            actions = rng.uniform(0, 1, size=(n, local.action_space.shape[0]))
            local.step_async(actions)
            remote.step_async(actions)
            want_obs, want_rewards, want_dones, want_infos = local.step_wait()
            obs, rewards, dones, infos = remote.step_wait()
            np.testing.assert_array_equal(obs, want_obs, err_msg=f"step {k}")
            assert rewards.dtype == want_rewards.dtype and dones.dtype == want_dones.dtype
            np.testing.assert_array_equal(rewards, want_rewards, err_msg=f"step {k}")
            np.testing.assert_array_equal(dones, want_dones, err_msg=f"step {k}")
            for i in range(n):
                want, got = dict(want_infos[i]), dict(infos[i])
                if want_dones[i]:
                    dones_seen += 1
                    np.testing.assert_array_equal(got.pop("terminal_observation"), want.pop("terminal_observation"))
                assert got == want, f"step {k} env {i}"
        assert dones_seen == 3 * n  # every environment crossed three autoresets
    finally:
        local.close()
        remote.close()


def test_a_killed_actor_ends_its_episodes_in_the_sb3_vec_env_over_ray(local_ray):
    pytest.importorskip("stable_baselines3")
    from octopus_arm.ray.sb3 import OctopusArmRayVecEnv

    n = 4
    env = OctopusArmRayVecEnv(n, scene(), num_actors=2, binary=str(octopus_bin()))
    try:
        env.seed(40)
        env.reset()
        actions = np.full((n, env.action_space.shape[0]), 0.5)
        env.step_async(actions)
        before, *_ = env.step_wait()
        victim = env.vector_env.actor_info[1]
        ray.kill(env.vector_env.actors[1])
        wait_for(lambda: process_gone(victim["pid"]), "the killed actor to exit")
        env.step_async(actions)
        obs, rewards, dones, infos = env.step_wait()
        assert list(dones) == [False, False, True, True] and list(rewards[2:]) == [0.0, 0.0]
        for i in (2, 3):
            assert "actor 1 (envs 2..3" in infos[i]["failure"]
            assert infos[i]["TimeLimit.truncated"] is True
            np.testing.assert_array_equal(infos[i]["terminal_observation"], before[i])
            assert infos[i]["autoreset"] == {"seed": 40 + i, "episode_index": 1}
        assert "failure" not in infos[0] and len(env.failures) == 1
        for _ in range(2 * LIMIT):  # and the run goes on
            env.step_async(actions)
            obs, *_ = env.step_wait()
            assert all(env.observation_space.contains(row) for row in obs)
    finally:
        env.close()


def test_ppo_learns_on_the_sb3_vec_env_over_ray(local_ray):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from octopus_arm.ray.sb3 import OctopusArmRayVecEnv

    env = OctopusArmRayVecEnv(2, scene(), num_actors=2, binary=str(octopus_bin()))
    try:
        model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=32)
        assert model.num_timesteps >= 32
    finally:
        env.close()


def test_a_hung_actor_is_replaced_after_the_step_timeout(local_ray):
    # The server under actor 0 stops answering (SIGSTOP): the step must not hang. The
    # timeout is long beside a step of two small arms (milliseconds) even on a loaded machine.
    envs = ray_env(2, 2, step_timeout=10.0)
    try:
        envs.reset(seed=5)
        stopped = envs.actor_info[0]["server_pid"]
        os.kill(stopped, signal.SIGSTOP)
        try:
            # NOTE: the step goes out once the stop has taken effect. One loaded run saw this
            # step come back from both actors without a replacement (restarts [0, 0]); the
            # state and the time below are there to tell why if it happens again.
            wait_for(lambda: process_state(stopped) == "T", "the server to stop")
            started = time.monotonic()
            obs, rewards, terminated, truncated, infos = envs.step(np.full((2, envs.single_action_space.shape[0]), 0.5))
            took = time.monotonic() - started
            state = process_state(stopped)
        finally:
            if not process_gone(stopped):
                os.kill(stopped, signal.SIGCONT)
        assert envs.restarts == [1, 0], (
            f"restarts {envs.restarts}; the step took {took:.1f} s; server {stopped} was in state "
            f"{state!r} after it; actors {envs.actor_info}; failures {envs.failures}"
        )
        assert list(infos["_failure"]) == [True, False] and "GetTimeoutError" in infos["failure"][0]
        assert list(truncated) == [True, False]
        wait_for(lambda: process_gone(stopped), "the hung actor's server to exit")
        envs.step(np.full((2, envs.single_action_space.shape[0]), 0.5))
    finally:
        envs.close()


def test_a_bad_action_fails_before_any_actor_steps(local_ray):
    envs = ray_env(3, 2)
    try:
        envs.reset(seed=1)
        actions = np.full((3, envs.single_action_space.shape[0]), 0.5)
        actions[2, 1] = np.nan
        with pytest.raises(ValueError, match="environment 2: element 1"):
            envs.step(actions)
        assert envs.failures == []
        infos = envs.step(np.full_like(actions, 0.5))[4]
        assert list(infos["elapsed_steps"]) == [1, 1, 1], "nothing stepped on the refused call"
    finally:
        envs.close()


# ---------------------------------------------------------------------- sharded evaluation

SUITE = """\
name = "ray-shards"
episodes = 3
think_time_ms = 60000
max_steps = 5
secret = "ray-shard-test-secret"

[[scenes]]
scene = "arm-3"
randomize = { base_angle = [-0.3, 0.3], target_offset = { x = [-1.0, 1.0], y = [-1.0, 1.0] } }

[[scenes]]
scene = "food"
label = "food-moved"
episodes = 2
randomize = { food_offset = { x = [-0.3, 0.3], y = [-0.3, 0.3] } }

[[scenes]]
scene = "arm-2"
max_steps = 3
randomize = { base_angle = [-0.5, 0.5] }
"""


class PulsePolicy:
    """Deterministic: the action depends on the observation and the step only."""

    def start(self, spec: Dict[str, Any], observation: np.ndarray) -> None:
        self.size = spec["action_space"]["shape"][0]

    def act(self, observation: np.ndarray, step: int) -> List[float]:
        level = 0.5 + 0.5 * np.tanh(observation[: self.size].sum() + step)
        return [float(level)] * self.size


def summary_tables(log: Path) -> List[str]:
    """``octopus evaluate-summary`` of a log, one table per run, with the run ids blanked."""
    out = subprocess.run([str(octopus_bin()), "evaluate-summary", str(log)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return [re.sub(r"  run \S+  ", "  run *  ", t) for t in out.stdout.strip().split("\n\n")]


def test_sharded_evaluation_merges_into_the_single_server_summary(local_ray, start_server, tmp_path):
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    agent_cmd = [sys.executable, str(REPO / "clients/python/examples/agent.py"), "--host", "{host}",
                 "--port", "{port}", "--evaluate", "--policy", "curl", "--agent", "prog"]

    # The reference: one server plays the whole suite with each agent in turn.
    single = tmp_path / "single.jsonl"
    srv = start_server("--log-level", "warn", "--evaluate", str(suite), "--results", str(single))
    with Client(srv.host, srv.port, timeout=60) as c:
        play_suite(c, PulsePolicy(), agent="pulse")
    done = subprocess.run([a.replace("{host}", srv.host).replace("{port}", str(srv.port)) for a in agent_cmd],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    srv.stop()

    merged = tmp_path / "merged.jsonl"
    report = evaluate_sharded(suite, {"pulse": PulsePolicy, "prog": AgentCommand(agent_cmd, timeout=300)},
                              merged, num_shards=2, binary=str(octopus_bin()), timeout=600)
    # Three scenes over two shards: the two-scene shard balances the longest one.
    assert sorted(map(sorted, report.shards)) == [["arm-2", "food-moved"], ["arm-3"]]
    assert report.agent_errors == {"pulse": [None, None], "prog": [None, None]}
    for paths in report.shard_logs.values():  # each shard's own log, as its server wrote it
        assert [sum(r["kind"] == "summary" for r in read_log(p.read_text())) for p in paths] == [1, 1]

    assert summary_tables(merged) == summary_tables(single)
    # The merged summary lines score as the server did, to the bit.
    want = {r["agent"]: r for r in read_log(single.read_text()) if r["kind"] == "summary"}
    for agent, logged in (("pulse", "pulse"), ("prog", "prog-curl")):  # agent.py adds the policy
        got = report.summary(agent)
        assert got["complete"] is True and got["agent"] == logged
        assert (got["scenes"], got["total"]) == (want[logged]["scenes"], want[logged]["total"])
    # Every episode is the single run's: same seed, same result, in the same order.
    fields = ("agent", "scene_index", "scene", "scene_name", "episode", "seed_hash", "return",
              "score", "steps", "terminated", "truncated", "aborted")
    pick = lambda log: [tuple(r[f] for f in fields) for r in read_log(log.read_text())  # noqa: E731
                        if r["kind"] == "episode"]
    assert pick(merged) == pick(single) and len(pick(single)) == 2 * (3 + 2 + 3)
    check = subprocess.run([str(octopus_bin()), "evaluate-seeds", str(suite), "--check", str(merged)],
                           capture_output=True, text=True, timeout=120)
    assert check.returncode == 0 and "16 episode(s) match" in check.stdout, check.stdout + check.stderr
    assert load_suite(suite).labels == ["arm-3", "food-moved", "arm-2"]


def test_the_command_line_runs_a_sharded_evaluation(local_ray, tmp_path, capsys):
    from octopus_arm.ray.__main__ import main

    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE.replace("episodes = 3", "episodes = 1"))
    log = tmp_path / "results.jsonl"
    agent = (f"{sys.executable} {REPO / 'clients/python/examples/agent.py'} --host {{host}} "
             "--port {port} --evaluate --policy random --agent cli")
    assert main(["evaluate", str(suite), "--results", str(log), "--agent", f"cli={agent}",
                 "--shards", "2", "--binary", str(octopus_bin()), "--timeout", "600"]) == 0
    out = capsys.readouterr().out
    assert "2 shard(s)" in out and "agent cli (complete)" in out, out
    tables = summary_tables(log)
    assert len(tables) == 1 and "agent cli-random" in tables[0] and "(complete)" in tables[0]
    assert re.search(r"^total\s+4\s+0\s", tables[0], re.M), tables[0]


def test_an_agent_program_that_hangs_is_stopped_and_reported(local_ray, tmp_path):
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE)
    hang = AgentCommand([sys.executable, "-c", "import time; time.sleep(600)"], timeout=3)
    report = evaluate_sharded(suite, {"sleeper": hang}, tmp_path / "r.jsonl", num_shards=2,
                              binary=str(octopus_bin()), timeout=600)
    assert report.agent_errors == {"sleeper": ["agent did not finish within 3 s"] * 2}
    assert report.runs == {"sleeper": []}, "it never connected: no run, nothing merged"
