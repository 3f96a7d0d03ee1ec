# The stack, one container per service, from one image, configured through
# the environment (WANDER_* variables; see README "Configuration").
# Profiles (mirrored by `wander up --profile`):
#   sim    everything on one host with the mock drivers
#   robot  the robot PC: the router (the only entry point from outside), bridges, controller
#   lab    the lab workstation: optimizer and recorder, reaching the robot through its router
#          (WANDER_ZENOH__CONNECT='["tcp/<robot>:7447"]'); the consoles run with `wander tune`, `wander record`...
# The variables read from the host are settings themselves (WANDER_<SECTION>__<FIELD>), so the
# same export configures `wander run` and `wander up` alike: real or mock drivers with
# WANDER_SENSOR_BRIDGE__DRIVER (mock | netft) and WANDER_BASE_BRIDGE__DRIVER (mock | ros2),
# the sensor's address WANDER_SENSOR_BRIDGE__NETFT__HOST, the walking path
# WANDER_SENSOR_BRIDGE__PERSON__PATH.
# On the robot, the loop's real-time tuning (README "Real-time tuning on the robot", which
# `wander up --profile robot` applies by itself): WANDER_REALTIME_PRIORITY=10 and
# WANDER_CPU_WAKEUP_LATENCY_US=0 on the three loop services; each is granted SYS_NICE and the
# PM QoS device below (unused unless those are set).
# Checked statically by tests/test_deployment.py (no Docker engine in CI).
x-wander: &wander
  image: wander:latest
  build: .
  restart: "no"
  environment: &wander-env
    WANDER_ROBOT_ID: ${WANDER_ROBOT_ID:-wander1}
    WANDER_ZENOH__MODE: peer
    WANDER_ZENOH__CONNECT: '["tcp/router:7447"]'
    WANDER_LOG_LEVEL: ${WANDER_LOG_LEVEL:-info}

x-lab-env: &lab-env
  <<: *wander-env
  WANDER_ZENOH__MODE: client          # through the robot's router only
  WANDER_ZENOH__CONNECT: '${WANDER_ZENOH__CONNECT:-["tcp/router:7447"]}'

services:
  router:
    image: eclipse/zenoh:1.0.0
    command: ["--no-multicast-scouting", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["7447:7447"]
    profiles: [sim, robot]

  base_bridge:
    <<: *wander
    command: ["wander", "run", "base_bridge"]
    profiles: [sim, robot]
    cap_add: [SYS_NICE]
    devices: ["/dev/cpu_dma_latency:/dev/cpu_dma_latency"]
    depends_on: [router]
    environment:
      <<: *wander-env
      WANDER_BASE_BRIDGE__DRIVER: ${WANDER_BASE_BRIDGE__DRIVER:-mock}

  admittance:
    <<: *wander
    command: ["wander", "run", "admittance"]
    profiles: [sim, robot]
    cap_add: [SYS_NICE]
    devices: ["/dev/cpu_dma_latency:/dev/cpu_dma_latency"]
    depends_on: [router]

  sensor_bridge:
    <<: *wander
    command: ["wander", "run", "sensor_bridge"]
    profiles: [sim, robot]
    cap_add: [SYS_NICE]
    devices: ["/dev/cpu_dma_latency:/dev/cpu_dma_latency"]
    depends_on: [router]
    environment:
      <<: *wander-env
      WANDER_SENSOR_BRIDGE__DRIVER: ${WANDER_SENSOR_BRIDGE__DRIVER:-mock}
      WANDER_SENSOR_BRIDGE__NETFT__HOST: ${WANDER_SENSOR_BRIDGE__NETFT__HOST:-192.168.1.1}
      WANDER_SENSOR_BRIDGE__PERSON__PATH: ${WANDER_SENSOR_BRIDGE__PERSON__PATH:-demo}

  optimizer:
    <<: *wander
    command: ["wander", "run", "optimizer"]
    profiles: [sim, lab]
    volumes: ["./wander-data:/opt/wander/wander-data"]
    environment: *lab-env

  recorder:
    <<: *wander
    command: ["wander", "run", "recorder"]
    profiles: [sim, lab]
    volumes: ["./recordings:/opt/wander/recordings"]
    environment: *lab-env
