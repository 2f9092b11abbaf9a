# `make run` and `make test` create .venv when it is missing and install into it first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install system-deps run quickstart test clean

# offscreen rendering (Safe Continual World scenes) needs OSMesa; installed where apt and root allow
system-deps:
	@ldconfig -p 2>/dev/null | grep -q libOSMesa || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null \
	  && (apt-get install -y -q libosmesa6 >/dev/null 2>&1 || (apt-get update -q >/dev/null && apt-get install -y -q libosmesa6 >/dev/null)) \
	  || echo "note: libosmesa6 not installed; rendering tests will be skipped"; }

$(STAMP): pyproject.toml
	[ -x $(PY) ] || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# the CPU wheel of torch first: a bare `torch` requirement may pull a multi-GB CUDA build
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

run: install  ## the paper's protocol: PPO on Damaged HalfCheetah Velocity, 8 tasks x 1M steps
	$(PY) -m safecrl $(ARGS)

quickstart: install  ## the same 8-task cycle with tiny budgets (about a minute)
	$(PY) -m safecrl experiment=quickstart $(ARGS)

test: install system-deps
	$(PY) -m pytest -q

clean:
	rm -rf outputs multirun .pytest_cache
