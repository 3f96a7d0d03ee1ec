"""The written access policy (src/wander/bus/security.py): what each role may do,
the tables of it in docs/reference.md, and the router configuration generated
from it."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from wander.bus.contract import KEY_TABLE, Keys
from wander.bus.security import (POLICY, PUBLISH, READ, SERVE, TOKEN, access_control, identity_table, markdown_table,
                                 rate_limits, robot_router_problems, size_limits)
from wander.config import SecurityConfig, ZenohConfig

ROOT = Path(__file__).resolve().parents[1]
KEYS = Keys("wander1")
ROBOT_ONLY_WRITES = ("wrench", "cmd_vel", "odom", "params", "safety", "fault", "estop_released")


def grants(role: str, action: str) -> set[str]:
    return {g.suffix for g in POLICY if action in g.of(role)}


def test_the_docs_access_table_is_the_policy():
    reference = (ROOT / "docs" / "reference.md").read_text()
    assert markdown_table() in reference, "regenerate the access table: .venv/bin/python tests/test_docs.py --write"
    assert identity_table() in reference, "regenerate the identity table: .venv/bin/python tests/test_docs.py --write"


def test_every_key_has_a_row_and_only_the_robot_writes_the_loop():
    assert {g.spec.name for g in POLICY} == {s.name for s in KEY_TABLE}
    for role in ("operator", "viewer"):
        written = grants(role, PUBLISH)
        for name in ROBOT_ONLY_WRITES:
            assert getattr(Keys, name).suffix not in written, (role, name)
    # a viewer publishes the e-stop and, hosting the browser console (its read-only page) or the Foxglove
    # bridge, their own diagnostics
    assert grants("viewer", PUBLISH) == {"estop", "diag/console", "diag/foxglove"}
    assert grants("operator", PUBLISH) == {"estop", "optimizer/session/state", "diag/optimizer", "diag/recorder",
                                           "diag/console", "diag/foxglove"}
    assert grants("viewer", SERVE) == set()
    assert grants("viewer", TOKEN) == {"alive/console", "alive/foxglove"}
    assert grants("operator", TOKEN) == {"alive/optimizer", "alive/recorder", "alive/console", "alive/foxglove"}
    # the viewer asks only queries that read; the release and the parameters are the operator's
    asked = {g.spec.name for g in POLICY if g.spec.kind == "query" and READ in g.viewer}
    assert asked == {"params_get", "safety_get", "base_state_get", "session_status", "session_surrogate",
                     "record_status"}
    assert {"estop_release", "params_set", "tare"} <= {g.spec.name for g in POLICY if READ in g.operator}


def _acl(**sec) -> dict:
    base = dict(enabled=True, control=["lab1"], telemetry=["viewer"], robot=["robot"], users_file="users.txt")
    return access_control(SecurityConfig(**(base | sec)), KEYS)


def test_router_allow_lists_name_exact_keys_so_a_wildcard_matches_none():
    acl = _acl()
    assert acl["default_permission"] == "deny"
    for rule in acl["rules"]:
        if rule["id"] == "robot_all":
            continue
        assert rule["permission"] == "allow"
        for expr in rule["key_exprs"]:
            wild = "*" in expr
            # only reading families (diag/*, alive/*) and declarations (samples are filtered per key)
            assert not wild or expr.endswith(("/diag/*", "/alive/*")) or expr == KEYS.everything, (rule, expr)
            if "query" in rule["messages"] and rule["flows"] == ["ingress"]:
                assert not wild, rule
    puts = {e for r in acl["rules"] if r["id"] == "viewer_ingress_put" for e in r["key_exprs"]}
    assert puts == {KEYS.estop, KEYS.diagnostics("console"), KEYS.diagnostics("foxglove")}


def test_an_identity_is_its_certificate_and_its_username_together():
    acl = _acl()
    by_id = {s["id"]: s for s in acl["subjects"]}
    viewer = [by_id[i] for p in acl["policies"] if p["id"] == "viewer" for i in p["subjects"]]
    # on TLS both; on a plain link (loopback tcp), which has no certificate, the username
    assert viewer == [{"id": "viewer_0_tls", "cert_common_names": ["viewer"], "usernames": ["viewer"]},
                      {"id": "viewer_0_user", "usernames": ["viewer"], "link_protocols": ["tcp", "unixsock-stream"]}]
    robot = [by_id[i] for p in acl["policies"] if p["id"] == "robot" for i in p["subjects"]]
    assert [s["id"] for s in robot] == ["robot_0_tls", "robot_0_user"]
    with pytest.raises(ValueError):
        _acl(robot=[])


def test_no_subject_names_an_interface_or_an_address():
    """Issue 32: a role comes from an identity only. The one subject without a
    username, the ROS side's link, may carry only the ROS keys it is given."""
    acl = _acl(replay=["replayer"], ros_side_keys=["0/robot/odom/**", "@ros2_lv/0/**"],
               ros_side_commands=["0/robot/cmd_vel/**"])
    for subject in acl["subjects"]:
        assert "interfaces" not in subject, subject
        assert "usernames" in subject or "cert_common_names" in subject or subject["id"] == "ros_side", subject
    rules = {r["id"]: r for r in acl["rules"]}
    ros = [rules[r] for p in acl["policies"] if p["id"] == "ros_side" for r in p["rules"]]
    assert {e for r in ros for e in r["key_exprs"]} == {"0/robot/odom/**", "@ros2_lv/0/**", "0/robot/cmd_vel/**"}
    # Every plain link matches that subject (it has no identity), so no command may come in on it.
    sent_in = {e for r in ros if "ingress" in r["flows"] and {"put", "delete", "query"} & set(r["messages"])
               for e in r["key_exprs"]}
    assert sent_in == {"0/robot/odom/**", "@ros2_lv/0/**"}
    replay = [rules[r] for p in acl["policies"] if p["id"] == "replay" for r in p["rules"]]
    exprs = {e for r in replay for e in r["key_exprs"]}
    assert exprs and all(e.startswith("wander/replay$*/") or e == "wander/*/alive/*" for e in exprs), exprs
    puts = {e for r in replay if "put" in r["messages"] and r["flows"] == ["ingress"] for e in r["key_exprs"]}
    assert not any(k in e for e in puts for k in ("cmd_vel", "params", "safety/state", "estop"))


