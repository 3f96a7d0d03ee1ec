"""The bus contract (wander.bus.contract): each channel's message models, QoS,
bound and grants are stated once, and what reads them (the router's ACL,
the schemas, the publishers) takes them from there."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from wander.bus import messages as m
from wander.bus.inputs import Counters
from wander.bus.contract import KEY_TABLE, Keys
from wander.bus.runtime import Publisher
from wander.bus.schemas import model_for_key
from wander.bus.session import QOS, open_session
from wander.config import ZenohConfig

ROOT = Path(__file__).resolve().parents[1]
K = Keys("contract-test")


def test_every_channel_names_its_models_and_a_known_qos():
    for spec in KEY_TABLE:
        if spec.kind == "pub":
            assert issubclass(spec.model, m.Message) and spec.qos in QOS, spec.name
        elif spec.kind == "query":
            assert issubclass(spec.model, m.Message), spec.name
            assert spec.request is None or issubclass(spec.request, m.Message), spec.name
        else:
            assert spec.model is None and spec.request is None, spec.name


def test_the_schemas_take_each_published_model_from_the_contract():
    for spec in KEY_TABLE:
        if spec.kind == "pub":
            assert model_for_key(f"{K.prefix}/{spec.suffix.format(service='x')}", K.prefix) is spec.model


def test_neither_the_acl_nor_the_schemas_name_a_channel():
    """Their rules come from the contract's fields, never from a key's name."""
    for module in ("security.py", "schemas.py"):
        tree = ast.parse((ROOT / "src" / "wander" / "bus" / module).read_text())
        doc_strings = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)
                       and isinstance(n.value, ast.Constant)}
        literals = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
                    and id(n) not in doc_strings}
        attributes = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        named = {lit for lit in literals for s in KEY_TABLE if _names(lit, s)}
        assert not named, (module, named)
        assert not attributes & {s.name for s in KEY_TABLE}, (module, attributes & {s.name for s in KEY_TABLE})


def _names(literal: str, spec) -> bool:
    """Whether a string names a channel: its attribute name, or its key's
    segments (a family's fixed ones) in a row."""
    if literal == spec.name:
        return True
    fixed = [p for p in spec.suffix.split("/") if "{" not in p]
    for path in re.findall(r"[\w{}*$.-]+(?:/[\w{}*$.-]+)*", literal):  # a key quoted in prose counts too
        parts = path.split("/")
        if any(parts[i:i + len(fixed)] == fixed for i in range(len(parts) - len(fixed) + 1)):
            return True
    return False


class _Owner:
    """What a Publisher takes from its service: a session, the keys, the counters."""

    def __init__(self, session):
        self.session, self.keys, self.counters = session, K, Counters()


@pytest.fixture
def owner():
    session = open_session(ZenohConfig(mode="peer", listen=[], connect=[], multicast_scouting=False))
    yield _Owner(session)
    session.close()


def test_a_publisher_sends_only_its_channels_message(owner):
    pub = Publisher(owner, K.odom, "odom")
    pub.put(m.Odometry(stamp=1.7e9, seq=1, x=0, y=0, yaw=0, vx=0, vy=0, wz=0))
    with pytest.raises(TypeError, match="carries Odometry, not Wrench"):
        pub.put(m.Wrench(stamp=1.7e9, seq=1, force=m.Vector3(), torque=m.Vector3()))
    assert owner.counters.snapshot()["published"] == {"odom": 1}


def test_a_foreign_key_needs_its_qos_named(owner):
    with pytest.raises(ValueError, match="not a channel of the contract"):
        Publisher(owner, "rt/cmd_vel", "twist")
    Publisher(owner, "rt/cmd_vel", "twist", QOS["control"]).put_bytes(b"\x00\x01")
