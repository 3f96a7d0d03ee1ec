"""Who may do what on the robot's bus: the written policy and the robot
router's access control (Zenoh ACL) generated from it, default deny.

Roles come from identities only: no interface, address or port grants one.
An identity is a username (its password in the router's users file) and,
on a TLS link, the certificate's common name as well; a link over plain
TCP (the robot's loopback listener) has no certificate, so there the
username alone names it. A viewer's password on loopback is a viewer.

Three roles:
- ``robot``: the robot's own services, with the robot identity's
  credentials (``zenoh.security.robot``): everything. They are the only
  writers of the force samples, the velocity commands, the odometry, the
  parameters, the safety state and the e-stop release announcement.
- ``operator``: the lab workstation that runs the session. It may set
  parameters through the validated queryable, re-zero the sensor, engage and release the
  e-stop, run tuning sessions, profiles and the recorder, and host the
  optimizer, the recorder, the browser console and the Foxglove live bridge
  (``wander up --profile lab``).
- ``viewer``: reads telemetry and may engage the e-stop, nothing else (it
  may host the browser console, whose page is then read-only, and the
  Foxglove live bridge, which reads telemetry).
- ``replay`` (``zenoh.security.replay``): ``wander replay`` on the robot's
  router, publishing telemetry under a replay robot id only
  (``wander/replay.../``), never under a live robot's.

And one link without an identity, where the robot's router links to the
ROS side's router (docs/operating.md, "Wiring beside the ROS side's router"; that
router offers no credentials): it may publish the base's odometry and the
ROS graph and receive the base's commands, nothing of ``wander/**``. Zenoh
cannot tell that link from another plain (loopback) one, so every plain
link gets this too; none of it moves the base.

The table (``POLICY``) is the one definition: docs/reference.md's access table and the
router's allow-lists are both generated from it. Every allow rule names
exact keys (a family only by its concrete members), so a wildcard query (a
family's ``*``, or one over the e-stop's keys) is included in no rule and is refused by the router (Zenoh
allows a message only when an allow rule's key expression includes the
message's); the queryable handlers refuse wildcards a second time
(``Service.serve``).
"""

from __future__ import annotations

from dataclasses import dataclass

from wander.bus.contract import (KEY_TABLE, PUBLISH, READ, ROS2_LIVELINESS_PREFIX, SERVE, TOKEN, KeySpec, Keys)
from wander.config import SecurityConfig, ZenohConfig

ROLES = ("robot", "operator", "viewer", "replay")
LAB_ROLES = ("operator", "viewer")
# Services the operator's workstation may host (the lab profile; the browser
# console, ``wander run console``, and the Foxglove live bridge, ``wander run
# foxglove``, are among them).
LAB_SERVICES = ("optimizer", "recorder", "console", "foxglove")
# Of those, what a viewer identity may host: the browser console with its
# read-only page, and the Foxglove bridge (it reads telemetry; a parameter
# change goes through the controller's validated queryable, which the router allows the operator alone);
# each seen alive and counted like any service.
VIEWER_SERVICES = ("console", "foxglove")

@dataclass(frozen=True)
class Grant:
    """One key (or one member of a family) and what each lab role may do."""

    spec: KeySpec
    member: str | None  # a family's service, e.g. the optimizer's diagnostics
    operator: frozenset[str]
    viewer: frozenset[str]

    @property
    def suffix(self) -> str:
        return self.spec.suffix.format(service=self.member) if self.member else self.spec.suffix

    def of(self, role: str) -> frozenset[str]:
        return getattr(self, role)


