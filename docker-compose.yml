# The local stack, one container per service, configured through the
# environment (WANDER_* variables; see README "Configuration").
# Checked statically by tests/test_deployment.py (no Docker engine in CI).
x-wander: &wander
  image: wander:latest
  build: .
  restart: "no"
  depends_on: [router]
  environment: &wander-env
    WANDER_ROBOT_ID: ${WANDER_ROBOT_ID:-wander1}
    WANDER_ZENOH__MODE: peer
    WANDER_ZENOH__CONNECT: '["tcp/router:7447"]'
    WANDER_LOG_LEVEL: ${WANDER_LOG_LEVEL:-info}

services:
  router:
    image: eclipse/zenoh:1.0.0
    command: ["--no-multicast-scouting", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["7447:7447"]

  base_bridge:
    <<: *wander
    command: ["wander", "run", "base_bridge"]
    environment:
      <<: *wander-env
      WANDER_BASE_BRIDGE__DRIVER: ${WANDER_BASE_DRIVER:-mock}     # ros2 for a real base

  admittance:
    <<: *wander
    command: ["wander", "run", "admittance"]

  optimizer:
    <<: *wander
    command: ["wander", "run", "optimizer"]

  recorder:
    <<: *wander
    command: ["wander", "run", "recorder"]
    volumes: ["./recordings:/opt/wander/recordings"]

  sensor_bridge:
    <<: *wander
    command: ["wander", "run", "sensor_bridge"]
    environment:
      <<: *wander-env
      WANDER_SENSOR_BRIDGE__PERSON__PATH: ${WANDER_PERSON_PATH:-demo}
      WANDER_SENSOR_BRIDGE__DRIVER: ${WANDER_SENSOR_DRIVER:-mock}   # netft for an ATI Net F/T
      WANDER_SENSOR_BRIDGE__NETFT__HOST: ${WANDER_NETFT_HOST:-192.168.1.1}
