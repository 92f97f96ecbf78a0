"""A server started with an access token serves a session only after ``hello`` with it."""

from __future__ import annotations

import pytest

from octopus_arm import OctopusError


def test_requests_before_the_token_are_unauthorized_and_the_token_opens_the_session(start_server):
    srv = start_server("--token", "t0ken-for-tests", "--log-level", "warn")
    with srv.client() as c:
        with pytest.raises(OctopusError) as info:
            c.make("food")
        assert info.value.code == "unauthorized"
        with pytest.raises(OctopusError) as info:
            c.hello(token="wrong")
        assert info.value.code == "unauthorized" and "wrong access token" in info.value.message
        c.hello(token="t0ken-for-tests")
        spec = c.make("food")
        obs, _ = c.reset(seed=1)
        assert len(obs) == spec["observation_space"]["shape"][0]
    # Another connection is not authenticated by the first one.
    with srv.client() as other:
        with pytest.raises(OctopusError) as info:
            other.reset(seed=1)
        assert info.value.code == "unauthorized"


def test_the_token_never_appears_in_the_log(start_server):
    srv = start_server("--token", "t0ken-for-tests", "--log-level", "debug")
    with srv.client() as c:
        c.hello(token="t0ken-for-tests")
        c.make("food")
    srv.stop()
    log = srv.log()
    assert "hello" in log and "make" in log, "the debug log records the requests"
    assert "t0ken-for-tests" not in log