def test_lab_links_are_rate_and_size_limited():
    limits = rate_limits(KEYS)
    assert all(r["link_protocols"] == ["tls", "quic"] and r["flows"] == ["ingress"] for r in limits)
    estop = [rule for r in limits for rule in r["rules"] if rule["key_expr"] == KEYS.estop]
    assert estop and estop[0]["freq"] <= 50
    queried = {rule["key_expr"] for r in limits if r["messages"] == ["query"] for rule in r["rules"]}
    assert KEYS.estop_release in queried and KEYS.params_set in queried
    sizes = {e: f["size_limit"] for f in size_limits(KEYS) for e in f["key_exprs"]}
    assert sizes[KEYS.estop] == Keys.estop.max_bytes and sizes[KEYS.session_start] == Keys.session_start.max_bytes


def _docs_robot_toml() -> dict:
    """robot.toml of docs/deployment.md, "Security on the robot-lab link"."""
    text = (ROOT / "docs" / "deployment.md").read_text()
    return tomllib.loads(re.search(r"<!-- security: robot.toml -->\n```toml\n(.*?)```", text, re.S).group(1))


def test_the_docs_robot_config_is_complete_and_each_missing_piece_is_named(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    z = _docs_robot_toml()["zenoh"]
    problems = robot_router_problems(ZenohConfig.model_validate(z))
    assert problems and all("no such file" in p for p in problems), problems  # nothing made yet
    (tmp_path / "certs").mkdir()
    for f in ("ca.pem", "robot.pem", "robot.key"):
        (tmp_path / "certs" / f).write_text("x")
    (tmp_path / "users.txt").write_text("robot:pw\n")
    assert robot_router_problems(ZenohConfig.model_validate(z)) == []
    for change, said in [({"tls": None}, "zenoh.tls is not set"),
                         ({"listen": ["tcp/0.0.0.0:7447", "tcp/127.0.0.1:7448"]}, "without TLS"),
                         ({"listen": ["tls/0.0.0.0:7447"]}, "no tcp/127.0.0.1:PORT"),
                         ({"password": None}, "own credentials"),
                         ({"security": z["security"] | {"enabled": False}}, "no access control")]:
        problems = robot_router_problems(ZenohConfig.model_validate(z | change))
        assert any(said in p for p in problems), (change, problems)
