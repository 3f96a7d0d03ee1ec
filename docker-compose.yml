# The stack, one container per service, from one image (`make image`: wander:latest,
# built offline from a wheelhouse; see docs/deployment.md, "Deploying with docker-compose").
#
# Profiles (mirrored by `wander up --profile`):
#   sim    everything on one host with the mock drivers (the browser console on
#          http://127.0.0.1:8080/); the router published on the
#          host's ROUTER_PORT (default 7447); consoles on the host:
#          wander status --mode client --connect tcp/127.0.0.1:7447
#   robot  the robot PC: the secured router (TLS for the lab, loopback for the robot's own
#          services, users and access control), the bridges and the controller, on the
#          host's network; the router's configuration and certificates are mounted from
#          ROBOT_CONFIG_DIR (default ./deploy/robot, what goes there: deploy/robot/README.md)
#   lab    the lab workstation: optimizer, recorder, the browser console and the Foxglove live
#          bridge (Foxglove connects to ws://127.0.0.1:8765 on the workstation), clients of the robot's router over
#          TLS, configured from LAB_CONFIG_DIR (default ./deploy/lab: deploy/lab/README.md);
#          consoles: `docker-compose --profile lab run --rm console wander status`
#
# Compose's own variables (none is WANDER_*: those are the stack's settings,
# docs/reference.md "Configuration"): ROUTER_PORT, ROBOT_CONFIG_DIR, LAB_CONFIG_DIR. The WANDER_* variables
# read from the host are settings themselves, so one export configures `docker-compose`
# and `wander` alike: the drivers WANDER_SENSOR_BRIDGE__DRIVER (mock | netft) and
# WANDER_BASE_BRIDGE__DRIVER (mock | ros2), the sensor's address
# WANDER_SENSOR_BRIDGE__NETFT__HOST, the walking path WANDER_SENSOR_BRIDGE__PERSON__PATH.
# In the robot and lab profiles a setting not exported comes from the mounted TOML file.
#
# The router is the project's own (`wander run router`); eclipse/zenoh instead, for the sim
# profile: docker-compose -f docker-compose.yml -f deploy/zenohd.yml --profile sim up.
# Checked statically by tests/test_deployment.py and run for real by `make compose-test`.
x-wander: &wander
  image: wander:latest
  restart: "no"

# ----- sim ---------------------------------------------------------------------------
# Clients of the router: each container's loopback is its own, and a peer listens on
# nothing but loopback unless told to, so peers in separate containers never meet.
x-sim-env: &sim-env
  WANDER_ROBOT_ID: ${WANDER_ROBOT_ID:-wander1}
  WANDER_ZENOH__MODE: client
  WANDER_ZENOH__CONNECT: '["tcp/router:7447"]'
  WANDER_LOG_LEVEL: ${WANDER_LOG_LEVEL:-info}

x-sim: &sim
  <<: *wander
  profiles: [sim]
  depends_on: [router]
  environment: *sim-env

# ----- robot -------------------------------------------------------------------------
# On the host's network: the Net F/T's UDP stream and the ROS side's router on the
# robot's loopback are reached directly, and no bridge or NAT sits in the loop.
x-robot: &robot
  <<: *wander
  profiles: [robot]
  network_mode: host
  depends_on: [robot_router]
  volumes: ["${ROBOT_CONFIG_DIR:-./deploy/robot}:/etc/wander:ro"]

# The loop's real-time tuning, as `wander up --profile robot` applies it (docs/operating.md,
# "Real-time tuning on the robot"), with its grants: SYS_NICE for SCHED_FIFO, the PM QoS
# device for the wake-up latency.
x-robot-loop: &robot-loop
  <<: *robot
  cap_add: [SYS_NICE]
  devices: ["/dev/cpu_dma_latency:/dev/cpu_dma_latency"]

x-robot-env: &robot-env
  WANDER_CONFIG: /etc/wander/services.toml   # the link to the router's loopback listener
  WANDER_REALTIME_PRIORITY: ${WANDER_REALTIME_PRIORITY:-10}
  WANDER_CPU_WAKEUP_LATENCY_US: ${WANDER_CPU_WAKEUP_LATENCY_US:-0}
  # passed on when exported, otherwise from services.toml
  WANDER_ROBOT_ID:
  WANDER_LOG_LEVEL:
  WANDER_SENSOR_BRIDGE__DRIVER:
  WANDER_SENSOR_BRIDGE__NETFT__HOST:
  WANDER_BASE_BRIDGE__DRIVER:

# ----- lab ---------------------------------------------------------------------------
x-lab: &lab
  <<: *wander
  profiles: [lab]
  environment: &lab-env
    WANDER_CONFIG: /etc/wander/lab.toml      # tls/ROBOT:7447, this workstation's certificate and user
    WANDER_ZENOH__CONNECT:                   # passed on when exported, otherwise from lab.toml
    WANDER_ROBOT_ID:
    WANDER_LOG_LEVEL:

