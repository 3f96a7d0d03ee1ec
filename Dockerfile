# One image for every service; the command picks the service (`wander run <name>`).
#
# Built from a wheelhouse with no network (`make image`: the wheels on the
# host, then `docker build --network none`), so it builds where no image or
# package registry is reachable. BASE_IMAGE is any Debian-based image with
# python3 (3.11, the wheels' Python) and its venv module: python:3.11-slim by
# default, or one made from Debian's packages (docs/deployment.md, "Deploying with
# docker-compose": debootstrap, then docker import).
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PIP_NO_INDEX=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /opt/wander

# The dependencies first, a layer of their own: it stays cached while only the
# project changes.
COPY wheels/deps/ /wheels/deps/
RUN python3 -m venv /opt/venv \
 && /opt/venv/bin/pip install --no-index --no-cache-dir /wheels/deps/*.whl

COPY wheels/wander-*.whl /wheels/
RUN /opt/venv/bin/pip install --no-index --no-cache-dir --find-links /wheels/deps /wheels/wander-*.whl \
 && wander keys > /dev/null

ENTRYPOINT []
CMD ["wander", "--help"]
