"""The robot router's access control (Zenoh ACL), default deny.

Three kinds of peers:
- the robot's own services, on a trusted interface (loopback): everything;
- ``telemetry`` identities: subscribe to and query telemetry, engage the e-stop;
- ``control`` identities (an authorized workstation): also set admittance
  parameters, tare, release the e-stop, and run tuning sessions, profiles and
  recordings.
Identities are certificate common names (mutual TLS) and usernames.
"""

from __future__ import annotations

from wander.config import SecurityConfig
from wander.bus.keys import Keys

# Queryables that change the robot or the study: the control identities only.
CONTROL_QUERIES = ("params_set", "tare", "estop_release", "session_start", "session_apply", "session_answer",
                   "session_undo", "session_finish", "profiles_apply", "record_start", "record_stop", "record_mark")
READ_MESSAGES = ["declare_subscriber", "put", "query", "reply", "liveliness_token", "declare_liveliness_subscriber",
                 "liveliness_query"]
ALL_MESSAGES = READ_MESSAGES + ["delete", "declare_queryable"]


def _subjects(sid: str, names: list[str]) -> list[dict]:
    # A subject matches a link only if every attribute it lists matches, so
    # certificate names and usernames are separate subjects.
    return [{"id": f"{sid}_cert", "cert_common_names": names}, {"id": f"{sid}_user", "usernames": names}]


def access_control(sec: SecurityConfig, keys: Keys) -> dict:
    everything = f"{keys.prefix}/**"
    control_keys = [getattr(keys, q) for q in CONTROL_QUERIES]
    rules = [
        {"id": "robot_all", "messages": ALL_MESSAGES, "flows": ["ingress", "egress"], "permission": "allow",
         "key_exprs": [everything, "@/**"]},
        # everything but the control queries: replies and samples both ways; queries in
        {"id": "telemetry", "messages": READ_MESSAGES, "flows": ["ingress", "egress"], "permission": "allow",
         "key_exprs": [everything]},
        {"id": "no_control", "messages": ["query"], "flows": ["ingress"], "permission": "deny",
         "key_exprs": control_keys},
        {"id": "control", "messages": ["query", "reply"], "flows": ["ingress", "egress"], "permission": "allow",
         "key_exprs": control_keys},
    ]
    subjects, policies = [], []

    def add(sid: str, found: list[dict], rule_ids: list[str]) -> None:
        subjects.extend(found)
        policies.append({"rules": rule_ids, "subjects": [f["id"] for f in found]})

    robot = ([{"id": "robot_if", "interfaces": sec.trusted_interfaces}] if sec.trusted_interfaces else [])
    robot += _subjects("robot", sec.robot) if sec.robot else []
    if robot:
        add("robot", robot, ["robot_all"])
    if sec.telemetry:
        add("telemetry", _subjects("telemetry", sec.telemetry), ["telemetry", "no_control"])
    if sec.control:
        add("control", _subjects("control", sec.control), ["telemetry", "control"])
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}
