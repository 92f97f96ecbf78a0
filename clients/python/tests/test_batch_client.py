"""Unit tests of the client's batch calls (protocol 4.10) against a fake server."""

from __future__ import annotations

import json
import time

import pytest

from octopus_arm import Client, OctopusError, ProtocolError

from fake_server import FakeServer, canned, dumps, echo_ok

np = pytest.importorskip("numpy")


def test_batch_calls_send_the_documented_data_and_unpack_replies():
    spec = {"scene": "food", "action_space": {"shape": [2]}}
    step_data = {
        "observations": [[0.1], [0.2]],
        "rewards": [-0.5, 0.0],
        "terminated": [True, False],
        "truncated": [False, False],
        "infos": [
            {"elapsed_steps": 3, "eaten": [0], "targets_hit": [], "reason": "all_food_eaten", "autoreset": None},
            {"elapsed_steps": 0, "eaten": [], "targets_hit": [], "reason": None, "autoreset": {"seed": 4, "episode": 1}},
        ],
    }
    resets = {"observations": [[1.0], [2.0]], "infos": [{"seed": 3, "episode": 0}, {"seed": 4, "episode": 0}]}
    with FakeServer(
        canned(
            echo_ok({"spec": spec, "count": 2, "autoreset": "next_step"}),
            echo_ok(resets),
            echo_ok(resets),
            echo_ok(resets),
            echo_ok(step_data),
            echo_ok({"observations": [[5.0], [6.0]]}),
        )
    ) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            assert c.make("food", count=2, autoreset="next_step") == spec
            assert c.batch_count == 2
            assert c.reset_batch(seed=3) == (resets["observations"], resets["infos"])
            c.reset_batch(seed=[np.int64(3), None], options={"base_angle": 0.1})
            c.reset_batch()
            obs, rewards, terminated, truncated, infos = c.step_batch(np.array([[0.0, 1.0], [0.5, 0.25]]))
            assert (obs, rewards, terminated, truncated) == (
                [[0.1], [0.2]], [-0.5, 0.0], [True, False], [False, False])
            assert infos[1]["autoreset"] == {"seed": 4, "episode": 1}
            assert c.observe_batch() == [[5.0], [6.0]]
        time.sleep(0.05)
    sent = [json.loads(line) for line in srv.received]
    assert sent[0]["data"] == {"scene": "food", "count": 2, "autoreset": "next_step"}
    assert sent[1]["data"] == {"seed": 3}
    assert sent[2]["data"] == {"seeds": [3, None], "options": {"base_angle": 0.1}}
    assert sent[3]["data"] == {}
    assert sent[4]["data"] == {"actions": [[0.0, 1.0], [0.5, 0.25]]}
    assert sent[5] == {"id": 6, "type": "observe"}


def test_a_single_make_clears_the_batch_count_and_single_replies_are_protocol_errors():
    with FakeServer(
        canned(
            echo_ok({"spec": {}, "count": 3, "autoreset": "disabled"}),
            echo_ok({"spec": {}}),
            echo_ok({"observation": [1.0], "info": {}}),
        )
    ) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            c.make(count=3, autoreset="disabled")
            assert c.batch_count == 3
            c.make()
            assert c.batch_count is None
            with pytest.raises(ProtocolError, match="observations"):
                c.reset_batch(seed=1)


def test_batch_errors_are_raised_with_their_code():
    def refuse(req: dict) -> bytes:
        return dumps({"id": req["id"], "error": {"code": "bad_action", "message": "actions[1] has 1 values, expected 2"}})

    with FakeServer(canned(refuse, echo_ok({"observations": [[0.0], [0.0]]}))) as srv:
        with Client(srv.host, srv.port, timeout=5) as c:
            with pytest.raises(OctopusError) as err:
                c.step_batch([[0.5, 0.5], [0.5]])
            assert err.value.code == "bad_action"
            assert "actions[1]" in err.value.message
            assert c.observe_batch() == [[0.0], [0.0]]  # the connection is still usable