services:
  router:
    <<: *wander
    command: ["wander", "run", "router", "--mode", "router", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["${ROUTER_PORT:-7447}:7447"]
    profiles: [sim]
    environment:
      WANDER_ROBOT_ID: ${WANDER_ROBOT_ID:-wander1}
      WANDER_LOG_LEVEL: ${WANDER_LOG_LEVEL:-info}

  base_bridge:
    <<: *sim
    command: ["wander", "run", "base_bridge"]
    environment:
      <<: *sim-env
      WANDER_BASE_BRIDGE__DRIVER: ${WANDER_BASE_BRIDGE__DRIVER:-mock}

  admittance:
    <<: *sim
    command: ["wander", "run", "admittance"]

  sensor_bridge:
    <<: *sim
    command: ["wander", "run", "sensor_bridge"]
    environment:
      <<: *sim-env
      WANDER_SENSOR_BRIDGE__DRIVER: ${WANDER_SENSOR_BRIDGE__DRIVER:-mock}
      WANDER_SENSOR_BRIDGE__NETFT__HOST: ${WANDER_SENSOR_BRIDGE__NETFT__HOST:-192.168.1.1}
      WANDER_SENSOR_BRIDGE__PERSON__PATH: ${WANDER_SENSOR_BRIDGE__PERSON__PATH:-demo}

  optimizer:
    <<: *sim
    command: ["wander", "run", "optimizer"]
    volumes: ["./wander-data:/opt/wander/wander-data"]

  recorder:
    <<: *sim
    command: ["wander", "run", "recorder"]
    volumes: ["./recordings:/opt/wander/recordings"]

  # The browser console (docs/operating.md, "The browser console"): its page on the host's 127.0.0.1:8080;
  # the operator URL with its token is in `docker-compose logs web_console`.
  web_console:
    <<: *sim
    command: ["wander", "run", "console"]
    ports: ["127.0.0.1:8080:8080"]
    environment:
      <<: *sim-env
      WANDER_CONSOLE__HOST: 0.0.0.0

  # The robot's router: the only entry point from outside. Its listeners, TLS files, users
  # and roles are in ROBOT_CONFIG_DIR/router.toml (docs/deployment.md, "Security on the robot-lab link").
  robot_router:
    <<: *robot
    command: ["wander", "run", "router", "--config", "/etc/wander/router.toml"]
    depends_on: []
    cap_add: [SYS_NICE]  # SCHED_FIFO one below the loop, as `wander up --profile robot` runs it
    environment:
      WANDER_ROBOT_ID:
      WANDER_LOG_LEVEL:
      WANDER_REALTIME_PRIORITY: ${WANDER_REALTIME_PRIORITY:-10}

  robot_base_bridge:
    <<: *robot-loop
    command: ["wander", "run", "base_bridge"]
    environment: *robot-env

  robot_admittance:
    <<: *robot-loop
    command: ["wander", "run", "admittance"]
    environment: *robot-env

  robot_sensor_bridge:
    <<: *robot-loop
    command: ["wander", "run", "sensor_bridge"]
    environment: *robot-env

  lab_optimizer:
    <<: *lab
    command: ["wander", "run", "optimizer"]
    volumes: ["${LAB_CONFIG_DIR:-./deploy/lab}:/etc/wander:ro", "./wander-data:/opt/wander/wander-data"]

  lab_recorder:
    <<: *lab
    command: ["wander", "run", "recorder"]
    volumes: ["${LAB_CONFIG_DIR:-./deploy/lab}:/etc/wander:ro", "./recordings:/opt/wander/recordings"]

  # The browser console for the lab's tablet, on the workstation's port 8080 (lab network).
  lab_web_console:
    <<: *lab
    command: ["wander", "run", "console"]
    ports: ["8080:8080"]
    volumes: ["${LAB_CONFIG_DIR:-./deploy/lab}:/etc/wander:ro"]
    environment:
      <<: *lab-env
      WANDER_CONSOLE__HOST: 0.0.0.0

  # The Foxglove live bridge: its WebSocket server on the workstation's loopback (a container's
  # own loopback would be unreachable, so it listens on the container's address, published to
  # 127.0.0.1 only).
  lab_foxglove:
    <<: *lab
    command: ["wander", "run", "foxglove"]
    ports: ["127.0.0.1:8765:8765"]
    environment:
      <<: *lab-env
      WANDER_FOXGLOVE__HOST: 0.0.0.0
    volumes: ["${LAB_CONFIG_DIR:-./deploy/lab}:/etc/wander:ro"]

  # One-shot consoles from the lab: docker-compose --profile lab run --rm console wander status
  console:
    <<: *lab
    profiles: [console]
    command: ["wander", "status"]
    volumes: ["${LAB_CONFIG_DIR:-./deploy/lab}:/etc/wander:ro"]
