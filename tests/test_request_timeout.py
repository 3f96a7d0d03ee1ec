"""A query nobody answers in time is "unreachable", with the time really
waited; zenoh delivers its deadline as an error reply ("Timeout"), which
must not read as a service's refusal."""

from __future__ import annotations

import time

import pytest

from wander.bus.errors import RequestRejected
from wander.bus.messages import SafetyState
from wander.bus.session import Unreachable, listening_endpoints, open_session, request
from wander.config import ZenohConfig


@pytest.fixture
def silent_service():
    # A router on a port the system chooses (one picked "free" first could be taken before the bind).
    service = open_session(ZenohConfig(mode="router", listen=["tcp/127.0.0.1:0"], multicast_scouting=False))
    (endpoint,) = listening_endpoints(service)
    queries = []
    queryable = service.declare_queryable("test/silent", queries.append)  # held, never answered
    client = open_session(ZenohConfig(mode="client", connect=[endpoint]))
    yield client
    client.close()
    queryable.undeclare()
    service.close()


def test_a_query_past_its_deadline_is_unreachable_with_the_time_waited(silent_service):
    t0 = time.monotonic()
    with pytest.raises(Unreachable, match=r"no reply on test/silent after \d+\.\d\d s") as err:
        request(silent_service, "test/silent", None, SafetyState, timeout_s=0.5)
    assert time.monotonic() - t0 >= 0.5
    assert not isinstance(err.value, RequestRejected)