def _grants_for(spec: KeySpec) -> list[Grant]:
    """A channel's lab grants, as the contract states them (wander.bus.contract);
    a family's per member, by which services each lab role may host."""
    f = frozenset
    if spec.kind == "pub" and "{service}" in spec.suffix:  # diagnostics: the lab-hosted services publish their own
        return ([Grant(spec, s, f({PUBLISH, READ}), f({PUBLISH, READ} if s in VIEWER_SERVICES else {READ}))
                 for s in LAB_SERVICES] + [Grant(spec, "*", f({READ}), f({READ}))])
    if spec.kind == "pub":
        return [Grant(spec, None, spec.operator, spec.viewer_grants)]
    if spec.kind == "query":  # the operator answers the queries of the services the lab may host
        hosted = f({SERVE}) if spec.owner in LAB_SERVICES and spec.operator else f()
        return [Grant(spec, None, spec.operator | hosted, spec.viewer_grants)]
    if spec.kind == "liveliness":
        return ([Grant(spec, s, f({TOKEN, READ}), f({TOKEN, READ} if s in VIEWER_SERVICES else {READ}))
                 for s in LAB_SERVICES]
                + [Grant(spec, "*", f({READ}), f({READ}))])
    raise ValueError(f"no policy for key kind {spec.kind!r}")


POLICY: tuple[Grant, ...] = tuple(g for spec in KEY_TABLE for g in _grants_for(spec))


def markdown_table() -> str:
    """docs/reference.md's access table: every key against every role."""
    def cell(g: Grant, role: str) -> str:
        if role == "robot":
            return "all"
        acts = g.of(role)
        # a query is read by asking it, a liveliness token by watching it
        label = {READ: {"query": "ask", "liveliness": "watch"}.get(g.spec.kind, READ)}
        return ", ".join(label.get(a, a) for a in (PUBLISH, READ, SERVE, TOKEN) if a in acts) or "-"

    rows = ["| key (under `wander/<robot_id>/`) | kind | robot | operator | viewer |", "|---|---|---|---|---|"]
    for g in POLICY:
        rows.append(f"| `{g.suffix}` | {g.spec.kind} | {cell(g, 'robot')} | {cell(g, 'operator')} "
                    f"| {cell(g, 'viewer')} |")
    return "\n".join(rows)


def identity_table() -> str:
    """docs/reference.md's table of what each identity may do from where: the same
    grants wherever an identity connects from (no place grants a role)."""
    def summary(role: str) -> str:
        acts: dict[str, list[str]] = {}
        for g in POLICY:
            for a in g.of(role):
                verb = {READ: {"query": "ask", "liveliness": "watch"}.get(g.spec.kind, "read")}.get(a, a)
                acts.setdefault(verb, []).append(f"`{g.suffix}`")
        reads = acts.pop("read", [])
        parts = [f"read {len(reads)} telemetry keys"] if reads else []
        for verb in ("publish", "ask", "serve", "token"):
            if acts.get(verb):
                parts.append(f"{verb} {', '.join(acts[verb])}")
        return "; ".join(parts)

    from wander.bus.contract import REPLAYED

    replay = ("publish and read " + ", ".join(f"`{getattr(Keys, n).suffix}`" for n in REPLAYED)
              + " under a replay id (`wander/replay.../`) only; watch `"
              + next(s.suffix.format(service="*") for s in KEY_TABLE if s.kind == "liveliness") + "`")
    rows = [
        "| identity (config) | from the lab: TLS, its certificate and its password | on the robot PC: loopback TCP, "
        "its password | certificate and password of different identities |",
        "|---|---|---|---|",
        "| robot (`zenoh.security.robot`) | everything | everything | nothing |",
        f"| operator (`zenoh.security.control`) | {summary('operator')} | the same | nothing |",
        f"| viewer (`zenoh.security.telemetry`) | {summary('viewer')} | the same | nothing |",
        f"| replay (`zenoh.security.replay`) | {replay} | the same | nothing |",
        "| none: the ROS side's router (`zenoh.security.ros_side_keys`, `ros_side_commands`), and so any "
        "loopback link beside its role | nothing | publish the base's odometry and ROS graph tokens, receive the "
        "base's commands; never publish a command, nothing under `wander/` | - |",
        "| none, or a wrong password | no link | no link | - |",
    ]
    return "\n".join(rows)


