# `make run` and `make test` create .venv when it is missing and install into it first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test

.PHONY: install system-deps run quickstart test test-slow test-all golden image test-container clean

# what some tests need beyond Python, installed where apt and root allow (else they skip):
# OSMesa for offscreen rendering, a single-node Slurm (slurm-wlm, munge) and a PostgreSQL server
SYSTEM_PACKAGES := libosmesa6 slurm-wlm munge postgresql
system-deps:
	@missing=$$(for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	[ -z "$$missing" ] || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null \
	  && (apt-get install -y -q $$missing >/dev/null 2>&1 || (apt-get update -q >/dev/null && apt-get install -y -q $$missing >/dev/null)) \
	  || echo "note: not installed: $$missing; the tests that need them will be skipped"; }

$(STAMP): pyproject.toml  ## what running needs (no test tools), and the compiled update step
	[ -x $(PY) ] || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# the CPU wheel of torch first: a bare `torch` requirement may pull a multi-GB CUDA build
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e .
	$(PY) -m safecrl.build || true
	touch $(STAMP)

$(TEST_STAMP): $(STAMP)  ## the test tools on top
	$(PY) -m pip install -q -e ".[test]"
	touch $(TEST_STAMP)

install: $(STAMP)

run: install  ## the paper's protocol: PPO on Damaged HalfCheetah Velocity, 8 tasks x 1M steps
	$(PY) -m safecrl $(ARGS)

quickstart: install  ## the same 8-task cycle with tiny budgets (about a minute)
	$(PY) -m safecrl experiment=quickstart $(ARGS)

test: $(TEST_STAMP) system-deps  ## the library's suite, one worker per core: what a change to safecrl must pass
	$(PY) -m pytest -q -n auto --dist loadgroup -m "not slow"

test-slow: $(TEST_STAMP) system-deps  ## the environment-bound and long checks: Slurm and PostgreSQL, the wheel, all 27 golden runs (a change meant to compute the same must pass it)
	$(PY) -m pytest -q -n auto --dist loadgroup -m slow

test-all: test test-slow

golden: install  ## regenerate the golden tiny runs (tests/data/golden/) on purpose: say why in the commit
	$(PY) tests/golden.py

image:  ## the container image with podman, its base made with debootstrap where no registry is reachable
	bash docker/build_image.sh

test-container: $(TEST_STAMP)  ## build the image, then the quickstart, report, video and a read-only non-root run inside it
	bash docker/test_container.sh

clean:
	rm -rf outputs multirun .pytest_cache
