# The sim profile's router from the eclipse/zenoh image instead of the project's:
#   docker-compose -f docker-compose.yml -f deploy/zenohd.yml --profile sim up -d
# (the image from a registry: docker pull eclipse/zenoh:1.0.0, or docker load where there is none).
# The robot profile's router stays the project's: its access control is made from the
# robot's configuration (router.toml).
services:
  router:
    image: ${ZENOH_IMAGE:-eclipse/zenoh:1.0.0}
    command: ["--no-multicast-scouting", "--listen", "tcp/0.0.0.0:7447"]