# ---- the router's ACL --------------------------------------------------------------------------------------

# Per action, the Zenoh message kinds and flows (as the router sees them) it needs.
_ACL_MESSAGES: dict[tuple[str, str], dict[str, list[str]]] = {
    # (key kind, action): {flow: [messages]}
    ("pub", PUBLISH): {"ingress": ["put"]},
    ("pub", READ): {"egress": ["put"]},
    ("query", READ): {"ingress": ["query"], "egress": ["reply"]},
    ("query", SERVE): {"ingress": ["declare_queryable", "reply"], "egress": ["query"]},
    ("liveliness", TOKEN): {"ingress": ["liveliness_token"]},
    ("liveliness", READ): {"ingress": ["declare_liveliness_subscriber", "liveliness_query"],
                           "egress": ["liveliness_token", "reply"]},
}

LAB_LINK_PROTOCOLS = ["tls", "quic"]


def _role_rules(role: str, keys: Keys) -> list[dict]:
    by_flow_msg: dict[tuple[str, str], list[str]] = {}
    for g in POLICY:
        for action in g.of(role):
            for flow, messages in _ACL_MESSAGES[(g.spec.kind, action)].items():
                for m in messages:
                    by_flow_msg.setdefault((flow, m), []).append(f"{keys.prefix}/{g.suffix}")
    # Declarations of subscribers may name any of the robot's keys: which
    # samples reach the link is decided per sample by the egress "put" rules,
    # so a recorder's "**" subscription gets exactly what the role may read.
    # Declarations the router forwards (who subscribes, who answers) name keys
    # that docs/reference.md lists anyway, and the link's own publishers and queriers need them.
    by_flow_msg[("ingress", "declare_subscriber")] = [keys.everything]
    by_flow_msg[("egress", "declare_subscriber")] = [keys.everything]
    by_flow_msg[("egress", "declare_queryable")] = [keys.everything]
    rules = []
    for (flow, message), exprs in sorted(by_flow_msg.items()):
        rules.append({"id": f"{role}_{flow}_{message}", "messages": [message], "flows": [flow],
                      "permission": "allow", "key_exprs": sorted(set(exprs))})
    return rules


ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
                "declare_liveliness_subscriber", "liveliness_query"]


# Link protocols that carry no certificate: there a username alone names an
# identity. A TLS link (with mutual TLS) must show both.
PLAIN_LINK_PROTOCOLS = ["tcp", "unixsock-stream"]


def _identity_subjects(role: str, names: list[str], sec: SecurityConfig, tls: bool) -> list[dict]:
    """The subjects of one role's identities, wherever they connect from.
    With mutual TLS a TLS link is the identity only when its certificate's
    common name and its username both name it: a viewer's certificate with an
    operator's password matches no subject and may do nothing (Zenoh ANDs a
    subject's attributes). A plain link (loopback TCP) is the identity its
    username names. No subject names an interface or an address."""
    out = []
    for i, name in enumerate(names):
        if tls:
            s: dict = {"id": f"{role}_{i}_tls", "cert_common_names": [name]}
            if sec.users_file:
                s["usernames"] = [name]
            out.append(s)
        if sec.users_file:
            s = {"id": f"{role}_{i}_user", "usernames": [name]}
            if tls:  # on a TLS link the certificate must agree: that subject above
                s["link_protocols"] = list(PLAIN_LINK_PROTOCOLS)
            out.append(s)
        if not (tls or sec.users_file):
            raise ValueError(f"identity {name!r}: the router has neither TLS nor a users file to check it by")
    return out


# Every robot id's liveliness tokens: what a replay watches before and while it publishes.
EVERY_ROBOTS_TOKENS = next(f"wander/*/{s.suffix.format(service='*')}" for s in KEY_TABLE if s.kind == "liveliness")


