# Set-up is part of every target: the first run creates .venv and installs
# the project with its test tools; later runs reuse it.
VENV ?= .venv
PY := $(VENV)/bin/python

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $@

.PHONY: run test test-loaded bench bench-pbo bench-faults image compose-test
run: $(VENV)/.installed
	$(VENV)/bin/wander up --tune demo

test: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

# The suite on a busy machine: two CPU-bound processes beside it the whole time.
test-loaded: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	@pids=""; for i in 1 2; do python3 -c 'while True: pass' & pids="$$pids $$!"; done; \
	$(PY) -m pytest -q; rc=$$?; kill $$pids; exit $$rc

bench: $(VENV)/.installed
	$(VENV)/bin/wander bench loop --seconds 30 --rate 1000 --json

# The preference optimizer against the reference glis (installs the benchmark extra) and the CoSpar anchors.
bench-pbo: $(VENV)/.installed
	$(PY) -m pip install -q -e '.[bench]'
	$(VENV)/bin/wander bench pbo --anchors cospar --json > bench-pbo.json
	$(PY) -c "import json; from wander.evaluation.bench.pbo import table, more_answers_table; s = json.load(open('bench-pbo.json'))['summary']; print(table(s)); print(); print(more_answers_table(s))"

# The fault table and the lab flood on the simulated stack (about 4 minutes).
bench-faults: $(VENV)/.installed
	$(VENV)/bin/wander bench faults

# The image every compose service runs: the project's wheels and its
# dependencies' built on this host (the one step that needs a package index;
# none with WHEEL_CACHE, a folder of wheels that already has them all), then
# `docker build` with no network from that wheelhouse. Any Debian-based
# BASE_IMAGE with python3.11 and venv: `make image BASE_IMAGE=wander-base:bookworm`.
# Same sources, same wheel bytes and times (SOURCE_DATE_EPOCH, touch): the
# engine's layer cache then holds.
BASE_IMAGE ?= python:3.11-slim
DOCKER ?= docker
WHEEL_CACHE ?=
image: $(VENV)/.installed
	rm -rf wheels
	$(if $(WHEEL_CACHE),SOURCE_DATE_EPOCH=315532800 $(PY) -m pip wheel -q --no-index --find-links $(WHEEL_CACHE) . -w wheels/deps 2>/dev/null || )SOURCE_DATE_EPOCH=315532800 $(PY) -m pip wheel -q . -w wheels/deps
	mv wheels/deps/wander-*.whl wheels/
	touch -d @315532800 wheels/deps/*.whl wheels/*.whl
	DOCKER_BUILDKIT=0 $(DOCKER) build --network none --build-arg BASE_IMAGE=$(BASE_IMAGE) -t wander:latest .

# The compose deployment on a real engine (deploy/compose_check.py; docs/deployment.md,
# "Deploying with docker-compose"): installs docker.io, docker-compose and
# debootstrap when missing, starts dockerd when none runs, builds the images
# offline, runs the sim profile and the robot profile's router, tears down.
compose-test: $(VENV)/.installed
	$(PY) deploy/compose_check.py
