"""A query nobody answers in time is "unreachable", with the time really
waited; zenoh delivers its deadline as an error reply ("Timeout"), which
must not read as a service's refusal."""

from __future__ import annotations

import time

import pytest

from wander.bus.errors import RequestRejected
from wander.bus.messages import SafetyState
from wander.bus.session import Unreachable, open_session, request
from wander.config import ZenohConfig
from wander.processes import free_port


@pytest.fixture
def silent_service():
    port = free_port()
    service = open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"]))
    queries = []
    queryable = service.declare_queryable("test/silent", queries.append)  # held, never answered
    client = open_session(ZenohConfig(mode="client", connect=[f"tcp/127.0.0.1:{port}"]))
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