def replay_rules(role: str = "replay") -> list[dict]:
    """What a replay identity may do: publish telemetry and read it under a
    replay robot id (``wander/replay$*/...``: "replay" and "replay-NAME"),
    watch who is alive there and under every id (it stops when a robot
    appears under its target), and nothing under a live robot's prefix."""
    from wander.bus.contract import REPLAY_KEYS

    return [
        {"id": f"{role}_ingress_put", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": list(REPLAY_KEYS)},
        {"id": f"{role}_egress_put", "messages": ["put"], "flows": ["egress"], "permission": "allow",
         "key_exprs": list(REPLAY_KEYS)},
        {"id": f"{role}_declare_subscriber", "messages": ["declare_subscriber"], "flows": ["ingress", "egress"],
         "permission": "allow", "key_exprs": list(REPLAY_KEYS)},
        {"id": f"{role}_liveliness", "messages": ["declare_liveliness_subscriber", "liveliness_query"],
         "flows": ["ingress"], "permission": "allow", "key_exprs": [EVERY_ROBOTS_TOKENS]},
        {"id": f"{role}_liveliness_out", "messages": ["liveliness_token", "reply"], "flows": ["egress"],
         "permission": "allow", "key_exprs": [EVERY_ROBOTS_TOKENS]},
    ]


def ros_side_rules(inbound: list[str], commands: list[str]) -> list[dict]:
    """A link without credentials (the ROS side's router's). Zenoh matches
    every plain link to this subject, a lab identity's on loopback too, so it
    grants nothing that moves the base: such a link may publish the base's
    odometry and ROS graph tokens and subscribe to the commands, and receive
    what our services send on them; it never publishes a command."""
    everything = sorted(set(inbound) | set(commands))
    return [
        {"id": "ros_side_out", "messages": ALL_MESSAGES, "flows": ["egress"], "permission": "allow",
         "key_exprs": everything},
        {"id": "ros_side_in", "messages": ["put", "delete", "reply", "liveliness_token",
                                           "declare_liveliness_subscriber", "liveliness_query"],
         "flows": ["ingress"], "permission": "allow", "key_exprs": sorted(set(inbound))},
        {"id": "ros_side_subscribe", "messages": ["declare_subscriber"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": everything},
    ]


def access_control(sec: SecurityConfig, keys: Keys, tls: bool = True) -> dict:
    """The router's ``access_control`` section, default deny."""
    # "**" matches no verbatim chunk ("@..."): Zenoh's admin space and the ROS
    # 2 graph's tokens are named.
    rules = [{"id": "robot_all", "messages": ALL_MESSAGES, "flows": ["ingress", "egress"], "permission": "allow",
              "key_exprs": ["**", "@/**", f"{ROS2_LIVELINESS_PREFIX}/**"]}]
    subjects, policies = [], []
    if not sec.robot:
        raise ValueError("zenoh.security.robot: name the robot services' identity (their username and, "
                         "with TLS, their certificate's common name)")
    robot = _identity_subjects("robot", list(sec.robot), sec, tls)
    subjects.extend(robot)
    policies.append({"id": "robot", "rules": ["robot_all"], "subjects": [r["id"] for r in robot]})
    for role, names in (("operator", sec.control), ("viewer", sec.telemetry), ("replay", sec.replay)):
        if not names:
            continue
        role_rules = replay_rules() if role == "replay" else _role_rules(role, keys)
        rules.extend(role_rules)
        found = _identity_subjects(role, names, sec, tls)
        subjects.extend(found)
        policies.append({"id": role, "rules": [r["id"] for r in role_rules], "subjects": [s["id"] for s in found]})
    if sec.ros_side_keys or sec.ros_side_commands:
        ros = ros_side_rules(sec.ros_side_keys, sec.ros_side_commands)
        rules.extend(ros)
        subjects.append({"id": "ros_side", "link_protocols": list(PLAIN_LINK_PROTOCOLS)})
        policies.append({"id": "ros_side", "rules": [r["id"] for r in ros], "subjects": ["ros_side"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def rate_limits(keys: Keys) -> list[dict]:
    """The router's ``downsampling`` section for lab links."""
    queries = [{"key_expr": f"{keys.prefix}/{g.suffix}", "freq": g.spec.lab_rate_hz}
               for g in POLICY if g.spec.kind == "query"]
    published = [{"key_expr": f"{keys.prefix}/{g.suffix}", "freq": g.spec.lab_rate_hz}
                 for g in POLICY if g.spec.kind == "pub" and PUBLISH in g.operator | g.viewer]
    return [
        {"id": "lab_puts", "link_protocols": LAB_LINK_PROTOCOLS, "flows": ["ingress"], "messages": ["put", "delete"],
         "rules": published},
        {"id": "lab_queries", "link_protocols": LAB_LINK_PROTOCOLS, "flows": ["ingress"], "messages": ["query"],
         "rules": queries},
    ]


def size_limits(keys: Keys) -> list[dict]:
    """The router's ``low_pass_filter`` section: each key's payload bound
    (``KeySpec.max_bytes``), for every link, so an oversized message is
    dropped at the router before any service reads it."""
    by_bound: dict[int, list[str]] = {}
    for g in POLICY:
        by_bound.setdefault(g.spec.max_bytes, []).append(f"{keys.prefix}/{g.suffix}")
    return [{"id": f"max_{n}", "link_protocols": LAB_LINK_PROTOCOLS, "flows": ["ingress"],
             "messages": ["put", "delete", "query", "reply"], "key_exprs": sorted(set(exprs)), "size_limit": n}
            for n, exprs in sorted(by_bound.items())]


# ---- the robot's router, secure by default ------------------------------------------------------------------

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
SECURE_PROTOCOLS = ("tls", "quic")


def loopback_endpoint(listen: list[str]) -> str | None:
    """The router's listener for the robot's own services (tcp on loopback)."""
    for e in listen:
        proto, _, rest = e.partition("/")
        if proto == "tcp" and rest.rsplit(":", 1)[0] in LOOPBACK_HOSTS:
            return e
    return None


def robot_router_problems(z: ZenohConfig) -> list[str]:
    """What is missing for the robot's router to be safe on a lab network
    (empty: nothing). ``wander up --profile robot`` refuses to start with any."""
    import os

    problems = []

    def need_file(what: str, path: str | None) -> None:
        if not path:
            problems.append(f"{what} is not set")
        elif not os.path.isfile(path):
            problems.append(f"{what} = {path!r}: no such file")

    if z.tls is None:
        problems.append("zenoh.tls is not set (root_ca, cert, key: the lab reaches the robot over mutual TLS)")
    else:
        need_file("zenoh.tls.root_ca", z.tls.root_ca)
        need_file("zenoh.tls.cert", z.tls.cert)
        need_file("zenoh.tls.key", z.tls.key)
        if not z.tls.mtls:
            problems.append("zenoh.tls.mtls is false (each workstation must show its certificate)")
    sec = z.security
    if not sec.enabled:
        problems.append("zenoh.security.enabled is false (no access control)")
    need_file("zenoh.security.users_file", sec.users_file)
    if not sec.robot:
        problems.append("zenoh.security.robot is empty (the robot services' username)")
    elif z.user not in sec.robot or not z.password:
        problems.append("zenoh.user / zenoh.password: the robot services' own credentials (a user in "
                        "zenoh.security.robot) are not set")
    if not (sec.control or sec.telemetry):
        problems.append("zenoh.security.control and .telemetry are both empty (no workstation could connect)")
    if loopback_endpoint(z.listen) is None:
        problems.append("zenoh.listen has no tcp/127.0.0.1:PORT endpoint for the robot's own services")
    for e in z.listen:
        if e != loopback_endpoint([e]) and e.partition("/")[0] not in SECURE_PROTOCOLS:
            problems.append(f"zenoh.listen {e!r} is reachable from the network without TLS (use tls/...)")
    return problems
