#!/usr/bin/env bash
# The robot's and the workstations' deployment folders for docker-compose, with
# their certificates (`wander certs`) and passwords. Run it where the lab keeps
# its CA (a lab laptop with wander installed), then copy each folder to its host:
#
#   deploy/make-config.sh --robot-host 10.0.0.2 --control lab1 --telemetry viewer
#
#   OUT/robot/         -> the robot PC's deploy/robot (ROBOT_CONFIG_DIR): router.toml,
#                         services.toml, users.txt, certs/{ca.pem,robot.pem,robot.key}
#   OUT/lab-<name>/    -> that workstation's deploy/lab (LAB_CONFIG_DIR): lab.toml (for the
#                         lab containers), laptop.toml (for wander on the laptop itself),
#                         certs/{ca.pem,<name>.pem,<name>.key}
#   OUT/ca/            -> the lab CA's key: keep it off the robot and the workstations
#
# OUT is deploy/ by default. --tls-port (7447) is where the lab reaches the router;
# --loopback-port (7448) is where the robot's own services do (the robot's loopback).
set -euo pipefail

out="$(cd "$(dirname "$0")" && pwd)"
robot_host="" tls_port=7447 loopback_port=7448 robot_id="wander1"
control=() telemetry=()
wander="${WANDER_BIN:-wander}"
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="$2"; shift 2 ;;
    --robot-host) robot_host="$2"; shift 2 ;;
    --control) control+=("$2"); shift 2 ;;
    --telemetry) telemetry+=("$2"); shift 2 ;;
    --tls-port) tls_port="$2"; shift 2 ;;
    --loopback-port) loopback_port="$2"; shift 2 ;;
    --robot-id) robot_id="$2"; shift 2 ;;
    *) echo "make-config.sh: unknown argument $1 (see the comment at the top)" >&2; exit 2 ;;
  esac
done
[ -n "$robot_host" ] || { echo "make-config.sh: --robot-host HOST (the robot PC's address on the lab network) is required" >&2; exit 2; }
[ ${#control[@]} -gt 0 ] || { echo "make-config.sh: name at least one --control workstation" >&2; exit 2; }
command -v "$wander" >/dev/null || { echo "make-config.sh: wander is not installed here (make .venv/.installed; source .venv/bin/activate)" >&2; exit 2; }

password() { od -An -N12 -tx1 /dev/urandom | tr -d ' \n'; }
toml_list() { local IFS=,; local q=(); for x in "$@"; do q+=("\"$x\""); done; echo "[${q[*]}]"; }

ca="$out/ca" robot="$out/robot"
mkdir -p "$ca" "$robot/certs"
args=()
for w in "${control[@]}" "${telemetry[@]}"; do args+=(--workstation "$w"); done
"$wander" certs --out "$ca" --robot-host "$robot_host" "${args[@]}" > /dev/null

cp "$ca/ca.pem" "$ca/robot.pem" "$ca/robot.key" "$robot/certs/"
robot_pw="$(password)"
umask 077
{
  echo "robot:$robot_pw"
  for w in "${control[@]}" "${telemetry[@]}"; do
    pw="$(password)"; echo "$w:$pw"; echo "$pw" > "$ca/$w.password"
  done
} > "$robot/users.txt"

cat > "$robot/router.toml" <<TOML
# The robot's router (docs/deployment.md, "Security on the robot-lab link"): TLS for the lab,
# loopback for the robot's own services, users and access control, default deny.
# In the container this folder is /etc/wander.
robot_id = "$robot_id"
[zenoh]
mode = "router"
listen = ["tcp/127.0.0.1:$loopback_port", "tls/0.0.0.0:$tls_port"]
tls = { root_ca = "/etc/wander/certs/ca.pem", cert = "/etc/wander/certs/robot.pem", key = "/etc/wander/certs/robot.key", mtls = true }
[zenoh.security]
enabled = true
robot = ["robot"]     # the robot's own services' identity (services.toml); no interface is a role
control = $(toml_list "${control[@]}")
telemetry = $(toml_list "${telemetry[@]}")
users_file = "/etc/wander/users.txt"
TOML

cat > "$robot/services.toml" <<TOML
# The robot's own services (sensor bridge, controller, base bridge): clients of the
# router's loopback listener, as the robot's identity.
robot_id = "$robot_id"
[zenoh]
mode = "client"
connect = ["tcp/127.0.0.1:$loopback_port"]
user = "robot"
password = "$robot_pw"
TOML

for w in "${control[@]}" "${telemetry[@]}"; do
  lab="$out/lab-$w"
  mkdir -p "$lab/certs"
  cp "$ca/ca.pem" "$ca/$w.pem" "$ca/$w.key" "$lab/certs/"
  for flavour in lab laptop; do
    if [ "$flavour" = lab ]; then dir=/etc/wander/certs; else dir="$(cd "$lab/certs" && pwd)"; fi
    cat > "$lab/$flavour.toml" <<TOML
# Workstation $w: a client of the robot's router over TLS, with its certificate and password.
# $( [ "$flavour" = lab ] && echo "For the lab containers (this folder is /etc/wander in them)." || echo "For wander on this laptop: wander status --config $lab/laptop.toml" )
robot_id = "$robot_id"
[zenoh]
mode = "client"
connect = ["tls/$robot_host:$tls_port"]
user = "$w"
password = "$(cat "$ca/$w.password")"
tls = { root_ca = "$dir/ca.pem", cert = "$dir/$w.pem", key = "$dir/$w.key", mtls = true }
TOML
  done
done
# What is handed out holds no CA key (wander certs keeps it in the CA's folder or beside it).
rm -f "$ca"/*.srl
ca_key="$(find "$ca" "$ca-ca-private" -name ca.key 2>/dev/null | head -1 || true)"
echo "robot:        $robot   (to the robot PC's deploy/robot)"
for w in "${control[@]}" "${telemetry[@]}"; do echo "workstation:  $out/lab-$w   (to $w's deploy/lab)"; done
echo "CA key:       ${ca_key:-$ca/ca.key}   (keep it off the robot and the workstations)"
