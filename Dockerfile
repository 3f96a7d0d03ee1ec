# One image for every service; the command picks the service.
FROM python:3.11-slim
WORKDIR /opt/wander
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY services ./services
RUN pip install --no-cache-dir .
ENTRYPOINT []
